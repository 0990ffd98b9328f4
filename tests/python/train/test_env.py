"""The batched Kuavo environment on every terrain kind: shapes, finiteness, standing, determinism,
and the success protocol on constructed trials."""

from __future__ import annotations

import numpy as np
import pytest
import tgmp
import torch
from stiff_legs import stiffen_legs
from tgmp_train.envs import PRIVILEGED_DIM, EnvConfig, KuavoEnv, Outcome
from tgmp_train.envs.config import DomainRandConfig, EvalConfig, TerminationConfig, TerrainConfig
from tgmp_train.envs.rewards import feet_neutral_xy, gait_stance, gait_stride_rate

KINDS = TerrainConfig().kinds


def small_config(kinds: tuple[str, ...], num_envs: int = 2, **kwargs) -> EnvConfig:
    cfg = EnvConfig(num_envs=num_envs, terrain=TerrainConfig(kinds=kinds), **kwargs)
    cfg.sim.nthread = 2
    return cfg


@pytest.mark.parametrize("kind", KINDS)
def test_random_actions_give_finite_observations_of_the_contract_shapes(kind: str) -> None:
    env = KuavoEnv(small_config((kind,)))
    obs = env.reset()
    shapes = {
        "actor": (2, 420),
        "command": (2, 3),
        "gait_clock": (2, 2),
        "height_scan": (2, 63),
        "critic": (2, 425 + 63 + PRIVILEGED_DIM),
        "expert_state": (2, 64),
    }
    g = torch.Generator().manual_seed(1)
    resets = 0
    for _ in range(1000):
        obs, reward, terminated, truncated, info = env.step(torch.rand(2, 26, generator=g) * 2.0 - 1.0)
        for name in shapes:
            assert torch.isfinite(getattr(obs, name)).all(), name
        assert torch.isfinite(reward).all()
        assert torch.isfinite(info["expert_state_next"]).all()
        done = (terminated | truncated).numpy()
        resets += int(done.sum())
        # Each foot's time in its mode runs while it stays there and restarts when it changes.
        contact = env.foot_contact[~done]
        assert ((env.feet_contact_time[~done] > 0) == contact).all()
        assert ((env.feet_air_time[~done] > 0) == ~contact).all()
    for name, shape in shapes.items():
        value = getattr(obs, name)
        assert value.shape == shape and value.dtype == torch.float32, name
    assert obs.proprio.shape == (2, 425)
    assert reward.shape == (2,) and reward.dtype == torch.float32
    assert terminated.dtype == torch.bool and truncated.dtype == torch.bool
    assert {"reward/lin_vel_tracking", "reward/foothold_toe", "reward/termination"} <= set(info["log"])
    assert resets > 0, "random actions should end some episodes"
    env.close()


def test_the_gait_clock_runs_per_robot_from_each_reset_and_pays_the_contact_schedule() -> None:
    cfg = small_config(("flat",))
    cfg.rewards.weights.gait_contact = 1.0
    with pytest.raises(ValueError, match="need a gait clock"):
        KuavoEnv(cfg)
    cfg.gait_period_steps = 8
    env = KuavoEnv(cfg)
    obs = env.reset()
    np.testing.assert_allclose(obs.gait_clock.numpy(), [[0.0, 1.0], [0.0, 1.0]], atol=1e-7)
    steps = np.zeros(2, dtype=int)
    g = torch.Generator().manual_seed(2)
    for _ in range(60):
        phase = env.gait_phase.clone()
        obs, _, terminated, truncated, info = env.step(0.3 * torch.randn(2, 26, generator=g))
        steps = np.where((terminated | truncated).numpy(), 0, steps + 1)
        expected = (steps % 8) / 8
        np.testing.assert_allclose(env.gait_phase, expected, atol=1e-12)
        clock = np.stack([np.sin(2 * np.pi * expected), np.cos(2 * np.pi * expected)], axis=1)
        np.testing.assert_allclose(obs.gait_clock.numpy(), clock, atol=1e-6)
        # The reward reads the phase the action was chosen on and the contacts it led to.
        if not (terminated | truncated).any():
            stance = gait_stance(phase, cfg.rewards.stance_fraction)
            paid = env.dt * (env.foot_contact == stance).double().mean(dim=1)
            assert info["log"]["reward/gait_contact"] == pytest.approx(float(paid.mean()), rel=1e-12)
    env.close()


def test_the_mean_velocity_term_averages_each_robot_s_last_steps_since_its_reset() -> None:
    cfg = small_config(("flat",), num_envs=3)
    cfg.rewards.weights.lin_vel_tracking_mean = 1.0
    cfg.rewards.velocity_window = 5
    cfg.rewards.tracking_sigma_mean = 0.05
    cfg.commands.resample_time = 1e9
    env = KuavoEnv(cfg)
    env.reset()
    history: list[list[np.ndarray]] = [[] for _ in range(3)]
    g = torch.Generator().manual_seed(3)
    checked = short = 0
    for _ in range(200):
        command = env.commands[:, :2].numpy().copy()
        _, _, terminated, truncated, info = env.step(0.6 * torch.randn(3, 26, generator=g))
        done = (terminated | truncated).numpy()
        for i in range(3):
            history[i].append(env.base_lin_vel[i, :2].numpy().copy())
        if not done.any():
            mean = np.array([np.mean(h[-5:], axis=0) for h in history])
            paid = env.dt * np.exp(-np.sum((mean - command) ** 2, axis=1) / 0.05)
            assert info["log"]["reward/lin_vel_tracking_mean"] == pytest.approx(paid.mean(), rel=1e-9)
            checked += 1
            short += any(len(h) < 5 for h in history)
        for i in np.flatnonzero(done):
            history[i] = []
    # Checked often, also early in episodes that followed a reset (fewer than 5 steps to average).
    assert checked > 100 and short > 0, (checked, short)
    env.close()


def test_the_stand_position_term_pays_the_drift_from_where_each_still_command_began() -> None:
    cfg = small_config(("flat",), num_envs=3)
    cfg.rewards.weights.stand_position = 1.0
    cfg.rewards.stand_sigma = 0.02
    cfg.commands.resample_time = 1e9
    env = KuavoEnv(cfg)
    env.reset()
    g = torch.Generator().manual_seed(5)
    anchors: list[np.ndarray | None] = [None, None, None]
    checked = re_anchored = 0
    lowest = 1.0  # the least a standing robot was paid: the kernel saw a drift, not only zeros
    for k in range(150):
        # Robot 0 stands throughout, robot 1 walks and then stands, robot 2 stands, turns, stands.
        moving = [False, k < 60, 50 <= k < 90]
        command = np.array([[0.4 if m else 0.0, 0.0, 0.0] for m in moving])
        env.commands[:] = torch.as_tensor(command, dtype=env.commands.dtype)
        _, _, terminated, truncated, info = env.step(0.5 * torch.randn(3, 26, generator=g))
        xy = env.base_pos[:, :2].numpy().copy()
        for i in range(3):
            if moving[i]:
                anchors[i] = None
            elif anchors[i] is None:
                anchors[i] = xy[i].copy()  # the first policy step of the still command
                re_anchored += k > 0
        done = (terminated | truncated).numpy()
        if not done.any():
            paid = [
                0.0 if a is None else np.exp(-np.sum((xy[i] - a) ** 2) / 0.02) for i, a in enumerate(anchors)
            ]
            assert info["log"]["reward/stand_position"] == pytest.approx(env.dt * np.mean(paid), rel=1e-9)
            checked += 1
            lowest = min([lowest] + [v for v, a in zip(paid, anchors, strict=True) if a is not None])
        for i in np.flatnonzero(done):
            anchors[i] = None  # a reset robot anchors again on its next step
    moved = np.linalg.norm(env.base_pos[0, :2].numpy() - anchors[0]) if anchors[0] is not None else 0.0
    assert checked > 100 and re_anchored >= 2, (checked, re_anchored)
    assert lowest < 0.5, lowest
    assert moved > 0.0  # the random actions moved the standing robot off its anchor: the term was exercised
    env.close()


def test_the_stride_reference_takes_its_rate_from_the_clock_and_the_urdf() -> None:
    cfg = small_config(("flat",))
    cfg.rewards.gait_stride = True
    with pytest.raises(ValueError, match="gait_stride needs a gait clock"):
        KuavoEnv(cfg)
    cfg.gait_period_steps = 40
    cfg.rewards.weights.gait_joint_ref = 1.0
    env = KuavoEnv(cfg)
    stance_seconds = cfg.rewards.stance_fraction * 40 * env.dt
    assert env.gait_stride_rate == gait_stride_rate(env.robot_spec, np.asarray(cfg.robot.q0), stance_seconds)
    env.reset()
    _, reward, *_ = env.step(torch.zeros(2, 26))
    assert torch.isfinite(reward).all()
    env.close()


@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.5])
def test_the_feet_in_the_heading_frame_at_q0_are_the_urdf_s_neutral_placement(yaw: float) -> None:
    """MuJoCo's sole sensors of a robot placed at q0 with a yaw, in the heading frame, against
    tgmp's forward kinematics of the URDF (the `feet_placement` term's neutral point)."""
    cfg = small_config(("flat",), domain_rand=DomainRandConfig(enabled=False))
    with pytest.raises(ValueError, match="need a gait clock"):
        cfg.rewards.weights.feet_placement = 1.0
        KuavoEnv(cfg)
    cfg.gait_period_steps = 40
    env = KuavoEnv(cfg)
    q0 = np.asarray(cfg.robot.q0)
    neutral = feet_neutral_xy(env.robot_spec, q0)
    assert neutral[0, 1] > 0.05 and neutral[1, 1] < -0.05  # left foot on +y, right on -y
    np.testing.assert_allclose(env.feet_neutral_xy.numpy(), neutral)
    quat = np.array([[np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]] * 2)
    env.place(np.arange(2), np.array([[1.0, -2.0, 1.2], [0.0, 3.0, 1.2]]), quat, np.stack([q0, q0]))
    feet = env.feet_xy().numpy()
    np.testing.assert_allclose(feet, np.stack([neutral, neutral]), atol=1e-6)
    assert env.stance_seconds == pytest.approx(cfg.rewards.stance_fraction * 40 * env.dt)
    env.close()


def test_feet_placement_pays_one_landing_per_foot_and_gait_cycle_and_no_flicker() -> None:
    """The env's bookkeeping of the landings the `feet_placement` term pays, on a constructed
    schedule: the clock's phase and the touchdowns set by hand, one robot walking, one standing
    (both feet scheduled for stance under `gait_still_stance`)."""
    cfg = small_config(("flat",), gait_period_steps=40)
    cfg.rewards.gait_still_stance = True
    env = KuavoEnv(cfg)
    env.commands[:] = torch.tensor([[0.5, 0.0, 0.0], [0.0, 0.0, 0.0]], dtype=env.commands.dtype)
    assert cfg.rewards.placement_min_air_time > 0.02  # the flicker below is shorter
    paid = []
    # Phases 0.6-1.0: the left foot's swing (stance fraction 0.55); 0.0-0.5: its stance.
    for phase, left_air in [
        (0.6, 0.0),
        (0.9, 0.0),
        (0.0, 0.3),
        (0.1, 0.02),
        (0.2, 0.3),
        (0.6, 0.0),
        (0.0, 0.3),
    ]:
        env.gait_phase = torch.full((2,), phase, dtype=torch.float64)
        env.touchdown_air_time = torch.tensor([[left_air, 0.0]] * 2, dtype=torch.float64)
        paid.append(env.placement_landings()[:, 0].tolist())
    # Walking: the first landing after the swing is paid, the flicker (0.02 s in the air) and a
    # second landing in the same stance are not, the next cycle's landing is.
    assert [p[0] for p in paid] == [False, False, True, False, False, False, True]
    # Standing: its feet are never scheduled to swing, so after its first landing nothing is owed.
    assert [p[1] for p in paid] == [False, False, True, False, False, False, False]
    env.close()


def stiff_standing_env() -> KuavoEnv:
    """Two nominal robots on flat ground with legs stiff enough to stand on PD alone, reset."""
    cfg = small_config(("flat",), num_envs=2, domain_rand=DomainRandConfig(enabled=False))
    stiffen_legs(cfg.robot)
    env = KuavoEnv(cfg)
    env.reset()
    return env


def test_zero_action_at_q0_stands_for_two_seconds_with_stiff_legs() -> None:
    env = stiff_standing_env()
    start = env.base_pos.clone()
    for _ in range(int(round(2.0 / env.dt))):
        _, _, terminated, truncated, _ = env.step(torch.zeros(2, 26))
        assert not (terminated | truncated).any()
    assert bool((env.base_height > 0.8).all())
    assert bool((-env.projected_gravity[:, 2] > np.cos(0.15)).all())  # tilted less than 0.15 rad
    assert bool((torch.linalg.vector_norm(env.base_pos[:, :2] - start[:, :2], dim=1) < 0.1).all())
    env.close()


@pytest.mark.parametrize("margin", [1.0, 0.0])
def test_a_robot_at_the_terrain_s_edge_is_timed_out_not_failed(margin: float) -> None:
    """Two standing robots, one moved 0.6 m inside the grid's rear edge (the Rust terrain's
    bounds), one left mid-tile: with a 1 m margin the first episode ends as a time-out on the
    next step (truncated, not terminated) and the other runs on; with no margin neither ends."""
    cfg = small_config(("flat",), num_envs=2, domain_rand=DomainRandConfig(enabled=False))
    stiffen_legs(cfg.robot)
    cfg.termination.terrain_margin = margin
    env = KuavoEnv(cfg)
    env.reset()
    (x0, _, _), _ = env.grid.terrain.bounds
    pos = env.base_pos.clone()
    pos[0, 0] = x0 + 0.6
    env.place([0, 1], pos, env.base_quat.clone(), env.q.clone())
    _, _, terminated, truncated, _ = env.step(torch.zeros(2, 26))
    assert not terminated.any()
    assert truncated.tolist() == [margin > 0.6, False]
    env.close()
    with pytest.raises(ValueError, match="terrain_margin"):
        TerminationConfig(terrain_margin=-1.0)


def test_feet_flat_on_flat_ground_pay_no_foothold_penalty() -> None:
    """Standing on flat ground, both soles touch it and no toe ray sees an edge close ahead."""
    env = stiff_standing_env()
    for _ in range(50):
        _, _, _, _, info = env.step(torch.zeros(2, 26))
    assert env.foot_contact.all()
    assert bool((env.d_sole < env.cfg.rewards.sole_threshold).all())
    assert bool((env.d_toe > env.cfg.rewards.toe_threshold).all())
    assert info["log"]["reward/foothold_toe"] == 0.0
    assert info["log"]["reward/foothold_sole"] == 0.0
    env.close()


def test_zero_action_on_the_deployed_gains_does_not_stand() -> None:
    """The deployed gains cannot hold the robot by PD alone: it falls without a policy."""
    env = KuavoEnv(small_config(("flat",), num_envs=2, domain_rand=DomainRandConfig(enabled=False)))
    env.reset()
    fell = np.zeros(2, dtype=bool)
    for _ in range(int(round(5.0 / env.dt))):
        _, _, terminated, _, _ = env.step(torch.zeros(2, 26))
        fell |= terminated.numpy()
    assert fell.all()
    env.close()


def test_the_head_is_held_at_the_runtime_pitch() -> None:
    env = KuavoEnv(small_config(("flat",), num_envs=2, domain_rand=DomainRandConfig(enabled=False)))
    env.reset()
    for _ in range(25):
        env.step(torch.zeros(2, 26))
    head = env.backend.qpos[:, env._head_qpos]
    np.testing.assert_allclose(head[:, 0], 0.0, atol=0.02)
    np.testing.assert_allclose(head[:, 1], tgmp.DEFAULT_HEAD_PITCH, atol=0.02)
    env.close()


def test_standing_contact_forces_reach_the_critic_unsaturated() -> None:
    """A standing robot's privileged contact forces carry its weight, well inside the clip."""
    env = stiff_standing_env()
    for _ in range(50):
        obs, *_ = env.step(torch.zeros(2, 26))
    privileged = obs.critic[:, -PRIVILEGED_DIM:].numpy().astype(np.float64)
    offsets = np.cumsum([0] + [size for _, size, _, _ in tgmp.PRIVILEGED_TERMS])
    names = [name for name, *_ in tgmp.PRIVILEGED_TERMS]
    k = names.index("contact_force")
    scale = tgmp.PRIVILEGED_TERMS[k][2]
    forces = privileged[:, offsets[k] : offsets[k + 1]].reshape(2, 2, 3) / scale
    weight = env.model.body_subtreemass[env.layout.base_body] * 9.81
    # The sensor reports the force on the world (negative z); the old +-100 clip gave 200 N.
    np.testing.assert_allclose(-forces[:, :, 2].sum(axis=1), weight, rtol=0.05)
    assert np.all(np.abs(privileged) < tgmp.PRIVILEGED_CLIP / 10)
    env.close()


def test_gain_variants_scale_the_actuators_they_report() -> None:
    env = KuavoEnv(small_config(("flat",), num_envs=8))
    act = env.layout.policy_actuators
    nominal = np.asarray(env.cfg.robot.kp)
    for k, model in enumerate(env.variants.models):
        np.testing.assert_allclose(model.actuator_gainprm[act, 0], nominal * env.variants.kp_scale[k])
        np.testing.assert_allclose(-model.actuator_biasprm[act, 1], nominal * env.variants.kp_scale[k])
    assert env.variants.kp_scale[0] == 1.0 and len(set(env.variants.kp_scale.round(6))) > 1
    env.close()


def rollout(seed: int, steps: int) -> tuple[list[torch.Tensor], np.ndarray]:
    env = KuavoEnv(small_config(("stairs_up", "gap"), num_envs=4, seed=seed))
    g = torch.Generator().manual_seed(7)
    record = [env.reset().critic]
    for _ in range(steps):
        obs, reward, *_ = env.step(torch.rand(4, 26, generator=g) * 2.0 - 1.0)
        record += [obs.critic, obs.actor, obs.expert_state, reward]
    state = env.backend.state.copy()
    env.close()
    return record, state


def test_same_seed_same_actions_same_trajectory_bit_for_bit() -> None:
    a, state_a = rollout(seed=5, steps=150)
    b, state_b = rollout(seed=5, steps=150)
    assert all(torch.equal(x, y) for x, y in zip(a, b, strict=True))
    assert np.array_equal(state_a, state_b)
    c, _ = rollout(seed=6, steps=5)
    assert not all(torch.equal(x, y) for x, y in zip(a[:10], c[:10], strict=True))


def evaluation_env(kind: str = "stage") -> KuavoEnv:
    cfg = EnvConfig(
        num_envs=2, domain_rand=DomainRandConfig(enabled=False), evaluation=EvalConfig(kinds=(kind,))
    )
    cfg.sim.nthread = 2
    return KuavoEnv(cfg, evaluation=True)


def test_evaluation_success_when_the_goal_line_is_crossed() -> None:
    env = evaluation_env()
    tiles = env.grid.tiles
    goal = tiles.goal[env.tile[0]]
    env.place(
        np.array([0]),
        base_pos=np.array([[goal[0] + 0.2, goal[1], goal[2] + env.cfg.robot.base_height]]),
        base_quat=np.array([[1.0, 0.0, 0.0, 0.0]]),
        q=np.asarray(env.cfg.robot.q0)[None],
    )
    _, _, terminated, _, info = env.step(torch.zeros(2, 26))
    assert info["outcome"].tolist() == [Outcome.SUCCESS, Outcome.RUNNING]
    assert not terminated[0]
    assert env.success_rates() == {"stage": 1.0}
    env.close()


def test_the_flat_evaluation_tile_is_crossed_forward_at_the_evaluation_speed() -> None:
    """Flat ground in evaluation is walked like the other tiles: forward command, goal line, success.

    In training the same kind is walked with the flat-tile command modes and has no goal."""
    env = evaluation_env("flat")
    tiles = env.grid.tiles
    heading = tiles.heading[env.tile[0]]
    forward = np.array([np.cos(heading), np.sin(heading)])
    assert (tiles.goal[env.tile[0], :2] - tiles.start[env.tile[0], :2]) @ forward > 6.0
    np.testing.assert_array_equal(env.commands[:, 0], env.cfg.evaluation.forward_speed)
    np.testing.assert_array_equal(env.commands[:, 1], 0.0)
    goal = tiles.goal[env.tile[0]]
    env.place(
        np.array([0]),
        base_pos=np.array([[goal[0] + 0.2, goal[1], goal[2] + env.cfg.robot.base_height]]),
        base_quat=np.array([[1.0, 0.0, 0.0, 0.0]]),
        q=np.asarray(env.cfg.robot.q0)[None],
    )
    _, _, _, _, info = env.step(torch.zeros(2, 26))
    assert info["outcome"].tolist() == [Outcome.SUCCESS, Outcome.RUNNING]
    assert env.success_rates() == {"flat": 1.0}
    env.close()
    training = KuavoEnv(small_config(("flat",)))
    assert not training.grid.tiles.traversal.any()
    training.close()


def test_evaluation_failure_on_a_non_foot_collision() -> None:
    env = evaluation_env()
    start = env.grid.tiles.start[env.tile[1]]
    pitched = np.array([[np.cos(np.pi / 4), 0.0, np.sin(np.pi / 4), 0.0]])  # 90 degrees nose down
    env.place(
        np.array([1]),
        base_pos=np.array([[start[0], start[1], start[2] + 0.12]]),
        base_quat=pitched,
        q=np.asarray(env.cfg.robot.q0)[None],
    )
    _, _, terminated, _, info = env.step(torch.zeros(2, 26))
    assert info["outcome"][1] == Outcome.NON_FOOT_CONTACT
    assert terminated[1] and not terminated[0]
    assert env.success_rates() == {"stage": 0.0}
    env.close()
