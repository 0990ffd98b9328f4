"""PNG figures of an evaluation report (matplotlib, Agg backend: no display needed).

* success rates per terrain and method, with the Wilson intervals as error bars;
* MMD per terrain and method, plus the mean over terrains;
* t-SNE of the PCA features of every method (and the motion data), coloured by terrain, with the
  silhouette score in each panel title;
* mean and standard deviation of joint torques and accelerations per method, over all terrains and per
  terrain.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import numpy.typing as npt  # noqa: E402

from tgmp_train.eval.naturalness import MmdResult  # noqa: E402
from tgmp_train.eval.smoothness import SmoothnessResult  # noqa: E402
from tgmp_train.eval.success import SuccessRate  # noqa: E402
from tgmp_train.eval.terrains import column_title  # noqa: E402

#: Figure resolution, dots per inch.
DPI: int = 120


@dataclass(frozen=True)
class TsnePanel:
    """One panel of the t-SNE figure.

    Attributes:
        title: Method name (or "Motion data").
        embedding: 2-D points, shape (N, 2).
        labels: Terrain kind of every point, shape (N,).
        silhouette: Silhouette score of the panel's method (on its PCA features), or None.
    """

    title: str
    embedding: npt.NDArray[np.float64]
    labels: npt.NDArray[np.str_]
    silhouette: float | None


def _grouped_bars(
    ax: plt.Axes,
    groups: Sequence[str],
    series: Mapping[str, Sequence[float]],
    errors: Mapping[str, npt.NDArray[np.float64]] | None = None,
) -> None:
    width = 0.8 / max(len(series), 1)
    x = np.arange(len(groups))
    for i, (name, values) in enumerate(series.items()):
        err = None if errors is None else errors[name]
        ax.bar(x + (i - (len(series) - 1) / 2) * width, values, width, yerr=err, capsize=2, label=name)
    ax.set_xticks(x, [column_title(g) for g in groups], rotation=20)
    ax.legend(fontsize="small")
    ax.grid(axis="y", alpha=0.3)


def plot_success_rates(
    rates: Mapping[str, Mapping[str, SuccessRate]], terrains: Sequence[str], path: Path
) -> Path:
    """Bar chart of success rates (%) with Wilson-interval error bars.

    Args:
        rates: Method -> terrain -> success rate.
        terrains: Terrain kinds in column order.
        path: Output PNG.

    Returns:
        ``path``.
    """
    fig, ax = plt.subplots(figsize=(10, 4))
    series = {m: [100 * r[t].rate for t in terrains] for m, r in rates.items()}
    errors = {
        m: 100
        * np.array(
            [[r[t].rate - r[t].ci_low for t in terrains], [r[t].ci_high - r[t].rate for t in terrains]]
        )
        for m, r in rates.items()
    }
    _grouped_bars(ax, terrains, series, errors)
    confidence = next(iter(next(iter(rates.values())).values())).confidence
    ax.set_ylabel(f"success rate (%), {100 * confidence:.0f} % Wilson interval")
    ax.set_ylim(0, 105)
    ax.set_title("Terrain-traversal success rates")
    return _save(fig, path)


def plot_mmd(mmd: Mapping[str, Mapping[str, MmdResult]], terrains: Sequence[str], path: Path) -> Path:
    """Bar chart of the MMD per terrain and its mean, per method (lower is closer to the motion data).

    Args:
        mmd: Method -> terrain -> MMD result (terrains without motion data are left out).
        terrains: Terrain kinds in column order.
        path: Output PNG.

    Returns:
        ``path``.
    """
    fig, ax = plt.subplots(figsize=(10, 4))
    present = [t for t in terrains if all(t in r for r in mmd.values())]
    series = {
        m: [r[t].mmd for t in present] + [float(np.mean([r[t].mmd for t in present]))] for m, r in mmd.items()
    }
    _grouped_bars(ax, [*present, "Mean"], series)
    ax.set_ylabel("MMD (RBF kernel, median heuristic)")
    ax.set_title("Naturalness: MMD between policy and motion-data clips")
    return _save(fig, path)


def plot_tsne(panels: Sequence[TsnePanel], terrains: Sequence[str], path: Path) -> Path:
    """t-SNE scatter plots, one panel per method, points coloured by terrain.

    Args:
        panels: The panels.
        terrains: Terrain kinds (fixes the colours).
        path: Output PNG.

    Returns:
        ``path``.
    """
    cols = min(len(panels), 4)
    rows = int(np.ceil(len(panels) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 4 * rows), squeeze=False)
    colours = plt.get_cmap("tab10")
    for ax in axes.flat[len(panels) :]:
        ax.axis("off")
    for ax, panel in zip(axes.flat, panels, strict=False):
        for i, kind in enumerate(terrains):
            mask = panel.labels == kind
            if mask.any():
                ax.scatter(*panel.embedding[mask].T, s=3, color=colours(i % 10), label=column_title(kind))
        score = "" if panel.silhouette is None else f" (silhouette {panel.silhouette:.3f})"
        ax.set_title(panel.title + score, fontsize="medium")
        ax.set_xticks([])
        ax.set_yticks([])
    axes.flat[0].legend(fontsize="x-small", markerscale=3)
    fig.suptitle("t-SNE of 10-D PCA features of joint positions, by terrain")
    return _save(fig, path)


def plot_smoothness(results: Mapping[str, SmoothnessResult], terrains: Sequence[str], path: Path) -> Path:
    """Mean +- standard deviation of joint torques (a) and accelerations (b), overall and per terrain.

    Args:
        results: Method -> smoothness statistics.
        terrains: Terrain kinds in column order.
        path: Output PNG.

    Returns:
        ``path``.
    """
    fig, (ax_tau, ax_acc) = plt.subplots(2, 1, figsize=(10, 7))
    groups = ["all", *[t for t in terrains if all(t in r.torque_per_terrain for r in results.values())]]
    for ax, quantity, unit in ((ax_tau, "torque", "N m"), (ax_acc, "acceleration", "rad/s^2")):

        def stats(r: SmoothnessResult, g: str, q: str = quantity) -> tuple[float, float]:
            s = getattr(r, q) if g == "all" else getattr(r, f"{q}_per_terrain")[g]
            return s.mean, s.std

        series = {m: [stats(r, g)[0] for g in groups] for m, r in results.items()}
        errors = {m: np.array([stats(r, g)[1] for g in groups]) for m, r in results.items()}
        _grouped_bars(ax, groups, series, errors)
        reduction = next(iter(results.values())).reduction
        ax.set_ylabel(f"joint {quantity} ({'norm' if reduction == 'norm' else '|value|'}), {unit}")
    ax_tau.set_title("(a) joint torques: mean and standard deviation")
    ax_acc.set_title("(b) joint accelerations: mean and standard deviation")
    return _save(fig, path)


def _save(fig: plt.Figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI, format="png")
    plt.close(fig)
    return path
