"""The training assistant: its wrench against hand-built cases, its effect in
MuJoCo, its curriculum, and that evaluation never gets it."""

from __future__ import annotations

import numpy as np
import pytest
import tgmp
import torch
from scipy.spatial.transform import Rotation
from stiff_legs import STIFF_LEG_KD, STIFF_LEG_KP
from tgmp_train.envs import PRIVILEGED_DIM, EnvConfig, KuavoEnv
from tgmp_train.envs.assist import Assist
from tgmp_train.envs.config import AssistConfig, DomainRandConfig, TerrainConfig
from tgmp_train.envs.rewards import scheduled_joint_reference, scheduled_stance


def flat_env(level: float, num_envs: int = 2, joint_limit_margin: float = 0.0, **assist) -> KuavoEnv:
    cfg = EnvConfig(
        num_envs=num_envs,
        terrain=TerrainConfig(kinds=("flat",)),
        domain_rand=DomainRandConfig(enabled=False),
        assist=AssistConfig(level=level, **assist),
    )
    cfg.sim.nthread = 2
    cfg.termination.joint_limit_margin = joint_limit_margin
    return KuavoEnv(cfg)


def test_the_wrench_rights_the_tilt_steers_the_yaw_and_pushes_along_the_command() -> None:
    cfg = AssistConfig(
        level=0.5, kp_tilt=1000.0, kd_tilt=100.0, kv_yaw=50.0, kv_propel=200.0, max_propel=150.0
    )
    assist = Assist(cfg)
    # Robot 0: pitched nose-down by 0.1 rad about y, pitching further at 0.5 rad/s, still, facing
    # +x, told to walk at 0.5 m/s. Robot 1: upright, facing +y (yaw pi/2), told v_x 0.2 and a yaw
    # rate of 0.4 while turning at 0.1 and moving at 0.1 m/s along +y.
    pitch = Rotation.from_euler("y", 0.1)
    yaw = Rotation.from_euler("z", np.pi / 2)
    quat = np.stack([np.roll(pitch.as_quat(), 1), np.roll(yaw.as_quat(), 1)])
    ang_vel = np.array([[0.0, 0.5, 0.0], [0.0, 0.0, 0.1]])
    lin_vel = np.array([[0.0, 0.0, 0.0], [0.0, 0.1, 0.0]])
    command = np.array([[0.5, 0.0, 0.0], [0.2, 0.0, 0.4]])
    inputs = (quat, ang_vel, lin_vel, command, np.array([0.0, np.pi / 2]))
    force, torque = assist.wrench(*(torch.from_numpy(x) for x in inputs))
    # Tilt: z_base = (sin 0.1, 0, cos 0.1), z_base x z_world = (0, -sin 0.1, 0); the pitch rate in
    # the world frame is the body's, turned by 0.1 rad about y (still along y).
    expected = np.array([0.0, -1000.0 * np.sin(0.1) - 100.0 * 0.5, 0.0])
    np.testing.assert_allclose(torque[0], 0.5 * expected, atol=1e-9)
    np.testing.assert_allclose(torque[1], 0.5 * np.array([0.0, 0.0, 50.0 * 0.3]), atol=1e-9)
    # Propulsion: 200 N s/m x 0.5 m/s = 100 N along +x; robot 1's command points along +y.
    np.testing.assert_allclose(force[0], 0.5 * np.array([100.0, 0.0, 0.0]), atol=1e-9)
    np.testing.assert_allclose(force[1], 0.5 * np.array([0.0, 200.0 * 0.1, 0.0]), atol=1e-9)
    # The cap: a 2 m/s error asks 400 N, capped at 150 N in the error's direction.
    backward = np.array([[-2.0, 0.0, 0.0]])
    inputs = (quat[:1], np.zeros((1, 3)), lin_vel[:1], backward, np.zeros(1))
    force, _ = assist.wrench(*(torch.from_numpy(x) for x in inputs))
    np.testing.assert_allclose(force[0], 0.5 * np.array([-150.0, 0.0, 0.0]), atol=1e-9)


def test_level_zero_and_evaluation_give_no_wrench() -> None:
    quat = torch.tensor([[1.0, 0.0, 0.0, 0.0]], dtype=torch.float64)
    ones = torch.ones((1, 3), dtype=torch.float64)
    args = (quat, ones, ones, ones, torch.zeros(1, dtype=torch.float64))
    for assist in (Assist(AssistConfig(level=0.0)), Assist(AssistConfig(level=1.0), active=False)):
        assert not assist.enabled
        force, torque = assist.wrench(*args)
        assert not force.any() and not torque.any()


def test_the_curriculum_lowers_the_level_while_robots_track_and_raises_it_when_they_fall() -> None:
    assist = Assist(AssistConfig(level=0.6, window_steps=3, level_step=0.1, lower_error=0.2))
    good, bad_error = (
        torch.full((100,), 0.1, dtype=torch.float64),
        torch.full((100,), 0.5, dtype=torch.float64),
    )
    no_falls, falls = torch.zeros(100, dtype=torch.bool), torch.arange(100) < 2
    log = assist.record(good, no_falls)
    assert log == {"assist/level": 0.6}
    for _ in range(2):
        log = assist.record(good, no_falls)
    assert assist.level == pytest.approx(0.5) and log["assist/level"] == pytest.approx(0.5)
    assert log["assist/window_error"] == pytest.approx(0.1)
    log = assist.record(bad_error, no_falls)
    assert log["assist/window_error"] == pytest.approx(0.1), "the last finished window's figure"
    for _ in range(2):
        assist.record(bad_error, no_falls)
    assert assist.level == pytest.approx(0.5), "not tracking: the level holds"
    for _ in range(3):
        log = assist.record(good, falls)  # 2 % of robot steps end in a fall: back up
    assert assist.level == pytest.approx(0.6) and log["assist/window_terminations"] == pytest.approx(0.02)
    for _ in range(3):
        assist.record(good, falls)
    assert assist.level == pytest.approx(0.6), "never above the start level"
    for _ in range(30):
        assist.record(good, no_falls)
    assert assist.level == 0.0, "never below zero"


def test_bad_assist_settings_and_levels_are_refused() -> None:
    with pytest.raises(ValueError, match="level"):
        AssistConfig(level=1.5)
    with pytest.raises(ValueError, match="window_steps"):
        AssistConfig(window_steps=0)
    with pytest.raises(ValueError, match="lower_terminations"):
        AssistConfig(lower_terminations=0.1, raise_terminations=0.01)
    assist = Assist(AssistConfig(level=0.5))
    with pytest.raises(ValueError, match="assist level 0.8"):
        assist.load_state_dict({"assist_level": 0.8})
    assist.load_state_dict({})
    assert assist.level == 0.5
    assist.load_state_dict({"assist_level": 0.25})
    assert assist.level == 0.25


def test_the_assistant_holds_a_zero_action_robot_up_in_mujoco_and_shows_in_the_critic() -> None:
    """On the deployed gains zero action tips over (MuJoCo's physics): 0.45 rad within a second;
    at level 1 the assistant's tilt PD keeps the base within 0.1 rad of upright over that second
    while the knees give (the legs carry the weight: no vertical help, and the robot sinks to a
    fall after about 1.2 s), and the critic sees its wrench. Joint-limit terminations off: the
    sagging ankles reach their stops."""
    tilt = {}
    for level in (0.0, 1.0):
        env = flat_env(level, joint_limit_margin=10.0, kv_propel=0.0, kv_yaw=0.0)
        env.reset()
        worst = np.zeros(2)
        for _ in range(int(round(1.0 / env.dt))):
            obs, _, terminated, _, info = env.step(torch.zeros(2, 26))
            angle = np.arccos(np.clip(-env.projected_gravity[:, 2].numpy(), -1.0, 1.0))
            worst = np.where(terminated.numpy(), np.inf, np.maximum(worst, angle))
        tilt[level] = worst
        assert info["log"]["assist/level"] == level
        if level > 0.0:
            names = [name for name, *_ in tgmp.PRIVILEGED_TERMS]
            offsets = np.cumsum([0] + [size for _, size, _, _ in tgmp.PRIVILEGED_TERMS])
            k = names.index("push_torque")
            privileged = obs.critic[:, -PRIVILEGED_DIM:].numpy()
            expected = env.assist_torque * tgmp.PRIVILEGED_TERMS[k][2]
            seen = privileged[:, offsets[k] : offsets[k + 1]]
            np.testing.assert_allclose(seen, expected, rtol=1e-5, atol=1e-6)
        env.close()
    assert np.all(tilt[0.0] > 0.45), tilt
    assert np.all(tilt[1.0] < 0.1), tilt


def test_a_resumed_environment_continues_at_the_saved_level() -> None:
    env = flat_env(0.8, window_steps=1, lower_error=10.0, lower_terminations=0.5, raise_terminations=0.5)
    env.step(torch.zeros(2, 26))
    assert env.assist.level == pytest.approx(0.75)
    state = env.state_dict()
    env.close()
    resumed = flat_env(0.8)
    resumed.load_state_dict(state)
    assert resumed.assist.level == pytest.approx(0.75)
    resumed.close()


def test_gain_help_hands_the_joints_over_from_stiff_to_deployed_gains_as_the_level_falls() -> None:
    stiff_kp = [*STIFF_LEG_KP, *STIFF_LEG_KP] + [50.0] * 14
    stiff_kd = [*STIFF_LEG_KD, *STIFF_LEG_KD] + [5.0] * 14
    env = flat_env(
        1.0,
        kp=stiff_kp,
        kd=stiff_kd,
        kv_propel=0.0,
        window_steps=1,
        level_step=0.5,
        lower_error=10.0,
        lower_terminations=1.0,
        raise_terminations=1.0,
    )
    act = env.layout.policy_actuators
    deployed_kp, deployed_kd = np.asarray(env.cfg.robot.kp), np.asarray(env.cfg.robot.kd)

    def actuator_gains() -> tuple[np.ndarray, np.ndarray]:
        model = env.variants.models[0]  # the nominal variant: factors 1
        assert len(env.variants.models) == 1
        return model.actuator_gainprm[act, 0].copy(), -model.actuator_biasprm[act, 2].copy()

    np.testing.assert_allclose(actuator_gains()[0], stiff_kp)
    np.testing.assert_allclose(-env.variants.models[0].actuator_biasprm[act, 1], stiff_kp)
    np.testing.assert_allclose(actuator_gains()[1], stiff_kd)
    # One window (one step) later the level is 0.5: halfway; one more and the deployed gains are back.
    env.step(torch.zeros(2, 26))
    assert env.assist.level == 0.5
    np.testing.assert_allclose(actuator_gains()[0], 0.5 * (deployed_kp + np.asarray(stiff_kp)))
    np.testing.assert_allclose(actuator_gains()[1], 0.5 * (deployed_kd + np.asarray(stiff_kd)))
    env.step(torch.zeros(2, 26))
    np.testing.assert_allclose(actuator_gains()[0], deployed_kp)
    np.testing.assert_allclose(actuator_gains()[1], deployed_kd)
    env.close()


def test_gain_help_needs_a_gain_per_policy_joint() -> None:
    with pytest.raises(ValueError, match="AssistConfig.kp must be empty or 26"):
        AssistConfig(level=1.0, kp=(100.0,) * 12)


def test_at_level_one_the_helped_gains_hold_a_zero_action_robot_up() -> None:
    """Zero action falls on the deployed gains (test_env.py); with the stiff legs' gains as the
    assistant's, the robot stands 3 s at level 1 (MuJoCo's physics, joint-limit terminations on)."""
    env = flat_env(1.0, kp=[*STIFF_LEG_KP, *STIFF_LEG_KP] + [30.0] * 14, kv_propel=0.0, kv_yaw=0.0)
    for _ in range(int(round(3.0 / env.dt))):
        _, _, terminated, _, _ = env.step(torch.zeros(2, 26))
        assert not terminated.any()
    assert env.assist.level == 1.0 and bool((env.base_height > 0.8).all())
    env.close()


def test_a_mode_limited_wrench_helps_those_robots_only_and_its_curriculum_counts_them() -> None:
    quat = torch.tensor([[1.0, 0.0, 0.0, 0.0]] * 3, dtype=torch.float64)
    ang_vel = torch.tensor([[0.1, 0.2, 0.3]] * 3, dtype=torch.float64)
    lin_vel = torch.zeros((3, 3), dtype=torch.float64)
    command = torch.tensor([[-0.3, 0.0, 0.0]] * 3, dtype=torch.float64)
    args = (quat, ang_vel, lin_vel, command, torch.zeros(3, dtype=torch.float64))
    assist = Assist(AssistConfig(level=0.5, modes=("backward",), window_steps=1, lower_error=0.2))
    full_force, full_torque = assist.wrench(*args)
    helped = torch.tensor([True, False, True])
    force, torque = assist.wrench(*args, helped)
    np.testing.assert_array_equal(force[helped], full_force[helped])
    np.testing.assert_array_equal(torque[helped], full_torque[helped])
    assert full_force[1].any() and not force[1].any() and not torque[1].any()
    # The helped robots track within 0.1 m/s, the other is 1 m/s off: the window sees 0.1.
    error = torch.tensor([0.1, 1.0, 0.1], dtype=torch.float64)
    log = assist.record(error, torch.zeros(3, dtype=torch.bool), helped)
    assert log["assist/window_error"] == pytest.approx(0.1) and assist.level == pytest.approx(0.45)
    # A window with no helped robot moves nothing: it waits for one.
    log = assist.record(error, torch.zeros(3, dtype=torch.bool), torch.zeros(3, dtype=torch.bool))
    assert assist.level == pytest.approx(0.45)


def test_mode_limited_help_is_refused_with_gain_help_or_an_unknown_mode() -> None:
    with pytest.raises(ValueError, match="modes must name modes"):
        AssistConfig(level=0.5, modes=("sideways",))
    with pytest.raises(ValueError, match="leave kp and kd empty"):
        AssistConfig(level=0.5, modes=("backward",), kd=(3.0,) * 26)


def test_in_mujoco_a_backward_only_assistant_holds_up_the_robots_told_to_walk_backward() -> None:
    """Zero action on the deployed gains, 12 robots drawn forward, backward or a stand: MuJoCo's
    physics keeps the backward robots (a negative forward command, the draws' own record) within
    0.1 rad of upright for a second under the tilt PD, while the rest, unhelped, tip past 0.45
    rad as every robot does without the assistant."""
    cfg = EnvConfig(
        num_envs=12,
        terrain=TerrainConfig(kinds=("flat",)),
        domain_rand=DomainRandConfig(enabled=False),
        assist=AssistConfig(level=1.0, modes=("backward",), kv_propel=0.0, kv_yaw=0.0),
    )
    cfg.commands.flat_modes = ("forward", "backward")
    cfg.commands.standing_fraction = 0.25
    cfg.sim.nthread = 2
    cfg.termination.joint_limit_margin = 10.0
    env = KuavoEnv(cfg)
    env.reset()
    backward = (env.commands[:, 0] < 0.0).numpy()
    standing = (env.commands == 0.0).all(dim=1).numpy()
    assert backward.any() and (~backward).any() and standing.any()
    worst, helped = np.zeros(12), np.zeros(12, dtype=bool)
    for _ in range(int(round(1.0 / env.dt))):
        _, _, terminated, _, _ = env.step(torch.zeros(12, 26))
        helped |= env.assist_torque.abs().sum(dim=1).numpy() > 0.0
        angle = np.arccos(np.clip(-env.projected_gravity[:, 2].numpy(), -1.0, 1.0))
        worst = np.where(terminated.numpy(), np.inf, np.maximum(worst, angle))
    np.testing.assert_array_equal(helped, backward)
    assert np.all(worst[backward] < 0.1), worst
    assert np.all(worst[~backward] > 0.45), worst
    env.close()


def test_the_stepping_help_adds_the_scaled_reference_offset_to_the_helped_robots_only() -> None:
    offset = torch.tensor([[0.1] * 12, [-0.2] * 12, [0.3] * 12], dtype=torch.float64)
    assist = Assist(AssistConfig(level=0.5, joint_reference=0.8))
    np.testing.assert_allclose(assist.joint_targets(offset), 0.4 * offset.numpy())
    helped = torch.tensor([True, False, True])
    added = assist.joint_targets(offset, helped).numpy()
    np.testing.assert_allclose(added[[0, 2]], 0.4 * offset.numpy()[[0, 2]])
    assert not added[1].any()
    for off in (Assist(AssistConfig(level=0.0, joint_reference=1.0)), Assist(AssistConfig(level=1.0))):
        assert not off.joint_targets(offset).any()
    with pytest.raises(ValueError, match="joint_reference"):
        AssistConfig(level=1.0, joint_reference=-1.0)
    with pytest.raises(ValueError, match="needs a gait clock"):
        flat_env(1.0, joint_reference=1.0)


def stepping_env(joint_reference: float) -> KuavoEnv:
    cfg = EnvConfig(
        num_envs=2,
        terrain=TerrainConfig(kinds=("flat",)),
        domain_rand=DomainRandConfig(enabled=False),
        gait_period_steps=40,
        assist=AssistConfig(
            level=1.0,
            kp=[*STIFF_LEG_KP, *STIFF_LEG_KP] + [30.0] * 14,
            kv_propel=0.0,
            kv_yaw=0.0,
            joint_reference=joint_reference,
        ),
    )
    cfg.rewards.gait_stride = True
    cfg.commands.flat_modes = ("backward",)
    cfg.commands.standing_fraction = 0.0
    cfg.commands.resample_time = 100.0
    cfg.sim.nthread = 2
    cfg.termination.joint_limit_margin = 10.0
    return KuavoEnv(cfg)


def test_in_mujoco_the_stepping_help_makes_a_zero_action_robot_step() -> None:
    """Stiff gains, zero action, a backward command of 0.3 m/s, the striding gait clock: without
    the stepping help no sole rises 2 cm in two gait cycles (MuJoCo's physics); with it at level
    1 the PD targets follow the clock's reference (checked against `scheduled_joint_reference`),
    each foot leaves the ground (its contact sensor) in its scheduled swing and rises past 3 cm."""
    heights, airborne = {}, {}
    for joint_reference in (0.0, 1.0):
        env = stepping_env(joint_reference)
        env.reset()
        top, up = np.zeros((2, 2)), np.zeros((2, 2), dtype=bool)
        for _ in range(2 * 40):
            env.commands[:] = torch.tensor([-0.3, 0.0, 0.0], dtype=torch.float64)
            phase = env.gait_phase.clone()
            _, _, terminated, _, _ = env.step(torch.zeros(2, 26))
            assert not terminated.any()
            reference = scheduled_joint_reference(
                phase, env.q0, env.commands, env.cfg.rewards, env.gait_stride_rate
            )
            expected = env.q0[:12] + joint_reference * (reference - env.q0[:12])
            np.testing.assert_allclose(env.targets[:, :12].numpy(), expected.numpy(), atol=1e-12)
            swing = ~scheduled_stance(phase, env.commands, env.cfg.rewards)
            up |= (~env.foot_contact & swing).numpy()
            top = np.maximum(top, env.feet_height.numpy())
        heights[joint_reference], airborne[joint_reference] = top, up
        env.close()
    assert np.all(heights[0.0] < 0.02), heights[0.0]
    assert airborne[1.0].all() and np.all(heights[1.0] > 0.03), heights[1.0]
