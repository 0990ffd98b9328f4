"""Training curves of one or more runs: a PNG of chosen TensorBoard scalars and a printed summary.

``python -m tgmp_train.runners.curves --run-dirs runs/a runs/b --labels A B --output curves.png``

Several runs are drawn in the same panels against environment steps (the runner's TensorBoard step),
so an A/B comparison reads at equal samples. With ``--per-weight`` each reward term is divided by its
weight in that run's ``manifest.json``, so arms that weight a term differently compare on one scale.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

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

    run_dirs: tuple[Path, ...]
    """Directories holding the TensorBoard events of training runs, one curve each."""
    labels: tuple[str, ...] = ()
    """Legend label of each run (the directory names when empty)."""
    output: Path = Path("curves.png")
    """Destination PNG."""
    tags: tuple[str, ...] = DEFAULT_TAGS
    """Scalars to plot, one panel each."""
    smooth: int = 5
    """Width of the moving average drawn over each curve (1 = none)."""
    per_weight: bool = False
    """Divide every reward term's scalar (``reward/<term>``, ``episode/reward_<term>``) by the term's
    weight in the run's ``manifest.json`` (``config.env.rewards.weights``): the unweighted term
    (times the policy step where the run scales by it), comparable across arms that weight it
    differently. The panel titles say so."""
    step_offsets: tuple[int, ...] = ()
    """Env steps added to each run's axis, one per run (empty: none). A warm-started run
    (``--runner.init-from``) counts its steps from 0: its source checkpoint's steps draw it beside
    runs resumed from that checkpoint."""


#: A reward term's scalar: ``reward/<term>`` per step or ``episode/reward_<term>`` per episode.
_TERM_TAG = re.compile(r"^(?:reward/|episode/reward_)(\w+)$")


def term_weights(run_dir: Path) -> dict[str, float]:
    """The reward weights of a run, from the ``manifest.json`` the runner writes beside its checkpoints.

    Raises:
        ValueError: The manifest is missing or has no reward weights.
    """
    manifest = run_dir / "manifest.json"
    try:
        weights = json.loads(manifest.read_text())["config"]["env"]["rewards"]["weights"]
    except FileNotFoundError as err:
        raise ValueError(f"{run_dir}: no manifest.json, so --per-weight has no weights to divide by") from err
    except (json.JSONDecodeError, KeyError, TypeError) as err:
        raise ValueError(f"{manifest}: no readable config.env.rewards.weights ({err!r})") from err
    return {str(k): float(v) for k, v in weights.items()}


def per_weight(run_dir: Path, scalars: dict[str, tuple[np.ndarray, np.ndarray]]) -> set[str]:
    """Divides, in place, each reward term's scalar in `scalars` by the term's weight in the run.

    ``reward/total`` and other tags that are not a weighted term are left as they are.

    Returns:
        The tags divided.

    Raises:
        ValueError: The run has no manifest, or a plotted term has weight 0 in it (nothing to
            divide by: the term was off).
    """
    weights = term_weights(run_dir)
    divided = set()
    for tag, (steps, values) in scalars.items():
        match = _TERM_TAG.match(tag)
        if match is None or match.group(1) not in weights:
            continue
        weight = weights[match.group(1)]
        if weight == 0.0:
            raise ValueError(f"{run_dir}: {tag} has weight 0 in this run, so it cannot be divided by it")
        scalars[tag] = (steps, values / weight)
        divided.add(tag)
    return divided


def read_scalars(
    run_dir: Path, tags: tuple[str, ...] | None = None
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Reads scalars from TensorBoard events.

    Args:
        run_dir: The run directory.
        tags: Scalar names; None reads every scalar of the run.

    Returns:
        For each tag present: (steps, values), shape (K,) each.
    """
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(run_dir), size_guidance={"scalars": 0})
    events.Reload()
    present = events.Tags()["scalars"]
    out = {}
    for tag in present if tags is None else tags:
        if tag in present:
            scalars = events.Scalars(tag)
            out[tag] = (np.array([s.step for s in scalars]), np.array([s.value for s in scalars]))
    return out


def figure(cfg: CurvesConfig) -> tuple[Any, dict[str, tuple[float, float]]]:
    """The figure of :func:`plot`, one panel per tag, and its summary.

    Each run keeps one colour (``C<k>`` for the k-th run) in every panel, also in panels where an
    earlier run lacks the tag.

    Returns:
        ``(figure, {f"{label}: {tag}": (first, last)})``: a matplotlib Figure (imported lazily).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    labels = cfg.labels or tuple(d.name for d in cfg.run_dirs)
    if len(labels) != len(cfg.run_dirs):
        raise ValueError(f"{len(labels)} labels for {len(cfg.run_dirs)} runs")
    offsets = cfg.step_offsets or (0,) * len(cfg.run_dirs)
    if len(offsets) != len(cfg.run_dirs):
        raise ValueError(f"{len(offsets)} step offsets for {len(cfg.run_dirs)} runs")
    runs = [read_scalars(d, cfg.tags) for d in cfg.run_dirs]
    divided: set[str] = set()
    if cfg.per_weight:
        for run_dir, run in zip(cfg.run_dirs, runs, strict=True):
            divided |= per_weight(run_dir, run)
    tags = [t for t in cfg.tags if any(t in run for run in runs)]
    cols = max(len(tags), 1)
    fig, axes = plt.subplots(1, cols, figsize=(4 * cols, 3.2), squeeze=False)
    summary = {}
    for ax, tag in zip(axes[0], tags, strict=False):
        for k, (label, run, offset) in enumerate(zip(labels, runs, offsets, strict=True)):
            if tag not in run:
                continue
            steps, values = run[tag]
            steps = steps + offset
            width = max(1, min(cfg.smooth, len(values)))
            smooth = np.convolve(values, np.ones(width) / width, mode="valid")
            ax.plot(steps[width - 1 :], smooth, label=label, color=f"C{k}")
            ax.plot(steps, values, alpha=0.25, color=f"C{k}")
            summary[f"{label}: {tag}"] = (float(smooth[0]), float(smooth[-1]))
        ax.set_title(f"{tag} / weight" if tag in divided else tag, fontsize=9)
        ax.set_xlabel("env steps")
    if len(runs) > 1:
        handles = [Line2D([], [], color=f"C{k}", label=label) for k, label in enumerate(labels)]
        axes[0][0].legend(handles=handles, fontsize=8)
    fig.tight_layout()
    return fig, summary


def plot(cfg: CurvesConfig) -> dict[str, tuple[float, float]]:
    """Writes the PNG and returns the first and last smoothed value of every plotted scalar.

    Args:
        cfg: The configuration.

    Returns:
        ``{tag: (first, last)}``.
    """
    import matplotlib.pyplot as plt

    fig, summary = figure(cfg)
    cfg.output.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(cfg.output, dpi=110)
    plt.close(fig)
    return summary


def execute(cfg: CurvesConfig) -> None:
    """``tgmp-train curves``: plots and prints ``tag: first -> last``."""
    for tag, (first, last) in plot(cfg).items():
        print(f"{tag}: {first:.4g} -> {last:.4g}")


def main() -> None:
    """Command-line entry point."""
    execute(tyro.cli(CurvesConfig))


if __name__ == "__main__":
    main()
