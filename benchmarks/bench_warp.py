"""Control steps per second of the MuJoCo Warp backend, beside `mujoco.rollout` in the same run.

For each number of worlds and each terrain (flat tiles; the whole training grid of eight kinds),
with random PD targets around q0 (robots fall and lie on the ground as in early training):

* warp physics: `MujocoWarpBackend.step` alone (the controls copied into the device's sequence
  buffers, `decimation` physics steps, captured as a CUDA graph on a GPU);
* warp env: `KuavoEnv.step` on the warp backend (physics, the environment's torch arithmetic on
  the device, the poses the tgmp geometry and observation calls need copied to the host and their
  results back);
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


def controls(env: KuavoEnv, steps: int, rng: np.random.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """(steps, N, decimation, nu) random PD targets around q0 and zero wrenches, float64 on the
    backend's device."""
    n, dec, m = env.num_envs, env.cfg.sim.decimation, env.model
    ctrl = np.zeros((steps, n, dec, m.nu))
    q0 = env.q0.cpu().numpy()
    ctrl[..., :26] = (q0 + env.action_scale * rng.uniform(-1.0, 1.0, size=(steps, n, 26)))[:, :, None]
    device = env.backend.device
    xfrc = torch.zeros((n, dec, m.nbody, 6), dtype=torch.float64, device=device)
    return torch.from_numpy(ctrl).to(device), xfrc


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
    start = backend.qpos.clone(), backend.qvel.clone()
    ids = torch.arange(num_envs, device=backend.device)

    def sync() -> None:
        wp.synchronize_device(backend.warp_device)

    result = {"num_envs": num_envs, "terrain": terrain}
    result["warp_physics"] = rate(lambda k: backend.step(ctrl[k], xfrc), steps, num_envs, sync)
    actions = torch.from_numpy(rng.uniform(-1.0, 1.0, size=(steps, num_envs, 26)).astype(np.float32))
    env.reset()
    result["warp_env"] = rate(lambda k: env.step(actions[k]), steps, num_envs, sync)
    cpu = MujocoRolloutBackend(env.variants.models, cfg.sim.decimation, num_envs, nthread)
    cpu.set_state(ids.cpu(), start[0].cpu().double(), start[1].cpu().double())
    ctrl, xfrc = ctrl.cpu(), xfrc.cpu()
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
    columns = ("warp_physics", "warp_env", "rollout_physics")
    print(f"{'N':>6} {'terrain':>7} " + " ".join(f"{c:>20}" for c in columns))
    rows = []
    for terrain in args.terrains:
        for n in args.sizes:
            row = bench(n, terrain, args.device, args.steps, args.nthread)
            rows.append(row)
            figures = " ".join(f"{row[c]:>20,.0f}" for c in columns)
            print(f"{n:>6} {terrain:>7} {figures}", flush=True)
    if args.out is not None:
        args.out.write_text(
            json.dumps({"machine": header, "control_steps_per_second": rows}, indent=2) + "\n"
        )


if __name__ == "__main__":
    main()
