"""The evaluation metrics against independent references: scikit-learn, scipy and closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy.interpolate import interp1d
from scipy.spatial.distance import cdist, pdist
from scipy.stats import binomtest
from sklearn.decomposition import PCA
from sklearn.metrics import silhouette_samples as sk_silhouette_samples
from sklearn.metrics import silhouette_score as sk_silhouette_score
from tgmp_train.eval.diversity import (
    fit_pca,
    silhouette_samples,
    silhouette_score,
    stack_trajectories,
    terrain_diversity,
)
from tgmp_train.eval.errors import EvalInputError
from tgmp_train.eval.metrics import MetricsConfig, evaluate_rollouts
from tgmp_train.eval.naturalness import (
    clip_mmd,
    median_heuristic,
    mmd2,
    resample,
    sample_clips,
)
from tgmp_train.eval.rollouts import (
    MethodRollouts,
    TerrainRollouts,
    load_reference,
    reference_from_dataset,
    save_reference,
)
from tgmp_train.eval.smoothness import smoothness, step_magnitudes
from tgmp_train.eval.success import (
    OTHER_FAILURES,
    PAPER_FAILURES,
    RUNNING,
    SUCCESS,
    success_rate,
    wilson_interval,
)
from tgmp_train.eval.terrains import EVAL_TERRAINS, in_table_order


def environment_modules() -> tuple:
    """The environment package, which needs the compiled ``tgmp`` bindings; skips the test without them."""
    try:
        from tgmp_train.envs.config import EvalConfig, TerminationConfig
        from tgmp_train.envs.terminations import Outcome, evaluation_outcome
    except ImportError as err:
        pytest.skip(f"tgmp_train.envs cannot be imported ({err}); build the bindings with maturin develop")
    return EvalConfig, TerminationConfig, Outcome, evaluation_outcome


def blobs(
    rng: np.random.Generator, sizes: list[int], dim: int, spread: float
) -> tuple[np.ndarray, np.ndarray]:
    centres = rng.normal(scale=3.0, size=(len(sizes), dim))
    x = np.concatenate([c + spread * rng.normal(size=(s, dim)) for c, s in zip(centres, sizes, strict=True)])
    labels = np.concatenate([np.full(s, f"terrain_{i}") for i, s in enumerate(sizes)])
    order = rng.permutation(x.shape[0])
    return x[order], labels[order]


# --- diversity ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("spread", [0.3, 1.0, 4.0])
def test_silhouette_matches_sklearn_on_clustered_data(spread: float) -> None:
    rng = np.random.default_rng(1)
    x, labels = blobs(rng, [120, 60, 200, 35], dim=10, spread=spread)
    ours = silhouette_samples(x, labels)
    np.testing.assert_allclose(ours, sk_silhouette_samples(x, labels), rtol=0, atol=1e-10)
    assert silhouette_score(x, labels) == pytest.approx(sk_silhouette_score(x, labels), abs=1e-12)


def test_silhouette_matches_sklearn_across_blocks_and_with_a_singleton() -> None:
    rng = np.random.default_rng(2)
    x, labels = blobs(rng, [900, 700, 1], dim=4, spread=1.5)  # 1601 rows: two distance blocks
    np.testing.assert_allclose(silhouette_samples(x, labels), sk_silhouette_samples(x, labels), atol=1e-10)
    assert silhouette_samples(x, labels)[labels == "terrain_2"] == pytest.approx(0.0)


def test_silhouette_separated_clusters_score_high_and_overlapping_near_zero() -> None:
    rng = np.random.default_rng(3)
    tight, tight_labels = blobs(rng, [100, 100, 100], dim=5, spread=0.05)
    mixed = rng.normal(size=(300, 5))
    mixed_labels = rng.integers(0, 3, size=300)
    assert silhouette_score(tight, tight_labels) > 0.9
    assert abs(silhouette_score(mixed, mixed_labels)) < 0.05


def test_silhouette_rejects_bad_labels() -> None:
    x = np.zeros((5, 2))
    with pytest.raises(EvalInputError, match="2 <= labels"):
        silhouette_score(x, np.zeros(5))
    with pytest.raises(EvalInputError, match=r"expected \(5,\)"):
        silhouette_score(x, np.zeros(4))


def test_pca_matches_sklearn_up_to_sign() -> None:
    rng = np.random.default_rng(4)
    x = rng.normal(size=(500, 26)) @ rng.normal(size=(26, 26))
    ours = fit_pca(x, 10)
    reference = PCA(n_components=10).fit(x)
    np.testing.assert_allclose(ours.explained_variance_ratio, reference.explained_variance_ratio_, rtol=1e-9)
    np.testing.assert_allclose(ours.explained_variance, reference.explained_variance_, rtol=1e-9)
    ours_t, ref_t = ours.transform(x), reference.transform(x)
    signs = np.sign((ours_t * ref_t).sum(axis=0))
    np.testing.assert_allclose(ours_t, ref_t * signs, atol=1e-8)


def test_terrain_diversity_is_sklearn_silhouette_of_sklearn_pca_features() -> None:
    rng = np.random.default_rng(5)
    trajectories = {
        key: rng.normal(loc=0.3 * i, scale=0.2, size=(800, 26))
        for i, key in enumerate(["gap", "beam", "stage"])
    }
    result = terrain_diversity(trajectories, steps=700, n_components=10)
    frames = np.concatenate([t[:700] for t in trajectories.values()])
    labels = np.repeat(list(trajectories), 700)
    expected = sk_silhouette_score(PCA(n_components=10).fit_transform(frames), labels)
    assert result.features.shape == (2100, 10)
    assert result.silhouette == pytest.approx(expected, abs=1e-10)
    stacked, stacked_labels = stack_trajectories({"a": np.zeros((5, 3)), "b": np.ones((900, 3))}, steps=700)
    assert stacked.shape == (705, 3) and (stacked_labels == "a").sum() == 5


# --- naturalness -------------------------------------------------------------------------------------------


def direct_mmd2(x: np.ndarray, y: np.ndarray, sigma: float, unbiased: bool) -> float:
    def k(a: np.ndarray, b: np.ndarray) -> float:
        return math.exp(-float(np.sum((a - b) ** 2)) / (2.0 * sigma**2))

    def mean_k(p: np.ndarray, q: np.ndarray, skip_diagonal: bool) -> float:
        total, count = 0.0, 0
        for i in range(len(p)):
            for j in range(len(q)):
                if skip_diagonal and i == j:
                    continue
                total += k(p[i], q[j])
                count += 1
        return total / count

    return mean_k(x, x, unbiased) + mean_k(y, y, unbiased) - 2.0 * mean_k(x, y, False)


@pytest.mark.parametrize("estimator", ["biased", "unbiased"])
def test_mmd_matches_a_direct_double_loop(estimator: str) -> None:
    rng = np.random.default_rng(6)
    x = rng.normal(size=(15, 4))
    y = rng.normal(loc=0.5, size=(12, 4))
    expected = direct_mmd2(x, y, 1.7, unbiased=estimator == "unbiased")
    assert mmd2(x, y, 1.7, estimator) == pytest.approx(expected, rel=1e-12, abs=1e-14)


def test_mmd_two_gaussians_closed_form() -> None:
    # X ~ N(mu1, s1^2 I_d), Y ~ N(mu2, s2^2 I_d), k = exp(-|u|^2 / 2 sigma^2):
    # E k(X, X') = (sigma^2 / (sigma^2 + 2 s1^2))^(d/2), and
    # E k(X, Y) = (sigma^2 / (sigma^2 + s1^2 + s2^2))^(d/2) exp(-|mu1 - mu2|^2 / 2 (sigma^2 + s1^2 + s2^2)).
    d, s1, s2, sigma = 3, 1.0, 1.5, 2.0
    delta = np.array([1.0, 0.5, 0.0])
    c = sigma**2 + s1**2 + s2**2
    exact = (
        (sigma**2 / (sigma**2 + 2 * s1**2)) ** (d / 2)
        + (sigma**2 / (sigma**2 + 2 * s2**2)) ** (d / 2)
        - 2 * (sigma**2 / c) ** (d / 2) * math.exp(-float(delta @ delta) / (2 * c))
    )
    # The U-statistic is unbiased; average independent replicates (sd of one is about 0.0065 at n = 3000).
    estimates = []
    for seed in range(6):
        rng = np.random.default_rng(seed)
        x = s1 * rng.normal(size=(3000, d))
        y = delta + s2 * rng.normal(size=(3000, d))
        estimates.append(mmd2(x, y, sigma, "unbiased"))
    assert exact > 0.1
    assert float(np.mean(estimates)) == pytest.approx(exact, abs=0.008)


def test_mmd_identical_samples_and_point_masses() -> None:
    rng = np.random.default_rng(8)
    x = rng.normal(size=(50, 6))
    assert mmd2(x, x.copy(), 1.0, "biased") == pytest.approx(0.0, abs=1e-12)
    a, b = np.zeros((20, 2)), np.tile([0.6, 0.8], (30, 1))  # |a - b| = 1
    sigma = 0.5
    expected = 2.0 - 2.0 * math.exp(-1.0 / (2 * sigma**2))
    assert mmd2(a, b, sigma, "biased") == pytest.approx(expected, rel=1e-12)
    assert mmd2(a, b, sigma, "unbiased") == pytest.approx(expected, rel=1e-12)


def test_median_heuristic_is_the_median_pairwise_distance() -> None:
    x = np.random.default_rng(9).normal(size=(41, 5))
    assert median_heuristic(x) == pytest.approx(float(np.median(pdist(x))), rel=1e-12)
    with pytest.raises(EvalInputError, match="identical"):
        median_heuristic(np.ones((4, 2)))


def test_sample_clips_cuts_real_consecutive_windows_without_replacement() -> None:
    # Value = 1000 * trajectory + frame, so each clip tells where it came from.
    lengths = [30, 9, 15]
    trajectories = [
        np.tile((1000 * i + np.arange(n))[:, None], (1, 2)).astype(float) for i, n in enumerate(lengths)
    ]
    clips = sample_clips(trajectories, 25, np.random.default_rng(10), clip_length=10)
    assert clips.shape == (25, 20)
    frames = clips[:, ::2]
    assert np.all(np.diff(frames, axis=1) == 1.0)  # consecutive frames of one trajectory
    starts = frames[:, 0]
    assert len(np.unique(starts)) == 25
    source, first = np.divmod(starts, 1000)
    assert set(source.astype(int)) <= {0, 2}  # the 9-frame trajectory holds no 10-frame window
    assert np.all(first + 10 <= np.array(lengths)[source.astype(int)])
    everything = sample_clips(trajectories, 1000, np.random.default_rng(0), clip_length=10)
    assert everything.shape[0] == 21 + 6  # all windows when fewer than asked


def test_clip_mmd_is_small_for_the_same_process_and_large_for_another() -> None:
    rng = np.random.default_rng(11)
    t = np.arange(400)[:, None] * 0.02
    phase = rng.uniform(0, 2 * np.pi, size=(1, 26))

    def gait(amplitude: float, count: int) -> list[np.ndarray]:
        return [amplitude * np.sin(2 * np.pi * t + phase + rng.uniform(0, 6.3)) for _ in range(count)]

    reference = gait(0.5, 6)
    same = clip_mmd(gait(0.5, 6), reference, 300, np.random.default_rng(1))
    other = clip_mmd(gait(0.2, 6), reference, 300, np.random.default_rng(1))
    assert same.num_policy_clips == same.num_reference_clips == 300
    assert other.bandwidth == pytest.approx(same.bandwidth, rel=0.1)
    assert other.mmd > 3 * same.mmd
    assert same.mmd == pytest.approx(math.sqrt(max(same.mmd2, 0.0)))


def direct_clip_mmd(policy: list[np.ndarray], reference: list[np.ndarray]) -> float:
    """The paper's naturalness number for one terrain, computed directly: every trajectory is one 10-frame
    clip, RBF kernel with the median pairwise reference distance, biased MMD^2, MMD = its root."""
    x = np.stack([t.reshape(-1) for t in policy])
    y = np.stack([t.reshape(-1) for t in reference])
    sigma = float(np.median(pdist(y)))

    def k(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return np.exp(-(cdist(a, b) ** 2) / (2 * sigma**2))

    return math.sqrt(max(k(x, x).mean() + k(y, y).mean() - 2 * k(x, y).mean(), 0.0))


def test_evaluate_rollouts_mmd_per_terrain_against_that_terrains_motion_data_and_the_mean() -> None:
    """Policy trials and motion data of exactly 10 frames, so every clip of the default length is drawn
    and the MMD of each terrain can be computed directly; the headline number is their mean."""
    rng = np.random.default_rng(21)
    kinds = ("gap", "stairs_up", "flat")
    policy = {k: [rng.normal(0.2 * i, 0.3, size=(10, 26)) for _ in range(4)] for i, k in enumerate(kinds)}
    reference = {
        k: [rng.normal(0.25 * i, 0.3, size=(10, 26)) for _ in range(5)] + [np.zeros((9, 26))]  # 9: no clip
        for i, k in enumerate(kinds)
    }
    rollouts = MethodRollouts(
        "Ours",
        {
            k: TerrainRollouts(
                0.02,
                np.array(["success"] * 4),
                np.full(4, 10),
                np.stack(policy[k]),
                np.zeros((4, 10, 26)),
                np.zeros((4, 10, 26)),
            )
            for k in kinds
        },
    )
    metrics = MetricsConfig()
    assert metrics.clip_length == 10 and metrics.num_clips >= 5
    report = evaluate_rollouts(rollouts, reference, metrics)
    assert list(report.mmd) == in_table_order(list(kinds))
    expected = {k: direct_clip_mmd(policy[k], reference[k][:5]) for k in kinds}
    for k in kinds:
        result = report.mmd[k]
        assert (result.num_policy_clips, result.num_reference_clips) == (4, 5)
        assert result.bandwidth == pytest.approx(np.median(pdist(np.stack(reference[k][:5]).reshape(5, -1))))
        assert result.mmd == pytest.approx(expected[k], rel=1e-9)
    # Another terrain's motion data would give another number: the pairing is by terrain.
    assert abs(direct_clip_mmd(policy["gap"], reference["flat"][:5]) - expected["gap"]) > 0.05
    assert report.mean_mmd == pytest.approx(np.mean(list(expected.values())), rel=1e-9)
    assert report.to_dict()["mean_mmd"] == report.mean_mmd


def test_resample_matches_scipy_linear_interpolation() -> None:
    t = np.arange(101) * 0.01
    trajectory = np.stack([np.sin(3 * t), np.cos(5 * t)], axis=1)
    out = resample(trajectory, 0.01, 0.02)
    assert out.shape == (51, 2)
    np.testing.assert_allclose(out, interp1d(t, trajectory, axis=0)(np.arange(51) * 0.02), atol=1e-12)
    np.testing.assert_allclose(
        resample(trajectory, 0.01, 0.015)[:, 0], np.sin(3 * 0.015 * np.arange(67)), atol=2e-4
    )


# --- success ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("k", "n"), [(0, 10), (10, 10), (253, 256), (238, 256), (1, 3), (50, 100)])
def test_wilson_interval_matches_scipy(k: int, n: int) -> None:
    expected = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    low, high = wilson_interval(k, n, 0.95)
    assert low == pytest.approx(expected.low, abs=1e-12)
    assert high == pytest.approx(expected.high, abs=1e-12)
    ci90 = binomtest(k, n).proportion_ci(confidence_level=0.9, method="wilson")
    assert wilson_interval(k, n, 0.9) == pytest.approx((ci90.low, ci90.high), abs=1e-12)


def test_wilson_interval_known_value() -> None:
    # 8 of 10 at 95 %: (0.4902, 0.9433) (Wilson 1927; e.g. Newcombe 1998, Table I, method 3).
    low, high = wilson_interval(8, 10)
    assert (round(low, 4), round(high, 4)) == (0.4902, 0.9433)
    with pytest.raises(EvalInputError):
        wilson_interval(11, 10)


def test_success_rate_aggregates_constructed_outcomes() -> None:
    outcomes = np.array(["success"] * 45 + ["non_foot_contact"] * 3 + ["timeout"] * 2 + ["joint_limit"])
    rate = success_rate(outcomes)
    assert (rate.trials, rate.successes) == (51, 45)
    assert rate.rate == pytest.approx(45 / 51)
    assert dict(rate.failures) == {"non_foot_contact": 3, "joint_limit": 1, "timeout": 2}
    expected = binomtest(45, 51).proportion_ci(confidence_level=0.95, method="wilson")
    assert (rate.ci_low, rate.ci_high) == pytest.approx((expected.low, expected.high), abs=1e-12)
    assert success_rate(np.array(["fall"] * 4)).rate == 0.0
    with pytest.raises(EvalInputError, match="finished trial"):
        success_rate(np.array(["success", "running"]))
    with pytest.raises(EvalInputError, match="names"):
        success_rate(np.array([1, 2]))


def test_protocol_from_the_environment_to_the_rate() -> None:
    """Constructed per-step events through the environment's protocol, then this package's aggregation."""
    eval_config, _, outcome_enum, evaluation_outcome = environment_modules()
    assert outcome_enum.SUCCESS.name.lower() == SUCCESS and outcome_enum.RUNNING.name.lower() == RUNNING
    cfg = eval_config()
    dt = 0.5
    horizon, n, goal_step = int(cfg.time_limit / dt) + 2, 5, int(cfg.time_limit / dt / 2)
    reached = np.zeros((horizon, n), dtype=bool)
    causes = ("non_foot_contact", "joint_limit", "joint_acc", "fall")
    flags = {k: np.zeros((horizon, n), dtype=bool) for k in causes}
    reached[goal_step:, [0, 1, 2, 4]] = True  # trials 0, 1, 2, 4 cross the goal line at goal_step
    flags["non_foot_contact"][3, 1] = True  # trial 1: a knee on the edge before the goal
    flags["joint_acc"][goal_step, 2] = True  # trial 2: fails on the very step it reaches the goal
    flags["joint_limit"][5, 4] = flags["fall"][5, 4] = True  # trial 4: two causes on one step
    # trial 3 never reaches the goal: time-out
    final = np.full(n, "", dtype=object)
    for t in range(horizon):
        step = evaluation_outcome(
            flags={k: torch.from_numpy(v[t]) for k, v in flags.items()},
            reached=torch.from_numpy(reached[t]),
            elapsed=torch.full((n,), (t + 1) * dt, dtype=torch.float64),
            time_limit=cfg.time_limit,
        ).numpy()
        for i in np.flatnonzero((step != outcome_enum.RUNNING) & (final == "")):
            final[i] = outcome_enum(int(step[i])).name.lower()
    assert final.tolist() == ["success", "non_foot_contact", "joint_acc", "timeout", "joint_limit"]
    rate = success_rate(final.astype(str))
    assert (rate.successes, rate.trials) == (1, 5)
    assert dict(rate.failures) == {"joint_acc": 1, "joint_limit": 1, "non_foot_contact": 1, "timeout": 1}


def test_failure_causes_split_the_environments_outcomes_into_the_papers_and_fall() -> None:
    """Every failure outcome of the environment is either one of the paper's four causes or, apart, fall."""
    _, _, outcome_enum, _ = environment_modules()
    names = [o.name.lower() for o in outcome_enum]
    failures = [n for n in names if n not in (SUCCESS, RUNNING)]
    assert list(PAPER_FAILURES) == ["non_foot_contact", "joint_limit", "joint_acc", "timeout"]
    assert list(OTHER_FAILURES) == ["fall"]
    assert sorted(failures) == sorted([*PAPER_FAILURES, *OTHER_FAILURES])


def test_evaluation_terrains_are_the_papers() -> None:
    """The environment's evaluation terrains are the paper's seven, with the paper's parameters, and flat
    ground walked forward."""
    eval_config, termination_config, _, _ = environment_modules()
    cfg = eval_config()
    assert sorted(cfg.kinds[:-1]) == sorted(EVAL_TERRAINS) and cfg.kinds[-1] == "flat"
    assert cfg.params["flat"] == {"mode": "forward"}
    assert in_table_order(list(cfg.kinds)) == [*EVAL_TERRAINS, "flat"]
    paper = {
        "gap": 0.4,
        "beam": 0.35,
        "stage": 0.3,
        "stairs_up": 0.13,
        "stairs_down": 0.13,
        "slope_up": 15.0,
        "slope_down": 15.0,
    }
    for kind, value in paper.items():
        # Parameter names belong to the terrain generator; the paper's value must be among them.
        assert any(v == pytest.approx(value) for v in cfg.params[kind].values()), (kind, cfg.params[kind])
    assert termination_config().max_joint_acc > 0


# --- smoothness and rollouts ------------------------------------------------------------------------------


def test_smoothness_pools_step_norms_over_terrains() -> None:
    rng = np.random.default_rng(12)
    tau = {"gap": [rng.normal(size=(7, 26)), rng.normal(size=(3, 26))], "beam": [rng.normal(size=(5, 26))]}
    acc = {k: [10.0 * a for a in v] for k, v in tau.items()}
    result = smoothness(tau, acc)
    norms = np.concatenate([np.sqrt((a**2).sum(axis=1)) for v in tau.values() for a in v])
    assert result.torque.count == 15
    assert result.torque.mean == pytest.approx(norms.mean())
    assert result.torque.std == pytest.approx(norms.std())
    assert result.acceleration.mean == pytest.approx(10 * norms.mean())
    gap = np.concatenate([np.sqrt((a**2).sum(axis=1)) for a in tau["gap"]])
    assert result.torque_per_terrain["gap"].mean == pytest.approx(gap.mean())
    assert step_magnitudes(np.array([[3.0, -4.0]]), "abs").tolist() == [3.0, 4.0]
    assert step_magnitudes(np.array([[3.0, -4.0]]), "norm").tolist() == [5.0]


def make_rollouts(rng: np.random.Generator, n: int = 4, horizon: int = 20) -> TerrainRollouts:
    lengths = rng.integers(5, horizon + 1, size=n)
    lengths[0] = horizon
    pos = rng.normal(size=(n, horizon, 26))
    pos[np.arange(horizon)[None, :] >= lengths[:, None]] = np.nan  # padding is ignored
    return TerrainRollouts(
        0.02,
        rng.choice(["success", "fall", "timeout"], size=n + 3),  # outcomes of all trials, M = n recorded
        lengths,
        pos,
        rng.normal(size=(n, horizon, 26)),
        np.zeros((n, horizon, 26)),
    )


def test_rollouts_round_trip_and_validation(tmp_path) -> None:
    rng = np.random.default_rng(13)
    method = MethodRollouts("Ours", {key: make_rollouts(rng) for key in EVAL_TERRAINS[:2]})
    method.save(tmp_path / "ours.npz")
    loaded = MethodRollouts.load(tmp_path / "ours.npz")
    assert loaded.name == "Ours" and list(loaded.terrains) == ["beam", "gap"]
    for key, original in method.terrains.items():
        again = loaded.terrains[key]
        np.testing.assert_array_equal(again.lengths, original.lengths)
        np.testing.assert_array_equal(again.outcomes, original.outcomes)
        for a, b in zip(again.trials("joint_pos"), original.trials("joint_pos"), strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-6)
    gap = method.terrains["gap"]
    assert gap.diversity_trajectory(25).shape == (25, 26)
    np.testing.assert_array_equal(gap.diversity_trajectory(25)[:20], gap.joint_pos[0])
    with pytest.raises(EvalInputError, match="lengths must be in"):
        TerrainRollouts(
            0.02,
            np.array(["success"]),
            np.array([30]),
            np.zeros((1, 20, 26)),
            np.zeros((1, 20, 26)),
            np.zeros((1, 20, 26)),
        )
    with pytest.raises(EvalInputError, match="torques has shape"):
        TerrainRollouts(
            0.02,
            np.array(["success"]),
            np.array([3]),
            np.zeros((1, 20, 26)),
            np.zeros((1, 20, 25)),
            np.zeros((1, 20, 26)),
        )


def test_reference_motion_round_trip_resamples_to_the_policy_rate(tmp_path) -> None:
    t = np.arange(201) * 0.01
    ramp = np.stack([t, -t], axis=1)
    save_reference(tmp_path / "ref.npz", {"gap": [ramp, ramp[:51]], "beam": [2 * ramp]}, dt=0.01)
    reference = load_reference(tmp_path / "ref.npz", target_dt=0.02)
    assert sorted(reference) == ["beam", "gap"]
    assert [r.shape for r in reference["gap"]] == [(101, 2), (26, 2)]
    np.testing.assert_allclose(reference["beam"][0][:, 0], 2 * 0.02 * np.arange(101), atol=1e-12)


def test_reference_from_a_state_terrain_dataset(tmp_path) -> None:
    """Episodes of the data package's MCAP dataset become per-terrain joint-position trajectories."""
    try:
        from tgmp_train.data.dataset import DatasetWriter, TerrainInfo
    except ImportError as err:
        pytest.skip(f"tgmp_train.data.dataset cannot be imported ({err}); build the bindings")
    rng = np.random.default_rng(14)
    episodes = {"stage": rng.normal(size=(40, 64)), "gap": rng.normal(size=(30, 64))}
    with DatasetWriter(tmp_path / "d.mcap", dt=0.02) as writer:
        for kind, states in episodes.items():
            writer.begin_episode(TerrainInfo(kind, {}, 0))
            writer.add_steps(states, np.zeros((len(states), 9, 7)))
            writer.end_episode()
    reference = load_reference(tmp_path / "d.mcap", target_dt=0.02)
    assert sorted(reference) == ["gap", "stage"]
    for kind, states in episodes.items():
        np.testing.assert_allclose(reference[kind][0], states[:, :26], atol=1e-6)


def test_reference_from_dataset_arrays() -> None:
    class Episodes:
        states = np.arange(10 * 64, dtype=np.float64).reshape(10, 64)
        episode_starts = np.array([0, 4])
        episode_lengths = np.array([4, 6])
        terrains = (type("T", (), {"kind": "beam"})(), type("T", (), {"kind": "beam"})())
        dt = 0.02

    reference = reference_from_dataset(Episodes(), 0.02)
    assert [r.shape for r in reference["beam"]] == [(4, 26), (6, 26)]
    np.testing.assert_array_equal(reference["beam"][1], Episodes.states[4:10, :26])
