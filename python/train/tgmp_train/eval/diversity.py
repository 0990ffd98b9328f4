"""Motion diversity: PCA features of joint-position trajectories, the silhouette score by terrain, and t-SNE.

Following the paper, each method contributes one 700-step joint-position trajectory ``{q_t}`` per terrain
(taken from its evaluation rollouts). Every frame ``q_t`` (26 joint angles) is one sample labelled with its
terrain. The frames of one method, all terrains together, are projected onto their first 10 principal
components (PCA fitted on that method's frames), and the silhouette score of the terrain labels is computed
on those 10-D features with Euclidean distances. Higher means tighter clusters per terrain and clearer
separation between terrains.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from tgmp_train.eval.errors import EvalInputError
from tgmp_train.eval.naturalness import squared_distances

FloatArray = npt.NDArray[np.float64]
#: Steps per trajectory in the paper.
DEFAULT_TRAJECTORY_STEPS: int = 700
#: PCA dimensions in the paper.
DEFAULT_PCA_COMPONENTS: int = 10
#: Rows of the distance matrix formed at once by the silhouette score.
_BLOCK_ROWS: int = 1024


@dataclass(frozen=True)
class Pca:
    """A fitted principal component analysis.

    Attributes:
        mean: Sample mean, shape (D,).
        components: Principal directions as rows, shape (K, D), orthonormal, by decreasing variance.
        explained_variance: Variance along each direction, shape (K,).
        explained_variance_ratio: Share of the total variance per direction, shape (K,).
    """

    mean: FloatArray
    components: FloatArray
    explained_variance: FloatArray
    explained_variance_ratio: FloatArray

    def transform(self, x: npt.ArrayLike) -> FloatArray:
        """Projects samples onto the components.

        Args:
            x: Shape (N, D).

        Returns:
            Shape (N, K).
        """
        xs = np.asarray(x, dtype=np.float64)
        if xs.ndim != 2 or xs.shape[1] != self.mean.shape[0]:
            raise EvalInputError(f"x has shape {xs.shape}, expected (N, {self.mean.shape[0]})")
        return (xs - self.mean) @ self.components.T


def fit_pca(x: npt.ArrayLike, n_components: int = DEFAULT_PCA_COMPONENTS) -> Pca:
    """Fits a PCA by singular value decomposition of the centred data.

    The sign of each component is fixed so that its largest-magnitude entry is positive (deterministic
    output).

    Args:
        x: Samples, shape (N, D), finite.
        n_components: K, ``1 <= K <= min(N, D)``.

    Returns:
        The fitted PCA.

    Raises:
        EvalInputError: Bad shape, non-finite values or K out of range.
    """
    xs = np.asarray(x, dtype=np.float64)
    if xs.ndim != 2 or xs.shape[0] < 2:
        raise EvalInputError(f"x must have shape (N, D) with N >= 2, got {xs.shape}")
    if not np.isfinite(xs).all():
        raise EvalInputError("x holds NaN or inf")
    if not 1 <= n_components <= min(xs.shape):
        raise EvalInputError(f"n_components must be in [1, {min(xs.shape)}] for x of shape {xs.shape}")
    mean = xs.mean(axis=0)
    _, singular, vt = np.linalg.svd(xs - mean, full_matrices=False)
    components = vt[:n_components]
    signs = np.sign(components[np.arange(n_components), np.abs(components).argmax(axis=1)])
    components = components * np.where(signs == 0, 1.0, signs)[:, None]
    variance = singular**2 / (xs.shape[0] - 1)
    total = variance.sum()
    ratio = variance[:n_components] / total if total > 0 else np.zeros(n_components)
    return Pca(mean, components, variance[:n_components], ratio)


def _check_labels(x: npt.ArrayLike, labels: npt.ArrayLike) -> tuple[FloatArray, npt.NDArray[np.int64], int]:
    xs = np.asarray(x, dtype=np.float64)
    if xs.ndim != 2 or xs.shape[0] == 0:
        raise EvalInputError(f"x must have shape (N, D) with N > 0, got {xs.shape}")
    if not np.isfinite(xs).all():
        raise EvalInputError("x holds NaN or inf")
    raw = np.asarray(labels)
    if raw.shape != (xs.shape[0],):
        raise EvalInputError(f"labels has shape {raw.shape}, expected ({xs.shape[0]},)")
    _, codes = np.unique(raw, return_inverse=True)
    num_labels = int(codes.max()) + 1
    if not 2 <= num_labels <= xs.shape[0] - 1:
        raise EvalInputError(
            f"the silhouette needs 2 <= labels <= N - 1, got {num_labels} labels for N = {xs.shape[0]}"
        )
    return np.ascontiguousarray(xs), codes.astype(np.int64), num_labels


def silhouette_samples(x: npt.ArrayLike, labels: npt.ArrayLike) -> FloatArray:
    """Silhouette coefficient of every sample, Euclidean distance.

    ``s_i = (b_i - a_i) / max(a_i, b_i)`` with ``a_i`` the mean distance from sample i to the other members
    of its cluster and ``b_i`` the smallest mean distance to the members of another cluster; ``s_i = 0`` for
    a sample alone in its cluster. The distance matrix is formed in row blocks, so memory stays O(block * N).

    Args:
        x: Features, shape (N, D).
        labels: Cluster label per sample, shape (N,), any hashable dtype numpy can sort; 2 to N - 1 labels.

    Returns:
        Shape (N,), each in [-1, 1].

    Raises:
        EvalInputError: Bad shapes, non-finite values or a label count outside [2, N - 1].
    """
    xs, codes, num_labels = _check_labels(x, labels)
    n = xs.shape[0]
    one_hot = np.zeros((n, num_labels))
    one_hot[np.arange(n), codes] = 1.0
    sizes = one_hot.sum(axis=0)
    result = np.empty(n)
    for start in range(0, n, _BLOCK_ROWS):
        stop = min(start + _BLOCK_ROWS, n)
        distances = np.sqrt(squared_distances(xs[start:stop], xs))
        # Exact zeros on the diagonal (the expansion of ||x - y||^2 can leave rounding there).
        distances[np.arange(stop - start), np.arange(start, stop)] = 0.0
        sums = distances @ one_hot
        own = codes[start:stop]
        rows = np.arange(stop - start)
        own_size = sizes[own]
        a = np.where(own_size > 1, sums[rows, own] / np.maximum(own_size - 1, 1), 0.0)
        means = sums / sizes[None, :]
        means[rows, own] = np.inf
        b = means.min(axis=1)
        denom = np.maximum(a, b)
        s = np.where(denom > 0, (b - a) / np.where(denom > 0, denom, 1.0), 0.0)
        result[start:stop] = np.where(own_size > 1, s, 0.0)
    return result


def silhouette_score(x: npt.ArrayLike, labels: npt.ArrayLike) -> float:
    """Mean silhouette coefficient over all samples (see :func:`silhouette_samples`).

    Args:
        x: Features, shape (N, D).
        labels: Cluster label per sample, shape (N,).

    Returns:
        The score in [-1, 1].
    """
    return float(silhouette_samples(x, labels).mean())


def stack_trajectories(
    trajectories: Mapping[str, npt.ArrayLike], steps: int = DEFAULT_TRAJECTORY_STEPS
) -> tuple[FloatArray, npt.NDArray[np.str_]]:
    """Stacks one trajectory per terrain into labelled frames, each cut to its first ``steps`` frames.

    Args:
        trajectories: Terrain key -> joint positions, shape (T_k, J) with T_k >= 1.
        steps: Frames taken per terrain (the paper's 700); shorter trajectories contribute all their frames.

    Returns:
        ``(frames, labels)``: frames of shape (sum_k min(T_k, steps), J) in the mapping's order, and the
        terrain key of every frame, shape (same,).
    """
    if steps <= 0:
        raise EvalInputError(f"steps must be positive, got {steps}")
    frames: list[FloatArray] = []
    labels: list[npt.NDArray[np.str_]] = []
    for key, trajectory in trajectories.items():
        traj = np.asarray(trajectory, dtype=np.float64)
        if traj.ndim != 2 or traj.shape[0] == 0:
            raise EvalInputError(f"trajectory of {key!r} must have shape (T, J) with T > 0, got {traj.shape}")
        frames.append(traj[:steps])
        labels.append(np.full(min(traj.shape[0], steps), key))
    if not frames or len({f.shape[1] for f in frames}) != 1:
        raise EvalInputError(f"need trajectories with one joint count, got {[f.shape for f in frames]}")
    return np.concatenate(frames), np.concatenate(labels)


@dataclass(frozen=True)
class DiversityResult:
    """The diversity of one method.

    Attributes:
        silhouette: Silhouette score of the terrain labels on the PCA features.
        features: PCA features of every frame, shape (N, K).
        labels: Terrain key of every frame, shape (N,).
        explained_variance_ratio: Variance share of each PCA component, shape (K,).
    """

    silhouette: float
    features: FloatArray
    labels: npt.NDArray[np.str_]
    explained_variance_ratio: FloatArray


def terrain_diversity(
    trajectories: Mapping[str, npt.ArrayLike],
    steps: int = DEFAULT_TRAJECTORY_STEPS,
    n_components: int = DEFAULT_PCA_COMPONENTS,
) -> DiversityResult:
    """Silhouette score by terrain of one method's trajectories on PCA features.

    Args:
        trajectories: Terrain key -> joint positions (T_k, J); at least two terrains.
        steps: Frames per terrain.
        n_components: PCA dimensions.

    Returns:
        The score and the features it was computed on.
    """
    frames, labels = stack_trajectories(trajectories, steps)
    pca = fit_pca(frames, n_components)
    features = pca.transform(frames)
    return DiversityResult(silhouette_score(features, labels), features, labels, pca.explained_variance_ratio)


def tsne_embedding(
    features: npt.ArrayLike,
    seed: int = 0,
    perplexity: float = 30.0,
    iterations: int = 1000,
    threads: int | None = 1,
) -> FloatArray:
    """Two-dimensional t-SNE embedding for plotting (scikit-learn's ``TSNE``, PCA initialisation).

    Args:
        features: Shape (N, K), N >= 4.
        seed: Random state of t-SNE.
        perplexity: t-SNE perplexity; lowered to ``(N - 1) / 3`` for small N.
        iterations: Gradient-descent iterations (>= 250).
        threads: OpenMP threads of the Barnes-Hut gradient (None: the library default, every core).
            One thread is the default because the OpenMP loop stalls badly when other work shares the
            cores (on a busy 2-core machine 1000 iterations on 140 points took 23 s with every core and 1 s
            with one).

    Returns:
        Shape (N, 2).
    """
    from sklearn.manifold import TSNE
    from threadpoolctl import threadpool_limits

    xs = np.asarray(features, dtype=np.float64)
    if xs.ndim != 2 or xs.shape[0] < 4:
        raise EvalInputError(f"features must have shape (N, K) with N >= 4, got {xs.shape}")
    perp = min(perplexity, (xs.shape[0] - 1) / 3.0)
    tsne = TSNE(n_components=2, perplexity=perp, init="pca", random_state=seed, max_iter=iterations)
    with threadpool_limits(limits=threads, user_api="openmp"):
        return tsne.fit_transform(xs)


def subsample_labelled(
    x: npt.ArrayLike, labels: Sequence[str] | npt.ArrayLike, per_label: int, rng: np.random.Generator
) -> tuple[FloatArray, npt.NDArray[np.str_]]:
    """At most ``per_label`` random samples of each label (to keep t-SNE plots cheap).

    Args:
        x: Shape (N, K).
        labels: Shape (N,).
        per_label: Samples kept per label (> 0).
        rng: Random generator.

    Returns:
        The kept samples and their labels, original order preserved.
    """
    xs = np.asarray(x, dtype=np.float64)
    lab = np.asarray(labels)
    keep: list[npt.NDArray[np.int64]] = []
    for value in dict.fromkeys(lab.tolist()):
        idx = np.flatnonzero(lab == value)
        keep.append(idx if idx.size <= per_label else rng.choice(idx, size=per_label, replace=False))
    order = np.sort(np.concatenate(keep))
    return xs[order], lab[order]
