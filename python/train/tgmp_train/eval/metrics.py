"""Every metric of the paper for one method, computed from its recorded evaluation trials.

:func:`evaluate_rollouts` turns a :class:`~tgmp_train.eval.rollouts.MethodRollouts` (and, for naturalness,
the motion data per terrain) into a :class:`MethodReport`: success rates with Wilson intervals, MMD per
terrain, the silhouette score of the PCA features by terrain, and torque / acceleration statistics.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Literal

import numpy as np
import numpy.typing as npt

from tgmp_train.eval.diversity import (
    DEFAULT_PCA_COMPONENTS,
    DEFAULT_TRAJECTORY_STEPS,
    DiversityResult,
    terrain_diversity,
)
from tgmp_train.eval.errors import EvalInputError
from tgmp_train.eval.naturalness import DEFAULT_CLIP_LENGTH, MmdResult, clip_mmd
from tgmp_train.eval.rollouts import MethodRollouts
from tgmp_train.eval.smoothness import SmoothnessResult, smoothness
from tgmp_train.eval.success import SuccessRate, success_rate
from tgmp_train.eval.terrains import in_table_order


@dataclass
class MetricsConfig:
    """How the metrics are computed (defaults: the paper's settings where it states them)."""

    confidence: float = 0.95
    """Confidence level of the Wilson score intervals of the success rates."""
    clip_length: int = DEFAULT_CLIP_LENGTH
    """Frames per joint-position clip of the MMD (paper: 10)."""
    num_clips: int = 1000
    """Clips drawn per terrain from the policy and from the motion data (without replacement)."""
    mmd_estimator: Literal["biased", "unbiased"] = "biased"
    """MMD^2 estimator: the V-statistic (biased, >= 0) or the U-statistic (unbiased)."""
    diversity_steps: int = DEFAULT_TRAJECTORY_STEPS
    """Joint-position frames per terrain for the silhouette score and t-SNE (paper: 700)."""
    pca_components: int = DEFAULT_PCA_COMPONENTS
    """PCA dimensions of the diversity features (paper: 10)."""
    smoothness_reduction: Literal["norm", "abs"] = "norm"
    """Per-step reduction over the joints of torques and accelerations: Euclidean norm or |value|."""
    tsne_points_per_terrain: int = 300
    """Points per terrain and method in the t-SNE figure (random subset of the diversity frames)."""
    tsne_perplexity: float = 30.0
    """t-SNE perplexity."""
    tsne_iterations: int = 1000
    """t-SNE gradient-descent iterations (>= 250)."""
    tsne_threads: int | None = 1
    """OpenMP threads of t-SNE (None: every core; one avoids stalls when other work shares the cores)."""
    seed: int = 0
    """Seed of the clip sampling and of t-SNE."""


@dataclass(frozen=True)
class MethodReport:
    """All metrics of one method.

    Attributes:
        name: Method name.
        success: Terrain kind -> success rate.
        mmd: Terrain kind -> MMD to the motion data (terrains without motion data are absent).
        diversity: Silhouette by terrain on PCA features; None with fewer than two usable terrains.
        smoothness: Torque and acceleration statistics.
    """

    name: str
    success: Mapping[str, SuccessRate]
    mmd: Mapping[str, MmdResult] = field(default_factory=dict)
    diversity: DiversityResult | None = None
    smoothness: SmoothnessResult | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "success", MappingProxyType(dict(self.success)))
        object.__setattr__(self, "mmd", MappingProxyType(dict(self.mmd)))

    @property
    def mean_mmd(self) -> float | None:
        """Mean MMD over the terrains that have one (the paper's headline naturalness number)."""
        return float(np.mean([r.mmd for r in self.mmd.values()])) if self.mmd else None

    def to_dict(self) -> dict[str, object]:
        """JSON-ready form (the diversity features are left out)."""
        return {
            "name": self.name,
            "success": {k: v.to_dict() for k, v in self.success.items()},
            "mmd": {k: v.to_dict() for k, v in self.mmd.items()},
            "mean_mmd": self.mean_mmd,
            "silhouette": None if self.diversity is None else self.diversity.silhouette,
            "pca_explained_variance_ratio": None
            if self.diversity is None
            else self.diversity.explained_variance_ratio.tolist(),
            "smoothness": None if self.smoothness is None else self.smoothness.to_dict(),
        }


def reference_diversity(
    reference: Mapping[str, Sequence[npt.ArrayLike]], metrics: MetricsConfig
) -> DiversityResult | None:
    """Silhouette of the motion data itself (its frames concatenated per terrain), for comparison.

    Args:
        reference: Terrain kind -> motion-data joint positions, each (T_i, 26).
        metrics: Metric settings.

    Returns:
        The result, or None with fewer than two terrains or too few frames for the PCA.
    """
    trajectories = {
        k: np.concatenate([np.asarray(t, dtype=np.float64) for t in v])[: metrics.diversity_steps]
        for k, v in reference.items()
        if v
    }
    frames = sum(t.shape[0] for t in trajectories.values())
    if len(trajectories) < 2 or frames <= max(metrics.pca_components, len(trajectories)):
        return None
    return terrain_diversity(trajectories, metrics.diversity_steps, metrics.pca_components)


def evaluate_rollouts(
    rollouts: MethodRollouts,
    reference: Mapping[str, Sequence[npt.ArrayLike]] | None,
    metrics: MetricsConfig,
) -> MethodReport:
    """Computes every metric of one method.

    Args:
        rollouts: The method's evaluation trials.
        reference: Terrain kind -> motion-data joint positions at the policy rate, each (T_i, 26); None
            skips the naturalness metric.
        metrics: Metric settings.

    Returns:
        The report.

    Raises:
        EvalInputError: No terrain in the rollouts.
    """
    if not rollouts.terrains:
        raise EvalInputError(f"method {rollouts.name!r} has no evaluated terrain")
    kinds = in_table_order(list(rollouts.terrains))
    rng = np.random.default_rng(metrics.seed)
    success = {k: success_rate(rollouts.terrains[k].outcomes, metrics.confidence) for k in kinds}
    mmd: dict[str, MmdResult] = {}
    for kind in kinds:
        policy = [t for t in rollouts.terrains[kind].trials("joint_pos") if t.shape[0] >= metrics.clip_length]
        motion = [t for t in (reference or {}).get(kind, []) if np.shape(t)[0] >= metrics.clip_length]
        if policy and motion:
            mmd[kind] = clip_mmd(
                policy,
                motion,
                metrics.num_clips,
                rng,
                metrics.clip_length,
                estimator=metrics.mmd_estimator,
            )
    trajectories = {
        k: rollouts.terrains[k].diversity_trajectory(metrics.diversity_steps)
        for k in kinds
        if rollouts.terrains[k].lengths.sum() > 0
    }
    frames = sum(t.shape[0] for t in trajectories.values())
    # PCA needs at least as many frames as components, the silhouette more frames than terrains.
    enough = len(trajectories) >= 2 and frames > max(metrics.pca_components, len(trajectories))
    diversity = (
        terrain_diversity(trajectories, metrics.diversity_steps, metrics.pca_components) if enough else None
    )
    with_steps = [k for k in kinds if rollouts.terrains[k].lengths.sum() > 0]
    smooth = (
        smoothness(
            {k: [t for t in rollouts.terrains[k].trials("torques") if t.size] for k in with_steps},
            {k: [t for t in rollouts.terrains[k].trials("joint_acc") if t.size] for k in with_steps},
            metrics.smoothness_reduction,
        )
        if with_steps
        else None
    )
    return MethodReport(rollouts.name, success, mmd, diversity, smooth)
