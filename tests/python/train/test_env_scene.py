"""The MuJoCo scene: PD actuators obey the contract's clamped PD law, joint dynamics and contacts."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import tgmp
from tgmp_train.envs.config import POLICY_JOINTS, RobotConfig, SimConfig
from tgmp_train.envs.scene import ROBOT_PREFIX, SceneError, build_scene

PLANE = '<mujoco><worldbody><geom name="ground" type="plane" size="20 20 1"/></worldbody></mujoco>'


@pytest.fixture(scope="module")
def scene():
    cfg = RobotConfig()
    _, model, layout = build_scene(cfg, SimConfig(), PLANE, friction=0.8)
    return cfg, model, layout


def test_pd_actuators_apply_the_clamped_pd_law(scene) -> None:
    cfg, model, layout = scene
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    q = np.asarray(cfg.q0) + rng.uniform(-0.3, 0.3, 26)
    qd = rng.uniform(-3.0, 3.0, 26)
    target = np.asarray(cfg.q0) + rng.uniform(-1.5, 1.5, 26)  # far enough to saturate ankles and wrists
    data.qpos[layout.qpos_joints] = q
    data.qvel[layout.qvel_joints] = qd
    data.ctrl[:26] = target
    mujoco.mj_forward(model, data)
    kp, kd = np.asarray(cfg.kp), np.asarray(cfg.kd)
    expected = np.clip(kp * (target - q) - kd * qd, -layout.effort_limits, layout.effort_limits)
    np.testing.assert_allclose(data.actuator_force[:26], expected, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(data.sensordata[layout.sensor_torque], expected, rtol=1e-12, atol=1e-9)
    assert np.any(np.abs(expected) == layout.effort_limits), "the draw should saturate some joint"


def test_joint_dynamics_and_limits_come_from_config_and_urdf(scene) -> None:
    cfg, model, layout = scene
    dof = layout.qvel_joints
    np.testing.assert_allclose(model.dof_armature[dof], cfg.armature)
    np.testing.assert_allclose(model.dof_damping[dof], cfg.damping)
    np.testing.assert_allclose(model.dof_frictionloss[dof], cfg.frictionloss)
    knee = POLICY_JOINTS.index("leg_l4_joint")
    np.testing.assert_allclose(
        layout.joint_limits[knee], [0.0, 2.5307], atol=1e-4
    )  # docs/specification.md section 8
    assert layout.effort_limits[knee] == 180.0
    assert model.jnt_type[model.joint(ROBOT_PREFIX + "root").id] == mujoco.mjtJoint.mjJNT_FREE


def test_configured_effort_limits_replace_the_urdfs_in_the_pd_clamp() -> None:
    urdf = RobotConfig()
    limits = [180.0, 100.0, 100.0, 180.0, 72.0, 36.0] * 2 + [30.0] * 14
    cfg = RobotConfig(effort_limits=limits)
    _, model, layout = build_scene(cfg, SimConfig(), PLANE, friction=0.8)
    np.testing.assert_array_equal(layout.effort_limits, limits)
    data = mujoco.MjData(model)
    data.qpos[layout.qpos_joints] = cfg.q0
    data.ctrl[:26] = np.asarray(cfg.q0) + 5.0  # 5 rad past every joint: every PD torque clamps
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(data.actuator_force[:26], limits, rtol=1e-12)
    np.testing.assert_allclose(data.qfrc_actuator[layout.qvel_joints], limits, rtol=1e-12)
    ankle = POLICY_JOINTS.index("leg_l5_joint")
    _, _, default_layout = build_scene(urdf, SimConfig(), PLANE, friction=0.8)
    assert default_layout.effort_limits[ankle] == 36.0 and layout.effort_limits[ankle] == 72.0


@pytest.mark.parametrize("limits", [[36.0] * 25, [36.0] * 25 + [0.0], [36.0] * 25 + [float("nan")]])
def test_bad_effort_limits_are_refused(limits: list[float]) -> None:
    with pytest.raises(SceneError, match="effort_limits must be 26 finite torques"):
        build_scene(RobotConfig(effort_limits=limits), SimConfig(), PLANE, friction=0.8)


def test_robot_collides_with_terrain_not_itself(scene) -> None:
    _, model, layout = scene
    terrain, robot = layout.terrain_geoms[0], layout.robot_geoms
    ct, ca = model.geom_contype, model.geom_conaffinity
    assert all((ct[g] & ca[terrain]) or (ct[terrain] & ca[g]) for g in robot)
    assert not any((ct[a] & ca[b]) or (ct[b] & ca[a]) for a in robot for b in robot if a != b)


def test_foot_contact_sensors_see_the_weight(scene) -> None:
    cfg, model, layout = scene
    data = mujoco.MjData(model)
    data.qpos[layout.qpos_root + 2] = cfg.base_height + 0.005
    data.qpos[layout.qpos_root + 3] = 1.0
    data.qpos[layout.qpos_joints] = cfg.q0
    data.ctrl[:26] = cfg.q0
    for _ in range(200):
        mujoco.mj_step(model, data)
    feet = data.sensordata[layout.sensor_foot_contact].reshape(2, 4)
    robot = data.sensordata[layout.sensor_robot_contact]
    weight = model.body_subtreemass[layout.base_body] * 9.81
    assert np.all(feet[:, 0] > 0) and robot[0] == feet[:, 0].sum()  # only the feet touch
    assert np.linalg.norm(feet[:, 1:].sum(axis=0)) == pytest.approx(weight, rel=0.05)


def test_foot_pose_sensors_give_the_link_frame_the_foothold_geometry_is_in(scene) -> None:
    cfg, model, layout = scene
    data = mujoco.MjData(model)
    rng = np.random.default_rng(3)
    data.qpos[layout.qpos_root : layout.qpos_root + 3] = [0.3, -0.2, 1.1]
    quat = rng.normal(size=4)
    data.qpos[layout.qpos_root + 3 : layout.qpos_root + 7] = quat / np.linalg.norm(quat)
    data.qpos[layout.qpos_joints] = np.asarray(cfg.q0) + rng.uniform(-0.3, 0.3, 26)
    mujoco.mj_forward(model, data)
    pos = data.sensordata[layout.sensor_foot_pos].reshape(2, 3)
    quat = data.sensordata[layout.sensor_foot_quat].reshape(2, 4)
    np.testing.assert_allclose(pos, data.xpos[layout.foot_bodies], atol=1e-12)
    np.testing.assert_allclose(np.abs(np.sum(quat * data.xquat[layout.foot_bodies], axis=1)), 1.0, atol=1e-12)
    # The sole sample points of tgmp's foot geometry, placed with these poses, lie on the bottom
    # face of MuJoCo's foot collision box: the foothold terms measure the foot the physics touches with.
    soles = tgmp.FootGeometry.kuavo().sole_points_world(pos, quat)
    for foot, body in enumerate(layout.foot_bodies):
        (box,) = [g for g in range(model.ngeom) if model.geom_bodyid[g] == body]
        points = soles[foot]
        local = (points - data.geom_xpos[box]) @ data.geom_xmat[box].reshape(3, 3)
        half = model.geom_size[box]
        np.testing.assert_allclose(local[:, 2], -half[2], atol=1e-6)
        assert np.all(np.abs(local[:, :2]) <= half[:2] + 1e-6)
        np.testing.assert_allclose(np.ptp(local[:, :2], axis=0), 2 * half[:2], atol=1e-6)


def test_bad_config_is_rejected(scene) -> None:
    cfg = RobotConfig(kp=[1.0] * 25)
    with pytest.raises(SceneError, match="kp"):
        build_scene(cfg, SimConfig(), PLANE, friction=1.0)
    with pytest.raises(SceneError, match="integrator"):
        build_scene(RobotConfig(), SimConfig(integrator="leapfrog"), PLANE, friction=1.0)
