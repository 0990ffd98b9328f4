"""The MuJoCo Warp backend against the `mujoco.rollout` backend, on warp's CPU device: the same
states and controls give the same trajectories and contacts (float32 against float64, so within
tolerances), per-world model variants and gain changes included; the environment runs its whole
reset/step/observation/reward path on it; overflows and bad inputs are refused."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from stiff_legs import stiffen_legs
from tgmp_train.envs import EnvConfig, KuavoEnv
from tgmp_train.envs.backend import MujocoRolloutBackend
from tgmp_train.envs.config import DomainRandConfig, SimConfig, TerrainConfig
from tgmp_train.envs.randomization import set_policy_gains
from tgmp_train.envs.warp_backend import MujocoWarpBackend, WarpBackendError


def stiff_env(kinds: tuple[str, ...], num_envs: int) -> KuavoEnv:
    """A rollout-backed environment (domain randomisation on: several variants) whose robots
    stand on PD alone; its scene, variants and start states seed both backends."""
    cfg = EnvConfig(num_envs=num_envs, terrain=TerrainConfig(kinds=kinds))
    cfg.sim.nthread = 2
    stiffen_legs(cfg.robot)
    return KuavoEnv(cfg)


def twin_backends(env: KuavoEnv) -> tuple[MujocoRolloutBackend, MujocoWarpBackend]:
    """Both backends over the environment's variants, each robot on a different variant, from the
    environment's start states."""
    n, dec = env.num_envs, env.cfg.sim.decimation
    models = env.variants.models
    assert len(models) >= 3
    backends = (MujocoRolloutBackend(models, dec, n, 2), MujocoWarpBackend(models, dec, n, device="cpu"))
    for backend in backends:
        backend.set_variants(np.arange(n), np.arange(n) % len(models))
        backend.set_state(np.arange(n), env.backend.qpos, env.backend.qvel)
    return backends


def controls(env: KuavoEnv, targets: np.ndarray) -> np.ndarray:
    """(N, decimation, nu) controls holding the policy joints at `targets` ((N, 26))."""
    ctrl = np.zeros((env.num_envs, env.cfg.sim.decimation, env.model.nu))
    ctrl[:, :, :26] = targets[:, None]
    ctrl[:, :, env._head_act.numpy()] = env._head_target.numpy()
    return ctrl


def feet_found(env: KuavoEnv, sensordata: np.ndarray) -> np.ndarray:
    """(N, decimation, 2) bool: each foot touches something, after each physics step."""
    found = np.asarray(sensordata)[:, :, env.layout.sensor_foot_contact].reshape(env.num_envs, -1, 2, 4)[
        ..., 0
    ]
    return found > 0


def test_pushed_and_squatting_robots_follow_the_rollout_backend_across_variants_and_a_gain_change() -> None:
    """Four robots on four model variants for 2 s: one stands, one is pushed forward, one is
    twisted about the vertical (both for 0.5 s), one squats at 1 Hz; after 1 s the knees are made
    softer in the variants, as the training assistant hands gains over."""
    env = stiff_env(("flat",), num_envs=4)
    rollout, warp = twin_backends(env)
    n, dec, lay = env.num_envs, env.cfg.sim.decimation, env.layout
    push = np.zeros((n, dec, env.model.nbody, 6))
    push[1, :, lay.base_body, 0] = 40.0
    push[2, :, lay.base_body, 5] = 15.0
    no_push = np.zeros_like(push)
    squat = np.zeros((n, 26))
    steps = int(round(1.0 / env.dt))
    feet_agree, qvel_error, torque_error = [], [], []
    for k in range(2 * steps):
        if k == steps:
            kp = env.model.actuator_gainprm[lay.policy_actuators, 0].copy()
            kd = -env.model.actuator_biasprm[lay.policy_actuators, 2].copy()
            kp[[3, 9]] *= 0.5
            set_policy_gains(env.variants, lay.policy_actuators, kp, kd)
            rollout.refresh_variants()
            warp.refresh_variants()
        phase = 0.5 - 0.5 * np.cos(2 * np.pi * k * env.dt)
        squat[3, [2, 8]], squat[3, [3, 9]], squat[3, [4, 10]] = -0.15 * phase, 0.3 * phase, -0.15 * phase
        ctrl = controls(env, env.q0.numpy() + squat)
        for backend in (rollout, warp):
            backend.step(ctrl, push if 10 <= k < 35 else no_push)
        np.testing.assert_allclose(warp.qpos[:, :3], rollout.qpos[:, :3], atol=5e-3)
        np.testing.assert_allclose(warp.qpos[:, lay.qpos_joints], rollout.qpos[:, lay.qpos_joints], atol=2e-2)
        feet_agree.append(feet_found(env, warp.sensordata) == feet_found(env, rollout.sensordata))
        qvel_error.append((warp.qvel[:, lay.qvel_joints] - rollout.qvel[:, lay.qvel_joints]).numpy())
        torque_error.append(
            (warp.sensordata[:, :, lay.sensor_torque] - rollout.sensordata[:, :, lay.sensor_torque]).numpy()
        )
    assert np.mean(feet_agree) > 0.98
    assert np.sqrt(np.mean(np.square(qvel_error))) < 0.05  # rad/s; contact events make brief spikes
    assert np.mean(np.abs(torque_error)) < 0.5  # N m
    # Every robot stayed up, the push moved robot 1 forward and the twist turned robot 2, in both.
    assert bool((rollout.qpos[:, 2] > 0.75).all())
    assert rollout.qpos[1, 0] - env.backend.qpos[1, 0] > 0.2
    assert (warp.qpos[2, 3:7] - env.backend.qpos[2, 3:7]).abs().max() > 0.02
    # Each world carries its own variant's halved knee gain.
    knee = lay.policy_actuators[3]
    world_kp = warp.model.actuator_gainprm.numpy()[:, knee, 0]
    variant_kp = [m.actuator_gainprm[knee, 0] for m in warp.robot_models]
    np.testing.assert_allclose(world_kp, variant_kp, rtol=1e-6)
    assert len(set(np.round(world_kp, 3))) == n
    rollout.close()
    warp.close()


def test_contacts_at_stair_and_gap_edges_match_the_rollout_backend() -> None:
    """Robots pushed over stairs up, stairs down and a gap edge until they fall: the same feet
    touch the same ground after every physics step while they cross the edges."""
    env = stiff_env(("stairs_up", "stairs_down", "gap"), num_envs=6)
    rollout, warp = twin_backends(env)
    n, dec, lay = env.num_envs, env.cfg.sim.decimation, env.layout
    xfrc = np.zeros((n, dec, env.model.nbody, 6))
    xfrc[:, :, lay.base_body, 0] = 120.0
    ctrl = controls(env, np.tile(env.q0.numpy(), (n, 1)))
    feet_agree, robot_agree = [], []
    for _ in range(int(round(1.0 / env.dt))):
        for backend in (rollout, warp):
            backend.step(ctrl, xfrc)
        feet_agree.append(feet_found(env, warp.sensordata) == feet_found(env, rollout.sensordata))
        robot = [(b.sensordata[:, :, lay.sensor_robot_contact][..., 0] > 0).numpy() for b in (rollout, warp)]
        robot_agree.append(robot[0] == robot[1])
    np.testing.assert_allclose(warp.qpos[:, :3], rollout.qpos[:, :3], atol=2e-2)
    assert np.mean(feet_agree) > 0.99
    assert np.mean(robot_agree) > 0.99
    # They did cross edges: every robot left its start by more than a stair tread.
    assert bool((rollout.qpos[:, 0] - env.backend.qpos[:, 0] > 0.5).all())
    rollout.close()
    warp.close()


def test_the_environment_runs_on_the_warp_backend_like_on_rollout() -> None:
    cfgs = []
    for backend in ("rollout", "warp"):
        cfg = EnvConfig(num_envs=3, terrain=TerrainConfig(kinds=("flat", "slope_up")))
        cfg.sim.nthread = 2
        cfg.sim.backend = backend
        cfg.sim.warp_device = "cpu"
        cfgs.append(cfg)
    envs = [KuavoEnv(cfg) for cfg in cfgs]
    g = torch.Generator().manual_seed(3)
    for _ in range(25):
        actions = 0.3 * (torch.rand(3, 26, generator=g) * 2.0 - 1.0)
        (obs_r, rew_r, term_r, _, info_r), (obs_w, rew_w, term_w, _, info_w) = (
            env.step(actions) for env in envs
        )
        torch.testing.assert_close(obs_w.actor, obs_r.actor, atol=0.05, rtol=0.02)
        torch.testing.assert_close(obs_w.critic, obs_r.critic, atol=0.5, rtol=0.05)
        torch.testing.assert_close(rew_w, rew_r, atol=0.02, rtol=0.05)
        assert torch.equal(term_w, term_r)
        assert set(info_w["log"]) == set(info_r["log"])
    for env in envs:
        env.close()


def test_overflowing_buffers_and_bad_inputs_are_refused() -> None:
    cfg = EnvConfig(
        num_envs=2, terrain=TerrainConfig(kinds=("flat",)), domain_rand=DomainRandConfig(enabled=False)
    )
    env = KuavoEnv(cfg)
    models, dec = env.variants.models, cfg.sim.decimation
    ctrl = controls(env, np.tile(env.q0.numpy(), (2, 1)))
    xfrc = np.zeros((2, dec, env.model.nbody, 6))
    # The model's default pose (robot at the origin) has 18 contacts and 98 constraint rows, which
    # the buffers must hold; a robot sunk to its base in the ground has 23 and 118.
    sunk = env.backend.qpos.clone()
    sunk[:, env.layout.qpos_root + 2] = 0.0
    for kwargs, message in (({"nconmax": 18}, "contacts"), ({"njmax": 100}, "njmax")):
        warp = MujocoWarpBackend(models, dec, 2, device="cpu", **kwargs)
        warp.set_state(np.arange(2), sunk, torch.zeros_like(env.backend.qvel))
        with pytest.raises(WarpBackendError, match=message):
            warp.step(ctrl, xfrc)
    with pytest.raises(ValueError, match="nconmax"):
        MujocoWarpBackend(models, dec, 2, device="cpu", nconmax=4)
    warp = MujocoWarpBackend(models, dec, 2, device="cpu")
    with pytest.raises(ValueError, match="model variant ids"):
        warp.set_variants(np.arange(2), np.array([0, 1]))
    with pytest.raises(ValueError, match="at least one model"):
        MujocoWarpBackend([], dec, 2, device="cpu")
    with pytest.raises(ValueError, match="SimConfig.backend"):
        SimConfig(backend="gpu")
    env.close()
