"""Evaluation mode of the MuJoCo environment: randomised trial starts and the state of a trial's last step.

Starts are checked against the tiles' `TileInfo` start poses from the Rust generator and the configured
half-widths; the last-step state against a second environment with the same seed and a longer time
limit, which runs the same physics without resetting.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from stiff_legs import stiffen_legs
from tgmp_train.envs import EnvConfig, KuavoEnv, Outcome
from tgmp_train.envs.config import DomainRandConfig, EvalConfig, TerrainConfig
from tgmp_train.eval.trials import KuavoEvaluationEnv, run_trials

EVAL_KINDS = EvalConfig().kinds


def eval_env(
    seed: int, num_envs: int = 8, kinds: tuple[str, ...] = EVAL_KINDS, stiff: bool = False, **evaluation
) -> KuavoEnv:
    cfg = EnvConfig(
        num_envs=num_envs,
        seed=seed,
        domain_rand=DomainRandConfig(enabled=False),
        evaluation=EvalConfig(kinds=kinds, **evaluation),
    )
    cfg.sim.nthread = 2
    if stiff:
        stiffen_legs(cfg.robot)
    return KuavoEnv(cfg, evaluation=True)


def start_pose(env: KuavoEnv) -> np.ndarray:
    """The full MuJoCo state of every robot right after a reset, (N, state size)."""
    return env.backend.state.copy()


def wrap(angle: np.ndarray) -> np.ndarray:
    return (angle + np.pi) % (2.0 * np.pi) - np.pi


def test_evaluation_starts_lie_within_the_configured_bounds_on_the_start_platform() -> None:
    env = eval_env(seed=3)
    ev, robot = env.cfg.evaluation, env.cfg.robot
    tiles = env.grid.tiles
    along, across, yaw, dq = [], [], [], []
    for _ in range(4):
        env.reset()
        tile, base_pos = env.tile.numpy(), env.base_pos.numpy()
        start, heading = tiles.start[tile], tiles.heading[tile]
        offset = base_pos[:, :2] - start[:, :2]
        c, s = np.cos(heading), np.sin(heading)
        along.append(c * offset[:, 0] + s * offset[:, 1])
        across.append(-s * offset[:, 0] + c * offset[:, 1])
        yaw.append(wrap(env.base_yaw.numpy() - heading))
        dq.append((env.q - env.q0).numpy())
        np.testing.assert_allclose(base_pos[:, 2], start[:, 2] + robot.base_height + robot.spawn_clearance)
    along, across, yaw, dq = (np.concatenate(x) for x in (along, across, yaw, dq))
    eps = 1e-9
    assert np.all(np.abs(along) <= ev.start_jitter_longitudinal + eps)
    assert np.all(np.abs(across) <= ev.start_jitter_lateral + eps)
    assert np.all(np.abs(yaw) <= ev.start_jitter_yaw + eps)
    assert np.all(np.abs(dq) <= ev.start_joint_noise + eps)
    limits = env.layout.joint_limits
    q = env.q.numpy()
    assert np.all((q >= limits[:, 0]) & (q <= limits[:, 1]))
    # 32 draws per quantity spread over their range (uniform: each half is hit with certainty in practice).
    for x, half in ((along, 0.1), (across, 0.1), (yaw, 0.1), (dq, 0.02)):
        assert x.min() < -0.5 * half and x.max() > 0.5 * half
    # The robot stands on the platform: the ground under the base is the start's ground.
    np.testing.assert_allclose(env.base_height, robot.base_height + robot.spawn_clearance, atol=1e-9)
    env.close()


def test_same_seed_same_starts_bit_for_bit_different_seed_different_starts() -> None:
    a, b, c = eval_env(seed=11), eval_env(seed=11), eval_env(seed=12)
    first = [start_pose(x) for x in (a, b, c)]
    for x in (a, b, c):
        x.reset()
    second = [start_pose(x) for x in (a, b, c)]
    assert np.array_equal(first[0], first[1]) and np.array_equal(second[0], second[1])
    assert not np.array_equal(first[0], first[2]) and not np.array_equal(second[0], second[2])
    assert not np.array_equal(first[0], second[0]), "each trial needs a new start"
    for x in (a, b, c):
        x.close()


def test_zero_jitter_starts_every_trial_at_the_tile_start() -> None:
    env = eval_env(
        seed=3,
        start_jitter_longitudinal=0.0,
        start_jitter_lateral=0.0,
        start_jitter_yaw=0.0,
        start_joint_noise=0.0,
    )
    tiles = env.grid.tiles
    np.testing.assert_array_equal(env.base_pos[:, :2], tiles.start[env.tile, :2])
    np.testing.assert_allclose(env.base_yaw, tiles.heading[env.tile], atol=1e-12)
    np.testing.assert_array_equal(env.q, np.tile(env.q0, (env.num_envs, 1)))
    env.close()


def test_training_resets_are_not_jittered_and_start_flat_robots_mid_tile() -> None:
    """A stairs tile starts at its generator's start line; a flat one in the middle of the tile
    (the Rust `TileInfo`'s origin plus half its size), where a robot has room to walk backward:
    at the start line, 0.8 m from the grid's edge, a backward walker fell off the world."""
    cfg = EnvConfig(num_envs=4, terrain=TerrainConfig(kinds=("flat", "stairs_up")))
    cfg.sim.nthread = 2
    env = KuavoEnv(cfg)
    infos = env.grid.terrain.tiles
    for i, tile in enumerate(env.tile.tolist()):
        info = infos[tile]
        if info.kind == "flat":
            centre = np.asarray(info.origin) + 0.5 * np.asarray(info.size)
            np.testing.assert_allclose(env.base_pos[i, :2], centre)
            assert np.linalg.norm(centre - np.asarray(info.start[:2])) > 3.0
        else:
            np.testing.assert_array_equal(env.base_pos[i, :2], info.start[:2])
    assert {infos[t].kind for t in env.tile.tolist()} == {"flat", "stairs_up"}
    np.testing.assert_array_equal(env.q, np.tile(env.q0, (env.num_envs, 1)))
    env.close()


def test_jitter_that_can_leave_the_start_platform_is_an_error() -> None:
    # The generators' start platform is 1.5 m long, the start at its centre.
    with pytest.raises(ValueError, match=r"start platform of the evaluation tile\(s\) \['gap', 'stage'\]"):
        eval_env(seed=0, num_envs=2, kinds=("stage", "gap"), start_jitter_longitudinal=0.6)
    with pytest.raises(ValueError, match="start_jitter_yaw must be finite and >= 0"):
        eval_env(seed=0, num_envs=2, kinds=("stage",), start_jitter_yaw=-0.1)


def test_jittered_robots_stand_on_every_evaluation_tile_under_zero_action() -> None:
    # Stiff legs: the deployed gains need a policy to balance; the starts themselves are tested.
    env = eval_env(seed=5, stiff=True)
    for _ in range(3):
        env.reset()
        for _ in range(25):
            *_, info = env.step(torch.zeros(env.num_envs, 26))
            assert bool((info["outcome"] == Outcome.RUNNING).all()), info["outcome"]
    env.close()


def test_the_state_of_a_trials_last_step_is_reported_and_recorded() -> None:
    time_limit = 0.1
    expected_steps, t = 0, 0.0
    while t < time_limit:  # the environment's own clock: episode_time += dt until >= time_limit
        t += 0.02
        expected_steps += 1

    reference = eval_env(seed=2, num_envs=1, kinds=("stage",), time_limit=10.0)  # never resets here
    reference.reset()
    ref = {"q": [], "tau": [], "qdd": []}
    for _ in range(expected_steps):
        reference.step(torch.zeros(1, 26))
        ref["q"].append(reference.q.numpy().copy())
        ref["tau"].append(reference.tau.numpy().copy())
        ref["qdd"].append(reference.qdd.numpy().copy())
    ref = {k: np.concatenate(v) for k, v in ref.items()}  # (steps, 26)
    reference.close()

    env = eval_env(seed=2, num_envs=1, kinds=("stage",), time_limit=time_limit)
    env.reset()
    for step in range(expected_steps):
        *_, info = env.step(torch.zeros(1, 26))
        ending = step == expected_steps - 1
        assert info["outcome"][0] == (Outcome.TIMEOUT if ending else Outcome.RUNNING)
        np.testing.assert_array_equal(info["final_joint_pos"][0], ref["q"][step])
        np.testing.assert_array_equal(info["final_joint_torque"][0], ref["tau"][step])
        np.testing.assert_array_equal(info["final_joint_acc"][0], ref["qdd"][step])
    assert not np.array_equal(env.q[0].numpy(), ref["q"][-1]), "the robot was reset after its last step"
    env.close()

    adapter = KuavoEvaluationEnv(eval_env(seed=2, num_envs=1, kinds=("stage",), time_limit=time_limit))
    rollouts = run_trials(adapter, lambda p, h: torch.zeros(p.shape[0], 26), 2, 2, progress=False)["stage"]
    adapter.close()
    assert rollouts.outcomes.tolist() == ["timeout", "timeout"]
    assert rollouts.lengths.tolist() == [expected_steps, expected_steps]
    f32 = {k: v.astype(np.float32).astype(np.float64) for k, v in ref.items()}
    np.testing.assert_array_equal(rollouts.joint_pos[0], f32["q"])
    np.testing.assert_array_equal(rollouts.torques[0], f32["tau"])
    np.testing.assert_array_equal(rollouts.joint_acc[0], f32["qdd"])
