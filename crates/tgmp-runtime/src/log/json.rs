//! JSON encoding of the logged messages and its exact inverse (used by replay).
//!
//! Finite floats are JSON numbers written with the shortest representation that reads back to
//! the same bits; NaN and infinities (which JSON lacks, and which a fault log must keep) are the
//! strings `"NaN"`, `"Infinity"` and `"-Infinity"`. The elevation map is a `foxglove.Grid`
//! whose `data` is base64 of little-endian float32 cells, columns along the map's x axis.

use serde_json::{Map, Value, json};

use crate::controller::PolicyIo;
use crate::msg::{
    ElevationMap, GRID_CAPACITY, OperatorCommand, PointCloud, RobotCommand, RobotState,
    RuntimeStatus,
};
use crate::state_machine::{Mode, Transition, TransitionReason, fault};

/// A JSON message that does not decode into its payload type.
#[derive(Debug, thiserror::Error)]
pub enum DecodeError {
    /// The bytes are not JSON.
    #[error("invalid JSON: {0}")]
    Json(#[from] serde_json::Error),
    /// A field is missing or has the wrong type or length.
    #[error("field `{0}` is missing or malformed")]
    Field(&'static str),
}

/// A float as JSON (strings for non-finite values).
pub fn float(v: f64) -> Value {
    if v.is_finite() {
        json!(v)
    } else if v.is_nan() {
        json!("NaN")
    } else if v > 0.0 {
        json!("Infinity")
    } else {
        json!("-Infinity")
    }
}

fn floats<T: Copy + Into<f64>>(values: &[T]) -> Value {
    Value::Array(values.iter().map(|&v| float(v.into())).collect())
}

fn read_float(v: &Value) -> Option<f64> {
    match v {
        Value::Number(n) => n.as_f64(),
        Value::String(s) => match s.as_str() {
            "NaN" => Some(f64::NAN),
            "Infinity" => Some(f64::INFINITY),
            "-Infinity" => Some(f64::NEG_INFINITY),
            _ => None,
        },
        _ => None,
    }
}

fn get<'a>(obj: &'a Value, key: &'static str) -> Result<&'a Value, DecodeError> {
    obj.get(key).ok_or(DecodeError::Field(key))
}

fn read_u64(obj: &Value, key: &'static str) -> Result<u64, DecodeError> {
    get(obj, key)?.as_u64().ok_or(DecodeError::Field(key))
}

fn read_f64(obj: &Value, key: &'static str) -> Result<f64, DecodeError> {
    read_float(get(obj, key)?).ok_or(DecodeError::Field(key))
}

fn read_array<const N: usize>(obj: &Value, key: &'static str) -> Result<[f64; N], DecodeError> {
    let arr = get(obj, key)?.as_array().ok_or(DecodeError::Field(key))?;
    if arr.len() != N {
        return Err(DecodeError::Field(key));
    }
    let mut out = [0.0; N];
    for (o, v) in out.iter_mut().zip(arr) {
        *o = read_float(v).ok_or(DecodeError::Field(key))?;
    }
    Ok(out)
}

fn read_array_f32<const N: usize>(obj: &Value, key: &'static str) -> Result<[f32; N], DecodeError> {
    // Every f32 is exactly representable as f64, so the round trip is exact.
    Ok(read_array::<N>(obj, key)?.map(|v| v as f32))
}

fn to_bytes(v: &Value) -> Vec<u8> {
    // Serialising a `Value` into memory cannot fail.
    serde_json::to_vec(v).unwrap_or_default()
}

/// `tgmp/robot/state` as JSON.
pub fn encode_state(s: &RobotState) -> Vec<u8> {
    to_bytes(&json!({
        "time_ns": s.time_ns,
        "sequence": s.sequence,
        "q": floats(&s.q),
        "qdot": floats(&s.qdot),
        "tau": floats(&s.tau),
        "base_quat": floats(&s.base_quat),
        "gyro": floats(&s.gyro),
        "accel": floats(&s.accel),
        "has_base_estimate": s.has_base_estimate,
        "base_pos": floats(&s.base_pos),
        "base_lin_vel": floats(&s.base_lin_vel),
    }))
}

/// Decodes [`encode_state`].
///
/// # Errors
/// [`DecodeError`] naming the first bad field.
pub fn decode_state(bytes: &[u8]) -> Result<RobotState, DecodeError> {
    let v: Value = serde_json::from_slice(bytes)?;
    Ok(RobotState {
        time_ns: read_u64(&v, "time_ns")?,
        sequence: read_u64(&v, "sequence")?,
        q: read_array(&v, "q")?,
        qdot: read_array(&v, "qdot")?,
        tau: read_array(&v, "tau")?,
        base_quat: read_array(&v, "base_quat")?,
        gyro: read_array(&v, "gyro")?,
        accel: read_array(&v, "accel")?,
        has_base_estimate: u32::try_from(read_u64(&v, "has_base_estimate")?)
            .map_err(|_| DecodeError::Field("has_base_estimate"))?,
        reserved: 0,
        base_pos: read_array(&v, "base_pos")?,
        base_lin_vel: read_array(&v, "base_lin_vel")?,
    })
}

/// `tgmp/robot/command` as JSON.
pub fn encode_command(c: &RobotCommand) -> Vec<u8> {
    to_bytes(&json!({
        "time_ns": c.time_ns,
        "sequence": c.sequence,
        "q_target": floats(&c.q_target),
        "qdot_target": floats(&c.qdot_target),
        "kp": floats(&c.kp),
        "kd": floats(&c.kd),
        "tau_ff": floats(&c.tau_ff),
        "mode": c.mode,
    }))
}

/// `tgmp/operator/command` as JSON.
pub fn encode_operator(c: &OperatorCommand) -> Vec<u8> {
    to_bytes(&json!({
        "time_ns": c.time_ns,
        "sequence": c.sequence,
        "velocity": floats(&c.velocity),
        "request": c.request,
    }))
}

/// Decodes [`encode_operator`].
///
/// # Errors
/// [`DecodeError`] naming the first bad field.
pub fn decode_operator(bytes: &[u8]) -> Result<OperatorCommand, DecodeError> {
    let v: Value = serde_json::from_slice(bytes)?;
    Ok(OperatorCommand {
        time_ns: read_u64(&v, "time_ns")?,
        sequence: read_u64(&v, "sequence")?,
        velocity: read_array(&v, "velocity")?,
        request: u32::try_from(read_u64(&v, "request")?)
            .map_err(|_| DecodeError::Field("request"))?,
        reserved: 0,
    })
}

fn fault_names(bits: u64) -> Value {
    Value::Array(fault::names(bits).map(|n| json!(n)).collect())
}

/// `tgmp/runtime/status` as JSON (numeric fields plus readable names).
pub fn encode_status(s: &RuntimeStatus) -> Vec<u8> {
    let mode = Mode::from_u32(s.mode).map_or("unknown", Mode::name);
    to_bytes(&json!({
        "time_ns": s.time_ns,
        "sequence": s.sequence,
        "tick": s.tick,
        "mode": s.mode,
        "mode_name": mode,
        "previous_mode": s.previous_mode,
        "active_faults": s.active_faults,
        "active_fault_names": fault_names(s.active_faults),
        "seen_faults": s.seen_faults,
        "seen_fault_names": fault_names(s.seen_faults),
        "last_reason": s.last_reason,
        "transitions": s.transitions,
        "clamped_targets": s.clamped_targets,
        "clamped_torques": s.clamped_torques,
        "deadline_misses": s.deadline_misses,
        "log_drops": s.log_drops,
        "last_tick_ns": s.last_tick_ns,
        "max_tick_ns": s.max_tick_ns,
    }))
}

/// One tick as logged on `tgmp/runtime/tick`: the tick's time and period, its mode, whether its
/// command missed the deadline (one period after the tick's scheduled time), and the policy's
/// inputs and output when it ran.
pub fn encode_tick(
    time_ns: u64,
    dt_s: f64,
    tick: u64,
    mode: u32,
    deadline_missed: bool,
    io: Option<&PolicyIo>,
) -> Vec<u8> {
    let mut obj = Map::new();
    obj.insert("time_ns".into(), json!(time_ns));
    obj.insert("dt_s".into(), float(dt_s));
    obj.insert("tick".into(), json!(tick));
    obj.insert("mode".into(), json!(mode));
    obj.insert("deadline_missed".into(), json!(deadline_missed));
    obj.insert("policy_ran".into(), json!(io.is_some()));
    if let Some(io) = io {
        obj.insert("proprio".into(), floats(&io.proprio));
        obj.insert("height_scan".into(), floats(&io.height_scan));
        obj.insert("action".into(), floats(&io.action));
    }
    to_bytes(&Value::Object(obj))
}

/// A decoded `tgmp/runtime/tick` record.
#[derive(Debug, Clone, PartialEq)]
pub struct TickRecord {
    /// Tick time, runtime clock, ns.
    pub time_ns: u64,
    /// Period passed to the tick, s.
    pub dt_s: f64,
    /// Tick counter.
    pub tick: u64,
    /// Mode after the tick.
    pub mode: u32,
    /// The tick's command missed its deadline (false in logs made before this was logged).
    pub deadline_missed: bool,
    /// The policy's inputs and output, when it ran.
    pub io: Option<PolicyIo>,
}

/// Decodes [`encode_tick`].
///
/// # Errors
/// [`DecodeError`] naming the first bad field.
pub fn decode_tick(bytes: &[u8]) -> Result<TickRecord, DecodeError> {
    let v: Value = serde_json::from_slice(bytes)?;
    let ran = get(&v, "policy_ran")?
        .as_bool()
        .ok_or(DecodeError::Field("policy_ran"))?;
    let io = if ran {
        Some(PolicyIo {
            proprio: read_array_f32(&v, "proprio")?,
            height_scan: read_array_f32(&v, "height_scan")?,
            action: read_array_f32(&v, "action")?,
        })
    } else {
        None
    };
    Ok(TickRecord {
        time_ns: read_u64(&v, "time_ns")?,
        dt_s: read_f64(&v, "dt_s")?,
        tick: read_u64(&v, "tick")?,
        mode: u32::try_from(read_u64(&v, "mode")?).map_err(|_| DecodeError::Field("mode"))?,
        deadline_missed: match v.get("deadline_missed") {
            None => false,
            Some(b) => b.as_bool().ok_or(DecodeError::Field("deadline_missed"))?,
        },
        io,
    })
}

/// A transition as logged on `tgmp/runtime/events`.
pub fn encode_transition(time_ns: u64, t: &Transition) -> Vec<u8> {
    to_bytes(&json!({
        "time_ns": time_ns,
        "from": t.from.name(),
        "to": t.to.name(),
        "reason": t.reason.name(),
        "reason_code": t.reason as u32,
        "faults": t.faults,
        "fault_names": fault_names(t.faults),
    }))
}

/// The reason names, for readers of the events channel.
pub fn reason_name(code: u32) -> &'static str {
    use TransitionReason as R;
    [
        R::None,
        R::RobotReady,
        R::StandComplete,
        R::OperatorStart,
        R::OperatorStop,
        R::OperatorDamp,
        R::Fault,
        R::MapFault,
        R::OperatorFault,
    ]
    .into_iter()
    .find(|r| *r as u32 == code)
    .map_or("unknown", TransitionReason::name)
}

/// `foxglove.Grid` field type code of float32 cells.
const FOXGLOVE_FLOAT32: u32 = 7;

/// `tgmp/perception/elevation` as a `foxglove.Grid` in the world frame `map`: grid column `c`
/// is map row `i` (along x), grid row `r` is map column `j` (along y), so Foxglove draws the
/// cell at its true position.
///
/// A map whose `rows * cols` exceeds what the message holds ([`GRID_CAPACITY`]; the runtime
/// rejects it) is logged with no cells and its dimensions under `overflow` (`rows`, `cols`), so
/// that encoding it costs no more than a valid map and replay rejects it as the run did.
pub fn encode_elevation(m: &ElevationMap) -> Vec<u8> {
    let (rows, cols) = (m.rows as usize, m.cols as usize);
    let fits = rows.checked_mul(cols).is_some_and(|n| n <= GRID_CAPACITY);
    let mut bytes = Vec::new();
    if fits {
        bytes.reserve(4 * rows * cols);
        for j in 0..cols {
            for i in 0..rows {
                bytes.extend_from_slice(&m.heights[i * cols + j].to_le_bytes());
            }
        }
    }
    let mut grid = json!({
        "timestamp": {"sec": m.time_ns / 1_000_000_000, "nsec": m.time_ns % 1_000_000_000},
        "frame_id": "map",
        "pose": {
            "position": {"x": float(m.origin[0]), "y": float(m.origin[1]), "z": 0.0},
            "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
        },
        "column_count": m.rows,
        "cell_size": {"x": float(m.resolution), "y": float(m.resolution)},
        "row_stride": 4 * u64::from(m.rows),
        "cell_stride": 4,
        "fields": [{"name": "elevation", "offset": 0, "type": FOXGLOVE_FLOAT32}],
        "data": base64_encode(&bytes),
    });
    if !fits {
        grid["overflow"] = json!({"rows": m.rows, "cols": m.cols});
    }
    to_bytes(&grid)
}

/// `tgmp/perception/points` as a `foxglove.PointCloud`: the valid points as float32 x, y, z in
/// the sensor frame, placed by the message's sensor pose in the world frame `map`.
pub fn encode_points(c: &PointCloud) -> Vec<u8> {
    let points = c.valid_points();
    let mut bytes = Vec::with_capacity(12 * points.len());
    for p in points {
        for v in p {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
    }
    let [w, x, y, z] = c.sensor_quat.map(float);
    to_bytes(&json!({
        "timestamp": {"sec": c.time_ns / 1_000_000_000, "nsec": c.time_ns % 1_000_000_000},
        "frame_id": "map",
        "pose": {
            "position": {"x": float(c.sensor_pos[0]), "y": float(c.sensor_pos[1]), "z": float(c.sensor_pos[2])},
            "orientation": {"x": x, "y": y, "z": z, "w": w},
        },
        "point_stride": 12,
        "fields": [
            {"name": "x", "offset": 0, "type": FOXGLOVE_FLOAT32},
            {"name": "y", "offset": 4, "type": FOXGLOVE_FLOAT32},
            {"name": "z", "offset": 8, "type": FOXGLOVE_FLOAT32},
        ],
        "data": base64_encode(&bytes),
    }))
}

/// Decodes [`encode_elevation`]; `sequence` is not part of a `foxglove.Grid` and comes back 0,
/// and a map logged with `overflow` comes back with its dimensions and no cells.
///
/// # Errors
/// [`DecodeError`] naming the first bad field.
pub fn decode_elevation(bytes: &[u8]) -> Result<Box<ElevationMap>, DecodeError> {
    let v: Value = serde_json::from_slice(bytes)?;
    let ts = get(&v, "timestamp")?;
    let time_ns = read_u64(ts, "sec")? * 1_000_000_000 + read_u64(ts, "nsec")?;
    let pos = get(get(&v, "pose")?, "position")?;
    let origin = [read_f64(pos, "x")?, read_f64(pos, "y")?];
    let resolution = read_f64(get(&v, "cell_size")?, "x")?;
    let mut map = ElevationMap::zeroed_box();
    map.time_ns = time_ns;
    map.origin = origin;
    map.resolution = resolution;
    if let Some(overflow) = v.get("overflow") {
        let dim = |key| {
            u32::try_from(read_u64(overflow, key)?).map_err(|_| DecodeError::Field("overflow"))
        };
        map.rows = dim("rows")?;
        map.cols = dim("cols")?;
        return Ok(map);
    }
    let rows = u32::try_from(read_u64(&v, "column_count")?)
        .map_err(|_| DecodeError::Field("column_count"))? as usize;
    let data = get(&v, "data")?
        .as_str()
        .ok_or(DecodeError::Field("data"))?;
    let raw = base64_decode(data).ok_or(DecodeError::Field("data"))?;
    let n = raw.len() / 4;
    // An empty map (which the runtime rejects) has no columns to count.
    let cols = match n {
        0 => 0,
        _ if rows == 0 || n % rows != 0 || n > GRID_CAPACITY => {
            return Err(DecodeError::Field("column_count"));
        }
        _ => n / rows,
    };
    for (k, chunk) in raw.chunks_exact(4).enumerate() {
        let (j, i) = (k / rows, k % rows);
        map.heights[i * cols + j] = f32::from_le_bytes([chunk[0], chunk[1], chunk[2], chunk[3]]);
    }
    map.rows = rows as u32;
    map.cols = cols as u32;
    Ok(map)
}

const B64: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

/// Standard base64 with padding.
pub fn base64_encode(bytes: &[u8]) -> String {
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for chunk in bytes.chunks(3) {
        let b = [
            chunk[0],
            *chunk.get(1).unwrap_or(&0),
            *chunk.get(2).unwrap_or(&0),
        ];
        let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        for k in 0..4 {
            if k <= chunk.len() {
                out.push(char::from(B64[((n >> (18 - 6 * k)) & 63) as usize]));
            } else {
                out.push('=');
            }
        }
    }
    out
}

/// Decodes standard base64 with padding; `None` on a malformed string.
pub fn base64_decode(text: &str) -> Option<Vec<u8>> {
    let t = text.as_bytes();
    if !t.len().is_multiple_of(4) {
        return None;
    }
    let value = |c: u8| B64.iter().position(|&b| b == c).map(|p| p as u32);
    let mut out = Vec::with_capacity(t.len() / 4 * 3);
    for quad in t.chunks(4) {
        let pad = quad.iter().rev().take_while(|&&c| c == b'=').count();
        if pad > 2 {
            return None;
        }
        let mut n = 0u32;
        for &c in &quad[..4 - pad] {
            n = (n << 6) | value(c)?;
        }
        n <<= 6 * pad as u32;
        let bytes = [(n >> 16) as u8, (n >> 8) as u8, n as u8];
        out.extend_from_slice(&bytes[..3 - pad]);
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_round_trips_every_length() {
        for len in 0..20u8 {
            let data: Vec<u8> = (0..len)
                .map(|k| k.wrapping_mul(37).wrapping_add(5))
                .collect();
            let text = base64_encode(&data);
            assert_eq!(base64_decode(&text).as_deref(), Some(&data[..]), "{text}");
        }
        assert_eq!(base64_encode(b"foobar"), "Zm9vYmFy");
        assert_eq!(base64_encode(b"fo"), "Zm8=");
        assert!(base64_decode("Zm9").is_none());
    }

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
        let back = decode_state(&encode_state(&s)).unwrap();
        assert_eq!(back.q.map(f64::to_bits), s.q.map(f64::to_bits));
        assert_eq!(back.qdot.map(f64::to_bits), s.qdot.map(f64::to_bits));
        assert!(back.tau[2].is_nan() && back.tau[3] == f64::NEG_INFINITY);
        assert_eq!(back.gyro.map(f64::to_bits), s.gyro.map(f64::to_bits));
    }

    #[test]
    fn maps_and_ticks_round_trip() {
        let mut m = ElevationMap::zeroed_box();
        m.time_ns = 3_500_000_123;
        m.origin = [-1.25, 0.5];
        m.resolution = 0.05;
        m.rows = 3;
        m.cols = 5;
        for k in 0..15 {
            m.heights[k] = k as f32 * 0.1;
        }
        m.heights[7] = f32::NAN;
        let back = decode_elevation(&encode_elevation(&m)).unwrap();
        assert_eq!((back.rows, back.cols, back.time_ns), (3, 5, m.time_ns));
        for k in 0..15 {
            assert_eq!(
                back.heights[k].to_bits(),
                m.heights[k].to_bits(),
                "cell {k}"
            );
        }
        let mut io = PolicyIo::default();
        io.action[3] = 0.1;
        io.proprio[400] = 1.0 / 3.0;
        let t = decode_tick(&encode_tick(9, 0.02, 4, 2, true, Some(&io))).unwrap();
        assert!(t.deadline_missed);
        assert_eq!(t.io.unwrap().action[3].to_bits(), 0.1f32.to_bits());
        assert_eq!(
            t.io.unwrap().proprio[400].to_bits(),
            (1.0f32 / 3.0).to_bits()
        );
        assert!(
            decode_tick(&encode_tick(9, 0.02, 4, 1, false, None))
                .unwrap()
                .io
                .is_none()
        );
    }

    #[test]
    fn a_map_beyond_the_capacity_is_logged_without_cells_and_decodes_as_rejected() {
        let mut m = ElevationMap::zeroed_box();
        m.resolution = 0.05;
        for (rows, cols) in [
            (u32::MAX, u32::MAX),
            (1 << 30, 3),
            (257, 256),
            (0, u32::MAX),
        ] {
            m.rows = rows;
            m.cols = cols;
            let start = std::time::Instant::now();
            let bytes = encode_elevation(&m);
            assert!(start.elapsed().as_secs_f64() < 1.0, "{rows} x {cols}");
            assert!(bytes.len() < 1024, "{rows} x {cols}: {} bytes", bytes.len());
            let v: Value = serde_json::from_slice(&bytes).unwrap();
            let over = (rows as u64) * (cols as u64) > GRID_CAPACITY as u64;
            assert_eq!(v.get("overflow").is_some(), over, "{rows} x {cols}");
            assert_eq!(v["row_stride"], 4 * u64::from(rows));
            assert_eq!(v["data"], "");
            let back = decode_elevation(&bytes).unwrap();
            if over {
                assert_eq!((back.rows, back.cols), (rows, cols));
                assert!(back.valid_heights().is_none(), "{rows} x {cols}");
            } else {
                assert_eq!(back.valid_heights().map(<[f32]>::len), Some(0));
            }
        }
    }
}
