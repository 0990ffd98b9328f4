//! The policy contract: the `tgmp.contract` JSON stored in an exported ONNX model's metadata,
//! and its check against the robot and the runtime's settings.
//!
//! This module is the one implementation of the contract: training builds its contract here
//! (Python `tgmp.PolicyContract`, from the values training chose, [`TrainingSetup`]), the export
//! writes [`PolicyContract::to_json`], and the runtime reads it back with
//! [`PolicyContract::from_json`] and refuses a model whose contract differs from what it drives,
//! naming the first difference ([`PolicyContract::check`]).
//!
//! # Versions
//!
//! - Version 3 (written and read by this code) adds the gait clock: `proprio` is
//!   `[O_t, c_t, g_t]` (425 wide) and `observation.gait_period_steps` is the clock's period in
//!   policy ticks (0: no clock, the two entries are zero). The runtime's observation builder
//!   generates the clock from it, restarting at phase 0 when the policy takes over.
//! - Version 2 added `head_pitch`, the head pitch the policy was trained with (rad); the runtime
//!   holds the head there. Versions 1 and 2 describe a 423-wide `proprio` without the clock and
//!   are refused ([`ContractError::Version`]): re-export such a policy with `tgmp-train export`,
//!   which widens its checkpoint with zero clock weights.
//!
//! # The head pitch and `gains.head-pitch-rad`
//!
//! The contract is the source of the head pitch: with the config key `gains.head-pitch-rad`
//! absent, the runtime holds the contract's. The key stays optional rather than removed so that
//! configs and run logs written before version 2 (whose resolved config always carries it) still
//! parse; when present it pins the pitch the operator expects and must equal the contract's
//! ([`ContractError::HeadPitch`] names both values). Either way the head targets (yaw 0, pitch)
//! must lie inside the URDF's head joint limits ([`ContractError::HeadLimits`]).

use serde::{Deserialize, Serialize};
use tgmp_core::obs::{
    FRAME_TERMS, HISTORY_LEN, NUM_ACTIONS, NUM_MOTORS, ObsConfig, SCAN_NX, SCAN_NY,
};

use crate::robot::RobotLimits;

/// The ONNX metadata key that holds the contract JSON.
pub const CONTRACT_KEY: &str = "tgmp.contract";
/// The contract version this runtime writes and reads.
pub const CONTRACT_VERSION: u32 = 3;
/// The action clip every contract carries: the training environment applies actions unclipped,
/// so the runtime's clip is only a bound on non-physical outputs.
pub const ACTION_CLIP: f64 = 100.0;
/// Control rate of the default Kuavo setup, Hz (the config's default `rates.policy-hz`).
pub const DEFAULT_POLICY_HZ: f64 = 50.0;

/// Largest tolerated difference between the contract's `policy_dt` and the configured period, s.
const DT_TOLERANCE_S: f64 = 1e-9;
/// Largest tolerated difference between the contract's and the config's scan pattern, m.
const PATTERN_TOLERANCE_M: f64 = 1e-9;
/// Largest tolerated difference between the contract's and the configured head pitch, rad.
const HEAD_PITCH_TOLERANCE_RAD: f64 = 1e-9;

/// Errors reading or checking a policy contract.
#[derive(Debug, thiserror::Error)]
pub enum ContractError {
    /// The model has no `tgmp.contract` metadata.
    #[error("the model has no `{CONTRACT_KEY}` metadata entry")]
    Missing,
    /// The metadata is not valid contract JSON.
    #[error("`{CONTRACT_KEY}` is not a valid contract: {0}")]
    Json(#[from] serde_json::Error),
    /// The contract's version is not one this runtime reads.
    #[error(
        "contract version {found}, this runtime reads version {CONTRACT_VERSION} (versions 1 and 2 have a 423-wide proprio without the gait clock: re-export the policy with `tgmp-train export`)"
    )]
    Version {
        /// Version in the file.
        found: u64,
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
    /// The head pitch differs from the one the config pins (`gains.head-pitch-rad`).
    #[error("contract head_pitch = {contract} rad, config gains.head-pitch-rad = {config} rad")]
    HeadPitch {
        /// The contract's pitch.
        contract: f64,
        /// The configured pitch.
        config: f64,
    },
    /// A head target (yaw 0, the contract's `head_pitch`) lies outside the robot's head limits.
    #[error(
        "head target of `{joint}` = {value} rad (yaw 0, pitch from contract head_pitch) is outside the joint limits [{lower}, {upper}]"
    )]
    HeadLimits {
        /// The head joint.
        joint: String,
        /// The target.
        value: f64,
        /// Lower limit.
        lower: f64,
        /// Upper limit.
        upper: f64,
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
    /// Head pitch the policy was trained with and the runtime holds (head yaw 0), rad.
    pub head_pitch: f64,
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
    /// Period of the gait clock `g_t` in policy ticks; 0: no clock (`g_t` is zero).
    pub gait_period_steps: u32,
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

/// The height-scan pattern (the 9 x 7 grid of `tgmp_core::scan::ScanPattern`) and its value range.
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

/// What training chose for a policy: every contract value the observation layout does not fix
/// (joint names, history, frame terms, scan shape, action clip and version come from the layout).
#[derive(Debug, Clone, PartialEq)]
pub struct TrainingSetup {
    /// `q0` and the observation scales and clips (the config of the environment's
    /// `tgmp_core::obs::ObservationBuilder`).
    pub obs: ObsConfig,
    /// PD position gains (26), N m/rad.
    pub kp: Vec<f64>,
    /// PD velocity gains (26), N m s/rad.
    pub kd: Vec<f64>,
    /// Joint targets are `q0 + action_scale * action`.
    pub action_scale: f64,
    /// Control period, s.
    pub policy_dt: f64,
    /// Head pitch the simulated head was held at, rad.
    pub head_pitch: f64,
    /// Spacing of the scan points, m.
    pub scan_resolution: f64,
    /// Smallest x and y of the scan grid in the yaw-aligned base frame, m.
    pub scan_offset: [f64; 2],
}

/// The runtime settings a contract must agree with ([`PolicyContract::check`]), read from the
/// runtime's config by `RuntimeConfig::deployment`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Deployment {
    /// Control period, s (`1 / rates.policy-hz`).
    pub policy_dt: f64,
    /// Spacing of the scan points, m (`height-scan.resolution`).
    pub scan_resolution: f64,
    /// Smallest x and y of the scan grid, m (`height-scan.x-min`, `height-scan.y-min`).
    pub scan_offset: [f64; 2],
    /// The head pitch the config pins (`gains.head-pitch-rad`), rad; `None` holds the
    /// contract's.
    pub head_pitch: Option<f64>,
}

impl PolicyContract {
    /// Parses a contract from its JSON text.
    ///
    /// # Errors
    /// [`ContractError::Version`] on a version other than [`CONTRACT_VERSION`],
    /// [`ContractError::Json`] on malformed JSON, a missing field or an unknown one.
    pub fn from_json(text: &str) -> Result<Self, ContractError> {
        let value: serde_json::Value = serde_json::from_str(text)?;
        // A missing or non-integer version is left to serde, which names the field; an old
        // version is named before its missing fields are.
        if let Some(found) = value.get("version").and_then(serde_json::Value::as_u64)
            && found != u64::from(CONTRACT_VERSION)
        {
            return Err(ContractError::Version { found });
        }
        Ok(serde_json::from_value(value)?)
    }

    /// The contract as JSON text.
    pub fn to_json(&self) -> String {
        // Serialising plain numbers, strings and vectors into a String cannot fail.
        serde_json::to_string(self).unwrap_or_default()
    }

    /// The contract of a policy trained with `setup`; the layout's values (joint names, history
    /// length, frame terms, scan shape, [`ACTION_CLIP`], [`CONTRACT_VERSION`]) come from
    /// tgmp-core. Not validated: see [`PolicyContract::validate`].
    pub fn new(setup: &TrainingSetup) -> Self {
        let obs = &setup.obs;
        let scales = [
            obs.ang_vel_scale,
            obs.gravity_scale,
            obs.joint_pos_scale,
            obs.joint_vel_scale,
            obs.last_action_scale,
        ];
        Self {
            version: CONTRACT_VERSION,
            joint_names: tgmp_core::kuavo::POLICY_JOINTS
                .iter()
                .map(|s| (*s).to_owned())
                .collect(),
            q0: obs.q0.to_vec(),
            action_scale: setup.action_scale,
            action_clip: ACTION_CLIP,
            kp: setup.kp.clone(),
            kd: setup.kd.clone(),
            head_pitch: setup.head_pitch,
            policy_dt: setup.policy_dt,
            observation: ObservationContract {
                history_len: HISTORY_LEN,
                frame: FRAME_TERMS
                    .iter()
                    .zip(scales)
                    .map(|((name, size), scale)| ObservationTerm {
                        name: (*name).to_owned(),
                        size: *size,
                        scale,
                    })
                    .collect(),
                command_scale: obs.command_scale,
                clip: obs.clip,
                gait_period_steps: obs.gait_period_steps,
            },
            height_scan: HeightScanContract {
                nx: SCAN_NX,
                ny: SCAN_NY,
                resolution: setup.scan_resolution,
                x_min: setup.scan_offset[0],
                y_min: setup.scan_offset[1],
                clip: obs.height_scan_clip,
                scale: obs.height_scan_scale,
            },
        }
    }

    /// The contract of a policy for the default Kuavo 4Pro setup: the default observation
    /// config (`tgmp_core::kuavo::DEFAULT_Q0`), [`DEFAULT_POLICY_HZ`], the default scan pattern,
    /// `tgmp_core::kuavo::DEFAULT_HEAD_PITCH` and the given gains and action scale.
    pub fn kuavo_default(kp: Vec<f64>, kd: Vec<f64>, action_scale: f64) -> Self {
        Self::new(&TrainingSetup {
            obs: ObsConfig::default(),
            kp,
            kd,
            action_scale,
            policy_dt: 1.0 / DEFAULT_POLICY_HZ,
            head_pitch: tgmp_core::kuavo::DEFAULT_HEAD_PITCH,
            scan_resolution: tgmp_core::scan::DEFAULT_RESOLUTION,
            scan_offset: tgmp_core::scan::DEFAULT_OFFSET,
        })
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
            gait_period_steps: self.observation.gait_period_steps,
        }
    }

    /// The head targets the runtime holds: yaw 0 and the contract's pitch, rad.
    pub fn head_target(&self) -> [f64; NUM_MOTORS - NUM_ACTIONS] {
        [0.0, self.head_pitch]
    }

    /// Checks the contract on its own: sizes, finiteness and ranges, independent of any robot.
    ///
    /// # Errors
    /// The first [`ContractError`] found, in field order.
    pub fn validate(&self) -> Result<(), ContractError> {
        if self.version != CONTRACT_VERSION {
            return Err(ContractError::Version {
                found: u64::from(self.version),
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
            "head_pitch",
            &[self.head_pitch],
            |v| v.is_finite(),
            "must be finite",
        )?;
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
        if obs.gait_period_steps == 1 {
            return Err(ContractError::Value {
                field: "observation.gait_period_steps",
                index: 0,
                value: 1.0,
                reason: "must be 0 (no clock) or at least 2",
            });
        }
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

    /// Checks the contract against the robot and the runtime's settings: joint order, the
    /// control period, the height-scan pattern, `q0` within the joint limits, the head targets
    /// within the head limits and, when the config pins one, the head pitch.
    ///
    /// # Errors
    /// The first [`ContractError`] found: the contract's own validity first, then joint order,
    /// period, scan pattern, joint limits, head limits and head pitch.
    pub fn check(&self, robot: &RobotLimits, runtime: &Deployment) -> Result<(), ContractError> {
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
        if (self.policy_dt - runtime.policy_dt).abs() > DT_TOLERANCE_S {
            return Err(ContractError::PolicyDt {
                contract: self.policy_dt,
                config: runtime.policy_dt,
            });
        }
        let scan = &self.height_scan;
        for (field, contract, cfg) in [
            ("resolution", scan.resolution, runtime.scan_resolution),
            ("x_min", scan.x_min, runtime.scan_offset[0]),
            ("y_min", scan.y_min, runtime.scan_offset[1]),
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
        for (&value, limit) in self
            .head_target()
            .iter()
            .zip(&robot.motors()[NUM_ACTIONS..])
        {
            if !(value >= limit.lower && value <= limit.upper) {
                return Err(ContractError::HeadLimits {
                    joint: limit.name.clone(),
                    value,
                    lower: limit.lower,
                    upper: limit.upper,
                });
            }
        }
        if let Some(config) = runtime.head_pitch
            && (self.head_pitch - config).abs() > HEAD_PITCH_TOLERANCE_RAD
        {
            return Err(ContractError::HeadPitch {
                contract: self.head_pitch,
                config,
            });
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

    /// The default runtime settings (the config's defaults, `RuntimeConfig::deployment`).
    fn deployment() -> Deployment {
        Deployment {
            policy_dt: 1.0 / DEFAULT_POLICY_HZ,
            scan_resolution: tgmp_core::scan::DEFAULT_RESOLUTION,
            scan_offset: tgmp_core::scan::DEFAULT_OFFSET,
            head_pitch: None,
        }
    }

    fn json_value(c: &PolicyContract) -> serde_json::Value {
        serde_json::from_str(&c.to_json()).unwrap()
    }

    #[test]
    fn default_contract_passes_and_round_trips() {
        let c = contract();
        assert_eq!(c.version, 3);
        assert_eq!(c.observation.gait_period_steps, 0);
        assert_eq!(c.head_pitch, tgmp_core::kuavo::DEFAULT_HEAD_PITCH);
        c.check(&kuavo_limits(), &deployment()).unwrap();
        assert_eq!(PolicyContract::from_json(&c.to_json()).unwrap(), c);
    }

    #[test]
    fn the_training_setup_is_what_the_contract_carries() {
        let mut obs = ObsConfig {
            ang_vel_scale: 0.3,
            joint_vel_scale: 0.07,
            command_scale: [1.0, 1.5, 0.5],
            height_scan_clip: [-1.0, 0.25],
            height_scan_scale: 2.0,
            gait_period_steps: 40,
            ..ObsConfig::default()
        };
        obs.q0[3] = 0.5;
        let setup = TrainingSetup {
            obs: obs.clone(),
            kp: vec![60.0; 26],
            kd: vec![1.5; 26],
            action_scale: 0.3,
            policy_dt: 0.025,
            head_pitch: 0.2,
            scan_resolution: 0.08,
            scan_offset: [-0.2, -0.24],
        };
        let c = PolicyContract::new(&setup);
        c.validate().unwrap();
        assert_eq!(c.obs_config(), obs);
        assert_eq!((c.kp[0], c.kd[0], c.action_scale), (60.0, 1.5, 0.3));
        assert_eq!((c.policy_dt, c.head_pitch), (0.025, 0.2));
        let scan = &c.height_scan;
        assert_eq!(
            (scan.resolution, scan.x_min, scan.y_min, scan.nx, scan.ny),
            (0.08, -0.2, -0.24, SCAN_NX, SCAN_NY)
        );
        assert_eq!(c.action_clip, ACTION_CLIP);
        assert_eq!(c.observation.history_len, HISTORY_LEN);
    }

    #[test]
    fn versions_and_the_head_pitch_field_are_checked_when_read() {
        for old in [1, 2] {
            let mut v = json_value(&contract());
            v["version"] = serde_json::json!(old);
            v["observation"]
                .as_object_mut()
                .unwrap()
                .remove("gait_period_steps");
            let err = PolicyContract::from_json(&v.to_string()).unwrap_err();
            assert!(
                matches!(err, ContractError::Version { found } if found == old),
                "{err}"
            );
            assert!(err.to_string().contains("423-wide proprio"), "{err}");
        }

        let mut v = json_value(&contract());
        v.as_object_mut().unwrap().remove("head_pitch");
        let err = PolicyContract::from_json(&v.to_string()).unwrap_err();
        assert!(err.to_string().contains("head_pitch"), "{err}");

        let mut v = json_value(&contract());
        v["observation"]
            .as_object_mut()
            .unwrap()
            .remove("gait_period_steps");
        let err = PolicyContract::from_json(&v.to_string()).unwrap_err();
        assert!(err.to_string().contains("gait_period_steps"), "{err}");

        let mut v = json_value(&contract());
        v["version"] = serde_json::json!(4);
        let err = PolicyContract::from_json(&v.to_string()).unwrap_err();
        assert!(matches!(err, ContractError::Version { found: 4 }), "{err}");

        let mut c = contract();
        c.version = 2;
        assert!(matches!(
            c.validate().unwrap_err(),
            ContractError::Version { found: 2 }
        ));
    }

    #[test]
    fn the_head_pitch_must_be_finite_inside_the_limits_and_match_a_pinned_one() {
        let limits = kuavo_limits();
        let mut c = contract();
        c.head_pitch = f64::NAN;
        assert!(matches!(
            c.validate().unwrap_err(),
            ContractError::Value {
                field: "head_pitch",
                ..
            }
        ));

        let pitch = &limits.motors()[NUM_ACTIONS + 1];
        let mut c = contract();
        c.head_pitch = pitch.upper + 0.01;
        let err = c.check(&limits, &deployment()).unwrap_err();
        assert!(
            matches!(&err, ContractError::HeadLimits { joint, .. } if *joint == pitch.name),
            "{err}"
        );
        c.head_pitch = pitch.upper;
        c.check(&limits, &deployment()).unwrap();

        let c = contract();
        let pinned = |head_pitch| Deployment {
            head_pitch: Some(head_pitch),
            ..deployment()
        };
        c.check(&limits, &pinned(c.head_pitch)).unwrap();
        let err = c.check(&limits, &pinned(0.0)).unwrap_err();
        assert!(
            matches!(err, ContractError::HeadPitch { contract, config: 0.0 } if contract == c.head_pitch),
            "{err}"
        );
        assert_eq!(
            err.to_string(),
            "contract head_pitch = 0.45 rad, config gains.head-pitch-rad = 0 rad"
        );
    }

    #[test]
    fn swapped_joints_name_the_first_difference() {
        let mut c = contract();
        c.joint_names.swap(3, 7);
        let err = c.check(&kuavo_limits(), &deployment()).unwrap_err();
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
        let c = contract();
        let fast = Deployment {
            policy_dt: 0.01,
            ..deployment()
        };
        let err = c.check(&kuavo_limits(), &fast).unwrap_err();
        assert!(
            matches!(err, ContractError::PolicyDt { contract, config: 0.01 } if contract == 0.02),
            "{err}"
        );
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
        let c = contract();
        let shifted = Deployment {
            scan_offset: [0.0, -0.3],
            ..deployment()
        };
        let err = c.check(&kuavo_limits(), &shifted).unwrap_err();
        assert!(
            matches!(err, ContractError::HeightScan { field: "x_min", .. }),
            "{err}"
        );

        let mut c = contract();
        c.q0[3] = -1.0; // knee limits are [0, 2.53]
        let err = c.check(&kuavo_limits(), &deployment()).unwrap_err();
        assert!(err.to_string().contains("leg_l4_joint"), "{err}");
    }

    #[test]
    fn unknown_and_missing_fields_are_json_errors() {
        let mut v = json_value(&contract());
        v["extra"] = serde_json::json!(1);
        assert!(PolicyContract::from_json(&v.to_string()).is_err());
        let mut v = json_value(&contract());
        v.as_object_mut().unwrap().remove("kd");
        assert!(PolicyContract::from_json(&v.to_string()).is_err());
    }
}
