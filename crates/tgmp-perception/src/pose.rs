//! Sensor poses as they arrive from a driver or a message: position plus unit quaternion.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};

use crate::error::MapError;

/// The pose of a sensor in the map (world) frame: `p_map = R(quaternion) p_sensor + position`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorPose {
    /// Sensor origin in the map frame (x, y, z), metres.
    pub position: [f64; 3],
    /// Orientation of the sensor frame in the map frame, unit quaternion (w, x, y, z).
    pub quaternion: [f64; 4],
}

impl SensorPose {
    /// A pose from a position and a (w, x, y, z) quaternion, unchecked until used.
    #[must_use]
    pub const fn new(position: [f64; 3], quaternion: [f64; 4]) -> Self {
        Self {
            position,
            quaternion,
        }
    }

    /// The pose as `[x, y, z, qw, qx, qy, qz]`, the layout of the Python API and of messages.
    #[must_use]
    pub const fn from_array(pose: [f64; 7]) -> Self {
        Self {
            position: [pose[0], pose[1], pose[2]],
            quaternion: [pose[3], pose[4], pose[5], pose[6]],
        }
    }

    /// The pose of an isometry (its rotation written as (w, x, y, z)).
    #[must_use]
    pub fn from_isometry(iso: &Isometry3<f64>) -> Self {
        let q = iso.rotation.quaternion();
        let t = iso.translation.vector;
        Self {
            position: [t.x, t.y, t.z],
            quaternion: [q.w, q.i, q.j, q.k],
        }
    }

    /// Checks the pose and returns it as an isometry (the quaternion renormalised).
    ///
    /// # Errors
    /// [`MapError::NonFinitePosition`] or [`MapError::NonFiniteQuaternion`] on a NaN or
    /// infinite component, [`MapError::NonUnitQuaternion`] when `| |q| - 1 | > tolerance`.
    pub fn to_isometry(&self, tolerance: f64) -> Result<Isometry3<f64>, MapError> {
        if self.position.iter().any(|v| !v.is_finite()) {
            return Err(MapError::NonFinitePosition {
                position: self.position,
            });
        }
        if self.quaternion.iter().any(|v| !v.is_finite()) {
            return Err(MapError::NonFiniteQuaternion {
                quaternion: self.quaternion,
            });
        }
        let [w, x, y, z] = self.quaternion;
        let q = Quaternion::new(w, x, y, z);
        let norm = q.norm();
        if (norm - 1.0).abs() > tolerance {
            return Err(MapError::NonUnitQuaternion {
                quaternion: self.quaternion,
                norm,
                tolerance,
            });
        }
        let [px, py, pz] = self.position;
        Ok(Isometry3::from_parts(
            Translation3::new(px, py, pz),
            UnitQuaternion::new_normalize(q),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_through_an_isometry() {
        let iso = Isometry3::new(
            nalgebra::Vector3::new(1.0, -2.0, 0.5),
            nalgebra::Vector3::new(0.1, 0.2, -0.3),
        );
        let back = SensorPose::from_isometry(&iso).to_isometry(1e-9).unwrap();
        approx::assert_relative_eq!(back, iso, epsilon = 1e-12);
    }

    #[test]
    fn rejects_bad_quaternions() {
        let pose = SensorPose::new([0.0; 3], [2.0, 0.0, 0.0, 0.0]);
        assert!(matches!(
            pose.to_isometry(1e-3),
            Err(MapError::NonUnitQuaternion { .. })
        ));
        let pose = SensorPose::new([0.0; 3], [f64::NAN, 0.0, 0.0, 0.0]);
        assert!(matches!(
            pose.to_isometry(1e-3),
            Err(MapError::NonFiniteQuaternion { .. })
        ));
        let pose = SensorPose::new([f64::INFINITY, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]);
        assert!(matches!(
            pose.to_isometry(1e-3),
            Err(MapError::NonFinitePosition { .. })
        ));
    }
}
