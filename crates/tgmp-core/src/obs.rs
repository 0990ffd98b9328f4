//! The observation, action and expert-state layout of the policy contract (docs/specification.md section 2).
//!
//! These sizes are the public interface between training, export and the runtime: the ONNX
//! policy's inputs are `proprio` (`PROPRIO_DIM`) and `height_scan` (`SCAN_LEN`), its output
//! `action` (`NUM_ACTIONS`).
//!
//! Observation building is implemented once, here: [`ObservationBuilder`] scales and clips
//! each actor frame by [`ObsConfig`], keeps the 5-frame history of N robots and writes
//! `proprio = [O_t, c_t, g_t]` (`g_t` the gait clock, zero unless the config sets a gait period);
//! the runtime uses it with N = 1 and the training environment (through
//! Python) with N robots. [`ExpertStateBuilder`] assembles the expert state
//! `s_t = [q, qdot, p_ee]` with the robot's forward kinematics.
//!
//! ```
//! use tgmp_core::obs::{FrameInputs, ObsConfig, ObservationBuilder, NUM_ACTIONS, PROPRIO_DIM};
//!
//! let mut builder = ObservationBuilder::new(ObsConfig::default(), 1)?;
//! let q = ObsConfig::default().q0;
//! let zeros = [0.0; NUM_ACTIONS];
//! let frame = FrameInputs {
//!     base_ang_vel: &[0.0; 3],
//!     projected_gravity: &[0.0, 0.0, -1.0],
//!     q: &q,
//!     qdot: &zeros,
//!     last_action: &zeros,
//! };
//! builder.reset(&[0], &frame)?;
//! let mut proprio = [0.0; PROPRIO_DIM];
//! builder.write_proprio(&[0.5, 0.0, 0.0], &mut proprio)?;
//! assert_eq!(proprio[5], -1.0); // projected gravity z of the oldest frame
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod base;
mod builder;
mod config;
mod error;
mod expert;

pub use builder::{FrameInputs, MAX_ENVS, ObservationBuilder};
pub use config::{
    DEFAULT_ANG_VEL_SCALE, DEFAULT_COMMAND_SCALE, DEFAULT_HEIGHT_SCAN_CLIP,
    DEFAULT_JOINT_POS_SCALE, DEFAULT_JOINT_VEL_SCALE, DEFAULT_OBS_CLIP, ObsConfig, frame_offsets,
};
pub use error::ObsError;
pub use expert::ExpertStateBuilder;

/// Number of policy joints (legs 12, arms 14; the head is held by the runtime).
pub const NUM_ACTIONS: usize = 26;
/// Number of motors on the wire: the policy joints plus the two head joints.
pub const NUM_MOTORS: usize = 28;
/// One actor frame `o_t`: base angular velocity (3), projected gravity (3), `q - q0`,
/// `qdot` and the previous action (26 each).
pub const ACTOR_FRAME_DIM: usize = 3 + 3 + 3 * NUM_ACTIONS;
/// Names and sizes of the terms of one actor frame, in frame order (the policy contract's
/// `observation.frame` lists them with their scales).
pub const FRAME_TERMS: [(&str, usize); 5] = [
    ("base_ang_vel", 3),
    ("projected_gravity", 3),
    ("joint_pos", NUM_ACTIONS),
    ("joint_vel", NUM_ACTIONS),
    ("last_action", NUM_ACTIONS),
];
/// Frames in the actor's history `O_t`, oldest first.
pub const HISTORY_LEN: usize = 5;
/// The flattened history `O_t`.
pub const HISTORY_DIM: usize = HISTORY_LEN * ACTOR_FRAME_DIM;
/// The velocity command `c_t = [v_x, v_y, w_z]`.
pub const COMMAND_DIM: usize = 3;
/// The gait clock `g_t = [sin 2 pi phase, cos 2 pi phase]` (zeros when the policy has none).
pub const GAIT_CLOCK_DIM: usize = 2;
/// The policy's `proprio` input: `[O_t, c_t, g_t]`.
pub const PROPRIO_DIM: usize = HISTORY_DIM + COMMAND_DIM + GAIT_CLOCK_DIM;
/// Height-scan points along x (forward).
pub const SCAN_NX: usize = 9;
/// Height-scan points along y (left).
pub const SCAN_NY: usize = 7;
/// The flattened height scan, row-major with x first.
pub const SCAN_LEN: usize = SCAN_NX * SCAN_NY;
/// End effectors in the expert state: left sole, right sole, left hand, right hand.
pub const NUM_END_EFFECTORS: usize = 4;
/// The expert state `s_t = [q, qdot, p_ee]`.
pub const EXPERT_STATE_DIM: usize = 2 * NUM_ACTIONS + 3 * NUM_END_EFFECTORS;

/// One term of the critic's privileged observations (the paper's table "Observation Terms").
///
/// The training environment writes each term in SI units (`unit`), multiplies it by `scale` so
/// that physically plausible values are of order 1, and clips the result to
/// `[-PRIVILEGED_CLIP, PRIVILEGED_CLIP]`: only non-physical values (an infinite foot height above
/// a bottomless gap, a solver blow-up) reach the clip, never a standing robot's contact forces.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PrivilegedTerm {
    /// Name of the term.
    pub name: &'static str,
    /// Number of values.
    pub size: usize,
    /// Factor from SI units to the scaled value.
    pub scale: f64,
    /// SI unit of the raw values.
    pub unit: &'static str,
}

const fn term(name: &'static str, size: usize, scale: f64, unit: &'static str) -> PrivilegedTerm {
    PrivilegedTerm {
        name,
        size,
        scale,
        unit,
    }
}

/// The privileged terms in the order the critic reads them.
pub const PRIVILEGED_TERMS: [PrivilegedTerm; 13] = [
    term("base_lin_vel", 3, 1.0, "m/s, base frame"),
    term("joint_torque", NUM_ACTIONS, 0.02, "N m"),
    term("joint_acc", NUM_ACTIONS, 0.005, "rad/s^2"),
    term("feet_vel", 6, 1.0, "m/s, world frame"),
    term("contact_force", 6, 0.005, "N, world frame"),
    term("added_mass", 1, 0.2, "kg"),
    term("friction", 1, 1.0, "1"),
    term("com_offset", 3, 10.0, "m"),
    term("action_delay", 1, 100.0, "s"),
    term("push_force", 3, 0.01, "N, world frame"),
    term("push_torque", 3, 0.05, "N m, world frame"),
    term("feet_height", 2, 1.0, "m"),
    term("feet_air_time", 2, 1.0, "s"),
];

/// The privileged observations: the sum of the terms' sizes.
pub const PRIVILEGED_DIM: usize = {
    let mut total = 0;
    let mut i = 0;
    while i < PRIVILEGED_TERMS.len() {
        total += PRIVILEGED_TERMS[i].size;
        i += 1;
    }
    total
};

/// Symmetric clip of every scaled privileged value.
pub const PRIVILEGED_CLIP: f64 = 100.0;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_terms_cover_the_frame_in_offset_order() {
        let offsets = frame_offsets();
        let mut start = 0;
        for (k, (_, size)) in FRAME_TERMS.iter().enumerate() {
            assert_eq!(offsets[k], start, "term {k}");
            start += size;
        }
        assert_eq!(start, ACTOR_FRAME_DIM);
    }

    #[test]
    fn sizes_match_the_contract() {
        assert_eq!(ACTOR_FRAME_DIM, 84);
        assert_eq!(HISTORY_DIM, 420);
        assert_eq!(PROPRIO_DIM, 425);
        assert_eq!(PRIVILEGED_DIM, 83);
        assert_eq!(
            FRAME_TERMS.iter().map(|t| t.1).sum::<usize>(),
            ACTOR_FRAME_DIM
        );
        assert_eq!(SCAN_LEN, 63);
        assert_eq!(EXPERT_STATE_DIM, 64);
    }
}
