//! JSON encoding of the logged messages and its exact inverse (used by replay), both derived with
//! serde from one definition per message: the service payloads of [`crate::msg`], the records
//! below, and the Foxglove messages of [`super::foxglove`]. Each channel's JSON Schema derives
//! from the same definition ([`super::channels`]).
//!
//! Floats are written as [`crate::nonfinite`] says (NaN and infinities as strings). Object keys
//! come out sorted, as logs have always had them: the message goes through a
//! `serde_json::Value`, whose objects keep their keys in order.

use std::borrow::Cow;

use schemars::{JsonSchema, Schema, SchemaGenerator, json_schema};
use serde::de::{self, DeserializeOwned, Deserializer};
use serde::ser::Serializer;
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

use crate::controller::PolicyIo;
use crate::msg::RuntimeStatus;
use crate::nonfinite::Float;
use crate::state_machine::{Mode, Transition, fault};

/// A JSON message that does not decode into its payload type.
#[derive(Debug, thiserror::Error)]
pub enum DecodeError {
    /// The bytes are not JSON.
    #[error("invalid JSON: {0}")]
    Json(serde_json::Error),
    /// A field is missing, or has the wrong type, length or value.
    #[error("{}{message}", in_field(.field))]
    Field {
        /// Path of the field (`pose.position`, `q[3]`), None for the message itself.
        field: Option<String>,
        /// What is wrong.
        message: String,
    },
}

fn in_field(field: &Option<String>) -> String {
    field
        .as_ref()
        .map(|f| format!("field `{f}`: "))
        .unwrap_or_default()
}

impl DecodeError {
    /// A bad value of the field at `path`.
    pub fn field(path: &str, message: impl Into<String>) -> Self {
        Self::Field {
            field: Some(path.to_owned()),
            message: message.into(),
        }
    }
}

impl From<serde_path_to_error::Error<serde_json::Error>> for DecodeError {
    fn from(e: serde_path_to_error::Error<serde_json::Error>) -> Self {
        let path = e.path().to_string();
        let inner = e.into_inner();
        if !inner.is_data() {
            return Self::Json(inner);
        }
        Self::Field {
            field: (path != ".").then_some(path),
            message: inner.to_string(),
        }
    }
}

/// `message` as logged.
pub fn encode<M: Serialize>(message: &M) -> Vec<u8> {
    // The logged types serialise into a `Value` without error (string keys, infallible fields),
    // and a `Value` into memory too.
    serde_json::to_value(message)
        .and_then(|v| serde_json::to_vec(&v))
        .unwrap_or_default()
}

/// Decodes [`encode`].
///
/// # Errors
/// [`DecodeError`] naming the first bad field.
pub fn decode<M: DeserializeOwned>(bytes: &[u8]) -> Result<M, DecodeError> {
    let mut de = serde_json::Deserializer::from_slice(bytes);
    let message = serde_path_to_error::deserialize(&mut de)?;
    de.end().map_err(DecodeError::Json)?;
    Ok(message)
}

/// One tick as logged on `tgmp/runtime/tick`: the tick's time and period, its mode, whether its
/// command missed the deadline (one period after the tick's scheduled time), and the policy's
/// inputs and output when it ran. The loop logs it, and replay reads it back and logs its own.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct TickRecord {
    /// Tick time, runtime clock, ns.
    pub time_ns: u64,
    /// Period passed to the tick, s.
    #[serde(with = "Float::<f64>")]
    pub dt_s: f64,
    /// Tick counter.
    pub tick: u64,
    /// Mode after the tick.
    pub mode: u32,
    /// The tick's command missed its deadline (false in logs made before this was logged).
    #[serde(default)]
    pub deadline_missed: bool,
    /// The policy's inputs and output, when it ran: `policy_ran`, then (when true) `proprio`,
    /// `height_scan` and `action` beside the other fields.
    #[serde(flatten, with = "PolicyRun")]
    pub io: Option<PolicyIo>,
}

/// The serde adapter and schema of [`TickRecord::io`].
struct PolicyRun;

impl PolicyRun {
    fn serialize<S: Serializer>(io: &Option<PolicyIo>, serializer: S) -> Result<S::Ok, S::Error> {
        #[derive(Serialize)]
        struct Ran<'a> {
            policy_ran: bool,
            #[serde(flatten)]
            io: Option<&'a PolicyIo>,
        }
        Ran {
            policy_ran: io.is_some(),
            io: io.as_ref(),
        }
        .serialize(serializer)
    }

    fn deserialize<'de, D: Deserializer<'de>>(
        deserializer: D,
    ) -> Result<Option<PolicyIo>, D::Error> {
        let mut fields = Map::<String, Value>::deserialize(deserializer)?;
        let ran = fields
            .remove("policy_ran")
            .ok_or_else(|| de::Error::missing_field("policy_ran"))?;
        let Value::Bool(ran) = ran else {
            return Err(de::Error::custom(format_args!(
                "field `policy_ran`: invalid type: {ran}, expected a boolean"
            )));
        };
        if !ran {
            return Ok(None);
        }
        serde_path_to_error::deserialize(Value::Object(fields))
            .map(Some)
            .map_err(|e| de::Error::custom(format_args!("field `{}`: {}", e.path(), e.inner())))
    }
}

impl JsonSchema for PolicyRun {
    fn inline_schema() -> bool {
        true
    }

    fn schema_name() -> Cow<'static, str> {
        "PolicyRun".into()
    }

    fn json_schema(generator: &mut SchemaGenerator) -> Schema {
        let io = PolicyIo::json_schema(generator);
        let mut properties = io.get("properties").cloned().unwrap_or_default();
        if let Value::Object(p) = &mut properties {
            p.insert(
                "policy_ran".into(),
                serde_json::json!({
                    "type": "boolean",
                    "description": "The policy ran this tick: its inputs and output follow.",
                }),
            );
        }
        json_schema!({
            "type": "object",
            "properties": properties,
            "required": ["policy_ran"],
            "if": {"properties": {"policy_ran": {"const": true}}},
            "then": {"required": io.get("required").cloned().unwrap_or_default()},
        })
    }
}

/// A set of [`fault`] bits as their names, in bit order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FaultNames(pub u64);

impl Serialize for FaultNames {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_seq(fault::names(self.0))
    }
}

impl JsonSchema for FaultNames {
    fn inline_schema() -> bool {
        true
    }

    fn schema_name() -> Cow<'static, str> {
        "FaultNames".into()
    }

    fn json_schema(_: &mut SchemaGenerator) -> Schema {
        let names: Vec<&str> = fault::NAMES.iter().map(|(_, name)| *name).collect();
        json_schema!({"type": "array", "items": {"enum": names}})
    }
}

/// `tgmp/runtime/status` as logged: the status's fields plus readable names of its mode and
/// faults. It decodes as a [`RuntimeStatus`] (the names are left out).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, JsonSchema)]
pub struct StatusRecord {
    /// The status.
    #[serde(flatten)]
    pub status: RuntimeStatus,
    /// Name of `mode` (`unknown` for a value that is no mode).
    pub mode_name: &'static str,
    /// Names of `active_faults`.
    pub active_fault_names: FaultNames,
    /// Names of `seen_faults`.
    pub seen_fault_names: FaultNames,
}

impl From<&RuntimeStatus> for StatusRecord {
    fn from(s: &RuntimeStatus) -> Self {
        Self {
            status: *s,
            mode_name: Mode::from_u32(s.mode).map_or("unknown", Mode::name),
            active_fault_names: FaultNames(s.active_faults),
            seen_fault_names: FaultNames(s.seen_faults),
        }
    }
}

/// A transition as logged on `tgmp/runtime/events`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, JsonSchema)]
pub struct TransitionRecord {
    /// Tick time of the transition, runtime clock, ns.
    pub time_ns: u64,
    /// Mode before.
    pub from: &'static str,
    /// Mode after.
    pub to: &'static str,
    /// Why, by name.
    pub reason: &'static str,
    /// Why, as its `TransitionReason` value.
    pub reason_code: u32,
    /// The faults active at the transition, as bits.
    pub faults: u64,
    /// The same faults by name.
    pub fault_names: FaultNames,
}

impl TransitionRecord {
    /// The record of `t` at `time_ns`.
    pub fn new(time_ns: u64, t: &Transition) -> Self {
        Self {
            time_ns,
            from: t.from.name(),
            to: t.to.name(),
            reason: t.reason.name(),
            reason_code: t.reason as u32,
            faults: t.faults,
            fault_names: FaultNames(t.faults),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::RobotState;
    use crate::state_machine::TransitionReason;

    #[test]
    fn states_round_trip_bit_for_bit_with_nonfinite_values() {
        let mut s = RobotState::default();
        for k in 0..28 {
            s.q[k] = 0.1 * k as f64 + 1e-17;
            s.qdot[k] = -1.0 / (k as f64 + 3.0);
        }
        s.tau[2] = f64::NAN;
        s.tau[3] = f64::NEG_INFINITY;
        s.gyro = [f64::MIN_POSITIVE, 1e300, -0.0];
        let back: RobotState = decode(&encode(&s)).unwrap();
        assert_eq!(back.q.map(f64::to_bits), s.q.map(f64::to_bits));
        assert_eq!(back.qdot.map(f64::to_bits), s.qdot.map(f64::to_bits));
        assert_eq!(back.tau.map(f64::to_bits), s.tau.map(f64::to_bits));
        assert_eq!(back.gyro.map(f64::to_bits), s.gyro.map(f64::to_bits));
    }

    #[test]
    fn ticks_round_trip_with_and_without_the_policy() {
        let mut io = PolicyIo::default();
        io.action[3] = 0.1;
        io.action[4] = f32::NAN;
        io.proprio[400] = 1.0 / 3.0;
        io.height_scan[0] = f32::NEG_INFINITY;
        let record = TickRecord {
            time_ns: 9,
            dt_s: 0.02,
            tick: 4,
            mode: 2,
            deadline_missed: true,
            io: Some(io),
        };
        let bytes = encode(&record);
        let back: TickRecord = decode(&bytes).unwrap();
        let (a, b) = (back.io.unwrap(), io);
        assert_eq!(a.action.map(f32::to_bits), b.action.map(f32::to_bits));
        assert_eq!(a.proprio.map(f32::to_bits), b.proprio.map(f32::to_bits));
        assert_eq!(
            a.height_scan.map(f32::to_bits),
            b.height_scan.map(f32::to_bits)
        );
        assert_eq!((back.time_ns, back.tick, back.mode), (9, 4, 2));
        assert!(back.deadline_missed && back.dt_s == 0.02);
        let idle = TickRecord { io: None, ..record };
        assert_eq!(decode::<TickRecord>(&encode(&idle)).unwrap(), idle);
        // Logs made before `deadline_missed` was logged.
        let old: TickRecord =
            decode(br#"{"dt_s":0.02,"mode":1,"policy_ran":false,"tick":1,"time_ns":4}"#).unwrap();
        assert!(!old.deadline_missed && old.io.is_none());
    }

    #[test]
    fn bad_fields_are_named_and_never_panic() {
        let state = String::from_utf8(encode(&RobotState::default())).unwrap();
        let tick = String::from_utf8(encode(&TickRecord {
            time_ns: 1,
            dt_s: 0.02,
            tick: 1,
            mode: 2,
            deadline_missed: false,
            io: Some(PolicyIo::default()),
        }))
        .unwrap();
        let cases: [(String, &str); 8] = [
            (
                state.replacen("\"q\":[0.0,", "\"q\":[\"x\",", 1),
                "field `q[0]`",
            ),
            (
                state.replacen("\"q\":[0.0,", "\"q\":[", 1),
                "field `q`: invalid length 27",
            ),
            (
                state.replacen("\"sequence\":0", "\"sequence\":-1", 1),
                "field `sequence`",
            ),
            (
                state.replacen("\"gyro\"", "\"gyr\"", 1),
                "missing field `gyro`",
            ),
            (
                tick.replacen("\"action\":[0.0,", "\"action\":[true,", 1),
                "field `action[0]`",
            ),
            (
                tick.replacen("\"policy_ran\":true", "\"policy_ran\":1", 1),
                "field `policy_ran`",
            ),
            (
                tick.replacen("\"dt_s\":0.02", "\"dt_s\":\"fast\"", 1),
                "field `dt_s`",
            ),
            (state[..state.len() / 2].to_owned(), "invalid JSON"),
        ];
        for (k, (text, expected)) in cases.iter().enumerate() {
            let err = if (4..7).contains(&k) {
                decode::<TickRecord>(text.as_bytes()).unwrap_err()
            } else {
                decode::<RobotState>(text.as_bytes()).unwrap_err()
            };
            assert!(err.to_string().contains(expected), "{k}: {err}");
        }
    }

    #[test]
    fn status_and_transition_records_carry_the_names() {
        let s = RuntimeStatus {
            mode: 2,
            active_faults: fault::MAP_STALE,
            seen_faults: fault::MAP_STALE | fault::ATTITUDE,
            tick: 7,
            ..RuntimeStatus::default()
        };
        let bytes = encode(&StatusRecord::from(&s));
        let v: Value = serde_json::from_slice(&bytes).unwrap();
        assert_eq!(v["mode_name"], "walking");
        assert_eq!(
            v["seen_fault_names"],
            serde_json::json!(["attitude", "map_stale"])
        );
        assert_eq!(decode::<RuntimeStatus>(&bytes).unwrap(), s);
        let t = Transition {
            from: Mode::Walking,
            to: Mode::Damping,
            reason: TransitionReason::OperatorTimeout,
            faults: fault::OPERATOR_TIMEOUT,
        };
        let v: Value = serde_json::from_slice(&encode(&TransitionRecord::new(5, &t))).unwrap();
        assert_eq!(
            v,
            serde_json::json!({
                "time_ns": 5, "from": "walking", "to": "damping", "reason": "operator_timeout",
                "reason_code": 9, "faults": fault::OPERATOR_TIMEOUT,
                "fault_names": ["operator_timeout"],
            })
        );
    }
}
