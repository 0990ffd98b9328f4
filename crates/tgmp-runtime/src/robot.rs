//! The robot as the runtime drives it: the wire motors (26 policy joints, then the two head
//! joints) with their position and effort limits, read from the URDF through
//! `tgmp_core::robot::RobotModel`.

use std::path::{Path, PathBuf};

use tgmp_core::kuavo::{HEAD_JOINTS, POLICY_JOINTS};
use tgmp_core::obs::{NUM_ACTIONS, NUM_MOTORS};
use tgmp_core::robot::{RobotModel, UrdfError};

/// Errors building the robot description.
#[derive(Debug, thiserror::Error)]
pub enum RobotError {
    /// The URDF file could not be read.
    #[error("cannot read URDF {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The URDF does not parse into a kinematic tree.
    #[error("invalid URDF {path}: {source}")]
    Urdf {
        /// The file.
        path: PathBuf,
        /// The parser's error.
        source: UrdfError,
    },
    /// A wire motor's joint is missing from the URDF.
    #[error("the URDF has no movable joint `{joint}`")]
    MissingJoint {
        /// The joint.
        joint: String,
    },
    /// A joint's limits are unusable (NaN, lower > upper, effort <= 0).
    #[error("joint `{joint}` has invalid limits [{lower}, {upper}], effort {effort}")]
    BadLimits {
        /// The joint.
        joint: String,
        /// Lower position limit.
        lower: f64,
        /// Upper position limit.
        upper: f64,
        /// Effort limit.
        effort: f64,
    },
}

/// Limits of one wire motor.
#[derive(Debug, Clone, PartialEq)]
pub struct MotorLimit {
    /// The joint's name.
    pub name: String,
    /// Lower position limit, rad.
    pub lower: f64,
    /// Upper position limit, rad.
    pub upper: f64,
    /// Effort limit, N m.
    pub effort: f64,
}

/// The wire motors in order with their limits.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotLimits {
    motors: Vec<MotorLimit>,
}

impl RobotLimits {
    /// Reads the wire motors' limits from a URDF file.
    ///
    /// # Errors
    /// [`RobotError::Read`], [`RobotError::Urdf`], or [`RobotError::MissingJoint`] /
    /// [`RobotError::BadLimits`] naming the joint.
    pub fn from_urdf_file(path: &Path) -> Result<Self, RobotError> {
        let text = std::fs::read_to_string(path).map_err(|source| RobotError::Read {
            path: path.to_owned(),
            source,
        })?;
        let model = RobotModel::from_urdf_str(&text).map_err(|source| RobotError::Urdf {
            path: path.to_owned(),
            source,
        })?;
        Self::from_model(&model)
    }

    /// Takes the wire motors' limits from a robot model.
    ///
    /// # Errors
    /// [`RobotError::MissingJoint`] or [`RobotError::BadLimits`] naming the joint.
    pub fn from_model(model: &RobotModel) -> Result<Self, RobotError> {
        let limits = model.joint_limits();
        let motors = POLICY_JOINTS
            .iter()
            .chain(HEAD_JOINTS.iter())
            .map(|&name| {
                let index = model
                    .joint_index(name)
                    .ok_or_else(|| RobotError::MissingJoint {
                        joint: name.to_owned(),
                    })?;
                let l = limits[index];
                let valid = !l.lower.is_nan()
                    && !l.upper.is_nan()
                    && l.lower <= l.upper
                    && l.effort.is_finite()
                    && l.effort > 0.0;
                if !valid {
                    return Err(RobotError::BadLimits {
                        joint: name.to_owned(),
                        lower: l.lower,
                        upper: l.upper,
                        effort: l.effort,
                    });
                }
                Ok(MotorLimit {
                    name: name.to_owned(),
                    lower: l.lower,
                    upper: l.upper,
                    effort: l.effort,
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        debug_assert_eq!(motors.len(), NUM_MOTORS);
        Ok(Self { motors })
    }

    /// The motor at a wire index (`0..NUM_MOTORS`).
    ///
    /// # Panics
    /// If `index >= NUM_MOTORS` (a programming error).
    pub fn joint(&self, index: usize) -> &MotorLimit {
        &self.motors[index]
    }

    /// All wire motors in order.
    pub fn motors(&self) -> &[MotorLimit] {
        &self.motors
    }

    /// Names of the 26 policy joints in order.
    pub fn policy_joint_names(&self) -> impl Iterator<Item = &str> + '_ {
        self.motors[..NUM_ACTIONS].iter().map(|m| m.name.as_str())
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// The repository's Kuavo 4Pro URDF.
    pub(crate) fn kuavo_urdf() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/robots/kuavo_s45/kuavo_s45.urdf")
    }

    pub(crate) fn kuavo_limits() -> RobotLimits {
        RobotLimits::from_urdf_file(&kuavo_urdf()).expect("the bundled URDF loads")
    }

    #[test]
    fn kuavo_has_the_wire_motors_with_urdf_limits() {
        let limits = kuavo_limits();
        assert_eq!(limits.motors().len(), NUM_MOTORS);
        let knee = limits.joint(3);
        assert_eq!(knee.name, "leg_l4_joint");
        assert_eq!(knee.lower, 0.0);
        assert!((knee.upper - 2.53072741539178).abs() < 1e-12);
        assert_eq!(knee.effort, 180.0);
        assert_eq!(limits.joint(27).name, "zhead_2_joint");
    }

    #[test]
    fn a_missing_joint_is_named() {
        let urdf = r#"<robot name="r"><link name="a"/><link name="b"/>
            <joint name="leg_l1_joint" type="revolute"><parent link="a"/><child link="b"/>
            <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="10" velocity="1"/></joint></robot>"#;
        let model = RobotModel::from_urdf_str(urdf).unwrap();
        let err = RobotLimits::from_model(&model).unwrap_err();
        assert!(err.to_string().contains("leg_l2_joint"), "{err}");
    }
}
