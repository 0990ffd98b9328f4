//! Scales and clips of the actor observation.

use super::error::ObsError;
use super::{ACTOR_FRAME_DIM, COMMAND_DIM, NUM_ACTIONS};
use crate::kuavo::DEFAULT_Q0;

/// Scale of the base angular velocity (rad/s -> observation units), as in legged_gym.
pub const DEFAULT_ANG_VEL_SCALE: f64 = 0.25;
/// Scale of `q - q0` (rad).
pub const DEFAULT_JOINT_POS_SCALE: f64 = 1.0;
/// Scale of the joint velocities (rad/s), as in legged_gym.
pub const DEFAULT_JOINT_VEL_SCALE: f64 = 0.05;
/// Scales of the command `[v_x (m/s), v_y (m/s), w_z (rad/s)]`, as in legged_gym.
pub const DEFAULT_COMMAND_SCALE: [f64; COMMAND_DIM] = [2.0, 2.0, 0.25];
/// Every scaled `proprio` entry is clipped to `[-clip, clip]`.
pub const DEFAULT_OBS_CLIP: f64 = 100.0;
/// Clip range of the height scan (terrain z minus base z, metres). At the default stance
/// flat ground reads about -0.85 m; -1.5 m keeps two 0.2 m steps down in view and cuts gaps
/// to a fixed depth, 0.5 m is far above any reachable terrain.
pub const DEFAULT_HEIGHT_SCAN_CLIP: [f64; 2] = [-1.5, 0.5];

/// The scales and clips of the actor observation (part of the policy contract).
///
/// An actor frame is `[ang_vel * ang_vel_scale, projected_gravity * gravity_scale,
/// (q - q0) * joint_pos_scale, qdot * joint_vel_scale, last_action * last_action_scale]`, each
/// entry then clipped to `[-clip, clip]`; the command is `c * command_scale`, clipped the same
/// way. The height scan is clipped to `height_scan_clip` and multiplied by `height_scan_scale`.
#[derive(Debug, Clone, PartialEq)]
pub struct ObsConfig {
    /// Default joint positions `q0` of the 26 policy joints, rad.
    pub q0: [f64; NUM_ACTIONS],
    /// Scale of the base angular velocity.
    pub ang_vel_scale: f64,
    /// Scale of the projected gravity (a unit vector).
    pub gravity_scale: f64,
    /// Scale of `q - q0`.
    pub joint_pos_scale: f64,
    /// Scale of the joint velocities.
    pub joint_vel_scale: f64,
    /// Scale of the previous action.
    pub last_action_scale: f64,
    /// Scales of `[v_x, v_y, w_z]`.
    pub command_scale: [f64; COMMAND_DIM],
    /// Symmetric clip of every `proprio` entry after scaling.
    pub clip: f64,
    /// `[low, high]` clip of the raw height scan, metres.
    pub height_scan_clip: [f64; 2],
    /// Scale of the clipped height scan.
    pub height_scan_scale: f64,
    /// Period of the gait clock in policy ticks; 0 means no clock (its two `proprio` entries
    /// are zero). With a period `P` a robot `k` ticks after its reset is at phase
    /// `(k mod P) / P` and sees `[sin 2 pi phase, cos 2 pi phase]`.
    pub gait_period_steps: u32,
}

impl Default for ObsConfig {
    fn default() -> Self {
        Self {
            q0: DEFAULT_Q0,
            ang_vel_scale: DEFAULT_ANG_VEL_SCALE,
            gravity_scale: 1.0,
            joint_pos_scale: DEFAULT_JOINT_POS_SCALE,
            joint_vel_scale: DEFAULT_JOINT_VEL_SCALE,
            last_action_scale: 1.0,
            command_scale: DEFAULT_COMMAND_SCALE,
            clip: DEFAULT_OBS_CLIP,
            height_scan_clip: DEFAULT_HEIGHT_SCAN_CLIP,
            height_scan_scale: 1.0,
            gait_period_steps: 0,
        }
    }
}

impl ObsConfig {
    /// Checks that every value is finite, the clip positive and the scan range ordered.
    ///
    /// # Errors
    /// [`ObsError::Config`] naming the first bad field.
    pub fn validate(&self) -> Result<(), ObsError> {
        let bad = |field, reason| Err(ObsError::Config { field, reason });
        if self.q0.iter().any(|v| !v.is_finite()) {
            return bad("q0", "must be finite");
        }
        for (field, value) in [
            ("ang_vel_scale", self.ang_vel_scale),
            ("gravity_scale", self.gravity_scale),
            ("joint_pos_scale", self.joint_pos_scale),
            ("joint_vel_scale", self.joint_vel_scale),
            ("last_action_scale", self.last_action_scale),
            ("height_scan_scale", self.height_scan_scale),
        ] {
            if !value.is_finite() {
                return bad(field, "must be finite");
            }
        }
        if self.command_scale.iter().any(|v| !v.is_finite()) {
            return bad("command_scale", "must be finite");
        }
        if !(self.clip.is_finite() && self.clip > 0.0) {
            return bad("clip", "must be finite and positive");
        }
        let [low, high] = self.height_scan_clip;
        if !(low.is_finite() && high.is_finite() && low < high) {
            return bad("height_scan_clip", "must be finite with low < high");
        }
        if self.gait_period_steps == 1 {
            return bad(
                "gait_period_steps",
                "must be 0 (no clock) or at least 2 ticks",
            );
        }
        Ok(())
    }

    /// The per-entry scale of an actor frame (`ACTOR_FRAME_DIM` values), in frame order.
    #[must_use]
    pub fn frame_scales(&self) -> [f64; ACTOR_FRAME_DIM] {
        let mut scales = [0.0; ACTOR_FRAME_DIM];
        let [ang, grav, pos, vel, act, end] = frame_offsets();
        scales[ang..grav].fill(self.ang_vel_scale);
        scales[grav..pos].fill(self.gravity_scale);
        scales[pos..vel].fill(self.joint_pos_scale);
        scales[vel..act].fill(self.joint_vel_scale);
        scales[act..end].fill(self.last_action_scale);
        scales
    }
}

/// Start offsets of the terms inside one actor frame, plus its end:
/// `[ang_vel, projected_gravity, q - q0, qdot, last_action, ACTOR_FRAME_DIM]`.
#[must_use]
pub const fn frame_offsets() -> [usize; 6] {
    [
        0,
        3,
        6,
        6 + NUM_ACTIONS,
        6 + 2 * NUM_ACTIONS,
        6 + 3 * NUM_ACTIONS,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offsets_cover_the_frame() {
        assert_eq!(frame_offsets()[5], ACTOR_FRAME_DIM);
    }

    #[test]
    fn default_is_valid_and_bad_fields_are_named() {
        assert_eq!(ObsConfig::default().validate(), Ok(()));
        let config = ObsConfig {
            height_scan_clip: [0.5, -1.0],
            ..ObsConfig::default()
        };
        assert!(matches!(
            config.validate(),
            Err(ObsError::Config {
                field: "height_scan_clip",
                ..
            })
        ));
        let config = ObsConfig {
            clip: 0.0,
            ..ObsConfig::default()
        };
        assert!(matches!(
            config.validate(),
            Err(ObsError::Config { field: "clip", .. })
        ));
        let config = ObsConfig {
            gait_period_steps: 1,
            ..ObsConfig::default()
        };
        assert!(matches!(
            config.validate(),
            Err(ObsError::Config {
                field: "gait_period_steps",
                ..
            })
        ));
    }
}
