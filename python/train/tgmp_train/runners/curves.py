"""Training curves of a run directory: a PNG of chosen TensorBoard scalars and a printed summary.

``python -m tgmp_train.runners.curves --run-dir runs/policy --output curves.png``
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import tyro

#: Scalars plotted by default: episode length, the two tracking terms per episode (legged_gym's
#: definition, see ``on_policy._EpisodeTracker``) and per step, total reward, speed.
DEFAULT_TAGS: tuple[str, ...] = (
    "episode/length",
    "episode/reward_lin_vel_tracking",
    "episode/reward_ang_vel_tracking",
    "reward/lin_vel_tracking",
    "reward/ang_vel_tracking",
    "reward/total",
    "perf/steps_per_second",
)


@dataclass
class CurvesConfig:
    """Which run to plot and where."""

    run_dir: Path
    """Directory holding the TensorBoard events of a training run."""
    output: Path = Path("curves.png")
    """Destination PNG."""
    tags: tuple[str, ...] = DEFAULT_TAGS
    """Scalars to plot, one panel each."""
    smooth: int = 5
    """Width of the moving average drawn over each curve (1 = none)."""


def read_scalars(run_dir: Path, tags: tuple[str, ...]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Reads scalars from TensorBoard events.

    Args:
        run_dir: The run directory.
        tags: Scalar names.

    Returns:
        For each tag present: (iterations, values), shape (K,) each.
    """
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(run_dir), size_guidance={"scalars": 0})
    events.Reload()
    present = set(events.Tags()["scalars"])
    out = {}
    for tag in tags:
        if tag in present:
            scalars = events.Scalars(tag)
            out[tag] = (np.array([s.step for s in scalars]), np.array([s.value for s in scalars]))
    return out


def plot(cfg: CurvesConfig) -> dict[str, tuple[float, float]]:
    """Writes the PNG and returns the first and last smoothed value of every plotted scalar.

    Args:
        cfg: The configuration.

    Returns:
        ``{tag: (first, last)}``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = read_scalars(cfg.run_dir, cfg.tags)
    fig, axes = plt.subplots(1, max(len(data), 1), figsize=(4 * max(len(data), 1), 3.2), squeeze=False)
    summary = {}
    for ax, (tag, (steps, values)) in zip(axes[0], data.items(), strict=False):
        width = max(1, min(cfg.smooth, len(values)))
        smooth = np.convolve(values, np.ones(width) / width, mode="valid")
        ax.plot(steps, values, alpha=0.3)
        ax.plot(steps[width - 1 :], smooth)
        ax.set_title(tag)
        ax.set_xlabel("iteration")
        summary[tag] = (float(smooth[0]), float(smooth[-1]))
    fig.tight_layout()
    cfg.output.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(cfg.output, dpi=110)
    plt.close(fig)
    return summary


def main() -> None:
    """Command-line entry point: plots and prints ``tag: first -> last``."""
    cfg = tyro.cli(CurvesConfig)
    for tag, (first, last) in plot(cfg).items():
        print(f"{tag}: {first:.4g} -> {last:.4g}")


if __name__ == "__main__":
    main()
