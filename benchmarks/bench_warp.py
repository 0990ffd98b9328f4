"""Control steps per second of the MuJoCo Warp backend, beside `mujoco.rollout` in the same run.

For each number of worlds and each terrain (flat tiles; the whole training grid of eight kinds),
with random PD targets around q0 (robots fall and lie on the ground as in early training):

* warp physics: `MujocoWarpBackend.advance` alone (upload of the controls, `decimation` physics
  steps, captured as a CUDA graph on a GPU);
* warp + host copy: `step` (the above, then positions, velocities and sensors copied to the host
  as float64, which the numpy environment reads); `host_copy_ms` times that copy alone;
* warp env: `KuavoEnv.step` on the warp backend (physics, the round trip, the environment's numpy
  arithmetic and the tgmp geometry calls on the host);
* rollout physics: `mujoco.rollout` on the CPU's cores over the same model variants (the baseline).

A control step is one robot advanced by one policy step. Run (the GPU run script does):

    python benchmarks/bench_warp.py --device cuda --sizes 1024 4096 8192 --out bench_warp.json

`--device cpu` runs it on warp's CPU device (a check that it runs, not a speed figure).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np
import torch
import warp as wp
from tgmp_train.envs.backend import MujocoRolloutBackend
from tgmp_train.envs.config import EnvConfig, TerrainConfig
from tgmp_train.envs.kuavo_env import KuavoEnv

TERRAINS = {"flat": ("flat",), "grid": TerrainConfig().kinds}


def controls(env: KuavoEnv, steps: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(steps, N, decimation, nu) random PD targets around q0 and zero wrenches."""
    n, dec, m = env.num_envs, env.cfg.sim.decimation, env.model
    ctrl = np.zeros((steps, n, dec, m.nu))
    ctrl[..., :26] = (env.q0 + env.action_scale * rng.uniform(-1.0, 1.0, size=(steps, n, 26)))[:, :, None]
    return ctrl, np.zeros((n, dec, m.nbody, 6))


def rate(fn, steps: int, num_envs: int, sync) -> float:
    """Control steps per second of `steps` calls of `fn(k)` (after one warm-up call)."""
    fn(0)
    sync()
    start = time.perf_counter()
    for k in range(steps):
        fn(k)
    sync()
    return steps * num_envs / (time.perf_counter() - start)


def bench(num_envs: int, terrain: str, device: str, steps: int, nthread: int) -> dict[str, float]:
    cfg = EnvConfig(num_envs=num_envs, terrain=TerrainConfig(kinds=TERRAINS[terrain]))
    cfg.sim.backend, cfg.sim.warp_device, cfg.sim.nthread = "warp", device, nthread
    env = KuavoEnv(cfg)
    rng = np.random.default_rng(0)
    ctrl, xfrc = controls(env, steps, rng)
    backend = env.backend
    start = backend.qpos.copy(), backend.qvel.copy()
    ids = np.arange(num_envs)

    def sync() -> None:
        wp.synchronize_device(backend.device)

    result = {"num_envs": num_envs, "terrain": terrain}
    result["warp_physics"] = rate(lambda k: backend.advance(ctrl[k], xfrc), steps, num_envs, sync)
    backend.set_state(ids, *start)
    result["warp_with_host_copy"] = rate(lambda k: backend.step(ctrl[k], xfrc), steps, num_envs, sync)
    # The copy to the host alone, per policy step (calls per second of `download`, inverted).
    result["host_copy_ms"] = 1e3 / rate(lambda k: backend.download(), steps, 1, sync)
    actions = torch.from_numpy(rng.uniform(-1.0, 1.0, size=(steps, num_envs, 26)).astype(np.float32))
    env.reset()
    result["warp_env"] = rate(lambda k: env.step(actions[k]), steps, num_envs, sync)
    cpu = MujocoRolloutBackend(env.variants.models, cfg.sim.decimation, num_envs, nthread)
    cpu.set_state(ids, *start)
    result["rollout_physics"] = rate(lambda k: cpu.step(ctrl[k], xfrc), steps, num_envs, lambda: None)
    cpu.close()
    env.close()
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--device", default="cuda", help="warp device (cuda, cuda:0, cpu)")
    parser.add_argument("--sizes", type=int, nargs="+", default=[1024, 4096, 8192])
    parser.add_argument("--terrains", nargs="+", default=list(TERRAINS), choices=list(TERRAINS))
    parser.add_argument("--steps", type=int, default=50, help="policy steps timed per figure")
    parser.add_argument("--nthread", type=int, default=0, help="rollout threads (0: every core)")
    parser.add_argument("--out", type=Path, help="also write the figures as JSON here")
    args = parser.parse_args()
    device = wp.get_device(args.device)
    header = {
        "device": device.name if device.is_cuda else f"cpu ({platform.processor() or platform.machine()})",
        "cpu_cores": os.cpu_count(),
        "torch": torch.__version__,
        "warp": wp.config.version,
    }
    print(json.dumps(header))
    columns = ("warp_physics", "warp_with_host_copy", "warp_env", "rollout_physics")
    print(f"{'N':>6} {'terrain':>7} " + " ".join(f"{c:>20}" for c in columns) + f" {'host copy ms':>13}")
    rows = []
    for terrain in args.terrains:
        for n in args.sizes:
            row = bench(n, terrain, args.device, args.steps, args.nthread)
            rows.append(row)
            figures = " ".join(f"{row[c]:>20,.0f}" for c in columns)
            print(f"{n:>6} {terrain:>7} {figures} {row['host_copy_ms']:>13.3f}", flush=True)
    if args.out is not None:
        args.out.write_text(
            json.dumps({"machine": header, "control_steps_per_second": rows}, indent=2) + "\n"
        )


if __name__ == "__main__":
    main()
