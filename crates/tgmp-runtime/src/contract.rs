//! The policy contract: the `tgmp.contract` JSON stored in an exported ONNX model's metadata
//! (CONTRACTS section 5), and its check against the robot and the runtime configuration.
//!
//! The export side (Python) writes exactly this structure; the runtime refuses a model whose
//! contract differs from what it drives, naming the first difference.

use serde::{Deserialize, Serialize};
use tgmp_core::obs::{
    ACTOR_FRAME_DIM, DEFAULT_ANG_VEL_SCALE, DEFAULT_COMMAND_SCALE, DEFAULT_HEIGHT_SCAN_CLIP,
    DEFAULT_JOINT_POS_SCALE, DEFAULT_JOINT_VEL_SCALE, DEFAULT_OBS_CLIP, HISTORY_LEN, NUM_ACTIONS,
    ObsConfig, SCAN_NX, SCAN_NY,
};

use crate::config::RuntimeConfig;
use crate::robot::RobotLimits;

/// The ONNX metadata key that holds the contract JSON.
pub const CONTRACT_KEY: &str = "tgmp.contract";
/// The contract version this runtime reads.
pub const CONTRACT_VERSION: u32 = 1;

/// Names and sizes of the actor-frame terms, in order (CONTRACTS section 2).
pub const FRAME_TERMS: [(&str, usize); 5] = [
    ("base_ang_vel", 3),
    ("projected_gravity", 3),
    ("joint_pos", NUM_ACTIONS),
    ("joint_vel", NUM_ACTIONS),
    ("last_action", NUM_ACTIONS),
];

/// Largest tolerated difference between the contract's `policy_dt` and the configured period, s.
const DT_TOLERANCE_S: f64 = 1e-9;
/// Largest tolerated difference between the contract's and the config's scan pattern, m.
const PATTERN_TOLERANCE_M: f64 = 1e-9;

/// Errors reading or checking a policy contract.
#[derive(Debug, thiserror::Error)]
pub enum ContractError {
    /// The model has no `tgmp.contract` metadata.
    #[error("the model has no `{CONTRACT_KEY}` metadata entry")]
    Missing,
    /// The metadata is not valid contract JSON.
    #[error("`{CONTRACT_KEY}` is not a valid contract: {0}")]
    Json(#[from] serde_json::Error),
    /// The contract's version is not the one this runtime reads.
    #[error("contract version {found}, this runtime reads version {expected}")]
    Version {
        /// Version in the file.
        found: u32,
        /// Version expected.
        expected: u32,
    },
    /// A list has the wrong length.
    #[error("contract field `{field}` has {found} entries, expected {expected}")]
    Length {
        /// The field.
        field: &'static str,
        /// Expected length.
        expected: usize,
        /// Length in the contract.
        found: usize,
    },
    /// A joint name differs from the robot's policy joint at the same index.
    #[error(
        "contract joint {index} is `{found}`, the robot's policy joint {index} is `{expected}`"
    )]
    JointName {
        /// Index in the policy joint order.
        index: usize,
        /// The robot's joint.
        expected: String,
        /// The contract's joint.
        found: String,
    },
    /// A number is NaN, infinite or out of its range.
    #[error("contract field `{field}`[{index}] = {value} is invalid: {reason}")]
    Value {
        /// The field.
        field: &'static str,
        /// Index in the field (0 for a scalar).
        index: usize,
        /// The value.
        value: f64,
        /// What is allowed.
        reason: &'static str,
    },
    /// The control period differs from the configured rate.
    #[error("contract policy_dt = {contract} s, config rates.policy-hz gives {config} s")]
    PolicyDt {
        /// The contract's period.
        contract: f64,
        /// The configured period.
        config: f64,
    },
    /// The history length differs from the runtime's.
    #[error("contract observation.history_len = {found}, expected {expected}")]
    HistoryLen {
        /// Expected length.
        expected: usize,
        /// Length in the contract.
        found: usize,
    },
    /// An actor-frame term differs from the runtime's layout.
    #[error(
        "contract observation term {index} is `{found}` ({found_size}), expected `{expected}` ({expected_size})"
    )]
    FrameTerm {
        /// Index of the term.
        index: usize,
        /// Expected name.
        expected: &'static str,
        /// Expected size.
        expected_size: usize,
        /// Name in the contract.
        found: String,
        /// Size in the contract.
        found_size: usize,
    },
    /// The height-scan pattern differs from the configured one.
    #[error("contract height_scan.{field} = {contract}, config gives {config}")]
    HeightScan {
        /// The field.
        field: &'static str,
        /// Value in the contract.
        contract: f64,
        /// Value from the config.
        config: f64,
    },
    /// A `q0` entry lies outside the robot's joint limits.
    #[error(
        "contract q0 of `{joint}` = {value} rad is outside the joint limits [{lower}, {upper}]"
    )]
    Q0Limits {
        /// The joint.
        joint: String,
        /// The contract's value.
        value: f64,
        /// Lower limit.
        lower: f64,
        /// Upper limit.
        upper: f64,
    },
}

/// The policy contract (`tgmp.contract`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicyContract {
    /// Contract version ([`CONTRACT_VERSION`]).
    pub version: u32,
    /// The 26 policy joints in action order.
    pub joint_names: Vec<String>,
    /// Default pose `q0` (26), rad.
    pub q0: Vec<f64>,
    /// Joint targets are `q0 + action_scale * action`.
    pub action_scale: f64,
    /// The action is clipped to `[-action_clip, action_clip]` before scaling.
    pub action_clip: f64,
    /// PD position gains the policy was trained with (26), N m/rad.
    pub kp: Vec<f64>,
    /// PD velocity gains the policy was trained with (26), N m s/rad.
    pub kd: Vec<f64>,
    /// Control period, s.
    pub policy_dt: f64,
    /// The observation layout, scales and clips.
    pub observation: ObservationContract,
    /// The height-scan pattern and value range.
    pub height_scan: HeightScanContract,
}

/// The observation layout of the `proprio` input.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObservationContract {
    /// Frames in the history, oldest first ([`HISTORY_LEN`]).
    pub history_len: usize,
    /// The terms of one actor frame, in order ([`FRAME_TERMS`]).
    pub frame: Vec<ObservationTerm>,
    /// Per-component scale of the velocity command `[v_x, v_y, w_z]`.
    pub command_scale: [f64; 3],
    /// Every scaled `proprio` entry (frame terms and command) is clipped to `[-clip, clip]`.
    pub clip: f64,
}

/// One term of the actor frame: the raw value is multiplied by `scale` (then clipped by the
/// observation's `clip`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObservationTerm {
    /// Term name ([`FRAME_TERMS`]).
    pub name: String,
    /// Number of values.
    pub size: usize,
    /// Multiplier applied to the raw value.
    pub scale: f64,
}

/// The height-scan pattern (CONTRACTS section 2) and its value range.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HeightScanContract {
    /// Points along x (forward), 9.
    pub nx: usize,
    /// Points along y (left), 7.
    pub ny: usize,
    /// Spacing of the points, m.
    pub resolution: f64,
    /// Smallest x in the yaw-aligned base frame, m.
    pub x_min: f64,
    /// Smallest y in the yaw-aligned base frame, m.
    pub y_min: f64,
    /// Values (surface z minus base z, m) are clipped to `[clip[0], clip[1]]`.
    pub clip: [f64; 2],
    /// The clipped values are multiplied by `scale`.
    pub scale: f64,
}

impl PolicyContract {
    /// Parses a contract from its JSON text.
    ///
    /// # Errors
    /// [`ContractError::Json`] on malformed JSON, a missing field or an unknown one.
    pub fn from_json(text: &str) -> Result<Self, ContractError> {
        Ok(serde_json::from_str(text)?)
    }

    /// The contract as JSON text.
    pub fn to_json(&self) -> String {
        // Serialising plain numbers, strings and vectors into a String cannot fail.
        serde_json::to_string(self).unwrap_or_default()
    }

    /// The contract of a policy for the default Kuavo 4Pro setup: the robot's policy joints,
    /// `tgmp_core::kuavo::DEFAULT_Q0`, the default config's rate and scan pattern, and the given
    /// gains and scales. Export code starts from this and overrides what it trained differently.
    pub fn kuavo_default(kp: Vec<f64>, kd: Vec<f64>, action_scale: f64) -> Self {
        let config = RuntimeConfig::default();
        Self {
            version: CONTRACT_VERSION,
            joint_names: tgmp_core::kuavo::POLICY_JOINTS
                .iter()
                .map(|s| (*s).to_owned())
                .collect(),
            q0: tgmp_core::kuavo::DEFAULT_Q0.to_vec(),
            action_scale,
            action_clip: 100.0,
            kp,
            kd,
            policy_dt: config.policy_dt(),
            observation: ObservationContract {
                history_len: HISTORY_LEN,
                frame: FRAME_TERMS
                    .iter()
                    .zip([
                        DEFAULT_ANG_VEL_SCALE,
                        1.0,
                        DEFAULT_JOINT_POS_SCALE,
                        DEFAULT_JOINT_VEL_SCALE,
                        1.0,
                    ])
                    .map(|((name, size), scale)| ObservationTerm {
                        name: (*name).to_owned(),
                        size: *size,
                        scale,
                    })
                    .collect(),
                command_scale: DEFAULT_COMMAND_SCALE,
                clip: DEFAULT_OBS_CLIP,
            },
            height_scan: HeightScanContract {
                nx: SCAN_NX,
                ny: SCAN_NY,
                resolution: config.height_scan.resolution,
                x_min: config.height_scan.x_min,
                y_min: config.height_scan.y_min,
                clip: DEFAULT_HEIGHT_SCAN_CLIP,
                scale: 1.0,
            },
        }
    }

    /// The observation scales and clips as `tgmp_core::obs::ObsConfig`, the builder training
    /// uses (meaningful for a contract that passed [`PolicyContract::validate`]).
    pub fn obs_config(&self) -> ObsConfig {
        let mut q0 = [0.0; NUM_ACTIONS];
        for (d, s) in q0.iter_mut().zip(&self.q0) {
            *d = *s;
        }
        let scale = |k: usize| self.observation.frame.get(k).map_or(1.0, |t| t.scale);
        ObsConfig {
            q0,
            ang_vel_scale: scale(0),
            gravity_scale: scale(1),
            joint_pos_scale: scale(2),
            joint_vel_scale: scale(3),
            last_action_scale: scale(4),
            command_scale: self.observation.command_scale,
            clip: self.observation.clip,
            height_scan_clip: self.height_scan.clip,
            height_scan_scale: self.height_scan.scale,
        }
    }

    /// Checks the contract on its own: sizes, finiteness and ranges, independent of any robot.
    ///
    /// # Errors
    /// The first [`ContractError`] found, in field order.
    pub fn validate(&self) -> Result<(), ContractError> {
        if self.version != CONTRACT_VERSION {
            return Err(ContractError::Version {
                found: self.version,
                expected: CONTRACT_VERSION,
            });
        }
        for (field, len) in [
            ("joint_names", self.joint_names.len()),
            ("q0", self.q0.len()),
            ("kp", self.kp.len()),
            ("kd", self.kd.len()),
        ] {
            if len != NUM_ACTIONS {
                return Err(ContractError::Length {
                    field,
                    expected: NUM_ACTIONS,
                    found: len,
                });
            }
        }
        check_all("q0", &self.q0, |v| v.is_finite(), "must be finite")?;
        check_all(
            "kp",
            &self.kp,
            |v| v.is_finite() && v >= 0.0,
            "must be >= 0",
        )?;
        check_all(
            "kd",
            &self.kd,
            |v| v.is_finite() && v >= 0.0,
            "must be >= 0",
        )?;
        check_all(
            "action_scale",
            &[self.action_scale],
            positive,
            "must be > 0",
        )?;
        check_all("action_clip", &[self.action_clip], positive, "must be > 0")?;
        check_all("policy_dt", &[self.policy_dt], positive, "must be > 0")?;
        let obs = &self.observation;
        if obs.history_len != HISTORY_LEN {
            return Err(ContractError::HistoryLen {
                expected: HISTORY_LEN,
                found: obs.history_len,
            });
        }
        for (index, (expected, expected_size)) in FRAME_TERMS.iter().enumerate() {
            let (found, found_size) = obs
                .frame
                .get(index)
                .map_or(("<missing>", 0), |t| (t.name.as_str(), t.size));
            if found != *expected || found_size != *expected_size {
                return Err(ContractError::FrameTerm {
                    index,
                    expected,
                    expected_size: *expected_size,
                    found: found.to_owned(),
                    found_size,
                });
            }
        }
        if let Some(extra) = obs.frame.get(FRAME_TERMS.len()) {
            return Err(ContractError::FrameTerm {
                index: FRAME_TERMS.len(),
                expected: "<end of frame>",
                expected_size: 0,
                found: extra.name.clone(),
                found_size: extra.size,
            });
        }
        debug_assert_eq!(
            FRAME_TERMS.iter().map(|t| t.1).sum::<usize>(),
            ACTOR_FRAME_DIM
        );
        let scales: Vec<f64> = obs.frame.iter().map(|t| t.scale).collect();
        check_all(
            "observation.frame.scale",
            &scales,
            |v| v.is_finite(),
            "must be finite",
        )?;
        check_all(
            "observation.command_scale",
            &obs.command_scale,
            |v| v.is_finite(),
            "must be finite",
        )?;
        check_all("observation.clip", &[obs.clip], positive, "must be > 0")?;
        check_all(
            "height_scan.scale",
            &[self.height_scan.scale],
            |v| v.is_finite(),
            "must be finite",
        )?;
        let scan = &self.height_scan;
        for (field, found, expected) in [("nx", scan.nx, SCAN_NX), ("ny", scan.ny, SCAN_NY)] {
            if found != expected {
                return Err(ContractError::Length {
                    field: if field == "nx" {
                        "height_scan.nx"
                    } else {
                        "height_scan.ny"
                    },
                    expected,
                    found,
                });
            }
        }
        check_all(
            "height_scan.resolution",
            &[scan.resolution],
            positive,
            "must be > 0",
        )?;
        if !(scan.clip[0].is_finite() && scan.clip[1].is_finite() && scan.clip[0] < scan.clip[1]) {
            return Err(ContractError::Value {
                field: "height_scan.clip",
                index: 0,
                value: scan.clip[0],
                reason: "must be finite with clip[0] < clip[1]",
            });
        }
        Ok(())
    }

    /// Checks the contract against the robot and the runtime configuration: joint order,
    /// `q0` within the joint limits, the control period and the height-scan pattern.
    ///
    /// # Errors
    /// The first [`ContractError`] found: the contract's own validity first, then joint order,
    /// period, scan pattern and limits.
    pub fn check(&self, robot: &RobotLimits, config: &RuntimeConfig) -> Result<(), ContractError> {
        self.validate()?;
        for (index, (found, expected)) in self
            .joint_names
            .iter()
            .zip(robot.policy_joint_names())
            .enumerate()
        {
            if found != expected {
                return Err(ContractError::JointName {
                    index,
                    expected: expected.to_owned(),
                    found: found.clone(),
                });
            }
        }
        let config_dt = config.policy_dt();
        if (self.policy_dt - config_dt).abs() > DT_TOLERANCE_S {
            return Err(ContractError::PolicyDt {
                contract: self.policy_dt,
                config: config_dt,
            });
        }
        let scan = &self.height_scan;
        for (field, contract, cfg) in [
            ("resolution", scan.resolution, config.height_scan.resolution),
            ("x_min", scan.x_min, config.height_scan.x_min),
            ("y_min", scan.y_min, config.height_scan.y_min),
        ] {
            if (contract - cfg).abs() > PATTERN_TOLERANCE_M {
                return Err(ContractError::HeightScan {
                    field,
                    contract,
                    config: cfg,
                });
            }
        }
        for (i, &value) in self.q0.iter().enumerate() {
            let limit = robot.joint(i);
            if value < limit.lower || value > limit.upper {
                return Err(ContractError::Q0Limits {
                    joint: limit.name.clone(),
                    value,
                    lower: limit.lower,
                    upper: limit.upper,
                });
            }
        }
        Ok(())
    }
}

fn positive(v: f64) -> bool {
    v.is_finite() && v > 0.0
}

fn check_all(
    field: &'static str,
    values: &[f64],
    ok: impl Fn(f64) -> bool,
    reason: &'static str,
) -> Result<(), ContractError> {
    match values.iter().position(|&v| !ok(v)) {
        Some(index) => Err(ContractError::Value {
            field,
            index,
            value: values[index],
            reason,
        }),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::tests::kuavo_limits;

    fn contract() -> PolicyContract {
        PolicyContract::kuavo_default(vec![100.0; 26], vec![2.0; 26], 0.25)
    }

    #[test]
    fn default_contract_passes_and_round_trips() {
        let c = contract();
        c.check(&kuavo_limits(), &RuntimeConfig::default()).unwrap();
        assert_eq!(PolicyContract::from_json(&c.to_json()).unwrap(), c);
    }

    #[test]
    fn swapped_joints_name_the_first_difference() {
        let mut c = contract();
        c.joint_names.swap(3, 7);
        let err = c
            .check(&kuavo_limits(), &RuntimeConfig::default())
            .unwrap_err();
        match err {
            ContractError::JointName {
                index,
                expected,
                found,
            } => {
                assert_eq!(index, 3);
                assert_eq!(expected, "leg_l4_joint");
                assert_eq!(found, "leg_r2_joint");
            }
            other => panic!("unexpected {other}"),
        }
    }

    #[test]
    fn period_mismatch_is_refused() {
        let mut c = contract();
        c.policy_dt = 0.01;
        let err = c
            .check(&kuavo_limits(), &RuntimeConfig::default())
            .unwrap_err();
        assert!(matches!(err, ContractError::PolicyDt { .. }), "{err}");
    }

    #[test]
    fn layout_and_size_mismatches_are_refused() {
        let mut c = contract();
        c.observation.frame.swap(0, 1);
        let err = c.validate().unwrap_err();
        assert!(
            matches!(err, ContractError::FrameTerm { index: 0, .. }),
            "{err}"
        );

        let mut c = contract();
        c.q0.pop();
        assert!(matches!(
            c.validate().unwrap_err(),
            ContractError::Length {
                field: "q0",
                found: 25,
                ..
            }
        ));

        let mut c = contract();
        c.height_scan.nx = 11;
        assert!(matches!(
            c.validate().unwrap_err(),
            ContractError::Length { .. }
        ));

        let mut c = contract();
        c.kp[5] = f64::NAN;
        assert!(matches!(
            c.validate().unwrap_err(),
            ContractError::Value {
                field: "kp",
                index: 5,
                ..
            }
        ));
    }

    #[test]
    fn scan_pattern_and_limits_are_checked() {
        let mut c = contract();
        c.height_scan.x_min = 0.0;
        let err = c
            .check(&kuavo_limits(), &RuntimeConfig::default())
            .unwrap_err();
        assert!(
            matches!(err, ContractError::HeightScan { field: "x_min", .. }),
            "{err}"
        );

        let mut c = contract();
        c.q0[3] = -1.0; // knee limits are [0, 2.53]
        let err = c
            .check(&kuavo_limits(), &RuntimeConfig::default())
            .unwrap_err();
        assert!(err.to_string().contains("leg_l4_joint"), "{err}");
    }

    #[test]
    fn unknown_and_missing_fields_are_json_errors() {
        let mut v: serde_json::Value = serde_json::from_str(&contract().to_json()).unwrap();
        v["extra"] = serde_json::json!(1);
        assert!(PolicyContract::from_json(&v.to_string()).is_err());
        let mut v: serde_json::Value = serde_json::from_str(&contract().to_json()).unwrap();
        v.as_object_mut().unwrap().remove("kd");
        assert!(PolicyContract::from_json(&v.to_string()).is_err());
    }
}
