//! Forward kinematics of small URDFs against hand-computed poses.

use approx::assert_relative_eq;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use tgmp_core::robot::{JointKind, POSE_DIM, RobotModel};

/// Planar 2-link arm: shoulder at z = 0.5 rotating about y, upper arm 0.3 m along -z,
/// forearm 0.25 m, tool at the forearm's end.
const TWO_LINK: &str = r#"<robot name="two_link">
  <link name="base"/><link name="upper"/><link name="fore"/><link name="tool"/>
  <joint name="shoulder" type="revolute">
    <parent link="base"/><child link="upper"/>
    <origin xyz="0 0 0.5" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" effort="30" velocity="4"/>
  </joint>
  <joint name="elbow" type="revolute">
    <parent link="upper"/><child link="fore"/>
    <origin xyz="0 0 -0.3" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="0" upper="2.5" effort="20" velocity="5"/>
  </joint>
  <joint name="tool_joint" type="fixed">
    <parent link="fore"/><child link="tool"/>
    <origin xyz="0 0 -0.25" rpy="0 0 0"/>
  </joint>
</robot>"#;

fn poses(model: &RobotModel, q: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; model.num_links() * POSE_DIM];
    model.forward_kinematics(q, &mut out).unwrap();
    out
}

fn link<'a>(model: &RobotModel, poses: &'a [f64], name: &str) -> &'a [f64] {
    let i = model.link_index(name).unwrap();
    &poses[i * POSE_DIM..(i + 1) * POSE_DIM]
}

#[test]
fn two_link_arm_matches_hand_computation() {
    let model = RobotModel::from_urdf_str(TWO_LINK).unwrap();
    assert_eq!(model.root_link(), "base");
    assert_eq!(model.joint_names(), ["shoulder", "elbow"]);
    assert_eq!(model.dof(), 2);
    let (a, b) = (0.4_f64, 0.9_f64);
    let out = poses(&model, &[a, b]);
    // Rotation about +y by t maps (0, 0, -l) to (-l sin t, 0, -l cos t).
    let elbow = [-0.3 * a.sin(), 0.0, 0.5 - 0.3 * a.cos()];
    let tool = [
        elbow[0] - 0.25 * (a + b).sin(),
        0.0,
        elbow[2] - 0.25 * (a + b).cos(),
    ];
    let fore = link(&model, &out, "fore");
    let tip = link(&model, &out, "tool");
    for k in 0..3 {
        assert_relative_eq!(fore[k], elbow[k], epsilon = 1e-12);
        assert_relative_eq!(tip[k], tool[k], epsilon = 1e-12);
    }
    // Orientation of the tool: rotation about y by a + b, quaternion (cos h, 0, sin h, 0).
    let h = 0.5 * (a + b);
    assert_relative_eq!(tip[3], h.cos(), epsilon = 1e-12);
    assert_relative_eq!(tip[4], 0.0, epsilon = 1e-12);
    assert_relative_eq!(tip[5], h.sin(), epsilon = 1e-12);
    assert_relative_eq!(tip[6], 0.0, epsilon = 1e-12);
    // The root is the identity.
    assert_eq!(
        link(&model, &out, "base"),
        [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]
    );
}

#[test]
fn limits_are_reported_in_dof_order() {
    let model = RobotModel::from_urdf_str(TWO_LINK).unwrap();
    let limits = model.joint_limits();
    assert_eq!(limits.len(), 2);
    assert_eq!(
        (
            limits[0].lower,
            limits[0].upper,
            limits[0].effort,
            limits[0].velocity
        ),
        (-2.0, 2.0, 30.0, 4.0)
    );
    assert_eq!(
        (
            limits[1].lower,
            limits[1].upper,
            limits[1].effort,
            limits[1].velocity
        ),
        (0.0, 2.5, 20.0, 5.0)
    );
}

/// Links in shuffled file order, a prismatic joint with an unnormalised axis, a continuous
/// joint, and origins with rpy.
const MIXED: &str = r#"<robot name="mixed">
  <link name="wheel"/>
  <joint name="spin" type="continuous">
    <parent link="slider"/><child link="wheel"/>
    <origin xyz="0.1 0.2 0.3" rpy="0.3 -0.2 0.5"/><axis xyz="1 0 0"/>
  </joint>
  <link name="slider"/>
  <joint name="slide" type="prismatic">
    <parent link="base"/><child link="slider"/>
    <origin xyz="1 0 0" rpy="0 0 1.5707963267948966"/><axis xyz="0 0 2"/>
    <limit lower="-0.5" upper="0.5" effort="100" velocity="1"/>
  </joint>
  <link name="base"/>
</robot>"#;

#[test]
fn prismatic_continuous_and_rpy_origins() {
    let model = RobotModel::from_urdf_str(MIXED).unwrap();
    assert_eq!(model.link_names(), ["wheel", "slider", "base"]);
    assert_eq!(model.root_link(), "base");
    assert_eq!(model.joint_names(), ["spin", "slide"]);
    let kinds: Vec<JointKind> = model.movable_joints().map(|j| j.kind).collect();
    assert_eq!(kinds, [JointKind::Continuous, JointKind::Prismatic]);
    let spin_limits = model.joint_limits()[0];
    assert!(spin_limits.lower == f64::NEG_INFINITY && spin_limits.upper == f64::INFINITY);

    let (spin, slide) = (2.7, 0.25);
    let out = poses(&model, &[spin, slide]);
    // Hand-built chain: base -> slider: translate (1,0,0), yaw 90 deg, then slide along +z.
    let slider = Isometry3::from_parts(
        Translation3::new(1.0, 0.0, slide),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2),
    );
    // URDF rpy = fixed-axis roll, pitch, yaw: R = Rz(yaw) Ry(pitch) Rx(roll).
    let rpy = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.5)
        * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -0.2)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.3);
    let wheel = slider
        * Isometry3::from_parts(Translation3::new(0.1, 0.2, 0.3), rpy)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), spin);
    for (name, expected) in [("slider", slider), ("wheel", wheel)] {
        let got = link(&model, &out, name);
        let t = expected.translation.vector;
        for k in 0..3 {
            assert_relative_eq!(got[k], t[k], epsilon = 1e-12);
        }
        let q = expected.rotation.quaternion();
        let sign = q.w.signum();
        for (k, v) in [q.w, q.i, q.j, q.k].into_iter().enumerate() {
            assert_relative_eq!(got[3 + k], sign * v, epsilon = 1e-12);
        }
    }
}

#[test]
fn points_follow_their_links() {
    let model = RobotModel::from_urdf_str(TWO_LINK).unwrap();
    let points = model
        .link_points(&[("fore", [0.0, 0.0, -0.25]), ("base", [1.0, 2.0, 3.0])])
        .unwrap();
    let q = [0.4, 0.9, -0.3, 1.2];
    let mut out = vec![0.0; 2 * 2 * 3];
    model.point_positions(&points, &q, &mut out).unwrap();
    for (i, qi) in q.chunks(2).enumerate() {
        let all = poses(&model, qi);
        let tool = link(&model, &all, "tool");
        for k in 0..3 {
            assert_relative_eq!(out[i * 6 + k], tool[k], epsilon = 1e-12);
        }
        assert_eq!(&out[i * 6 + 3..i * 6 + 6], [1.0, 2.0, 3.0]);
    }
    assert!(model.link_points(&[("nowhere", [0.0; 3])]).is_err());
}

#[test]
fn a_model_without_joints_has_one_identity_pose() {
    let model =
        RobotModel::from_urdf_str(r#"<robot name="r"><link name="only"/></robot>"#).unwrap();
    assert_eq!(model.dof(), 0);
    let mut out = vec![0.0; 3 * POSE_DIM];
    model.forward_kinematics(&[], &mut out).unwrap();
    assert!(
        out.chunks(POSE_DIM)
            .all(|p| p == [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    );
}
