"""Throughput of the T-GMP prior's batched sampling, ``TGMPCVAE.sample(h_t) -> s_{t:t+T}``, on CPU.

Prints windows per second (and states per second, T per window) for a batch of 4096 height maps
with the paper-sized network, side by side with the baseline the paper ablates ("w/o CVAE"):
drawing random recorded windows from a dataset of the paper's size (88.8k steps) with
``WindowSampler.sample``.

    .venv/bin/python benchmarks/bench_cvae_sample.py [--batch 4096] [--repeats 20] [--checkpoint model.pt]
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import tyro
from tgmp_train.data.dataset import StateTerrainDataset, TerrainInfo, WindowSampler
from tgmp_train.data.robot import RobotSpec
from tgmp_train.modules.cvae import TGMPCVAE, CVAEConfig

#: Steps in the paper's expert dataset (29.6 min at 50 Hz).
PAPER_DATASET_STEPS = 88_800


@dataclass
class BenchConfig:
    """Sampling benchmark."""

    batch: int = 4096
    """Height maps per call (robots in the vectorised environment)."""
    repeats: int = 20
    """Timed calls per measurement (after 3 warm-up calls)."""
    checkpoint: Path | None = None
    """A trained prior to time; a fresh paper-sized network when omitted."""
    threads: tuple[int, ...] = (1, 2)
    """Torch CPU thread counts to measure."""


def timed(fn, repeats: int) -> float:
    """Median seconds per call."""
    for _ in range(3):
        fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def main(config: BenchConfig) -> None:
    """Runs the benchmark and prints one line per measurement."""
    if config.checkpoint is not None:
        model = TGMPCVAE.from_checkpoint(config.checkpoint)
    else:
        robot = RobotSpec.from_urdf()
        model = TGMPCVAE(
            CVAEConfig(),
            torch.zeros(64),
            torch.ones(64),
            torch.as_tensor(robot.lower, dtype=torch.float32),
            torch.as_tensor(robot.upper, dtype=torch.float32),
            height_mean=-0.8,
            height_std=0.1,
        )
    model.eval()
    horizon = model.config.horizon
    rng = np.random.default_rng(0)
    heights = torch.as_tensor(rng.normal(-0.8, 0.1, size=(config.batch, 9, 7)), dtype=torch.float32)
    episodes = 100
    length = PAPER_DATASET_STEPS // episodes
    dataset = StateTerrainDataset(
        states=rng.normal(size=(episodes * length, 64)).astype(np.float32),
        height_maps=rng.normal(-0.8, 0.1, size=(episodes * length, 9, 7)).astype(np.float32),
        episode_starts=np.arange(episodes, dtype=np.int64) * length,
        episode_lengths=np.full(episodes, length, dtype=np.int64),
        terrains=tuple(TerrainInfo("flat") for _ in range(episodes)),
        dt=0.02,
    )
    sampler = WindowSampler(dataset, horizon)
    generator = torch.Generator().manual_seed(0)
    parameters = sum(p.numel() for p in model.parameters())
    print(
        f"T-GMP sampling, batch {config.batch}, T = {horizon}, {parameters} parameters, "
        f"torch {torch.__version__}"
    )
    for threads in config.threads:
        torch.set_num_threads(threads)
        with torch.inference_mode():
            cvae = timed(lambda: model.sample(heights, generator), config.repeats)
        recorded = timed(lambda: sampler.sample(config.batch, generator), config.repeats)
        for name, seconds in (
            ("cvae sample(h_t)", cvae),
            ("baseline: recorded windows (w/o CVAE)", recorded),
        ):
            print(
                f"threads {threads}  {name:40s} {seconds * 1e3:8.2f} ms/call  "
                f"{config.batch / seconds:12.0f} windows/s  {config.batch * horizon / seconds:12.0f} states/s"
            )


if __name__ == "__main__":
    main(tyro.cli(BenchConfig))
