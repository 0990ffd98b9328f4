"""One discriminator step (``AMP.update``'s arithmetic) on a batch of transitions: the terrain
embedding shared by the expert and the policy transitions (what ``AMP.update`` does) beside one
embedding per batch (what it did before), interleaved so both see the same machine load.

Usage:
    .venv/bin/python benchmarks/bench_discriminator.py [--batch 768] [--steps 20] [--threads 1]

Issue 13's baseline: 816 ms per step on 768 transitions with the paper-sized conditioned CNN, on
the quiet 2-core AMD EPYC (AVX2).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
from tgmp_train.algorithms.amp import gradient_penalty, lsgan_loss
from tgmp_train.modules.discriminator import Discriminator

STATE, SCAN = 64, 63


def step(
    disc: Discriminator, opt: torch.optim.Optimizer, batch: tuple[torch.Tensor, ...], shared: bool
) -> None:
    s, s_next, e, e_next, scan = batch
    embedding = disc.embed(scan) if shared else None
    penalty, expert_scores = gradient_penalty(disc, e, e_next, scan, embedding)
    policy_scores = disc.score(disc.features(s, s_next, scan, embedding))
    loss = lsgan_loss(expert_scores, policy_scores) + 5.0 * penalty
    opt.zero_grad(set_to_none=True)
    loss.backward()
    opt.step()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--batch", type=int, default=768)
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    disc = Discriminator(STATE, conditioned=True)
    opt = torch.optim.Adam(disc.parameters(), lr=1e-4)
    batch = tuple(torch.randn(args.batch, STATE) for _ in range(4)) + (0.2 * torch.randn(args.batch, SCAN),)
    times: dict[bool, list[float]] = {True: [], False: []}
    for shared in (True, False):
        step(disc, opt, batch, shared)
    for _ in range(args.steps):
        for shared in (False, True):
            t0 = time.perf_counter()
            step(disc, opt, batch, shared)
            times[shared].append(time.perf_counter() - t0)
    for shared, label in (
        (False, "one embedding per batch (before)"),
        (True, "shared embedding (AMP.update)"),
    ):
        ms = 1e3 * np.asarray(times[shared])
        print(f"{label:34s} median {np.median(ms):7.1f} ms  min {ms.min():7.1f} ms  ({args.steps} steps)")
    speedup = np.median(times[False]) / np.median(times[True])
    print(f"speed-up {speedup:.2f}x; issue 13 baseline: 816 ms per step on 768 transitions (quiet machine)")
    capability = torch.backends.cpu.get_cpu_capability()
    print(f"torch {torch.__version__}, {args.threads} thread(s), CPU capability {capability}")


if __name__ == "__main__":
    main()
