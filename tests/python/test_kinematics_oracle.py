"""tgmp's forward kinematics against MuJoCo's on the same URDF (positions and orientations of every link)."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest
import tgmp

REPO_ROOT = Path(__file__).resolve().parents[2]
PROJECT_URDF = REPO_ROOT / "assets" / "robots" / "kuavo_s45" / "kuavo_s45.urdf"
COMPILER = '<mujoco><compiler discardvisual="true" fusestatic="false" balanceinertia="true"/></mujoco>'
INERTIAL = (
    '<inertial><origin xyz="0.01 0.02 0.03" rpy="0 0 0"/><mass value="1"/>'
    '<inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>'
)

# Links in shuffled file order (children before parents), a prismatic joint with an unnormalised
# axis, a continuous joint, a fixed frame and origins with non-zero rpy.
MIXED_URDF = f"""<robot name="mixed">
  {COMPILER}
  <link name="tool"/>
  <joint name="wrist" type="continuous">
    <parent link="forearm"/><child link="hand"/>
    <origin xyz="0.05 -0.02 0.3" rpy="0.4 -0.7 1.1"/><axis xyz="0.3 0.5 -0.8"/>
  </joint>
  <link name="hand">{INERTIAL}</link>
  <joint name="tool_frame" type="fixed">
    <parent link="hand"/><child link="tool"/>
    <origin xyz="0.1 0 0.05" rpy="-0.3 0.2 0.9"/>
  </joint>
  <link name="forearm">{INERTIAL}</link>
  <joint name="slide" type="prismatic">
    <parent link="upper"/><child link="forearm"/>
    <origin xyz="0 0.2 0.1" rpy="1.2 0 -0.4"/><axis xyz="0 2 2"/>
    <limit lower="-0.3" upper="0.4" effort="50" velocity="1"/>
  </joint>
  <link name="upper">{INERTIAL}</link>
  <joint name="shoulder" type="revolute">
    <parent link="base"/><child link="upper"/>
    <origin xyz="0.1 0 0.5" rpy="0 0.3 0"/><axis xyz="1 0 0"/>
    <limit lower="-2" upper="2" effort="50" velocity="3"/>
  </joint>
  <link name="base">{INERTIAL}</link>
</robot>
"""


def mujoco_link_poses(model: mujoco.MjModel, q: np.ndarray, names: list[str]) -> np.ndarray:
    """Poses (N, L, 7) [x, y, z, qw, qx, qy, qz] of bodies `names` for joint positions q (N, nq)."""
    data = mujoco.MjData(model)
    ids = [model.body(n).id for n in names]
    out = np.empty((len(q), len(names), 7))
    for i, qi in enumerate(q):
        data.qpos[:] = qi
        mujoco.mj_kinematics(model, data)
        out[i, :, :3] = data.xpos[ids]
        out[i, :, 3:] = data.xquat[ids]
    return out


def assert_same_poses(ours: np.ndarray, theirs: np.ndarray) -> None:
    np.testing.assert_allclose(ours[..., :3], theirs[..., :3], atol=1e-9)
    # q and -q are one rotation: compare |<q1, q2>| with 1.
    dot = np.abs(np.sum(ours[..., 3:] * theirs[..., 3:], axis=-1))
    np.testing.assert_allclose(dot, 1.0, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(ours[..., 3:], axis=-1), 1.0, atol=1e-12)


def random_q(robot: tgmp.RobotModel, n: int, seed: int) -> np.ndarray:
    limits = np.clip(robot.joint_limits, -np.pi, np.pi)
    return np.random.default_rng(seed).uniform(limits[:, 0], limits[:, 1], size=(n, robot.dof))


def test_project_urdf_matches_mujoco() -> None:
    robot = tgmp.RobotModel.from_urdf(PROJECT_URDF)
    model = mujoco.MjModel.from_xml_path(str(PROJECT_URDF))
    assert robot.root_link == "base_link"
    assert robot.joint_names == [model.joint(j).name for j in range(model.njnt)]
    q = random_q(robot, 300, seed=1)
    assert_same_poses(robot.forward_kinematics(q), mujoco_link_poses(model, q, robot.link_names))


def test_constructed_urdf_with_prismatic_continuous_and_rpy_matches_mujoco(tmp_path: Path) -> None:
    path = tmp_path / "mixed.urdf"
    path.write_text(MIXED_URDF)
    robot = tgmp.RobotModel.from_urdf(path)
    model = mujoco.MjModel.from_xml_path(str(path))
    assert robot.link_names == ["tool", "hand", "forearm", "upper", "base"]
    assert robot.root_link == "base"
    # MuJoCo orders its joints by the tree; compare per name.
    order = [robot.joint_names.index(model.joint(j).name) for j in range(model.njnt)]
    assert sorted(order) == list(range(robot.dof))
    q = random_q(robot, 300, seed=2)
    q[:, robot.joint_names.index("wrist")] = np.random.default_rng(3).uniform(-9, 9, size=300)
    assert_same_poses(robot.forward_kinematics(q), mujoco_link_poses(model, q[:, order], robot.link_names))
    limits = robot.joint_limits
    assert np.isinf(limits[robot.joint_names.index("wrist")]).all()


def test_end_effectors_match_mujoco_points() -> None:
    robot = tgmp.RobotModel.from_urdf(PROJECT_URDF)
    model = mujoco.MjModel.from_xml_path(str(PROJECT_URDF))
    data = mujoco.MjData(model)
    sole = np.array([0.5 * (0.17084 - 0.073164), 0.0, -0.0595])
    points = [
        ("leg_l6_link", sole),
        ("leg_r6_link", sole),
        ("zarm_l7_link", np.array([0.0, -0.03, -0.17])),
        ("zarm_r7_link", np.array([0.0, 0.03, -0.17])),
    ]
    q = random_q(robot, 50, seed=4)
    ours = robot.end_effector_positions(q)
    assert ours.shape == (50, 4, 3)
    generic = robot.point_positions([n for n, _ in points], np.array([p for _, p in points]), q)
    np.testing.assert_array_equal(generic, ours)
    for i, qi in enumerate(q):
        data.qpos[:] = qi
        mujoco.mj_kinematics(model, data)
        for k, (link, point) in enumerate(points):
            b = model.body(link).id
            expected = data.xpos[b] + data.xmat[b].reshape(3, 3) @ point
            np.testing.assert_allclose(ours[i, k], expected, atol=1e-9)


def test_single_configuration_and_float32_inputs() -> None:
    robot = tgmp.RobotModel.from_urdf(PROJECT_URDF)
    q = random_q(robot, 1, seed=5)
    one = robot.forward_kinematics(q[0])
    assert one.shape == (1, robot.num_links, 7)
    np.testing.assert_array_equal(one, robot.forward_kinematics(q))
    np.testing.assert_allclose(robot.forward_kinematics(q.astype(np.float32)), one, atol=1e-6)


def test_limits_and_names() -> None:
    robot = tgmp.RobotModel.from_urdf(PROJECT_URDF)
    assert robot.dof == 28 and robot.joint_limits.shape == (28, 2)
    assert robot.effort_limits.shape == (28,) and robot.velocity_limits.shape == (28,)
    knee = robot.joint_index("leg_l4_joint")
    assert robot.effort_limits[knee] == 180.0 and robot.velocity_limits[knee] == 6.5
    assert "radar" in robot.link_names and "camera" in robot.link_names
    assert robot.link_names[robot.link_index("radar")] == "radar"


def test_bad_inputs_raise_named_errors(tmp_path: Path) -> None:
    robot = tgmp.RobotModel.from_urdf(PROJECT_URDF)
    with pytest.raises(ValueError, match=r"\(28,\) or \(N, 28\)"):
        robot.forward_kinematics(np.zeros((4, 27)))
    with pytest.raises(ValueError, match="non-finite"):
        robot.forward_kinematics(np.full(28, np.nan))
    with pytest.raises(ValueError, match="float32 or float64"):
        robot.forward_kinematics(np.zeros(28, dtype=np.int64))
    with pytest.raises(tgmp.UrdfError, match="joint 'j' has unknown type 'ball'"):
        tgmp.RobotModel.from_urdf_string(
            "<robot name='r'><link name='a'/><link name='b'/><joint name='j' type='ball'>"
            "<parent link='a'/><child link='b'/></joint></robot>"
        )
    with pytest.raises(tgmp.UrdfError, match="two root links"):
        tgmp.RobotModel.from_urdf_string("<robot name='r'><link name='a'/><link name='b'/></robot>")
    with pytest.raises(tgmp.UrdfError, match="cannot read"):
        tgmp.RobotModel.from_urdf(tmp_path / "missing.urdf")
    assert issubclass(tgmp.UrdfError, tgmp.TgmpError)
