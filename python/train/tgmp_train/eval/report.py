"""The evaluation report command: evaluate policies, write the paper's tables and figures.

Usage::

    python -m tgmp_train.eval.report --policies ours.onnx amp.onnx --names Ours AMP \
        --reference state_terrain_dataset.mcap --trials 256 --output-dir eval_report

Each entry of ``--policies`` is an exported ``.onnx`` file (run by the runtime's tract inference, or
onnxruntime), a ``.pt`` checkpoint of the training runner, or an ``.npz`` of recorded rollouts (from an
earlier run's ``rollouts/``, evaluated again without simulation). Policies run in the MuJoCo environment's
evaluation mode on the seven evaluation terrains and on flat ground. The output directory receives
``report.md`` (the success-rate table in the layout of the paper's table, rows = methods, columns = the
seven terrains, then the intervals, the failure causes, the flat-ground success rate apart, and the
naturalness, diversity and smoothness tables over all terrains, flat included), ``results.json``, the PNG
figures ``success_rates.png``, ``mmd.png``, ``tsne.png``, ``smoothness.png``, and ``rollouts/<method>.npz``.
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import numpy.typing as npt
import tyro

from tgmp_train.eval.diversity import DiversityResult, subsample_labelled, tsne_embedding
from tgmp_train.eval.errors import EvalError, EvalInputError, PolicySourceError
from tgmp_train.eval.metrics import MethodReport, MetricsConfig, evaluate_rollouts, reference_diversity
from tgmp_train.eval.plots import TsnePanel, plot_mmd, plot_smoothness, plot_success_rates, plot_tsne
from tgmp_train.eval.policies import load_policy
from tgmp_train.eval.rollouts import MethodRollouts, load_reference
from tgmp_train.eval.success import OTHER_FAILURES, PAPER_FAILURES
from tgmp_train.eval.tables import (
    diversity_table,
    failure_table,
    interval_table,
    mmd_table,
    smoothness_table,
    success_table,
)
from tgmp_train.eval.terrains import ALL_TERRAINS, column_title, in_success_table, in_table_order

#: Largest difference tolerated between a policy's contract and the environment (s, scale, rad).
_CONTRACT_TOLERANCE: float = 1e-6
#: Report file names inside the output directory.
REPORT_MD: str = "report.md"
RESULTS_JSON: str = "results.json"
FIGURES: Mapping[str, str] = {
    "success": "success_rates.png",
    "mmd": "mmd.png",
    "tsne": "tsne.png",
    "smoothness": "smoothness.png",
}


@dataclass
class ReportConfig:
    """Evaluate one or more policies and write the paper's tables and figures."""

    policies: tuple[Path, ...]
    """Policies to evaluate: ``.onnx`` exports, ``.pt`` checkpoints, or ``.npz`` recorded rollouts."""
    names: tuple[str, ...] = ()
    """Method names (table rows), one per policy; the file stems when empty."""
    trials: int = 256
    """Trials per terrain (the paper's rates are multiples of 1/256)."""
    record_trials: int = 16
    """Trials per terrain whose joint positions, torques and accelerations are kept for the metrics."""
    output_dir: Path = Path("eval_report")
    """Directory of the report, figures and recorded rollouts."""
    reference: Path | None = None
    """Motion data per terrain: a state-terrain dataset (``.mcap``) or an ``.npz`` of ``save_reference``;
    without it no naturalness metric."""
    env_config: Path | None = None
    """Environment settings (``.toml`` or ``.json``, nested as ``EnvConfig``: e.g. the evaluation time limit,
    which randomisations apply); unknown keys are errors. ``num_envs``, ``env_seed`` and ``domain_rand``
    below override it."""
    num_envs: int = 56
    """Robots simulated together (spread evenly over the eight evaluation tiles, the seven terrains of the
    paper's table and flat ground: use a multiple of 8)."""
    env_seed: int = 0
    """Seed of the environment."""
    domain_rand: bool = False
    """Evaluate with the environment's domain randomisation (masses, friction, delays, pushes, noise)."""
    onnx_backend: Literal["tract", "onnxruntime"] = "tract"
    """ONNX inference: the runtime's tract (``tgmp.Policy``) or onnxruntime."""
    device: str = "cpu"
    """Torch device of checkpoint policies."""
    progress: bool = True
    """Show a progress bar over trials."""
    metrics: MetricsConfig = field(default_factory=MetricsConfig)
    """How the metrics are computed."""


@dataclass(frozen=True)
class ReportFiles:
    """What :func:`write_report` wrote.

    Attributes:
        markdown: ``report.md``.
        results: ``results.json``.
        figures: Figure key (``success``, ``mmd``, ``tsne``, ``smoothness``) -> PNG path, for the figures
            that had data.
    """

    markdown: Path
    results: Path
    figures: Mapping[str, Path]


def _tsne_panels(
    reports: Sequence[MethodReport], motion: DiversityResult | None, metrics: MetricsConfig
) -> list[TsnePanel]:
    rng = np.random.default_rng(metrics.seed)
    sources: list[tuple[str, DiversityResult]] = [(r.name, r.diversity) for r in reports if r.diversity]
    if motion is not None:
        sources.append(("Motion data", motion))
    panels = []
    for title, result in sources:
        points, labels = subsample_labelled(
            result.features, result.labels, metrics.tsne_points_per_terrain, rng
        )
        if points.shape[0] < 4:
            continue
        embedding = tsne_embedding(
            points, metrics.seed, metrics.tsne_perplexity, metrics.tsne_iterations, metrics.tsne_threads
        )
        panels.append(TsnePanel(title, embedding, labels, result.silhouette))
    return panels


def _protocol(metrics: MetricsConfig, terrains: Sequence[str], trials: Sequence[int]) -> list[str]:
    """How the numbers of the report were obtained, one line per metric."""
    per_step = "Euclidean norm over the 26 joints" if metrics.smoothness_reduction == "norm" else "|value|"
    table, other = in_success_table(terrains)
    other_text = (
        f"; also {', '.join(column_title(t) for t in other)}, walked forward at the evaluation speed: a "
        "terrain of the naturalness, diversity and smoothness metrics (the paper computes them over all "
        "terrains, flat-ground walking included), not a column of the paper's success-rate table, its "
        "success rate reported apart"
        if other
        else ""
    )
    return [
        f"Terrains of the success-rate table: {', '.join(column_title(t) for t in table)}{other_text} "
        "(8 m x 8 m evaluation tiles).",
        f"Trials per terrain: {', '.join(map(str, trials))}. A trial succeeds when the robot crosses the "
        "tile within the time limit; it fails on the paper's causes, a non-foot contact, a joint past its "
        "limits, an excessive joint acceleration or the time-out (the environment's evaluation mode). The "
        "environment also ends a trial on a fall (base too low or too tilted), which is not a failure "
        "cause of the paper: falls are counted apart.",
        f"Success-rate intervals: {100 * metrics.confidence:.0f} % Wilson score intervals.",
        f"Naturalness: for each terrain, MMD between random {metrics.clip_length}-frame joint-position "
        f"clips of the policy and of that terrain's motion data, up to {metrics.num_clips} clips each; "
        "Gaussian RBF kernel, bandwidth = median pairwise distance of the terrain's motion-data clips "
        f"(median heuristic), {metrics.mmd_estimator} MMD^2 estimator, MMD = sqrt(max(MMD^2, 0)); the "
        "paper's single figure is the mean of the per-terrain MMDs over the terrains with motion data.",
        f"Diversity: {metrics.diversity_steps} joint-position frames per terrain, all terrains (recorded "
        f"trials, longest first), PCA to {metrics.pca_components} dimensions fitted per method, silhouette "
        f"score by terrain label (Euclidean); t-SNE of up to {metrics.tsne_points_per_terrain} frames per "
        "terrain.",
        f"Smoothness: per policy step the {per_step} of the joint torques and accelerations; mean and "
        "standard deviation over all recorded steps of all terrains.",
    ]


def write_report(
    reports: Sequence[MethodReport],
    output_dir: Path,
    metrics: MetricsConfig,
    motion: DiversityResult | None = None,
    notes: Sequence[str] = (),
) -> ReportFiles:
    """Writes ``report.md``, ``results.json`` and the figures.

    Args:
        reports: One report per method, in row order.
        output_dir: Destination directory (created).
        metrics: The metric settings (stated in the report).
        motion: The motion data's own diversity result, for the diversity table and the t-SNE figure.
        notes: Lines about how the rollouts were produced (stated in the report).

    Returns:
        The files written.

    Raises:
        EvalInputError: No report.
    """
    if not reports:
        raise EvalInputError("no method to report")
    output_dir.mkdir(parents=True, exist_ok=True)
    terrains = in_table_order(list(dict.fromkeys(t for r in reports for t in r.success)))
    table, other = in_success_table(terrains)
    figures: dict[str, Path] = {}
    if table:
        figures["success"] = plot_success_rates(
            {r.name: r.success for r in reports}, table, output_dir / FIGURES["success"]
        )
    if all(r.mmd for r in reports):
        figures["mmd"] = plot_mmd({r.name: r.mmd for r in reports}, terrains, output_dir / FIGURES["mmd"])
    panels = _tsne_panels(reports, motion, metrics)
    if panels:
        figures["tsne"] = plot_tsne(panels, terrains, output_dir / FIGURES["tsne"])
    if all(r.smoothness is not None for r in reports):
        figures["smoothness"] = plot_smoothness(
            {r.name: r.smoothness for r in reports if r.smoothness is not None},
            terrains,
            output_dir / FIGURES["smoothness"],
        )
    confidence = 100 * metrics.confidence
    trials = sorted({s.trials for r in reports for s in r.success.values()})
    sections = [
        "# Evaluation report",
        "## Protocol",
        "\n".join(f"- {line}" for line in [*_protocol(metrics, terrains, trials), *notes]),
        "## Success rate (%)",
        success_table(reports, table) if table else "No terrain of the paper's table evaluated.",
        f"### With {confidence:.0f} % Wilson intervals (successes / trials)",
        interval_table(reports, table),
        "### Failed trials by cause",
        failure_table(reports, table),
    ]
    if other:
        sections += [
            "## Success rate outside the paper's table: "
            + ", ".join(column_title(t) for t in other)
            + f" (%, {confidence:.0f} % Wilson intervals; not in the paper)",
            "Walked forward across their tiles at the evaluation speed like the table's terrains, these "
            "trials exist for the naturalness, diversity and smoothness metrics; the paper reports no "
            "success rate for them.",
            interval_table(reports, other),
            failure_table(reports, other),
        ]
    sections += [
        "## Naturalness: MMD to the motion data (lower is closer)",
        mmd_table(reports, terrains) if any(r.mmd for r in reports) else "No motion data given: skipped.",
        "## Diversity: silhouette score by terrain (PCA features)",
        diversity_table(reports, motion),
        "## Smoothness: joint torques and accelerations, all terrains",
        smoothness_table(reports),
        "## Figures",
        "\n".join(f"![{key}]({path.name})" for key, path in figures.items()),
    ]
    markdown = output_dir / REPORT_MD
    markdown.write_text("\n\n".join(sections) + "\n")
    results = output_dir / RESULTS_JSON
    results.write_text(
        json.dumps(
            {
                "metrics": asdict(metrics),
                "notes": list(notes),
                "success_table_terrains": table,
                "other_terrains": other,
                "failure_causes": {"paper": list(PAPER_FAILURES), "not_in_paper": list(OTHER_FAILURES)},
                "methods": [r.to_dict() for r in reports],
                "motion_data_silhouette": None if motion is None else motion.silhouette,
            },
            indent=2,
        )
    )
    return ReportFiles(markdown, results, figures)


def _method_names(cfg: ReportConfig) -> list[str]:
    if cfg.names and len(cfg.names) != len(cfg.policies):
        raise EvalInputError(f"{len(cfg.names)} names for {len(cfg.policies)} policies")
    names = list(cfg.names) if cfg.names else [p.stem for p in cfg.policies]
    if len(set(names)) != len(names):
        raise EvalInputError(f"method names must be distinct, got {names}")
    return names


def _file_name(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("_") or "method"


def _make_env(cfg: ReportConfig) -> tuple[Any, list[str]]:
    """The environment in evaluation mode (``KuavoEvaluationEnv``) and a line describing it."""
    try:
        from tgmp_train.envs.config import EnvConfig
        from tgmp_train.envs.kuavo_env import KuavoEnv
        from tgmp_train.eval.trials import KuavoEvaluationEnv
    except ImportError as err:
        raise EvalError(
            f"the MuJoCo environment is not available ({err}); evaluate recorded .npz rollouts"
        ) from err
    env_cfg = EnvConfig() if cfg.env_config is None else EnvConfig.from_dict(_read_mapping(cfg.env_config))
    env_cfg.num_envs = cfg.num_envs
    env_cfg.seed = cfg.env_seed
    env_cfg.domain_rand.enabled = cfg.domain_rand
    env = KuavoEnv(env_cfg, evaluation=True, device=cfg.device)
    notes = [
        f"Environment: MuJoCo KuavoEnv, evaluation mode, {cfg.num_envs} robots, policy step {env.dt:.3f} s, "
        f"time limit {env_cfg.evaluation.time_limit:.1f} s, "
        f"forward command {env_cfg.evaluation.forward_speed} m/s, "
        f"domain randomisation {'on' if cfg.domain_rand else 'off'}, seed {cfg.env_seed}"
        + ("" if cfg.env_config is None else f", settings from {cfg.env_config}")
        + ".",
    ]
    ev = env_cfg.evaluation
    notes.append(
        "Trials start from randomised poses on each tile's start platform "
        f"(+-{ev.start_jitter_longitudinal} m along and +-{ev.start_jitter_lateral} m across the heading, "
        f"yaw +-{ev.start_jitter_yaw} rad, "
        f"joints +-{ev.start_joint_noise} rad around q0), seeded by the environment seed."
    )
    return KuavoEvaluationEnv(env), notes


def _read_mapping(path: Path) -> dict[str, Any]:
    """A settings file as nested mappings (``.toml`` or ``.json``)."""
    try:
        if path.suffix == ".toml":
            import tomllib

            return tomllib.loads(path.read_text())
        if path.suffix == ".json":
            return json.loads(path.read_text())
    except (OSError, ValueError) as err:
        raise EvalInputError(f"{path}: unreadable settings file ({err})") from err
    raise EvalInputError(f"{path}: settings must be a .toml or .json file")


def _check_contract(path: Path, env: Any) -> None:
    """Refuses an ONNX policy whose contract disagrees with the environment it is about to run in.

    Checks the control period, the action scale, the default pose (the quantities that change what an
    action means) and the gait clock's period (what the policy reads as its phase); the runtime checks
    the full contract.
    """
    if path.suffix != ".onnx":
        return
    import tgmp

    from tgmp_train.export import read_contract

    try:
        contract = read_contract(path)
    except tgmp.ContractError as err:
        raise PolicySourceError(f"{path}: {err}") from err
    inner = getattr(env, "env", env)
    checks = [("policy_dt", contract.policy_dt, getattr(env, "dt", None))]
    checks.append(("action_scale", contract.action_scale, getattr(inner, "action_scale", None)))
    checks.append(("q0", contract.q0, getattr(inner, "q0", None)))
    env_cfg = getattr(inner, "cfg", None)
    checks.append(
        ("gait_period_steps", contract.gait_period_steps, getattr(env_cfg, "gait_period_steps", None))
    )
    for name, ours, theirs in checks:
        if theirs is not None and not np.allclose(ours, theirs, rtol=0.0, atol=_CONTRACT_TOLERANCE):
            raise PolicySourceError(f"{path}: contract {name} = {ours}, the environment uses {theirs}")


def run_report(cfg: ReportConfig) -> ReportFiles:
    """Evaluates every policy of the config and writes the report.

    Args:
        cfg: The command's configuration.

    Returns:
        The files written.
    """
    names = _method_names(cfg)
    metrics = cfg.metrics
    env: Any = None
    notes: list[str] = []
    reference: dict[str, list[npt.NDArray[np.float64]]] | None = None
    rollouts_dir = cfg.output_dir / "rollouts"
    all_rollouts: list[MethodRollouts] = []
    try:
        for name, path in zip(names, cfg.policies, strict=True):
            if path.suffix == ".npz":
                loaded = MethodRollouts.load(path)
                all_rollouts.append(MethodRollouts(name, loaded.terrains))
                notes.append(f"{name}: recorded rollouts read from {path}.")
                continue
            policy = load_policy(path, cfg.onnx_backend, cfg.device)
            if env is None:
                env, env_notes = _make_env(cfg)
                notes.extend(env_notes)
            _check_contract(path, env)
            from tgmp_train.eval.trials import run_trials

            record = min(cfg.record_trials, cfg.trials)
            terrains = run_trials(env, policy, cfg.trials, record, ALL_TERRAINS, cfg.progress, name)
            method = MethodRollouts(name, terrains)
            rollouts_dir.mkdir(parents=True, exist_ok=True)
            method.save(rollouts_dir / f"{_file_name(name)}.npz")
            all_rollouts.append(method)
            kind = f"ONNX, {cfg.onnx_backend}" if path.suffix == ".onnx" else "checkpoint"
            notes.append(f"{name}: {path} ({kind}).")
    finally:
        if env is not None:
            env.close()
    dts = {r.dt for m in all_rollouts for r in m.terrains.values()}
    if cfg.reference is not None:
        if len(dts) != 1:
            raise EvalInputError(
                f"the methods' policy steps differ ({sorted(dts)}): one reference rate needed"
            )
        reference = load_reference(cfg.reference, dts.pop())
        notes.append(
            f"Motion data: {cfg.reference} ({', '.join(f'{k}: {len(v)}' for k, v in reference.items())})."
        )
    reports = [evaluate_rollouts(m, reference, metrics) for m in all_rollouts]
    motion = None if reference is None else reference_diversity(reference, metrics)
    return write_report(reports, cfg.output_dir, metrics, motion, notes)


def main(argv: Sequence[str] | None = None) -> ReportFiles:
    """Command-line entry point (``python -m tgmp_train.eval.report``).

    Args:
        argv: Arguments (``sys.argv[1:]`` when None).

    Returns:
        The files written.
    """
    return execute(tyro.cli(ReportConfig, args=argv))


def execute(cfg: ReportConfig) -> ReportFiles:
    """``tgmp-train eval``: evaluates, writes the report, prints where it went."""
    files = run_report(cfg)
    print(f"wrote {files.markdown}, {files.results} and {len(files.figures)} figures")
    return files


if __name__ == "__main__":
    main()
