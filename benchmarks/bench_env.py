"""Control steps per second of the training environment against the physics alone.

For each batch size, on the stairs tiles (up and down, four difficulty rows) with random actions:

* env: `KuavoEnv.step` (physics + state unpacking + tgmp geometry + rewards + resets + observations);
* physics only: `mujoco.rollout` on the same model variants, same decimation, same controls;
* naive loop: a Python loop of `mj_step` over robots (one `MjData` each).

A control step is one robot advanced by one policy step (decimation physics steps). Run:

    .venv/bin/python benchmarks/bench_env.py [--sizes 64 256] [--steps 100]
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np
import torch
from mujoco import rollout
from tgmp_train.envs.config import EnvConfig, TerrainConfig
from tgmp_train.envs.kuavo_env import KuavoEnv


def stairs_config(num_envs: int) -> EnvConfig:
    """The environment on stairs tiles only, default randomisation."""
    cfg = EnvConfig(num_envs=num_envs)
    cfg.terrain = TerrainConfig(kinds=("stairs_up", "stairs_down"))
    return cfg


def bench_env(env: KuavoEnv, steps: int, rng: np.random.Generator) -> float:
    """Control steps per second of `env.step` with uniform random actions in [-1, 1]."""
    actions = torch.from_numpy(rng.uniform(-1.0, 1.0, size=(steps, env.num_envs, 26)).astype(np.float32))
    env.step(actions[0])
    start = time.perf_counter()
    for k in range(steps):
        env.step(actions[k])
    return steps * env.num_envs / (time.perf_counter() - start)


def physics_inputs(env: KuavoEnv, steps: int, rng: np.random.Generator) -> np.ndarray:
    """(steps, N, decimation, nu + 6 nbody) controls: random PD targets, no external force."""
    n, dec, m = env.num_envs, env.cfg.sim.decimation, env.model
    control = np.zeros((steps, n, dec, m.nu + 6 * m.nbody))
    targets = env.q0 + env.action_scale * rng.uniform(-1.0, 1.0, size=(steps, n, 26))
    control[:, :, :, :26] = targets[:, :, None, :]
    return control


def bench_physics(env: KuavoEnv, steps: int, rng: np.random.Generator) -> float:
    """Control steps per second of `mujoco.rollout` alone on the env's models and start states."""
    n, dec = env.num_envs, env.cfg.sim.decimation
    models = env.backend.robot_models  # the same per-robot model variants the env steps
    nthread = env.backend.nthread
    datas = [mujoco.MjData(models[0]) for _ in range(nthread)]
    state = env.backend.state.copy()
    out = np.empty((n, dec, state.shape[1]))
    sens = np.empty((n, dec, models[0].nsensordata))
    control = physics_inputs(env, steps, rng)
    spec = mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_XFRC_APPLIED
    with rollout.Rollout(nthread=nthread) as pool:
        start = time.perf_counter()
        for k in range(steps):
            pool.rollout(
                models, datas, state, control[k], control_spec=spec, skip_checks=True, nstep=dec,
                state=out, sensordata=sens,
            )  # fmt: skip
            state[:] = out[:, -1]
        return steps * n / (time.perf_counter() - start)


def bench_naive(env: KuavoEnv, steps: int, rng: np.random.Generator) -> float:
    """Control steps per second of a Python loop of `mj_step` over robots."""
    n, dec = env.num_envs, env.cfg.sim.decimation
    models = env.backend.robot_models
    datas = [mujoco.MjData(m) for m in models]
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    for i, d in enumerate(datas):
        mujoco.mj_setState(models[i], d, env.backend.state[i], spec)
    control = physics_inputs(env, steps, rng)[..., : env.model.nu]
    start = time.perf_counter()
    for k in range(steps):
        for i in range(n):
            datas[i].ctrl[:] = control[k, i, 0]
            for _ in range(dec):
                mujoco.mj_step(models[i], datas[i])
    return steps * n / (time.perf_counter() - start)


def main() -> None:
    """Print the table of control steps per second."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[64, 256])
    parser.add_argument("--steps", type=int, default=100, help="policy steps per measurement")
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    print(f"{'robots':>6} {'env':>10} {'physics':>10} {'naive':>10} {'env/physics':>12}  (control steps/s)")
    for n in args.sizes:
        env = KuavoEnv(stairs_config(n))
        physics = bench_physics(env, args.steps, rng)
        env_rate = bench_env(env, args.steps, rng)
        naive = bench_naive(env, max(args.steps // 4, 5), rng)
        env.close()
        print(f"{n:>6} {env_rate:>10.0f} {physics:>10.0f} {naive:>10.0f} {env_rate / physics:>11.0%}")


if __name__ == "__main__":
    main()
