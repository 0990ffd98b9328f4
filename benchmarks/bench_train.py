"""Where a training iteration's time goes, beside the physics-only and GEMM rates of the same run.

Builds the runner of a training recipe (or the paper's defaults for a method), runs a few
iterations, and splits their wall time into

* collection: physics (`backend.step`), geometry (the tgmp ray casts, scan, foothold distances),
  observations (the tgmp observation builder and the numpy assembly), policy forward (actor +
  critic), the rest of the environment step (rewards, resets, numpy) and the runner's own work;
* update: the PPO epochs, of which the discriminator steps and the expert sampling (dataset draws or
  T-GMP decoder windows) when the method has a style reward.

It then measures, in the same process, `mujoco.rollout` alone on the same model variants (physics
only, control steps/s) and a 2048 x 2048 float32 matmul (GFLOP/s): the two ceilings the training
rate is compared with. Which CPU kernels ran is printed (torch's capability, the BLAS of numpy).

    .venv/bin/python benchmarks/bench_train.py --recipe walk_flat --iterations 3
    .venv/bin/python benchmarks/bench_train.py --method baseline-rl --num-envs 512
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import tempfile
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
from bench_env import bench_physics
from tgmp_train.cli import load_recipe
from tgmp_train.configs import TrainPolicyConfig
from tgmp_train.runners.train import build_policy_runner
from threadpoolctl import threadpool_info

TIMES: dict[str, float] = defaultdict(float)


def timed(name: str, fn: Callable) -> Callable:
    """``fn`` with its wall time added to ``TIMES[name]``."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        start = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            TIMES[name] += time.perf_counter() - start

    return wrapper


def gemm_gflops(size: int = 2048, repeats: int = 10) -> float:
    """float32 matmul rate of torch on this CPU, GFLOP/s."""
    a, b = torch.randn(size, size), torch.randn(size, size)
    a @ b
    start = time.perf_counter()
    for _ in range(repeats):
        a @ b
    return 2.0 * size**3 * repeats / (time.perf_counter() - start) / 1e9


def instrument(runner) -> None:
    """Wraps the parts of the runner whose time is reported."""
    env = runner.env.env
    env.backend.step = timed("collect/physics", env.backend.step)
    env._geometry = timed("collect/geometry", env._geometry)
    env._observations = timed("collect/observations", env._observations)
    runner.env.step = timed("collect/env_step", runner.env.step)
    ac = runner.actor_critic
    distribution, evaluate = ac.distribution, ac.evaluate
    collect = runner._collect

    def collecting(*args, **kwargs):
        # The policy forward of collection only: PPO's own forward passes count as update.
        ac.distribution = timed("collect/policy_forward", distribution)
        ac.evaluate = timed("collect/policy_forward", evaluate)
        try:
            return collect(*args, **kwargs)
        finally:
            ac.distribution, ac.evaluate = distribution, evaluate

    runner._collect = timed("collect", collecting)
    runner.ppo.update = timed("update", runner.ppo.update)
    if runner.amp is not None:
        runner.amp.update = timed("update/discriminator", runner.amp.update)
        source = runner.amp.expert_source
        source.sample = timed("update/expert_sampling", source.sample)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--recipe", help="a recipe name or TOML file (tgmp-train --recipe)")
    parser.add_argument("--method", default=None, help="override the method")
    parser.add_argument("--num-envs", type=int, default=None, help="override env.num_envs")
    parser.add_argument("--iterations", type=int, default=3)
    parser.add_argument("--threads", type=int, default=2, help="torch threads and rollout threads")
    args = parser.parse_args()

    cfg = (
        load_recipe(args.recipe, TrainPolicyConfig)
        if args.recipe
        else TrainPolicyConfig(method="baseline-rl")
    )
    if args.method:
        cfg = dataclasses.replace(cfg, method=args.method)
    if args.num_envs:
        cfg.env.num_envs = args.num_envs
    cfg.env.sim.nthread = args.threads
    cfg.runner.torch_threads = args.threads
    cfg.runner.progress = False
    cfg.runner.tensorboard = False
    cfg.runner.log_dir = Path(tempfile.mkdtemp(prefix="bench_train_"))
    cfg.runner.save_interval = 10**9
    torch.set_num_threads(args.threads)

    runner = build_policy_runner(cfg)
    runner.learn(1)  # warm-up: allocations, first normaliser statistics
    TIMES.clear()
    instrument(runner)
    runner.learn(args.iterations)
    n = runner.env.num_envs
    samples = args.iterations * cfg.ppo.num_steps_per_env * n

    env = runner.env.env
    rng = np.random.default_rng(0)
    physics = bench_physics(env, 50, rng)
    gflops = gemm_gflops()
    runner.env.close()

    collect, update = TIMES["collect"], TIMES["update"]
    inside_env = TIMES["collect/env_step"]
    rows = [
        ("collection", collect),
        ("  physics (backend.step)", TIMES["collect/physics"]),
        ("  geometry (tgmp rays, scan, foothold)", TIMES["collect/geometry"]),
        ("  observations (tgmp builder, numpy)", TIMES["collect/observations"]),
        (
            "  rest of env.step (rewards, resets, numpy)",
            inside_env - TIMES["collect/physics"] - TIMES["collect/geometry"] - TIMES["collect/observations"],
        ),
        ("  policy forward (actor + critic)", TIMES["collect/policy_forward"]),
        ("  runner (style reward, storage, GAE)", collect - inside_env - TIMES["collect/policy_forward"]),
        ("update", update),
    ]
    if runner.amp is not None:
        rows += [
            ("  discriminator steps", TIMES["update/discriminator"]),
            ("    of which expert sampling", TIMES["update/expert_sampling"]),
            ("  PPO (actor + critic)", update - TIMES["update/discriminator"]),
        ]
    total = collect + update
    steps = cfg.ppo.num_steps_per_env
    print(f"method {cfg.method}, {n} robots, {steps} steps/robot, {args.iterations} iterations")
    print(
        f"ppo: {cfg.ppo.num_learning_epochs} epochs x {cfg.ppo.num_mini_batches} mini-batches, symmetry "
        f"{cfg.ppo.symmetry}; actor {cfg.policy.actor_hidden_dims}, critic {cfg.policy.critic_hidden_dims}"
    )
    print(f"threads {args.threads}; torch CPU capability {torch.backends.cpu.get_cpu_capability()}")
    blas = [
        (i.get("internal_api"), i.get("architecture"))
        for i in threadpool_info()
        if i.get("user_api") == "blas"
    ]
    print(f"numpy BLAS {blas}")
    print(f"{'stage':45s} {'s/iter':>8s} {'share':>6s}")
    for name, seconds in rows:
        print(f"{name:45s} {seconds / args.iterations:8.3f} {seconds / total:6.1%}")
    rate, collect_rate = samples / total, samples / collect
    print(f"training rate:            {rate:9.0f} samples/s (collection alone {collect_rate:.0f})")
    print(f"physics only (rollout):   {physics:9.0f} control steps/s, same models, {args.threads} threads")
    print(f"float32 GEMM 2048^3:      {gflops:9.1f} GFLOP/s")


if __name__ == "__main__":
    main()
