//! The shipped Kuavo 4Pro URDF through the kinematics: joint order, end effectors, stance height.

use approx::assert_relative_eq;
use nalgebra::Isometry3;
use tgmp_core::kuavo::{
    BASE_LINK, DEFAULT_BASE_HEIGHT, DEFAULT_Q0, FOOT_LINKS, FOOT_SOLE_Z, HEAD_JOINTS,
    POLICY_JOINTS, SOLE_CENTER,
};
use tgmp_core::robot::RobotModel;

const URDF: &str = include_str!("../../../assets/robots/kuavo_s45/kuavo_s45.urdf");

fn model() -> RobotModel {
    RobotModel::from_urdf_str(URDF).expect("the shipped URDF loads")
}

/// The model's joint vector with the policy joints at `q` and the head at 0.
fn full_q(model: &RobotModel, q: &[f64; 26]) -> Vec<f64> {
    let mut full = vec![0.0; model.dof()];
    for (name, value) in POLICY_JOINTS.iter().zip(q) {
        full[model.joint_index(name).unwrap()] = *value;
    }
    full
}

#[test]
fn joint_order_is_the_policy_order_then_the_head() {
    let model = model();
    assert_eq!(model.root_link(), BASE_LINK);
    let expected: Vec<&str> = POLICY_JOINTS.iter().chain(&HEAD_JOINTS).copied().collect();
    assert_eq!(model.joint_names(), expected);
    for frame in [
        "radar",
        "camera",
        "zarm_l7_end_effector",
        "zarm_r7_end_effector",
    ] {
        assert!(model.link_index(frame).is_some(), "{frame}");
    }
}

#[test]
fn default_base_height_is_the_lower_sole_depth_at_q0() {
    let model = model();
    let mut poses = vec![Isometry3::identity(); model.num_links()];
    model
        .link_poses(&full_q(&model, &DEFAULT_Q0), &mut poses)
        .unwrap();
    let mut depth = f64::NEG_INFINITY;
    for foot in FOOT_LINKS {
        let pose = poses[model.link_index(foot).unwrap()];
        // Soles flat: the foot frame's z axis is the base's.
        let z_axis = pose.rotation * nalgebra::Vector3::z();
        assert_relative_eq!(z_axis.z, 1.0, epsilon = 1e-12);
        depth = depth.max(-(pose.translation.vector.z + FOOT_SOLE_Z));
    }
    assert_relative_eq!(DEFAULT_BASE_HEIGHT, depth, epsilon = 1e-6);
}

#[test]
fn zero_pose_stands_about_0_884_m_tall() {
    // docs/specification.md section 8: base_link is about 0.884 m above the sole at the zero pose.
    let model = model();
    let points = model.kuavo_end_effectors().unwrap();
    let mut out = vec![0.0; 4 * 3];
    model
        .point_positions(&points, &vec![0.0; model.dof()], &mut out)
        .unwrap();
    for foot in 0..2 {
        assert!((out[foot * 3 + 2] + 0.884).abs() < 2e-3, "{out:?}");
        assert_relative_eq!(out[foot * 3], -0.0025 + SOLE_CENTER[0], epsilon = 2e-3);
    }
    // Left sole at +y, right at -y; hands hang at the shoulders' y.
    assert!(out[1] > 0.08 && out[4] < -0.08);
    assert!(out[7] > 0.25 && out[10] < -0.25);
}

#[test]
fn limits_follow_the_reference_figures() {
    let model = model();
    let limits = model.joint_limits();
    let knee = limits[model.joint_index("leg_l4_joint").unwrap()];
    assert_eq!((knee.lower, knee.effort, knee.velocity), (0.0, 180.0, 6.5));
    let hip_roll_r = limits[model.joint_index("leg_r1_joint").unwrap()];
    assert_relative_eq!(hip_roll_r.lower, -0.663225115757845);
    assert_relative_eq!(hip_roll_r.upper, 0.314159265358979);
}
