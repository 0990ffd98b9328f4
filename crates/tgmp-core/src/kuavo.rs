//! Constants of the Leju Kuavo 4Pro (`kuavo_s45`), the default robot (docs/specification.md section 1).
//!
//! Figures come from the robot's URDF (`assets/robots/kuavo_s45/kuavo_s45.urdf`); this module
//! names the few that code needs without parsing the file: joint order, end-effector points
//! and the foot's contact box.

/// The 26 policy joints, in policy order (= URDF order = MuJoCo order).
pub const POLICY_JOINTS: [&str; 26] = [
    "leg_l1_joint",
    "leg_l2_joint",
    "leg_l3_joint",
    "leg_l4_joint",
    "leg_l5_joint",
    "leg_l6_joint",
    "leg_r1_joint",
    "leg_r2_joint",
    "leg_r3_joint",
    "leg_r4_joint",
    "leg_r5_joint",
    "leg_r6_joint",
    "zarm_l1_joint",
    "zarm_l2_joint",
    "zarm_l3_joint",
    "zarm_l4_joint",
    "zarm_l5_joint",
    "zarm_l6_joint",
    "zarm_l7_joint",
    "zarm_r1_joint",
    "zarm_r2_joint",
    "zarm_r3_joint",
    "zarm_r4_joint",
    "zarm_r5_joint",
    "zarm_r6_joint",
    "zarm_r7_joint",
];

/// The two head joints: in the model and on the wire, held at 0 by the runtime.
pub const HEAD_JOINTS: [&str; 2] = ["zhead_1_joint", "zhead_2_joint"];

/// The root link of the floating base.
pub const BASE_LINK: &str = "base_link";

/// Left and right foot links (the ankle-roll links that carry the sole).
pub const FOOT_LINKS: [&str; 2] = ["leg_l6_link", "leg_r6_link"];

/// Left and right wrist-pitch links that carry the hand end points.
pub const HAND_LINKS: [&str; 2] = ["zarm_l7_link", "zarm_r7_link"];

/// Toe contact x in the foot link frame, metres.
pub const FOOT_TOE_X: f64 = 0.17084;
/// Heel contact x in the foot link frame, metres.
pub const FOOT_HEEL_X: f64 = -0.073164;
/// Half width of the sole (contact points at +-y), metres.
pub const FOOT_HALF_WIDTH: f64 = 0.04773;
/// Height of the sole plane in the foot link frame (below the ankle axes), metres.
pub const FOOT_SOLE_Z: f64 = -0.0595;
/// Radius of the toe and heel contact spheres of the reference model, metres.
pub const FOOT_CONTACT_RADIUS: f64 = 0.005;

/// Sole centre in the foot link frame: midway between toe and heel, on the sole plane.
pub const SOLE_CENTER: [f64; 3] = [0.5 * (FOOT_TOE_X + FOOT_HEEL_X), 0.0, FOOT_SOLE_Z];

// The sole centre lies between heel and toe.
const _: () = assert!(SOLE_CENTER[0] > FOOT_HEEL_X && SOLE_CENTER[0] < FOOT_TOE_X);

/// Hand end points in the wrist-pitch link frames (left, right), metres.
pub const HAND_POINTS: [[f64; 3]; 2] = [[0.0, -0.03, -0.17], [0.0, 0.03, -0.17]];

/// The expert state's end effectors, as (link, point in that link's frame), in the order of
/// docs/specification.md section 1: left sole centre, right sole centre, left hand, right hand.
pub const END_EFFECTORS: [(&str, [f64; 3]); 4] = [
    (FOOT_LINKS[0], SOLE_CENTER),
    (FOOT_LINKS[1], SOLE_CENTER),
    (HAND_LINKS[0], HAND_POINTS[0]),
    (HAND_LINKS[1], HAND_POINTS[1]),
];

/// The default standing pose `q0` of the 26 policy joints, radians: a symmetric crouch with
/// flat feet (hip pitch + knee + ankle pitch = 0), arms slightly abducted and bent. It is close
/// to the stance of the Leju whole-body motion (docs/specification.md section 8) and is the `q0` of the default
/// policy contract.
pub const DEFAULT_Q0: [f64; 26] = [
    0.0, 0.0, -0.28, 0.62, -0.34, 0.0, // left leg
    0.0, 0.0, -0.28, 0.62, -0.34, 0.0, // right leg
    0.0, 0.1, 0.0, -0.3, 0.0, 0.0, 0.0, // left arm
    0.0, -0.1, 0.0, -0.3, 0.0, 0.0, 0.0, // right arm
];

/// Base height above flat ground at `DEFAULT_Q0` with both soles flat, metres: the depth of
/// the lower sole plane below `base_link` (the model's legs differ by 0.12 mm, so the right sole
/// touches the ground and the left one hovers 0.12 mm above it). Checked against forward
/// kinematics of the shipped URDF in `tests/robot_kuavo.rs`.
pub const DEFAULT_BASE_HEIGHT: f64 = 0.853332;

/// Head pitch the runtime holds while standing and walking, radians (head yaw is held at 0),
/// and the pitch the training environment holds the simulated head at, so that the LiDAR and
/// the body's mass distribution are the same in training and on the robot. The inverted head
/// LiDAR sees the whole 9 x 7 patch around a standing robot only with the head pitched down by
/// at least about 0.45 rad (at 0 the ground closer than about 0.7 m ahead is never in view).
pub const DEFAULT_HEAD_PITCH: f64 = 0.45;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_stance_keeps_the_feet_flat() {
        for leg in [0, 6] {
            let pitch_sum = DEFAULT_Q0[leg + 2] + DEFAULT_Q0[leg + 3] + DEFAULT_Q0[leg + 4];
            assert!(pitch_sum.abs() < 1e-12, "leg at {leg}: {pitch_sum}");
        }
    }
}
