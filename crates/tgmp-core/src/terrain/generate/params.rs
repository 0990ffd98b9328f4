//! Generator parameters: values, the per-kind specification table, and checked lookup.

use std::collections::BTreeMap;

use crate::terrain::error::TerrainError;

/// A parameter value: a number or a word (the `flat` kind's `mode`).
#[derive(Debug, Clone, PartialEq)]
pub enum ParamValue {
    /// A number (lengths in metres, angles in degrees).
    Number(f64),
    /// A word from the parameter's list of choices.
    Text(String),
}

impl From<f64> for ParamValue {
    fn from(value: f64) -> Self {
        ParamValue::Number(value)
    }
}

impl From<&str> for ParamValue {
    fn from(value: &str) -> Self {
        ParamValue::Text(value.to_owned())
    }
}

impl From<String> for ParamValue {
    fn from(value: String) -> Self {
        ParamValue::Text(value)
    }
}

/// Named generator parameters; any parameter left out takes its documented default.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Params {
    values: BTreeMap<String, ParamValue>,
}

impl Params {
    /// No parameters: every default.
    pub fn new() -> Self {
        Self::default()
    }

    /// These parameters with `name` set to `value`.
    pub fn with(mut self, name: &str, value: impl Into<ParamValue>) -> Self {
        self.insert(name, value);
        self
    }

    /// Sets `name` to `value`.
    pub fn insert(&mut self, name: &str, value: impl Into<ParamValue>) {
        self.values.insert(name.to_owned(), value.into());
    }

    /// The value of `name`, if set.
    pub fn get(&self, name: &str) -> Option<&ParamValue> {
        self.values.get(name)
    }

    /// All set parameters, by name.
    pub fn iter(&self) -> impl Iterator<Item = (&str, &ParamValue)> {
        self.values.iter().map(|(k, v)| (k.as_str(), v))
    }
}

/// The default and valid values of one parameter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ParamDefault {
    /// A number with its default and inclusive valid range.
    Number {
        /// Default value.
        value: f64,
        /// Smallest valid value.
        min: f64,
        /// Largest valid value.
        max: f64,
    },
    /// A word with its default and the valid words.
    Choice {
        /// Default word.
        value: &'static str,
        /// Valid words.
        choices: &'static [&'static str],
    },
}

/// One documented parameter of a terrain kind.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamSpec {
    /// Parameter name, as given to [`Params`] or as a Python keyword.
    pub name: &'static str,
    /// Default and valid values.
    pub default: ParamDefault,
    /// Meaning and unit.
    pub doc: &'static str,
}

/// A numeric parameter spec.
pub(crate) const fn num(
    name: &'static str,
    value: f64,
    min: f64,
    max: f64,
    doc: &'static str,
) -> ParamSpec {
    ParamSpec {
        name,
        default: ParamDefault::Number { value, min, max },
        doc,
    }
}

/// Parameters checked against a kind's specification, with defaults filled in.
pub(crate) struct Resolved<'a> {
    kind: &'static str,
    specs: &'static [ParamSpec],
    given: &'a Params,
}

impl<'a> Resolved<'a> {
    /// Checks that every parameter in `given` exists for `kind`, has the right type and lies in
    /// its range.
    pub(crate) fn check(
        kind: &'static str,
        specs: &'static [ParamSpec],
        given: &'a Params,
    ) -> Result<Self, TerrainError> {
        for (name, value) in given.iter() {
            let Some(spec) = specs.iter().find(|s| s.name == name) else {
                return Err(TerrainError::UnknownParameter {
                    kind,
                    name: name.to_owned(),
                    known: specs.iter().map(|s| s.name).collect::<Vec<_>>().join(", "),
                });
            };
            match (spec.default, value) {
                (ParamDefault::Number { min, max, .. }, ParamValue::Number(v)) => {
                    if !(v.is_finite() && *v >= min && *v <= max) {
                        return Err(TerrainError::ParameterOutOfRange {
                            kind,
                            name: spec.name,
                            value: *v,
                            min,
                            max,
                        });
                    }
                }
                (ParamDefault::Choice { choices, .. }, ParamValue::Text(t)) => {
                    if !choices.contains(&t.as_str()) {
                        return Err(TerrainError::ParameterType {
                            kind,
                            name: spec.name,
                            expected: format!("one of {}, got {t:?}", choices.join(", ")),
                        });
                    }
                }
                (ParamDefault::Number { .. }, ParamValue::Text(t)) => {
                    return Err(TerrainError::ParameterType {
                        kind,
                        name: spec.name,
                        expected: format!("a number, got {t:?}"),
                    });
                }
                (ParamDefault::Choice { choices, .. }, ParamValue::Number(v)) => {
                    return Err(TerrainError::ParameterType {
                        kind,
                        name: spec.name,
                        expected: format!("one of {}, got {v}", choices.join(", ")),
                    });
                }
            }
        }
        Ok(Self { kind, specs, given })
    }

    /// The kind these parameters belong to.
    pub(crate) fn kind(&self) -> &'static str {
        self.kind
    }

    /// The number `name` (given or default). `name` must be a numeric parameter of the kind.
    pub(crate) fn num(&self, name: &str) -> f64 {
        if let Some(ParamValue::Number(v)) = self.given.get(name) {
            return *v;
        }
        match self
            .specs
            .iter()
            .find(|s| s.name == name)
            .map(|s| s.default)
        {
            Some(ParamDefault::Number { value, .. }) => value,
            _ => {
                debug_assert!(false, "{name} is not a numeric parameter of {}", self.kind);
                f64::NAN
            }
        }
    }

    /// The word `name` (given or default). `name` must be a choice parameter of the kind.
    pub(crate) fn text(&self, name: &str) -> &str {
        if let Some(ParamValue::Text(t)) = self.given.get(name) {
            return t;
        }
        match self
            .specs
            .iter()
            .find(|s| s.name == name)
            .map(|s| s.default)
        {
            Some(ParamDefault::Choice { value, .. }) => value,
            _ => {
                debug_assert!(false, "{name} is not a choice parameter of {}", self.kind);
                ""
            }
        }
    }
}
