"""Motion naturalness: the maximum mean discrepancy between policy and motion-data joint-position clips.

For one terrain, consecutive ``clip_length``-frame windows (10 in the paper) of joint positions are cut at
random from the policy's trajectories and from the motion data of that terrain (both at the policy rate),
each window flattened to a vector of ``clip_length * 26`` radians. The two clip sets are compared with

* the Gaussian RBF kernel ``k(x, y) = exp(-||x - y||^2 / (2 sigma^2))``,
* the bandwidth ``sigma`` from the median heuristic on the **motion-data** clips (median of their pairwise
  Euclidean distances), so that every method is measured with the same kernel on a given terrain,
* the biased (V-statistic) estimate ``MMD^2 = mean k(X, X') + mean k(Y, Y') - 2 mean k(X, Y)`` over all
  pairs including ``i == j`` (always >= 0), or on request the unbiased U-statistic that leaves the diagonals
  out (can be slightly negative),

and the reported MMD is ``sqrt(max(MMD^2, 0))``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt

from tgmp_train.eval.errors import EvalInputError

FloatArray = npt.NDArray[np.float64]
#: Frames per clip in the paper.
DEFAULT_CLIP_LENGTH: int = 10
#: Pairs per block when forming kernel matrices (bounds the memory to a few tens of MB).
_BLOCK_ROWS: int = 2048

Estimator = Literal["biased", "unbiased"]


def _check_samples(name: str, x: npt.ArrayLike, dim: int | None = None) -> FloatArray:
    array = np.asarray(x, dtype=np.float64)
    if array.ndim != 2 or array.shape[0] == 0:
        raise EvalInputError(f"{name} must have shape (N, D) with N > 0, got {array.shape}")
    if dim is not None and array.shape[1] != dim:
        raise EvalInputError(f"{name} has shape {array.shape}, expected (N, {dim})")
    if not np.isfinite(array).all():
        raise EvalInputError(f"{name} holds NaN or inf")
    return np.ascontiguousarray(array)


def squared_distances(x: FloatArray, y: FloatArray) -> FloatArray:
    """Pairwise squared Euclidean distances.

    Args:
        x: Shape (N, D).
        y: Shape (M, D).

    Returns:
        Shape (N, M), clipped at 0 against rounding.
    """
    d2 = (x * x).sum(axis=1)[:, None] + (y * y).sum(axis=1)[None, :] - 2.0 * (x @ y.T)
    return np.maximum(d2, 0.0)


def median_heuristic(x: npt.ArrayLike) -> float:
    """Median of the pairwise Euclidean distances between distinct samples.

    Args:
        x: Samples, shape (N, D), N >= 2.

    Returns:
        The bandwidth ``sigma`` (> 0).

    Raises:
        EvalInputError: Fewer than two samples, non-finite values, or all samples identical.
    """
    samples = _check_samples("x", x)
    n = samples.shape[0]
    if n < 2:
        raise EvalInputError(f"the median heuristic needs at least 2 samples, got {n}")
    upper = np.triu_indices(n, k=1)
    distances = np.sqrt(squared_distances(samples, samples)[upper])
    sigma = float(np.median(distances))
    if not sigma > 0.0:
        raise EvalInputError("the median pairwise distance is 0 (samples identical); pass a bandwidth")
    return sigma


def rbf_kernel(x: npt.ArrayLike, y: npt.ArrayLike, bandwidth: float) -> FloatArray:
    """Gaussian RBF kernel matrix ``exp(-||x_i - y_j||^2 / (2 bandwidth^2))``.

    Args:
        x: Shape (N, D).
        y: Shape (M, D).
        bandwidth: ``sigma`` > 0.

    Returns:
        Shape (N, M).
    """
    if not bandwidth > 0.0:
        raise EvalInputError(f"bandwidth must be positive, got {bandwidth}")
    xs = _check_samples("x", x)
    ys = _check_samples("y", y, xs.shape[1])
    return np.exp(-squared_distances(xs, ys) / (2.0 * bandwidth * bandwidth))


def _kernel_sum(x: FloatArray, y: FloatArray, bandwidth: float) -> float:
    total = 0.0
    for start in range(0, x.shape[0], _BLOCK_ROWS):
        total += float(rbf_kernel(x[start : start + _BLOCK_ROWS], y, bandwidth).sum())
    return total


def mmd2(x: npt.ArrayLike, y: npt.ArrayLike, bandwidth: float, estimator: Estimator = "biased") -> float:
    """Squared MMD between two samples with the Gaussian RBF kernel.

    Args:
        x: First sample, shape (N, D).
        y: Second sample, shape (M, D).
        bandwidth: Kernel bandwidth ``sigma`` > 0.
        estimator: ``"biased"`` (V-statistic, diagonals included, >= 0) or ``"unbiased"`` (U-statistic,
            diagonals excluded; needs N, M >= 2).

    Returns:
        The estimate of MMD^2.

    Raises:
        EvalInputError: Bad shapes, non-finite values, a non-positive bandwidth or an unknown estimator.
    """
    xs = _check_samples("x", x)
    ys = _check_samples("y", y, xs.shape[1])
    n, m = xs.shape[0], ys.shape[0]
    kxx = _kernel_sum(xs, xs, bandwidth)
    kyy = _kernel_sum(ys, ys, bandwidth)
    kxy = _kernel_sum(xs, ys, bandwidth)
    if estimator == "biased":
        return kxx / (n * n) + kyy / (m * m) - 2.0 * kxy / (n * m)
    if estimator == "unbiased":
        if n < 2 or m < 2:
            raise EvalInputError(f"the unbiased estimator needs at least 2 samples each, got {n} and {m}")
        # k(x, x) = 1 on the diagonal of an RBF kernel.
        return (kxx - n) / (n * (n - 1)) + (kyy - m) / (m * (m - 1)) - 2.0 * kxy / (n * m)
    raise EvalInputError(f"estimator must be 'biased' or 'unbiased', got {estimator!r}")


def sample_clips(
    trajectories: Sequence[npt.ArrayLike],
    num_clips: int,
    rng: np.random.Generator,
    clip_length: int = DEFAULT_CLIP_LENGTH,
) -> FloatArray:
    """Cuts random windows of consecutive frames out of trajectories and flattens them.

    Every window start of every trajectory is equally likely; windows are drawn without replacement, so when
    the trajectories hold fewer than ``num_clips`` windows all of them are returned.

    Args:
        trajectories: Joint-position trajectories, each of shape (T_i, J); shorter ones than ``clip_length``
            contribute nothing.
        num_clips: Number of clips wanted (> 0).
        rng: Random generator.
        clip_length: Frames per clip (> 0).

    Returns:
        Shape (min(num_clips, available), clip_length * J), frames of a clip concatenated in time order.

    Raises:
        EvalInputError: Trajectories with different joint counts or of the wrong rank, or no trajectory long
            enough for one clip.
    """
    if clip_length <= 0 or num_clips <= 0:
        raise EvalInputError(f"clip_length and num_clips must be positive, got {clip_length} and {num_clips}")
    arrays = [np.asarray(t, dtype=np.float64) for t in trajectories]
    joints = {a.shape[1] for a in arrays if a.ndim == 2}
    if any(a.ndim != 2 for a in arrays) or len(joints) > 1:
        raise EvalInputError(
            f"trajectories must all have shape (T_i, J) with one J, got {[a.shape for a in arrays]}"
        )
    starts = [max(a.shape[0] - clip_length + 1, 0) for a in arrays]
    available = int(sum(starts))
    if available == 0:
        raise EvalInputError(f"no trajectory has the {clip_length} frames one clip needs")
    picks = np.sort(rng.choice(available, size=min(num_clips, available), replace=False))
    offsets = np.cumsum([0, *starts])
    which = np.searchsorted(offsets, picks, side="right") - 1
    clips = [
        arrays[i][p - offsets[i] : p - offsets[i] + clip_length].reshape(-1)
        for i, p in zip(which, picks, strict=True)
    ]
    return np.stack(clips)


def resample(trajectory: npt.ArrayLike, source_dt: float, target_dt: float) -> FloatArray:
    """Linearly interpolates a trajectory onto another time step (motion data onto the policy rate).

    Args:
        trajectory: Shape (T, J), frames ``source_dt`` apart.
        source_dt: Time between input frames, seconds (> 0).
        target_dt: Time between output frames, seconds (> 0).

    Returns:
        Shape (floor((T - 1) * source_dt / target_dt) + 1, J), starting at the first input frame.
    """
    traj = np.asarray(trajectory, dtype=np.float64)
    if traj.ndim != 2 or traj.shape[0] == 0:
        raise EvalInputError(f"trajectory must have shape (T, J) with T > 0, got {traj.shape}")
    if not (source_dt > 0.0 and target_dt > 0.0):
        raise EvalInputError(f"time steps must be positive, got {source_dt} and {target_dt}")
    t_in = np.arange(traj.shape[0]) * source_dt
    count = int(np.floor(t_in[-1] / target_dt + 1e-9)) + 1
    t_out = np.arange(count) * target_dt
    return np.stack([np.interp(t_out, t_in, traj[:, j]) for j in range(traj.shape[1])], axis=1)


@dataclass(frozen=True)
class MmdResult:
    """The naturalness of one method on one terrain.

    Attributes:
        mmd: ``sqrt(max(mmd2, 0))``.
        mmd2: The MMD^2 estimate.
        bandwidth: Kernel bandwidth ``sigma`` used, radians (clip-vector norm).
        estimator: ``"biased"`` or ``"unbiased"``.
        num_policy_clips: Clips drawn from the policy.
        num_reference_clips: Clips drawn from the motion data.
    """

    mmd: float
    mmd2: float
    bandwidth: float
    estimator: str
    num_policy_clips: int
    num_reference_clips: int

    def to_dict(self) -> dict[str, object]:
        """JSON-ready form of the record."""
        return dict(self.__dict__)


def clip_mmd(
    policy_trajectories: Sequence[npt.ArrayLike],
    reference_trajectories: Sequence[npt.ArrayLike],
    num_clips: int,
    rng: np.random.Generator,
    clip_length: int = DEFAULT_CLIP_LENGTH,
    bandwidth: float | None = None,
    estimator: Estimator = "biased",
) -> MmdResult:
    """MMD between random joint-position clips of a policy and of the motion data, for one terrain.

    Args:
        policy_trajectories: The policy's joint positions, each (T_i, J), at the policy rate.
        reference_trajectories: The motion data's joint positions, each (T_k, J), at the same rate.
        num_clips: Clips drawn from each side (fewer if the data hold fewer windows).
        rng: Random generator.
        clip_length: Frames per clip.
        bandwidth: Kernel bandwidth; the median heuristic on the reference clips when None.
        estimator: ``"biased"`` or ``"unbiased"`` (see :func:`mmd2`).

    Returns:
        The MMD, MMD^2 and how they were computed.
    """
    policy = sample_clips(policy_trajectories, num_clips, rng, clip_length)
    reference = sample_clips(reference_trajectories, num_clips, rng, clip_length)
    if policy.shape[1] != reference.shape[1]:
        raise EvalInputError(
            f"policy clips have {policy.shape[1]} values, motion-data clips {reference.shape[1]}: "
            "joint counts differ"
        )
    sigma = median_heuristic(reference) if bandwidth is None else float(bandwidth)
    value = mmd2(policy, reference, sigma, estimator)
    return MmdResult(
        float(np.sqrt(max(value, 0.0))), value, sigma, estimator, policy.shape[0], reference.shape[0]
    )
