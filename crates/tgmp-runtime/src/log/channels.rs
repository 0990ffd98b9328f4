//! The MCAP channels of a runtime log: one per service (topics named after the services), plus
//! the per-tick policy record and the transition events. Every channel is JSON with a JSON
//! Schema, which Foxglove shows without ROS; the elevation map uses `foxglove.Grid`.
//!
//! Each channel's message is one Rust type ([`Message`]): serde gives its JSON
//! ([`super::json`]) and schemars its schema ([`schema`]), from the same definition.

use schemars::JsonSchema;
use schemars::generate::SchemaSettings;
use serde::Serialize;

use super::foxglove::{Grid, PointCloud};
use super::json::{StatusRecord, TickRecord, TransitionRecord};
use crate::msg::{OperatorCommand, RobotCommand, RobotState};

/// Topic of the per-tick record (tick time, mode, policy inputs and output).
pub const TICK_TOPIC: &str = "tgmp/runtime/tick";
/// Topic of the transition events.
pub const EVENTS_TOPIC: &str = "tgmp/runtime/events";
/// MCAP metadata record that holds the run's resolved config and the policy contract.
pub const RUN_METADATA: &str = "tgmp.run";

/// The message type of a logged channel.
pub trait Message: Serialize + JsonSchema {
    /// The channel's schema name.
    const SCHEMA_NAME: &'static str;
}

impl Message for RobotState {
    const SCHEMA_NAME: &'static str = "tgmp.RobotState";
}

impl Message for RobotCommand {
    const SCHEMA_NAME: &'static str = "tgmp.RobotCommand";
}

impl Message for OperatorCommand {
    const SCHEMA_NAME: &'static str = "tgmp.OperatorCommand";
}

impl Message for StatusRecord {
    const SCHEMA_NAME: &'static str = "tgmp.RuntimeStatus";
}

impl Message for TickRecord {
    const SCHEMA_NAME: &'static str = "tgmp.Tick";
}

impl Message for TransitionRecord {
    const SCHEMA_NAME: &'static str = "tgmp.Transition";
}

impl Message for Grid {
    const SCHEMA_NAME: &'static str = "foxglove.Grid";
}

impl Message for PointCloud {
    const SCHEMA_NAME: &'static str = "foxglove.PointCloud";
}

/// The JSON Schema (draft 2020-12) of `M`'s channel, titled with its schema name and
/// self-contained (every subschema inline, no references).
pub fn schema<M: Message>() -> serde_json::Value {
    let mut schema = SchemaSettings::draft2020_12()
        .with(|s| s.inline_subschemas = true)
        .into_generator()
        .into_root_schema_for::<M>();
    schema.insert("title".into(), M::SCHEMA_NAME.into());
    schema.to_value()
}

#[cfg(test)]
mod tests {
    use std::collections::{BTreeMap, HashMap};

    use mcap::records::Record;
    use serde::de::DeserializeOwned;
    use serde_json::{Value, json};

    use super::*;
    use crate::config::{LogConfig, ServicesConfig};
    use crate::controller::PolicyIo;
    use crate::log::json::{self as log_json, DecodeError};
    use crate::log::{LogReader, Logger};
    use crate::msg::{self, ElevationMap, RuntimeStatus};
    use crate::state_machine::{Mode, Transition, TransitionReason, fault};

    /// Every message of a log with its topic and the schema its channel was written with.
    fn messages(bytes: &[u8]) -> Vec<(String, Value, Vec<u8>)> {
        let mut schemas = HashMap::new();
        let mut channels = HashMap::new();
        let mut out = Vec::new();
        for record in LogReader::new(bytes).unwrap() {
            match record {
                Record::Schema { header, data } => {
                    assert_eq!(header.encoding, "jsonschema");
                    schemas.insert(header.id, serde_json::from_slice::<Value>(&data).unwrap());
                }
                Record::Channel(c) => {
                    channels.insert(c.id, (c.topic, c.schema_id));
                }
                Record::Message { header, data } => {
                    let (topic, schema) = &channels[&header.channel_id];
                    out.push((topic.clone(), schemas[schema].clone(), data.into_owned()));
                }
                _ => {}
            }
        }
        out
    }

    /// A log of every channel, written by the logger, with NaN and infinities in every kind
    /// of float field.
    fn written_log() -> Vec<u8> {
        let path = std::env::temp_dir().join(format!("tgmp-schemas-{}.mcap", std::process::id()));
        let mut log = Logger::create(
            &path,
            &LogConfig::default(),
            &ServicesConfig::default(),
            BTreeMap::new(),
        )
        .unwrap();
        let mut state = msg::RobotState {
            time_ns: 1,
            sequence: 2,
            ..msg::RobotState::default()
        };
        state.tau[2] = f64::NAN;
        state.gyro = [f64::INFINITY, f64::NEG_INFINITY, -0.0];
        log.state(3, &state);
        log.operator(
            4,
            &msg::OperatorCommand {
                velocity: [f64::NAN, 0.5, f64::INFINITY],
                request: 1,
                ..msg::OperatorCommand::default()
            },
        );
        let mut command = msg::RobotCommand::default();
        command.q_target[0] = f64::NAN;
        log.command(&command);
        log.status(&RuntimeStatus {
            mode: 3,
            active_faults: fault::NONFINITE_STATE,
            seen_faults: fault::NONFINITE_STATE | fault::MAP_STALE,
            ..RuntimeStatus::default()
        });
        let mut io = PolicyIo::default();
        io.proprio[0] = f32::NAN;
        io.action[25] = f32::NEG_INFINITY;
        let tick = log_json::TickRecord {
            time_ns: 5,
            dt_s: 0.02,
            tick: 1,
            mode: 2,
            deadline_missed: true,
            io: Some(io),
        };
        log.tick(&tick);
        log.tick(&log_json::TickRecord {
            dt_s: f64::INFINITY,
            io: None,
            ..tick
        });
        log.transition(
            6,
            &Transition {
                from: Mode::Walking,
                to: Mode::Damping,
                reason: TransitionReason::Fault,
                faults: fault::NONFINITE_STATE,
            },
        );
        let mut map = ElevationMap::zeroed_box();
        map.origin = [f64::NAN, -1.0];
        map.resolution = 0.05;
        map.rows = 2;
        map.cols = 3;
        map.heights[1] = f32::NAN;
        log.map(7, &map);
        map.rows = u32::MAX;
        log.map(8, &map);
        let mut cloud = msg::PointCloud::zeroed_box();
        cloud.sensor_quat = [1.0, 0.0, 0.0, f64::NAN];
        cloud.count = 2;
        cloud.points[1] = [f32::NAN, 1.0, 2.0];
        log.points(9, &cloud);
        log.finish().unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let _ = std::fs::remove_file(&path);
        bytes
    }

    /// Whether `bytes` decode as the message type of `topic` (None for the channels that are
    /// written only).
    fn decodes(topic: &str, bytes: &[u8]) -> Option<bool> {
        fn ok<M: DeserializeOwned>(bytes: &[u8]) -> bool {
            log_json::decode::<M>(bytes).is_ok()
        }
        let s = ServicesConfig::default();
        Some(match topic {
            t if t == s.robot_state => ok::<msg::RobotState>(bytes),
            t if t == s.robot_command => ok::<msg::RobotCommand>(bytes),
            t if t == s.operator => ok::<msg::OperatorCommand>(bytes),
            t if t == s.points => ok::<PointCloud>(bytes),
            t if t == s.elevation => log_json::decode::<Grid>(bytes)
                .and_then(|g| g.to_map())
                .is_ok(),
            TICK_TOPIC => ok::<TickRecord>(bytes),
            _ => return None,
        })
    }

    /// The messages made from `message` by breaking it once: each field removed (but the
    /// optional ones), each field given a wrong type, and each float array given a bad
    /// element and a wrong length.
    fn broken(message: &Value) -> Vec<(String, Value)> {
        let obj = message.as_object().unwrap();
        let mut out = Vec::new();
        for (key, value) in obj {
            if key != "deadline_missed" && key != "overflow" {
                let mut m = obj.clone();
                m.remove(key);
                out.push((format!("without `{key}`"), Value::Object(m)));
            }
            let mut m = obj.clone();
            m.insert(key.clone(), json!({"wrong": true}));
            out.push((format!("`{key}` of the wrong type"), Value::Object(m)));
            if let Value::Array(a) = value
                && a.first().is_some_and(|v| v.is_number() || v.is_string())
                && !key.ends_with("names")
            {
                let mut m = obj.clone();
                m[key.as_str()][0] = json!("nan");
                out.push((format!("`{key}[0]` a bad float"), Value::Object(m)));
                let mut m = obj.clone();
                m[key.as_str()].as_array_mut().unwrap().pop();
                out.push((format!("`{key}` one short"), Value::Object(m)));
            }
        }
        out
    }

    #[test]
    fn every_written_message_fits_its_schema_and_every_broken_one_does_not() {
        let written = messages(&written_log());
        let topics: std::collections::BTreeSet<&str> =
            written.iter().map(|(t, _, _)| t.as_str()).collect();
        assert_eq!(topics.len(), 8, "{topics:?}");
        let mut nonfinite = 0;
        for (topic, schema, data) in &written {
            let validator = jsonschema::validator_for(schema)
                .unwrap_or_else(|e| panic!("{topic}: the schema is not a valid schema: {e}"));
            let message: Value = serde_json::from_slice(data).unwrap();
            if let Err(e) = validator.validate(&message) {
                panic!("{topic}: {message} does not fit its schema: {e}");
            }
            let text = String::from_utf8_lossy(data);
            nonfinite += usize::from(text.contains("\"NaN\"") || text.contains("Infinity\""));
            assert_ne!(
                decodes(topic, data),
                Some(false),
                "{topic}: does not decode"
            );
            for (what, bad) in broken(&message) {
                assert!(
                    !validator.is_valid(&bad),
                    "{topic}: the schema accepts a message {what}: {bad}"
                );
                let bytes = serde_json::to_vec(&bad).unwrap();
                assert_ne!(
                    decodes(topic, &bytes),
                    Some(true),
                    "{topic}: decodes {what}"
                );
            }
        }
        assert_eq!(nonfinite, 8, "messages with non-finite values");
    }

    #[test]
    fn schemas_are_titled_and_self_contained() {
        let s = schema::<TickRecord>();
        assert_eq!(s["title"], "tgmp.Tick");
        assert_eq!(s["$schema"], "https://json-schema.org/draft/2020-12/schema");
        assert!(!s.to_string().contains("$ref"), "{s}");
        assert_eq!(
            schema::<msg::RobotState>()["properties"]["q"]["maxItems"],
            msg::NUM_MOTORS
        );
    }

    /// The bundled sim2sim recording, written by the hand-written encoders these types replace.
    fn recording() -> Vec<u8> {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../assets/sim2sim/recording.mcap"
        );
        std::fs::read(path).unwrap()
    }

    fn round_trip<M: DeserializeOwned + Serialize>(data: &[u8]) -> Result<Vec<u8>, DecodeError> {
        log_json::decode::<M>(data).map(|m| log_json::encode(&m))
    }

    #[test]
    fn the_bundled_recording_decodes_and_encodes_back_to_the_same_bytes() {
        let s = ServicesConfig::default();
        let validators: HashMap<&str, jsonschema::Validator> = [
            (s.robot_state.as_str(), schema::<msg::RobotState>()),
            (&s.robot_command, schema::<msg::RobotCommand>()),
            (&s.operator, schema::<msg::OperatorCommand>()),
            (&s.status, schema::<StatusRecord>()),
            (&s.elevation, schema::<Grid>()),
            (TICK_TOPIC, schema::<TickRecord>()),
            (EVENTS_TOPIC, schema::<TransitionRecord>()),
        ]
        .into_iter()
        .map(|(topic, schema)| (topic, jsonschema::validator_for(&schema).unwrap()))
        .collect();
        let mut counts = BTreeMap::new();
        for (topic, _, data) in messages(&recording()) {
            let again = match topic.as_str() {
                t if t == s.robot_state => round_trip::<msg::RobotState>(&data),
                t if t == s.robot_command => round_trip::<msg::RobotCommand>(&data),
                t if t == s.operator => round_trip::<msg::OperatorCommand>(&data),
                t if t == s.status => log_json::decode::<RuntimeStatus>(&data)
                    .map(|m| log_json::encode(&StatusRecord::from(&m))),
                t if t == s.elevation => log_json::decode::<Grid>(&data)
                    .and_then(|g| g.to_map())
                    .map(|m| log_json::encode(&Grid::from_map(&m))),
                TICK_TOPIC => round_trip::<TickRecord>(&data),
                EVENTS_TOPIC => Ok(data.clone()),
                other => panic!("unexpected topic {other}"),
            };
            let again = again.unwrap_or_else(|e| panic!("{topic}: {e}"));
            let message: Value = serde_json::from_slice(&data).unwrap();
            // The recording predates `deadline_missed`, which reads back as false and is
            // written since.
            let expected = match topic.as_str() {
                TICK_TOPIC => {
                    let mut m = message.clone();
                    m["deadline_missed"] = json!(false);
                    serde_json::to_vec(&m).unwrap()
                }
                _ => data.clone(),
            };
            let differs = again.iter().zip(&expected).position(|(a, b)| a != b);
            assert!(
                again == expected,
                "{topic}: re-encoded differently from byte {differs:?} of {}",
                String::from_utf8_lossy(&data)
            );
            assert!(
                validators[topic.as_str()].is_valid(&message),
                "{topic}: {message} does not fit the derived schema"
            );
            *counts.entry(topic).or_insert(0) += 1;
        }
        assert_eq!(counts.len(), 7, "{counts:?}");
    }
}
