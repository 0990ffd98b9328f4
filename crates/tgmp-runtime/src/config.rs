//! The runtime's TOML configuration.
//!
//! Every table rejects unknown keys (a typo is an error, not a silent default) and every field
//! has a documented default, so an empty file is a complete configuration for the Kuavo 4Pro:
//!
//! ```toml
//! robot-urdf = "assets/robots/kuavo_s45/kuavo_s45.urdf"
//! policy = "policy.onnx"
//! inference = "native"          # or "tract"
//!
//! [rates]
//! policy-hz = 50.0
//!
//! [safety]
//! state-timeout-s = 0.05
//! stale-map-action = "stand"   # or "damp"
//! ```
//!
//! Every safety threshold has an upper bound as well as a lower one (the `MAX_*` constants):
//! a value that would switch a check off in practice (`state-timeout-s = 1e6`, `max-tilt-rad =
//! 4`) is an error naming the key, not a silently disabled check.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use tgmp_perception::ElevationMapConfig;

use crate::contract::{DEFAULT_POLICY_HZ, Deployment};
use crate::policy::Inference;

/// Errors reading a configuration file.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read config {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is not valid TOML for this schema (unknown key, wrong type...).
    #[error("invalid config {path}: {source}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The TOML error, naming the key.
        source: Box<toml::de::Error>,
    },
    /// A value is outside its allowed range.
    #[error("invalid config value {key} = {value}: {reason}")]
    Value {
        /// The dotted key.
        key: &'static str,
        /// The value as written.
        value: String,
        /// What is allowed.
        reason: &'static str,
    },
    /// A value is above its upper bound (a `MAX_*` constant of this module).
    #[error("invalid config value {key} = {value}: must be at most {max}")]
    TooLarge {
        /// The dotted key.
        key: &'static str,
        /// The value.
        value: f64,
        /// The bound.
        max: f64,
    },
}

/// The whole runtime configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, rename_all = "kebab-case")]
pub struct RuntimeConfig {
    /// The robot's URDF, for joint order and position/effort limits. Relative paths are
    /// relative to the config file's directory.
    pub robot_urdf: PathBuf,
    /// The exported ONNX policy, whose contract (`crate::contract`) must fit this config.
    /// Relative to the config file's directory.
    pub policy: PathBuf,
    /// The policy's executor: `native` (checked against tract at load, tract when it cannot be
    /// used) or `tract`.
    pub inference: Inference,
    /// Loop rates.
    pub rates: RatesConfig,
    /// Gains and timing of the non-policy modes.
    pub gains: GainsConfig,
    /// Safety thresholds and fault responses.
    pub safety: SafetyConfig,
    /// The 9 x 7 height-scan pattern (must equal the policy contract's).
    pub height_scan: HeightScanConfig,
    /// iceoryx2 service names (docs/specification.md section 6).
    pub services: ServicesConfig,
    /// MCAP logging.
    pub log: LogConfig,
    /// The perception process (`tgmp-runtime perception`).
    pub perception: PerceptionConfig,
}

impl Default for RuntimeConfig {
    fn default() -> Self {
        Self {
            robot_urdf: PathBuf::from("assets/robots/kuavo_s45/kuavo_s45.urdf"),
            policy: PathBuf::from("policy.onnx"),
            inference: Inference::default(),
            rates: RatesConfig::default(),
            gains: GainsConfig::default(),
            safety: SafetyConfig::default(),
            height_scan: HeightScanConfig::default(),
            services: ServicesConfig::default(),
            log: LogConfig::default(),
            perception: PerceptionConfig::default(),
        }
    }
}

/// Loop rates.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, rename_all = "kebab-case")]
pub struct RatesConfig {
    /// Control (policy) rate, Hz; `1 / policy-hz` must equal the contract's `policy_dt`.
    pub policy_hz: f64,
    /// Every how many ticks a status message is published (1 = every tick).
    pub status_every_ticks: u32,
}

impl Default for RatesConfig {
    fn default() -> Self {
        Self {
            policy_hz: DEFAULT_POLICY_HZ,
            status_every_ticks: 5,
        }
    }
}

/// Gains and timing of the modes the runtime drives without the policy.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, rename_all = "kebab-case")]
pub struct GainsConfig {
    /// Time to interpolate from the measured pose to `q0` when standing up, s.
    pub stand_duration_s: f64,
    /// Velocity gain of the damping mode for every motor, N m s/rad.
    pub damping_kd: f64,
    /// Position gain of the two head joints, N m/rad.
    pub head_kp: f64,
    /// Velocity gain of the head joints, N m s/rad.
    pub head_kd: f64,
    /// Head pitch to hold while standing and walking, rad (head yaw is held at 0). Optional: the
    /// runtime holds the policy contract's `head_pitch`, the pitch the policy was trained with;
    /// when given, this key must equal it (see `crate::contract`, "The head pitch and
    /// `gains.head-pitch-rad`"). The contract check also refuses a pitch outside the URDF's
    /// head-pitch limits (0.5236 rad on the Kuavo).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub head_pitch_rad: Option<f64>,
    /// Stand up automatically at the first valid robot state (otherwise wait for `Start`).
    pub auto_stand: bool,
    /// Walk automatically once standing is complete (otherwise wait for `Start`).
    pub auto_walk: bool,
}

impl Default for GainsConfig {
    fn default() -> Self {
        Self {
            stand_duration_s: 2.0,
            damping_kd: 3.0,
            head_kp: 20.0,
            head_kd: 1.0,
            head_pitch_rad: None,
            auto_stand: true,
            auto_walk: false,
        }
    }
}

/// What the runtime does when the elevation map goes stale while walking.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum StaleMapAction {
    /// Stop walking and stand at `q0`.
    Stand,
    /// Go to damping.
    Damp,
}

/// Largest `safety.state-timeout-s`, s.
pub const MAX_STATE_TIMEOUT_S: f64 = 0.5;
/// Largest `safety.map-timeout-s`, s.
pub const MAX_MAP_TIMEOUT_S: f64 = 2.0;
/// Largest `safety.operator-timeout-s`, s.
pub const MAX_OPERATOR_TIMEOUT_S: f64 = 5.0;
/// Largest `safety.robot-command-timeout-s`, s (its smallest is one policy period).
pub const MAX_ROBOT_COMMAND_TIMEOUT_S: f64 = 0.5;
/// Largest `safety.max-tilt-rad`, rad (57 degrees).
pub const MAX_TILT_RAD: f64 = 1.0;
/// Largest component of `safety.max-velocity-command` (m/s or rad/s).
pub const MAX_VELOCITY_COMMAND: f64 = 3.0;
/// Largest `safety.joint-limit-margin-rad`, rad.
pub const MAX_JOINT_LIMIT_MARGIN_RAD: f64 = 0.5;
/// Largest `safety.effort-limit-fraction` (the URDF effort limit itself).
pub const MAX_EFFORT_LIMIT_FRACTION: f64 = 1.0;
/// Largest `safety.max-missed-deadlines`.
pub const MAX_MISSED_DEADLINES: u32 = 50;
/// Largest `perception.stale-after-s`, s.
pub const MAX_PERCEPTION_STALE_S: f64 = 2.0;

/// Safety thresholds and fault responses. Each threshold lies in a bounded range (the `MAX_*`
/// constants of this module); a value outside it is an error naming the key.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, rename_all = "kebab-case")]
pub struct SafetyConfig {
    /// Watchdog: the longest time without a fresh robot state before damping, s, in
    /// (0, [`MAX_STATE_TIMEOUT_S`]]. A state is fresh when both its `sequence` and its `time_ns`
    /// advance: a driver repeating one state is as silent as a dead one.
    pub state_timeout_s: f64,
    /// The oldest elevation map the policy may walk on, s (receive-time based), in
    /// (0, [`MAX_MAP_TIMEOUT_S`]].
    pub map_timeout_s: f64,
    /// What to do when the map is stale (or its patch holds unknown cells) while walking.
    pub stale_map_action: StaleMapAction,
    /// Operator timeout: the longest time without an operator command, once one has been
    /// received, before the velocity command drops to zero and a walking robot stands, s, in
    /// (0, [`MAX_OPERATOR_TIMEOUT_S`]].
    pub operator_timeout_s: f64,
    /// The robot side's command watchdog (docs/specification.md section 6): a robot driver that
    /// gets no fresh command (advancing `sequence`) within this time damps its motors (zero kp,
    /// `gains.damping-kd`), s; more than one policy period, at most
    /// [`MAX_ROBOT_COMMAND_TIMEOUT_S`].
    pub robot_command_timeout_s: f64,
    /// Consecutive ticks whose command went out more than one policy period after the tick's
    /// scheduled time that send the robot to damping, in 1..=[`MAX_MISSED_DEADLINES`].
    pub max_missed_deadlines: u32,
    /// Largest tilt of the base from upright (angle between base z and world z), rad, in
    /// (0, [`MAX_TILT_RAD`]].
    pub max_tilt_rad: f64,
    /// Largest magnitude of each velocity-command component `[v_x, v_y, w_z]` (m/s, m/s, rad/s),
    /// each in [0, [`MAX_VELOCITY_COMMAND`]]; larger commands are clamped.
    pub max_velocity_command: [f64; 3],
    /// Margin kept inside the URDF position limits when clamping targets, rad, in
    /// [0, [`MAX_JOINT_LIMIT_MARGIN_RAD`]].
    pub joint_limit_margin_rad: f64,
    /// Fraction of the URDF effort limit the PD torque may reach before targets are clamped, in
    /// (0, [`MAX_EFFORT_LIMIT_FRACTION`]].
    pub effort_limit_fraction: f64,
}

impl Default for SafetyConfig {
    fn default() -> Self {
        Self {
            state_timeout_s: 0.05,
            map_timeout_s: 0.5,
            stale_map_action: StaleMapAction::Stand,
            operator_timeout_s: 1.0,
            robot_command_timeout_s: 0.1,
            max_missed_deadlines: 5,
            max_tilt_rad: 0.8,
            max_velocity_command: [1.0, 0.5, 1.0],
            joint_limit_margin_rad: 0.0,
            effort_limit_fraction: 1.0,
        }
    }
}

/// The height-scan grid (9 x 7 points, `tgmp_core::scan::ScanPattern`); the policy contract must
/// carry the same one.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, rename_all = "kebab-case")]
pub struct HeightScanConfig {
    /// Smallest x of the grid in the yaw-aligned base frame, m.
    pub x_min: f64,
    /// Smallest y of the grid in the yaw-aligned base frame, m.
    pub y_min: f64,
    /// Spacing of the points, m.
    pub resolution: f64,
}

impl Default for HeightScanConfig {
    fn default() -> Self {
        Self {
            x_min: tgmp_core::scan::DEFAULT_OFFSET[0],
            y_min: tgmp_core::scan::DEFAULT_OFFSET[1],
            resolution: tgmp_core::scan::DEFAULT_RESOLUTION,
        }
    }
}

/// iceoryx2 service names (docs/specification.md section 6).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, rename_all = "kebab-case")]
pub struct ServicesConfig {
    /// Robot state, robot -> runtime.
    pub robot_state: String,
    /// Motor commands, runtime -> robot.
    pub robot_command: String,
    /// LiDAR points, driver -> perception.
    pub points: String,
    /// Elevation map, perception -> runtime.
    pub elevation: String,
    /// Operator commands, operator -> runtime.
    pub operator: String,
    /// Runtime status, runtime -> anyone.
    pub status: String,
}

impl Default for ServicesConfig {
    fn default() -> Self {
        Self {
            robot_state: "tgmp/robot/state".into(),
            robot_command: "tgmp/robot/command".into(),
            points: "tgmp/perception/points".into(),
            elevation: "tgmp/perception/elevation".into(),
            operator: "tgmp/operator/command".into(),
            status: "tgmp/runtime/status".into(),
        }
    }
}

/// MCAP logging.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, rename_all = "kebab-case")]
pub struct LogConfig {
    /// Output file; empty disables logging. Relative to the working directory.
    pub path: PathBuf,
    /// Records the control thread may queue for the writer; beyond it records are dropped
    /// (and counted), never waited for.
    pub queue_capacity: usize,
    /// Target uncompressed chunk size, bytes, at most [`MAX_LOG_CHUNK_BYTES`]; a crash loses at
    /// most the open chunk.
    pub chunk_bytes: u64,
    /// Longest time a chunk stays open, s, at most [`MAX_LOG_INTERVAL_S`]: the writer thread
    /// then closes it and hands it to the operating system, so a killed process loses at most
    /// this much of the log.
    pub max_chunk_age_s: f64,
    /// Longest time closed chunks wait for `fsync` (`File::sync_data`), s, at most
    /// [`MAX_LOG_INTERVAL_S`]: a power cut loses at most this much more. The writer thread
    /// syncs, never the control thread.
    pub fsync_interval_s: f64,
}

/// Upper bound of `log.max-chunk-age-s` and `log.fsync-interval-s`, s.
pub const MAX_LOG_INTERVAL_S: f64 = 10.0;
/// Upper bound of `log.chunk-bytes` (64 MiB), which keeps every chunk within what the log
/// reader accepts (`crate::log::recover::RECORD_LIMIT`).
pub const MAX_LOG_CHUNK_BYTES: u64 = 64 << 20;

impl Default for LogConfig {
    fn default() -> Self {
        Self {
            path: PathBuf::new(),
            queue_capacity: 4096,
            chunk_bytes: 1 << 20,
            max_chunk_age_s: 1.0,
            fsync_interval_s: 1.0,
        }
    }
}

/// The perception process.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, rename_all = "kebab-case")]
pub struct PerceptionConfig {
    /// Rate at which the elevation map is published, Hz.
    pub publish_hz: f64,
    /// The process publishes no map while its newest fused LiDAR frame is older than this, s,
    /// in (0, [`MAX_PERCEPTION_STALE_S`]]: a frozen sensor leaves the runtime without a fresh
    /// map (`safety.stale-map-action`) instead of a republished old one.
    pub stale_after_s: f64,
    /// The elevation map (`tgmp_perception::ElevationMapConfig`, table `[perception.map]`);
    /// its cell count must fit one message (`GRID_CAPACITY`).
    pub map: ElevationMapConfig,
}

impl Default for PerceptionConfig {
    fn default() -> Self {
        Self {
            publish_hz: 20.0,
            stale_after_s: 0.5,
            map: ElevationMapConfig::default(),
        }
    }
}

impl RuntimeConfig {
    /// Reads and validates a configuration file; relative `robot-urdf` and `policy` paths are
    /// resolved against the file's directory.
    ///
    /// # Errors
    /// [`ConfigError::Read`] when the file cannot be read, [`ConfigError::Parse`] on invalid TOML
    /// or an unknown key, [`ConfigError::Value`] on an out-of-range value.
    pub fn from_file(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.to_owned(),
            source,
        })?;
        let mut config = Self::from_toml_str(&text).map_err(|e| match e {
            ConfigError::Parse { source, .. } => ConfigError::Parse {
                path: path.to_owned(),
                source,
            },
            other => other,
        })?;
        let dir = path.parent().unwrap_or(Path::new("."));
        for p in [&mut config.robot_urdf, &mut config.policy] {
            if p.is_relative() {
                *p = dir.join(&*p);
            }
        }
        Ok(config)
    }

    /// Parses and validates a configuration from TOML text (paths are kept as written).
    ///
    /// # Errors
    /// [`ConfigError::Parse`] on invalid TOML or an unknown key, [`ConfigError::Value`] on an
    /// out-of-range value.
    pub fn from_toml_str(text: &str) -> Result<Self, ConfigError> {
        let config: Self = toml::from_str(text).map_err(|source| ConfigError::Parse {
            path: PathBuf::from("<string>"),
            source: Box::new(source),
        })?;
        config.validate()?;
        Ok(config)
    }

    /// The control period, s.
    pub fn policy_dt(&self) -> f64 {
        1.0 / self.rates.policy_hz
    }

    /// The settings a policy contract must agree with ([`crate::contract::PolicyContract::check`]).
    pub fn deployment(&self) -> Deployment {
        Deployment {
            policy_dt: self.policy_dt(),
            scan_resolution: self.height_scan.resolution,
            scan_offset: [self.height_scan.x_min, self.height_scan.y_min],
            head_pitch: self.gains.head_pitch_rad,
        }
    }

    /// Checks the ranges of every numeric field.
    ///
    /// # Errors
    /// [`ConfigError::Value`] naming the first bad key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        fn positive(key: &'static str, v: f64) -> Result<(), ConfigError> {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(ConfigError::Value {
                    key,
                    value: v.to_string(),
                    reason: "must be a positive finite number",
                })
            }
        }
        fn non_negative(key: &'static str, v: f64) -> Result<(), ConfigError> {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(ConfigError::Value {
                    key,
                    value: v.to_string(),
                    reason: "must be a non-negative finite number",
                })
            }
        }
        fn below(key: &'static str, v: f64, max: f64) -> Result<(), ConfigError> {
            if v > max {
                return Err(ConfigError::TooLarge { key, value: v, max });
            }
            Ok(())
        }
        fn at_most(key: &'static str, v: f64, max: f64) -> Result<(), ConfigError> {
            positive(key, v)?;
            below(key, v, max)
        }
        positive("rates.policy-hz", self.rates.policy_hz)?;
        if self.rates.status_every_ticks == 0 {
            return Err(ConfigError::Value {
                key: "rates.status-every-ticks",
                value: "0".into(),
                reason: "must be at least 1",
            });
        }
        positive("gains.stand-duration-s", self.gains.stand_duration_s)?;
        non_negative("gains.damping-kd", self.gains.damping_kd)?;
        non_negative("gains.head-kp", self.gains.head_kp)?;
        non_negative("gains.head-kd", self.gains.head_kd)?;
        // Its range is the robot's: the contract check compares it with the contract's pitch,
        // which must lie inside the URDF's head limits.
        if let Some(pitch) = self.gains.head_pitch_rad.filter(|v| !v.is_finite()) {
            return Err(ConfigError::Value {
                key: "gains.head-pitch-rad",
                value: pitch.to_string(),
                reason: "must be finite",
            });
        }
        let s = &self.safety;
        at_most(
            "safety.state-timeout-s",
            s.state_timeout_s,
            MAX_STATE_TIMEOUT_S,
        )?;
        at_most("safety.map-timeout-s", s.map_timeout_s, MAX_MAP_TIMEOUT_S)?;
        at_most(
            "safety.operator-timeout-s",
            s.operator_timeout_s,
            MAX_OPERATOR_TIMEOUT_S,
        )?;
        at_most(
            "safety.robot-command-timeout-s",
            s.robot_command_timeout_s,
            MAX_ROBOT_COMMAND_TIMEOUT_S,
        )?;
        if s.robot_command_timeout_s <= self.policy_dt() {
            return Err(ConfigError::Value {
                key: "safety.robot-command-timeout-s",
                value: s.robot_command_timeout_s.to_string(),
                reason: "must be longer than one policy period (1 / rates.policy-hz)",
            });
        }
        if !(1..=MAX_MISSED_DEADLINES).contains(&s.max_missed_deadlines) {
            return Err(ConfigError::Value {
                key: "safety.max-missed-deadlines",
                value: s.max_missed_deadlines.to_string(),
                reason: "must be in 1..=50",
            });
        }
        at_most("safety.max-tilt-rad", s.max_tilt_rad, MAX_TILT_RAD)?;
        for v in s.max_velocity_command {
            non_negative("safety.max-velocity-command", v)?;
            below("safety.max-velocity-command", v, MAX_VELOCITY_COMMAND)?;
        }
        non_negative("safety.joint-limit-margin-rad", s.joint_limit_margin_rad)?;
        below(
            "safety.joint-limit-margin-rad",
            s.joint_limit_margin_rad,
            MAX_JOINT_LIMIT_MARGIN_RAD,
        )?;
        at_most(
            "safety.effort-limit-fraction",
            s.effort_limit_fraction,
            MAX_EFFORT_LIMIT_FRACTION,
        )?;
        positive("height-scan.resolution", self.height_scan.resolution)?;
        if !(self.height_scan.x_min.is_finite() && self.height_scan.y_min.is_finite()) {
            return Err(ConfigError::Value {
                key: "height-scan.x-min",
                value: format!("{}, {}", self.height_scan.x_min, self.height_scan.y_min),
                reason: "x-min and y-min must be finite",
            });
        }
        if self.log.queue_capacity == 0 {
            return Err(ConfigError::Value {
                key: "log.queue-capacity",
                value: "0".into(),
                reason: "must be at least 1",
            });
        }
        if !(1..=MAX_LOG_CHUNK_BYTES).contains(&self.log.chunk_bytes) {
            return Err(ConfigError::Value {
                key: "log.chunk-bytes",
                value: self.log.chunk_bytes.to_string(),
                reason: "must be in 1..=67108864 (64 MiB)",
            });
        }
        for (key, v) in [
            ("log.max-chunk-age-s", self.log.max_chunk_age_s),
            ("log.fsync-interval-s", self.log.fsync_interval_s),
        ] {
            positive(key, v)?;
            if v > MAX_LOG_INTERVAL_S {
                return Err(ConfigError::Value {
                    key,
                    value: v.to_string(),
                    reason: "must be at most 10 s",
                });
            }
        }
        positive("perception.publish-hz", self.perception.publish_hz)?;
        at_most(
            "perception.stale-after-s",
            self.perception.stale_after_s,
            MAX_PERCEPTION_STALE_S,
        )?;
        let cells = self
            .perception
            .map
            .cells()
            .map_err(|_| ConfigError::Value {
                key: "perception.map",
                value: format!("{:?}", self.perception.map),
                reason: "is not a valid elevation-map configuration",
            })?;
        if cells.0 * cells.1 > crate::msg::GRID_CAPACITY {
            return Err(ConfigError::Value {
                key: "perception.map",
                value: format!("{} x {} cells", cells.0, cells.1),
                reason: "must have at most GRID_CAPACITY (65536) cells",
            });
        }
        for name in [
            &self.services.robot_state,
            &self.services.robot_command,
            &self.services.points,
            &self.services.elevation,
            &self.services.operator,
            &self.services.status,
        ] {
            if name.is_empty() {
                return Err(ConfigError::Value {
                    key: "services",
                    value: String::new(),
                    reason: "service names must not be empty",
                });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_file_is_the_default() {
        assert_eq!(
            RuntimeConfig::from_toml_str("").unwrap(),
            RuntimeConfig::default()
        );
    }

    #[test]
    fn keys_are_kebab_case() {
        let c = RuntimeConfig::from_toml_str(
            "policy = \"p.onnx\"\n[rates]\npolicy-hz = 100.0\n[safety]\nstale-map-action = \"damp\"\n",
        )
        .unwrap();
        assert_eq!(c.rates.policy_hz, 100.0);
        assert_eq!(c.safety.stale_map_action, StaleMapAction::Damp);
        assert_eq!(c.policy, PathBuf::from("p.onnx"));
    }

    #[test]
    fn the_head_pitch_is_pinned_only_when_given() {
        let config = RuntimeConfig::from_toml_str("").unwrap();
        assert_eq!(config.deployment().head_pitch, None);
        assert!(!toml::to_string(&config).unwrap().contains("head-pitch-rad"));
        let config = RuntimeConfig::from_toml_str("[gains]\nhead-pitch-rad = 0.45\n").unwrap();
        assert_eq!(config.deployment().head_pitch, Some(0.45));
        let text = toml::to_string(&config).unwrap();
        assert_eq!(RuntimeConfig::from_toml_str(&text).unwrap(), config);
        let err = RuntimeConfig::from_toml_str("[gains]\nhead-pitch-rad = nan\n").unwrap_err();
        assert!(err.to_string().contains("gains.head-pitch-rad"), "{err}");
    }

    #[test]
    fn the_deployment_is_the_configured_period_and_scan_grid() {
        let config = RuntimeConfig::from_toml_str(
            "[rates]\npolicy-hz = 40.0\n[height-scan]\nx-min = -0.2\ny-min = -0.25\nresolution = 0.08\n",
        )
        .unwrap();
        let d = config.deployment();
        assert_eq!(d.policy_dt, 0.025);
        assert_eq!((d.scan_resolution, d.scan_offset), (0.08, [-0.2, -0.25]));
    }

    #[test]
    fn unknown_keys_are_errors() {
        for text in [
            "polcy = \"x\"",
            "[rates]\npolicy_hz = 50.0",
            "[safety]\nstale-map-action = \"run\"",
            "[nope]",
        ] {
            let err = RuntimeConfig::from_toml_str(text).unwrap_err();
            assert!(matches!(err, ConfigError::Parse { .. }), "{text}: {err}");
        }
    }

    #[test]
    fn out_of_range_values_name_their_key() {
        let err = RuntimeConfig::from_toml_str("[rates]\npolicy-hz = -5.0").unwrap_err();
        assert!(err.to_string().contains("rates.policy-hz"), "{err}");
        let err =
            RuntimeConfig::from_toml_str("[perception.map]\nlength-x = 20.0\nlength-y = 20.0")
                .unwrap_err();
        assert!(err.to_string().contains("perception.map"), "{err}");
    }

    #[test]
    fn safety_thresholds_have_upper_bounds_that_name_their_key() {
        for (table, key, value) in [
            ("safety", "state-timeout-s", "1e6"),
            ("safety", "map-timeout-s", "10.0"),
            ("safety", "operator-timeout-s", "60.0"),
            ("safety", "robot-command-timeout-s", "2.0"),
            ("safety", "robot-command-timeout-s", "0.01"),
            ("safety", "max-missed-deadlines", "0"),
            ("safety", "max-missed-deadlines", "1000"),
            ("safety", "max-tilt-rad", "4.0"),
            ("safety", "max-velocity-command", "[1.0, 9.0, 1.0]"),
            ("safety", "joint-limit-margin-rad", "1.0"),
            ("safety", "effort-limit-fraction", "1.5"),
            ("perception", "stale-after-s", "30.0"),
        ] {
            let text = format!("[{table}]\n{key} = {value}\n");
            let err = RuntimeConfig::from_toml_str(&text).unwrap_err();
            assert!(
                matches!(
                    err,
                    ConfigError::Value { .. } | ConfigError::TooLarge { .. }
                ),
                "{text}: {err}"
            );
            assert!(err.to_string().contains(&format!("{table}.{key}")), "{err}");
        }
        let at_bounds = format!(
            "[safety]\nstate-timeout-s = {MAX_STATE_TIMEOUT_S}\nmax-tilt-rad = {MAX_TILT_RAD}\n\
             operator-timeout-s = {MAX_OPERATOR_TIMEOUT_S}\nmax-missed-deadlines = {MAX_MISSED_DEADLINES}\n"
        );
        RuntimeConfig::from_toml_str(&at_bounds).unwrap();
    }

    #[test]
    fn relative_paths_follow_the_file() {
        let dir = std::env::temp_dir().join(format!("tgmp-config-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("runtime.toml");
        std::fs::write(
            &file,
            "policy = \"p.onnx\"\nrobot-urdf = \"/abs/robot.urdf\"\n",
        )
        .unwrap();
        let c = RuntimeConfig::from_file(&file).unwrap();
        assert_eq!(c.policy, dir.join("p.onnx"));
        assert_eq!(c.robot_urdf, PathBuf::from("/abs/robot.urdf"));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn log_intervals_and_chunks_are_bounded() {
        let c = RuntimeConfig::from_toml_str(
            "[log]
fsync-interval-s = 10.0
",
        )
        .unwrap();
        assert_eq!(c.log.fsync_interval_s, MAX_LOG_INTERVAL_S);
        for text in [
            "max-chunk-age-s = 10.5",
            "max-chunk-age-s = 0.0",
            "fsync-interval-s = 3600.0",
            "fsync-interval-s = -1.0",
            "chunk-bytes = 0",
            "chunk-bytes = 100000000",
        ] {
            let err = RuntimeConfig::from_toml_str(&format!("[log]\n{text}\n")).unwrap_err();
            let key = text.split(' ').next().unwrap();
            assert!(err.to_string().contains(&format!("log.{key}")), "{err}");
        }
    }
}
