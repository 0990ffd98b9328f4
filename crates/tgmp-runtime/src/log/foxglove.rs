//! The Foxglove messages of the perception channels, the fields the runtime writes of them:
//! the elevation map as a [`Grid`] (`foxglove.Grid`) and LiDAR frames as a [`PointCloud`]
//! (`foxglove.PointCloud`), both in the world frame `map`. Each is defined once, for its JSON
//! encoding and decoding ([`super::json`]) and its channel's schema ([`super::channels`]);
//! cell and point data are base64 of little-endian float32 values.

use std::borrow::Cow;

use schemars::{JsonSchema, Schema, SchemaGenerator, json_schema};
use serde::de::{self, Deserializer};
use serde::ser::Serializer;
use serde::{Deserialize, Serialize};

use super::json::DecodeError;
use crate::msg::{self, ElevationMap, GRID_CAPACITY};
use crate::nonfinite::Float;

/// Frame of the logged maps and clouds.
const FRAME: &str = "map";

/// `foxglove.PackedElementField` type code of float32 values.
const FLOAT32: u32 = 7;

/// A time as seconds and nanoseconds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct Time {
    /// Seconds.
    pub sec: u64,
    /// Nanoseconds, below 1e9.
    pub nsec: u64,
}

impl Time {
    fn from_ns(ns: u64) -> Self {
        Self {
            sec: ns / 1_000_000_000,
            nsec: ns % 1_000_000_000,
        }
    }

    fn to_ns(self) -> Result<u64, DecodeError> {
        if self.nsec >= 1_000_000_000 {
            return Err(DecodeError::field("timestamp.nsec", "not below 1e9"));
        }
        self.sec
            .checked_mul(1_000_000_000)
            .and_then(|ns| ns.checked_add(self.nsec))
            .ok_or_else(|| DecodeError::field("timestamp.sec", "beyond u64 nanoseconds"))
    }
}

/// A 2-vector.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Vector2 {
    /// x.
    #[serde(with = "Float::<f64>")]
    pub x: f64,
    /// y.
    #[serde(with = "Float::<f64>")]
    pub y: f64,
}

/// A 3-vector.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Vector3 {
    /// x.
    #[serde(with = "Float::<f64>")]
    pub x: f64,
    /// y.
    #[serde(with = "Float::<f64>")]
    pub y: f64,
    /// z.
    #[serde(with = "Float::<f64>")]
    pub z: f64,
}

/// A unit quaternion.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Quaternion {
    /// x.
    #[serde(with = "Float::<f64>")]
    pub x: f64,
    /// y.
    #[serde(with = "Float::<f64>")]
    pub y: f64,
    /// z.
    #[serde(with = "Float::<f64>")]
    pub z: f64,
    /// w.
    #[serde(with = "Float::<f64>")]
    pub w: f64,
}

/// A pose in the message's frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Pose {
    /// Position, m.
    pub position: Vector3,
    /// Orientation.
    pub orientation: Quaternion,
}

/// One field of the packed `data`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct PackedElementField {
    /// Name.
    pub name: Cow<'static, str>,
    /// Byte offset in a cell or point.
    pub offset: u32,
    /// Numeric type (7: float32).
    #[serde(rename = "type")]
    pub numeric_type: u32,
}

impl PackedElementField {
    const fn float32(name: &'static str, offset: u32) -> Self {
        Self {
            name: Cow::Borrowed(name),
            offset,
            numeric_type: FLOAT32,
        }
    }
}

/// The dimensions of a map too large for the message, logged instead of its cells.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct Overflow {
    /// Cells along x.
    pub rows: u32,
    /// Cells along y.
    pub cols: u32,
}

/// `tgmp/perception/elevation` as a `foxglove.Grid`: grid column `c` is map row `i` (along x),
/// grid row `r` is map column `j` (along y), so Foxglove draws each cell at its true position.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Grid {
    /// Time of the newest data fused into the map.
    pub timestamp: Time,
    /// Frame of the pose (`map`).
    pub frame_id: Cow<'static, str>,
    /// World position of cell (0, 0), identity orientation.
    pub pose: Pose,
    /// Grid columns: the map's rows.
    pub column_count: u32,
    /// Cell size, m.
    pub cell_size: Vector2,
    /// Bytes per grid row.
    pub row_stride: u64,
    /// Bytes per cell.
    pub cell_stride: u32,
    /// The cell's field (`elevation`, float32).
    pub fields: Vec<PackedElementField>,
    /// The cells, grid row by grid row.
    #[serde(with = "Base64")]
    pub data: Vec<u8>,
    /// Present (and `data` empty) when the map's `rows * cols` exceeds what the message holds:
    /// logging it costs no more than a valid map, and replay rejects it as the run did.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub overflow: Option<Overflow>,
}

impl Grid {
    /// The grid of `m`.
    pub fn from_map(m: &ElevationMap) -> Self {
        let (rows, cols) = (m.rows as usize, m.cols as usize);
        let fits = rows.checked_mul(cols).is_some_and(|n| n <= GRID_CAPACITY);
        let mut data = Vec::new();
        if fits {
            data.reserve(4 * rows * cols);
            for j in 0..cols {
                for i in 0..rows {
                    data.extend_from_slice(&m.heights[i * cols + j].to_le_bytes());
                }
            }
        }
        Self {
            timestamp: Time::from_ns(m.time_ns),
            frame_id: FRAME.into(),
            pose: Pose {
                position: Vector3 {
                    x: m.origin[0],
                    y: m.origin[1],
                    z: 0.0,
                },
                orientation: IDENTITY,
            },
            column_count: m.rows,
            cell_size: Vector2 {
                x: m.resolution,
                y: m.resolution,
            },
            row_stride: 4 * u64::from(m.rows),
            cell_stride: 4,
            fields: vec![PackedElementField::float32("elevation", 0)],
            data,
            overflow: (!fits).then_some(Overflow {
                rows: m.rows,
                cols: m.cols,
            }),
        }
    }

    /// The map of [`Grid::from_map`]; `sequence` is not part of a grid and comes back 0, and a
    /// map logged with `overflow` comes back with its dimensions and no cells.
    ///
    /// # Errors
    /// [`DecodeError`] naming the field that does not fit a map.
    pub fn to_map(&self) -> Result<Box<ElevationMap>, DecodeError> {
        let mut map = ElevationMap::zeroed_box();
        map.time_ns = self.timestamp.to_ns()?;
        map.origin = [self.pose.position.x, self.pose.position.y];
        map.resolution = self.cell_size.x;
        if let Some(overflow) = self.overflow {
            map.rows = overflow.rows;
            map.cols = overflow.cols;
            return Ok(map);
        }
        let rows = self.column_count as usize;
        if !self.data.len().is_multiple_of(4) {
            return Err(DecodeError::field(
                "data",
                "not a whole number of float32 cells",
            ));
        }
        let n = self.data.len() / 4;
        // An empty map (which the runtime rejects) has no columns to count.
        let cols = match n {
            0 => 0,
            _ if rows == 0 || !n.is_multiple_of(rows) || n > GRID_CAPACITY => {
                return Err(DecodeError::field(
                    "column_count",
                    format!("{rows} columns do not divide {n} cells (at most {GRID_CAPACITY})"),
                ));
            }
            _ => n / rows,
        };
        for (k, cell) in self.data.chunks_exact(4).enumerate() {
            let (j, i) = (k / rows, k % rows);
            map.heights[i * cols + j] = f32::from_le_bytes([cell[0], cell[1], cell[2], cell[3]]);
        }
        map.rows = self.column_count;
        map.cols = cols as u32;
        Ok(map)
    }
}

const IDENTITY: Quaternion = Quaternion {
    x: 0.0,
    y: 0.0,
    z: 0.0,
    w: 1.0,
};

/// `tgmp/perception/points` as a `foxglove.PointCloud`: the valid points as float32 x, y, z in
/// the sensor frame, placed by the sensor's pose in the world frame `map`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct PointCloud {
    /// Time of the sweep.
    pub timestamp: Time,
    /// Frame of the pose (`map`).
    pub frame_id: Cow<'static, str>,
    /// The sensor's pose.
    pub pose: Pose,
    /// Bytes per point.
    pub point_stride: u32,
    /// The point's fields (`x`, `y`, `z`, float32).
    pub fields: Vec<PackedElementField>,
    /// The points.
    #[serde(with = "Base64")]
    pub data: Vec<u8>,
}

impl From<&msg::PointCloud> for PointCloud {
    fn from(c: &msg::PointCloud) -> Self {
        let points = c.valid_points();
        let mut data = Vec::with_capacity(12 * points.len());
        for p in points {
            for v in p {
                data.extend_from_slice(&v.to_le_bytes());
            }
        }
        let [w, x, y, z] = c.sensor_quat;
        let [px, py, pz] = c.sensor_pos;
        Self {
            timestamp: Time::from_ns(c.time_ns),
            frame_id: FRAME.into(),
            pose: Pose {
                position: Vector3 {
                    x: px,
                    y: py,
                    z: pz,
                },
                orientation: Quaternion { x, y, z, w },
            },
            point_stride: 12,
            fields: vec![
                PackedElementField::float32("x", 0),
                PackedElementField::float32("y", 4),
                PackedElementField::float32("z", 8),
            ],
            data,
        }
    }
}

/// The serde adapter and schema of bytes as standard base64 with padding.
struct Base64;

const B64: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

impl Base64 {
    fn serialize<S: Serializer>(bytes: &[u8], serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_str(&base64_encode(bytes))
    }

    fn deserialize<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Vec<u8>, D::Error> {
        let text = Cow::<str>::deserialize(deserializer)?;
        base64_decode(&text)
            .ok_or_else(|| de::Error::invalid_value(de::Unexpected::Str(&text), &"base64"))
    }
}

impl JsonSchema for Base64 {
    fn inline_schema() -> bool {
        true
    }

    fn schema_name() -> Cow<'static, str> {
        "Base64".into()
    }

    fn json_schema(_: &mut SchemaGenerator) -> Schema {
        json_schema!({"type": "string", "contentEncoding": "base64"})
    }
}

fn base64_encode(bytes: &[u8]) -> String {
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

/// `None` on a malformed string.
fn base64_decode(text: &str) -> Option<Vec<u8>> {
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
    use crate::log::json::{decode, encode};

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
    fn maps_round_trip_bit_for_bit() {
        let mut m = ElevationMap::zeroed_box();
        m.time_ns = 3_500_000_123;
        m.origin = [-1.25, f64::NAN];
        m.resolution = 0.05;
        m.rows = 3;
        m.cols = 5;
        for k in 0..15 {
            m.heights[k] = k as f32 * 0.1;
        }
        m.heights[7] = f32::NAN;
        m.heights[8] = f32::NEG_INFINITY;
        let back = decode::<Grid>(&encode(&Grid::from_map(&m)))
            .unwrap()
            .to_map()
            .unwrap();
        assert_eq!((back.rows, back.cols, back.time_ns), (3, 5, m.time_ns));
        assert_eq!(back.origin.map(f64::to_bits), m.origin.map(f64::to_bits));
        for k in 0..15 {
            assert_eq!(
                back.heights[k].to_bits(),
                m.heights[k].to_bits(),
                "cell {k}"
            );
        }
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
            let bytes = encode(&Grid::from_map(&m));
            assert!(start.elapsed().as_secs_f64() < 1.0, "{rows} x {cols}");
            assert!(bytes.len() < 1024, "{rows} x {cols}: {} bytes", bytes.len());
            let v: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
            let over = (rows as u64) * (cols as u64) > GRID_CAPACITY as u64;
            assert_eq!(v.get("overflow").is_some(), over, "{rows} x {cols}");
            assert_eq!(v["row_stride"], 4 * u64::from(rows));
            assert_eq!(v["data"], "");
            let back = decode::<Grid>(&bytes).unwrap().to_map().unwrap();
            if over {
                assert_eq!((back.rows, back.cols), (rows, cols));
                assert!(back.valid_heights().is_none(), "{rows} x {cols}");
            } else {
                assert_eq!(back.valid_heights().map(<[f32]>::len), Some(0));
            }
        }
    }

    #[test]
    fn a_grid_that_fits_no_map_is_an_error_naming_the_field() {
        let mut m = ElevationMap::zeroed_box();
        m.resolution = 0.05;
        m.rows = 2;
        m.cols = 2;
        let good = String::from_utf8(encode(&Grid::from_map(&m))).unwrap();
        for (text, field) in [
            (
                good.replace("\"column_count\":2", "\"column_count\":3"),
                "column_count",
            ),
            (
                good.replace("\"column_count\":2", "\"column_count\":0"),
                "column_count",
            ),
            (
                good.replace("\"nsec\":0", "\"nsec\":1000000000"),
                "timestamp.nsec",
            ),
            (
                good.replace("\"sec\":0", "\"sec\":18446744073709551615"),
                "timestamp.sec",
            ),
            (good.replace("\"data\":\"", "\"data\":\"A"), "data"),
            (good.replace("\"data\":\"", "\"data\":\"AAAA"), "data"),
            (good.replace("\"x\":0.05", "\"x\":null"), "cell_size.x"),
        ] {
            let err = decode::<Grid>(text.as_bytes())
                .and_then(|g| g.to_map())
                .unwrap_err();
            assert!(
                err.to_string().contains(&format!("field `{field}`")),
                "{text}: {err}"
            );
        }
    }
}
