//! Floats in the JSON logs (docs/specification.md section 7): a finite value is a JSON number
//! written with the shortest text that reads back to the same bits; NaN and the infinities
//! (which JSON lacks, and which a fault log must keep) are the strings `"NaN"`, `"Infinity"` and
//! `"-Infinity"`. An `f32` is written as the `f64` of the same value, so it reads back exactly.
//!
//! [`Float`] is both the serde adapter of a float field, or of an array of them, and (with the
//! `ipc` feature) the field's JSON Schema, so one attribute gives the field's encoding, decoding
//! and schema: `#[serde(with = "Float::<[f64; 3]>")]`.

use std::fmt;
use std::marker::PhantomData;

use serde::de::{self, Deserializer, SeqAccess, Visitor};
use serde::ser::{SerializeSeq, Serializer};

/// The strings of the non-finite values.
pub const NAN: &str = "NaN";
/// See [`NAN`].
pub const INFINITY: &str = "Infinity";
/// See [`NAN`].
pub const NEG_INFINITY: &str = "-Infinity";

/// A float, or a fixed-size array of them, as the logs write it.
pub trait LogFloat: Sized {
    /// Writes the value.
    ///
    /// # Errors
    /// The serializer's.
    fn write<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error>;

    /// Reads a value written by [`LogFloat::write`].
    ///
    /// # Errors
    /// The deserializer's, or a type or length error naming what was expected.
    fn read<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error>;

    /// The JSON Schema of the written value.
    #[cfg(feature = "ipc")]
    fn schema(generator: &mut schemars::SchemaGenerator) -> schemars::Schema;
}

impl LogFloat for f64 {
    fn write<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let v = *self;
        if v.is_finite() {
            serializer.serialize_f64(v)
        } else if v.is_nan() {
            serializer.serialize_str(NAN)
        } else if v > 0.0 {
            serializer.serialize_str(INFINITY)
        } else {
            serializer.serialize_str(NEG_INFINITY)
        }
    }

    fn read<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        deserializer.deserialize_any(FloatVisitor)
    }

    #[cfg(feature = "ipc")]
    fn schema(_: &mut schemars::SchemaGenerator) -> schemars::Schema {
        schemars::json_schema!({
            "anyOf": [{"type": "number"}, {"enum": [NAN, INFINITY, NEG_INFINITY]}]
        })
    }
}

impl LogFloat for f32 {
    fn write<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        f64::from(*self).write(serializer)
    }

    fn read<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        // Every f32 is exactly an f64, so a written f32 comes back with its bits.
        f64::read(deserializer).map(|v| v as f32)
    }

    #[cfg(feature = "ipc")]
    fn schema(generator: &mut schemars::SchemaGenerator) -> schemars::Schema {
        f64::schema(generator)
    }
}

impl<T: LogFloat + Copy + Default, const N: usize> LogFloat for [T; N] {
    fn write<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut seq = serializer.serialize_seq(Some(N))?;
        for v in self {
            seq.serialize_element(&Element(*v))?;
        }
        seq.end()
    }

    fn read<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        deserializer.deserialize_seq(ArrayVisitor::<T, N>(PhantomData))
    }

    #[cfg(feature = "ipc")]
    fn schema(generator: &mut schemars::SchemaGenerator) -> schemars::Schema {
        schemars::json_schema!({
            "type": "array",
            "items": T::schema(generator),
            "minItems": N,
            "maxItems": N,
        })
    }
}

/// The serde adapter and JSON Schema of a [`LogFloat`] field: `#[serde(with = "Float::<T>")]`
/// on a field of type `T`.
#[derive(Debug)]
pub struct Float<T>(PhantomData<T>);

impl<T: LogFloat> Float<T> {
    /// Writes `value` (serde's `serialize_with`).
    ///
    /// # Errors
    /// The serializer's.
    pub fn serialize<S: Serializer>(value: &T, serializer: S) -> Result<S::Ok, S::Error> {
        value.write(serializer)
    }

    /// Reads a value (serde's `deserialize_with`).
    ///
    /// # Errors
    /// The deserializer's, or a type or length error naming what was expected.
    pub fn deserialize<'de, D: Deserializer<'de>>(deserializer: D) -> Result<T, D::Error> {
        T::read(deserializer)
    }
}

#[cfg(feature = "ipc")]
impl<T: LogFloat> schemars::JsonSchema for Float<T> {
    fn inline_schema() -> bool {
        true
    }

    fn schema_name() -> std::borrow::Cow<'static, str> {
        "Float".into()
    }

    fn schema_id() -> std::borrow::Cow<'static, str> {
        format!(
            "tgmp_runtime::nonfinite::Float<{}>",
            std::any::type_name::<T>()
        )
        .into()
    }

    fn json_schema(generator: &mut schemars::SchemaGenerator) -> schemars::Schema {
        T::schema(generator)
    }
}

/// An array element, through [`LogFloat`].
struct Element<T>(T);

impl<T: LogFloat> serde::Serialize for Element<T> {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        self.0.write(serializer)
    }
}

impl<'de, T: LogFloat> serde::Deserialize<'de> for Element<T> {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        T::read(deserializer).map(Element)
    }
}

struct FloatVisitor;

impl Visitor<'_> for FloatVisitor {
    type Value = f64;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "a number or one of \"{NAN}\", \"{INFINITY}\", \"{NEG_INFINITY}\""
        )
    }

    fn visit_f64<E: de::Error>(self, v: f64) -> Result<f64, E> {
        Ok(v)
    }

    fn visit_u64<E: de::Error>(self, v: u64) -> Result<f64, E> {
        Ok(v as f64)
    }

    fn visit_i64<E: de::Error>(self, v: i64) -> Result<f64, E> {
        Ok(v as f64)
    }

    fn visit_str<E: de::Error>(self, v: &str) -> Result<f64, E> {
        match v {
            NAN => Ok(f64::NAN),
            INFINITY => Ok(f64::INFINITY),
            NEG_INFINITY => Ok(f64::NEG_INFINITY),
            _ => Err(E::invalid_value(de::Unexpected::Str(v), &self)),
        }
    }
}

struct ArrayVisitor<T, const N: usize>(PhantomData<T>);

impl<'de, T: LogFloat + Copy + Default, const N: usize> Visitor<'de> for ArrayVisitor<T, N> {
    type Value = [T; N];

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "an array of {N} floats")
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<[T; N], A::Error> {
        let mut out = [T::default(); N];
        for (k, o) in out.iter_mut().enumerate() {
            let Some(Element(v)) = seq.next_element::<Element<T>>()? else {
                return Err(de::Error::invalid_length(k, &self));
            };
            *o = v;
        }
        let mut extra = 0;
        while seq.next_element::<de::IgnoredAny>()?.is_some() {
            extra += 1;
        }
        if extra > 0 {
            return Err(de::Error::invalid_length(N + extra, &self));
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, serde::Serialize, serde::Deserialize)]
    struct Sample {
        #[serde(with = "Float::<f64>")]
        x: f64,
        #[serde(with = "Float::<[f32; 3]>")]
        v: [f32; 3],
    }

    #[test]
    fn floats_round_trip_bit_for_bit_with_nonfinite_values() {
        for x in [
            0.1,
            -0.0,
            1e-17,
            f64::MIN_POSITIVE,
            1e300,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ] {
            let s = Sample {
                x,
                v: [x as f32, 1.0 / 3.0, f32::NAN],
            };
            let text = serde_json::to_string(&s).unwrap();
            let back: Sample = serde_json::from_str(&text).unwrap();
            assert_eq!(back.x.to_bits(), x.to_bits(), "{text}");
            assert_eq!(back.v.map(f32::to_bits), s.v.map(f32::to_bits), "{text}");
        }
        assert_eq!(
            serde_json::to_string(&Sample {
                x: f64::NEG_INFINITY,
                v: [0.1, f32::INFINITY, f32::NAN],
            })
            .unwrap(),
            r#"{"x":"-Infinity","v":[0.10000000149011612,"Infinity","NaN"]}"#
        );
    }

    #[test]
    fn a_wrong_value_or_length_is_an_error() {
        for (text, expected) in [
            (r#"{"x":"nan","v":[0,0,0]}"#, "expected a number or one of"),
            (r#"{"x":true,"v":[0,0,0]}"#, "expected a number or one of"),
            (
                r#"{"x":1,"v":[0,0]}"#,
                "invalid length 2, expected an array of 3",
            ),
            (
                r#"{"x":1,"v":[0,0,0,0,0]}"#,
                "invalid length 5, expected an array of 3",
            ),
            (r#"{"x":1,"v":{}}"#, "expected an array of 3 floats"),
        ] {
            let err = serde_json::from_str::<Sample>(text).unwrap_err();
            assert!(err.to_string().contains(expected), "{text}: {err}");
        }
    }
}
