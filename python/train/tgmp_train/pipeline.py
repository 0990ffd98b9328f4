"""``tgmp-train pipeline``: the paper end to end, stage by stage, resumable.

    tgmp-train pipeline --config small            # a shipped config (tgmp_train/pipelines/small.toml)
    tgmp-train pipeline --config my_run.toml --output-dir ~/runs/my_run

The stages, in order (each one the existing subcommand's code, fed the previous stages' outputs):

- ``motions``: BVH clips retargeted to the robot (``retarget``); robot motion files pass through.
- ``expert/<terrain>``: a privileged AMP expert per terrain (``train-expert``), with the paper's
  terrain constraints (CoM regulation on stairs and slopes, arm balance on gaps and beams).
- ``dataset/<terrain>``: the expert's rollouts (``collect``), ``<terrain>.mcap``.
- ``prior``: the T-GMP CVAE on every terrain's dataset (``train-prior``), its held-out figures.
- ``policy/<method>``: the unified policy and the baselines/ablations of the config (``train-policy``).
- ``export/<method>``: each policy as ONNX with its contract and a manifest (``export``).
- ``evaluation``: the paper's tables and figures (``eval``) against the expert datasets.

Every stage directory holds ``stage.json``: the hash of the stage's resolved configuration and of
each input file, its status, wall time and outputs. A stage whose manifest says ``done`` with the
same hashes is skipped; one that was cut off (``running``) is resumed (the training stages from
their newest checkpoint, the others rerun); one whose configuration or inputs changed is moved aside
to ``<stage>.superseded-<n>`` (nothing recorded is deleted) and run again.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import logging
import shutil
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import tomllib

from tgmp_train.configs import CollectConfig, ExportConfig, Method, TrainExpertConfig, TrainPolicyConfig
from tgmp_train.envs.config import EnvConfig, from_dict
from tgmp_train.runners.on_policy import latest_checkpoint, runs_root

logger = logging.getLogger("tgmp_train")

#: Pipeline configs shipped with the package.
PIPELINES_DIR = Path(__file__).resolve().parent / "pipelines"

#: Terrains on which the paper's appendix adds CoM regulation to the expert's reward.
COM_TERRAINS = frozenset({"stairs_up", "stairs_down", "slope_up", "slope_down"})
#: Terrains on which it adds arm balance.
ARM_BALANCE_TERRAINS = frozenset({"gap", "beam"})

#: Suffixes of robot motion files, which need no retargeting.
ROBOT_MOTION_SUFFIXES = (".pkl", ".csv")


class PipelineConfigError(ValueError):
    """A pipeline config that cannot run (the message names the file and the problem)."""


@dataclass
class PipelineConfig:
    """One pipeline run: which terrains, motions and methods, and each stage's settings.

    The stage tables (``expert``, ``collect``, ``prior``, ``policy``, ``evaluation``) hold fields of
    the stage's own config (``TrainExpertConfig``, ``CollectConfig``, ``PriorConfig``,
    ``TrainPolicyConfig``, ``ReportConfig``), nested as in those classes; the pipeline sets the
    fields that connect the stages (terrains, motions, checkpoints, datasets, run directories).
    """

    name: str = "pipeline"
    """Name of the run (its default output directory is ``$TGMP_RUNS/pipeline/<name>``)."""
    terrains: tuple[str, ...] = ("flat",)
    """Terrain kinds: one expert and one dataset each; the unified policy trains on all of them."""
    methods: tuple[Method, ...] = ("ours", "amp", "baseline-rl")
    """Policies trained on the datasets and the prior, all with the same ``policy`` settings."""
    motions: tuple[Path, ...] = ()
    """Human (BVH) or robot (GMR ``.pkl``, Leju ``.csv``) motion every expert imitates."""
    terrain_motions: dict[str, tuple[Path, ...]] = field(default_factory=dict)
    """Per-terrain motion that replaces ``motions`` for that terrain's expert (terrain mocap)."""
    init_from: Path | None = None
    """A policy checkpoint (or run directory) every expert starts from (``RunnerConfig.init_from``)."""
    retarget: dict[str, Any] = field(default_factory=dict)
    """``RetargetArgs`` fields for the BVH clips (``scale``, ``up_axis``, ``config``)."""
    expert: dict[str, Any] = field(default_factory=dict)
    """``TrainExpertConfig`` fields for every expert."""
    collect: dict[str, Any] = field(default_factory=dict)
    """``CollectConfig`` fields for every terrain's collection."""
    prior: dict[str, Any] = field(default_factory=dict)
    """``PriorConfig`` fields."""
    policy: dict[str, Any] = field(default_factory=dict)
    """``TrainPolicyConfig`` fields for every method."""
    evaluation: dict[str, Any] = field(default_factory=dict)
    """``ReportConfig`` fields."""


@dataclass
class PipelineArgs:
    """``tgmp-train pipeline``: run (or continue) a pipeline config to its evaluation report."""

    config: str
    """A pipeline TOML file, or the name of a shipped one (``paper``, ``small``)."""
    output_dir: Path | None = None
    """Where the stages go; ``$TGMP_RUNS/pipeline/<name>`` when omitted."""
    stop_after: str | None = None
    """Stop after the stage of this name (e.g. ``prior``), or after the first stage of this group
    (``expert``, ``dataset``, ``policy``, ``export``)."""


@dataclass
class StageResult:
    """What one stage did: ``ran``, ``resumed`` or ``skipped``, its wall time and outputs."""

    name: str
    status: str
    wall_time_s: float
    outputs: list[str]


def resolve_config_path(name: str) -> Path:
    """A pipeline config file: ``name`` itself, or a shipped config of that name.

    Raises:
        FileNotFoundError: Neither exists (lists the shipped configs).
    """
    path = Path(name)
    if path.is_file():
        return path
    shipped = PIPELINES_DIR / f"{name}.toml"
    if shipped.is_file():
        return shipped
    names = sorted(p.stem for p in PIPELINES_DIR.glob("*.toml"))
    raise FileNotFoundError(
        f"pipeline config {name!r}: no such file, and no shipped config of that name ({names})"
    )


def load_pipeline_config(path: Path) -> PipelineConfig:
    """Reads and checks a pipeline TOML; relative paths in it are relative to the file.

    Raises:
        PipelineConfigError: Not TOML, an unknown key, no terrain or method, a motion file that
            does not exist, or a stage table its stage's config refuses (each names the problem).
    """
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as err:
        raise PipelineConfigError(f"{path}: not valid TOML: {err}") from err
    try:
        cfg = from_dict(PipelineConfig, data)
    except (ValueError, TypeError) as err:
        raise PipelineConfigError(f"{path}: {err}") from err
    base = path.resolve().parent

    def resolved(p: str | Path) -> Path:
        return (base / Path(p).expanduser()).resolve()

    cfg.motions = tuple(resolved(p) for p in cfg.motions)
    cfg.terrain_motions = {k: tuple(resolved(p) for p in v) for k, v in cfg.terrain_motions.items()}
    if cfg.init_from is not None:
        cfg.init_from = resolved(cfg.init_from)
    if not cfg.terrains:
        raise PipelineConfigError(f"{path}: `terrains` is empty")
    if not cfg.methods:
        raise PipelineConfigError(f"{path}: `methods` is empty")
    known = EnvConfig().terrain.levels
    for kind in (*cfg.terrains, *cfg.terrain_motions):
        if kind not in known:
            raise PipelineConfigError(f"{path}: unknown terrain {kind!r}; known: {sorted(known)}")
    for kind in cfg.terrains:
        motions = cfg.terrain_motions.get(kind, cfg.motions)
        if not motions:
            raise PipelineConfigError(f"{path}: no motion for the {kind!r} expert (set `motions`)")
        for m in motions:
            if not m.is_file():
                raise PipelineConfigError(f"{path}: motion file {m} does not exist")
    if cfg.init_from is not None and not cfg.init_from.exists():
        raise PipelineConfigError(f"{path}: init_from {cfg.init_from} does not exist")
    _retarget_args(cfg, Path("-"), str(path))
    for kind in cfg.terrains:
        _expert_config(cfg, kind, (), str(path))
    _collect_config(cfg, "flat", Path("-"), str(path))
    _prior_config(cfg, (), str(path))
    for method in cfg.methods:
        _policy_config(cfg, method, None, (), str(path))
    _report_config(cfg, (), (), None, str(path))
    return cfg


#: Nested fields the pipeline sets itself, by stage table.
CONNECTED_NESTED: dict[str, tuple[str, ...]] = {
    "expert": ("runner.log_dir", "runner.resume", "runner.init_from"),
    "policy": ("runner.log_dir", "runner.resume", "env.terrain.kinds"),
    "prior": ("run_dir", "resume"),
    "evaluation": ("output_dir", "reference"),
}


def _check_nested(table: Mapping[str, Any], name: str, where: str) -> None:
    for dotted in CONNECTED_NESTED.get(name, ()):
        node: Any = table
        for part in dotted.split("."):
            node = node.get(part) if isinstance(node, Mapping) else None
        if node is not None:
            raise PipelineConfigError(f"{where}: [{name}] sets {dotted}, which the pipeline sets")


def _build(cls: type, table: Mapping[str, Any], where: str, **connected: Any) -> Any:
    """``cls`` from a stage table plus the top-level fields the pipeline connects.

    Raises:
        PipelineConfigError: The table sets a field the pipeline connects, or one ``cls`` lacks.
    """
    clash = sorted(set(table) & set(connected))
    if clash:
        raise PipelineConfigError(f"{where}: {clash} are set by the pipeline, not by the config")
    try:
        return from_dict(cls, {**table, **connected})
    except (ValueError, TypeError) as err:
        raise PipelineConfigError(f"{where}: {err}") from err


def file_hash(path: Path) -> str:
    """SHA-256 of a file's bytes."""
    digest = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def config_hash(cfg: Any, root: Path) -> str:
    """SHA-256 of a dataclass config's canonical JSON, paths under ``root`` written relative to it
    (so an output directory that is moved or copied keeps its stages done)."""
    text = json.dumps(dataclasses.asdict(cfg), sort_keys=True, default=str)
    return hashlib.sha256(text.replace(f"{root}/", "<output>/").encode()).hexdigest()


def _portable(path: Path, root: Path) -> str:
    return f"<output>/{path.relative_to(root)}" if path.is_relative_to(root) else str(path)


@dataclass
class Stage:
    """One step of the pipeline: its name, its resolved config, its input files, and how to run it.

    ``run(directory, resume)`` does the work into ``directory`` and returns the output files;
    ``resume`` is True when an earlier attempt with the same config and inputs was cut off.
    """

    name: str
    config: Any
    inputs: tuple[Path, ...]
    run: Callable[[Path, bool], list[Path]]


class Pipeline:
    """Runs the stages of a `PipelineConfig` into one output directory.

    Args:
        cfg: The pipeline config (paths resolved, as `load_pipeline_config` returns it).
        output_dir: Where every stage's directory goes.
    """

    def __init__(self, cfg: PipelineConfig, output_dir: Path) -> None:
        self.cfg = cfg
        self.root = output_dir.expanduser().resolve()
        self.results: list[StageResult] = []

    def stage_dir(self, name: str) -> Path:
        """The directory of stage ``name`` (``expert/stairs_up`` -> ``<root>/expert/stairs_up``)."""
        return self.root / name

    def execute(self, stage: Stage) -> list[Path]:
        """Runs one stage unless its manifest says it is done with the same config and inputs.

        Returns:
            The stage's output files.
        """
        directory = self.stage_dir(stage.name)
        manifest_path = directory / "stage.json"
        key = {
            "config": config_hash(stage.config, self.root),
            "inputs": {_portable(p, self.root): file_hash(p) for p in stage.inputs},
        }
        resume = False
        if manifest_path.is_file():
            manifest = json.loads(manifest_path.read_text())
            if manifest.get("key") == key:
                outputs = [directory / o for o in manifest.get("outputs", [])]
                if manifest.get("status") == "done" and all(o.exists() for o in outputs):
                    self._report(stage.name, "skipped", 0.0, outputs)
                    return outputs
                resume = True
            else:
                self._supersede(directory, "its configuration or inputs changed")
        elif directory.exists() and any(directory.iterdir()):
            self._supersede(directory, "it holds files without a stage manifest")
        directory.mkdir(parents=True, exist_ok=True)
        logger.info("[%d] %s: %s", len(self.results) + 1, stage.name, "resuming" if resume else "running")
        started = time.monotonic()
        self._write_manifest(manifest_path, key, "running", stage.config, [], 0.0)
        outputs = stage.run(directory, resume)
        wall = time.monotonic() - started
        self._write_manifest(manifest_path, key, "done", stage.config, outputs, wall)
        self._report(stage.name, "resumed" if resume else "ran", wall, outputs)
        return outputs

    def stage_names(self) -> list[str]:
        """Every stage of this config, in order."""
        cfg = self.cfg
        return [
            "motions",
            *(f"expert/{k}" for k in cfg.terrains),
            *(f"dataset/{k}" for k in cfg.terrains),
            "prior",
            *(f"policy/{m}" for m in cfg.methods),
            *(f"export/{m}" for m in cfg.methods),
            "evaluation",
        ]

    def run(self, stop_after: str | None = None) -> list[StageResult]:
        """Runs (or skips, or resumes) every stage in order.

        Args:
            stop_after: A stage name or a group (``expert``, ``dataset``, ``policy``, ``export``):
                stop once it is done.

        Returns:
            What each stage did.

        Raises:
            PipelineConfigError: ``stop_after`` names no stage or group.
        """
        names = self.stage_names()
        groups = {n.split("/")[0] for n in names}
        if stop_after is not None and stop_after not in names and stop_after not in groups:
            raise PipelineConfigError(f"--stop-after {stop_after!r}: no such stage or group; stages: {names}")
        last = stop_after
        if stop_after in groups and stop_after not in names:
            last = [n for n in names if n.split("/")[0] == stop_after][-1]
        self.root.mkdir(parents=True, exist_ok=True)
        try:
            self._run_all(last)
        except _Stopped:
            logger.info("stopped after %s", last)
        self._write_summary()
        return self.results

    def _run_all(self, last: str | None) -> None:
        cfg = self.cfg

        def step(stage: Stage) -> list[Path]:
            outputs = self.execute(stage)
            if stage.name == last:
                raise _Stopped
            return outputs

        motions = self._motions_stage()
        retargeted = dict(zip(motions.inputs, step(motions), strict=True))
        experts = {}
        for kind in cfg.terrains:
            own = tuple(retargeted[m] for m in cfg.terrain_motions.get(kind, cfg.motions))
            experts[kind] = step(self._expert_stage(kind, own))[0]
        datasets = tuple(step(self._dataset_stage(kind, experts[kind]))[0] for kind in cfg.terrains)
        prior = step(self._prior_stage(datasets))[0]
        checkpoints = {m: step(self._policy_stage(m, prior, datasets))[0] for m in cfg.methods}
        exports = tuple(step(self._export_stage(m, checkpoints[m]))[0] for m in cfg.methods)
        step(self._evaluation_stage(exports, datasets))

    def _motions_stage(self) -> Stage:
        cfg = self.cfg
        files = tuple(dict.fromkeys([*cfg.motions, *(m for ms in cfg.terrain_motions.values() for m in ms)]))
        stems = [f.stem for f in files]
        clash = sorted({s for s in stems if stems.count(s) > 1})
        if clash:
            raise PipelineConfigError(f"motion files share a name ({clash}): give them distinct file names")

        def run(directory: Path, resume: bool) -> list[Path]:
            from tgmp_train.data.retarget import retarget_file

            outputs = []
            for f in files:
                if f.suffix.lower() in ROBOT_MOTION_SUFFIXES:
                    out = directory / f.name
                    shutil.copyfile(f, out)
                else:
                    args = _retarget_args(cfg, f, "pipeline")
                    args.output = directory / f"{f.stem}.pkl"
                    retarget_file(args)
                    out = args.output
                outputs.append(out)
            return outputs

        return Stage("motions", MotionsStage(files, cfg.retarget), files, run)

    def _expert_stage(self, kind: str, motions: tuple[Path, ...]) -> Stage:
        expert = _expert_config(self.cfg, kind, motions, "pipeline")
        init = self.cfg.init_from
        if init is not None and init.is_dir():
            init = _newest(init)

        expert.runner.init_from = init

        def run(directory: Path, resume: bool) -> list[Path]:
            from tgmp_train.runners import train

            return _train_in(expert, directory, train.build_expert_runner)

        return Stage(f"expert/{kind}", expert, (*motions, *((init,) if init else ())), run)

    def _dataset_stage(self, kind: str, expert: Path) -> Stage:
        collect = _collect_config(self.cfg, kind, expert, "pipeline")

        def run(directory: Path, resume: bool) -> list[Path]:
            from tgmp_train.runners import train

            c = copy.deepcopy(collect)
            final = directory / collect.output
            c.output = final.with_name(final.name + ".partial")
            steps = train.collect(c)
            c.output.replace(final)
            logger.info("dataset %s: %d steps (%.1f min)", kind, steps, steps * _policy_dt(c.env) / 60.0)
            return [final]

        return Stage(f"dataset/{kind}", collect, (expert,), run)

    def _prior_stage(self, datasets: tuple[Path, ...]) -> Stage:
        prior = _prior_config(self.cfg, datasets, "pipeline")

        def run(directory: Path, resume: bool) -> list[Path]:
            from tgmp_train.runners.prior import PriorRunner

            c = copy.deepcopy(prior)
            c.run_dir = directory
            c.resume = latest_checkpoint(directory)
            result = PriorRunner(c).learn()
            held_out = directory / "held_out.json"
            held_out.write_text(json.dumps(result["final"], indent=2) + "\n")
            return [Path(result["checkpoint"]), held_out]

        return Stage("prior", prior, datasets, run)

    def _policy_stage(self, method: str, prior: Path, datasets: tuple[Path, ...]) -> Stage:
        policy = _policy_config(self.cfg, method, prior, datasets, "pipeline")
        inputs = (*((policy.prior,) if policy.prior else ()), *policy.datasets)

        def run(directory: Path, resume: bool) -> list[Path]:
            from tgmp_train.runners import train

            return _train_in(policy, directory, train.build_policy_runner)

        return Stage(f"policy/{method}", policy, inputs, run)

    def _export_stage(self, method: str, checkpoint: Path) -> Stage:
        export = ExportConfig(checkpoint=checkpoint, output=Path(f"{method}.onnx"))

        def run(directory: Path, resume: bool) -> list[Path]:
            from tgmp_train.export import export_onnx, verify_export
            from tgmp_train.runners import train

            actor_critic, state = train.load_actor_critic(checkpoint)
            onnx = directory / export.output
            export_onnx(actor_critic, state["policy_contract"], onnx)
            verification = verify_export(actor_critic, onnx)
            run_manifest = json.loads((checkpoint.parent / "manifest.json").read_text())
            manifest = directory / f"{method}.json"
            payload = {
                "method": method,
                "checkpoint": checkpoint.name,
                "env_steps": run_manifest.get("env_steps"),
                "wall_time_s": run_manifest.get("wall_time_s"),
                "git_commit": run_manifest.get("git_commit"),
                "metrics": run_manifest.get("metrics"),
                "verification": verification,
                "config": run_manifest.get("config"),
            }
            manifest.write_text(json.dumps(payload, indent=2, default=str) + "\n")
            return [onnx, manifest]

        return Stage(f"export/{method}", export, (checkpoint,), run)

    def _evaluation_stage(self, exports: tuple[Path, ...], datasets: tuple[Path, ...]) -> Stage:
        names = tuple(METHOD_NAMES.get(m, m) for m in self.cfg.methods)
        report = _report_config(self.cfg, exports, names, None, "pipeline")

        def run(directory: Path, resume: bool) -> list[Path]:
            from tgmp_train.data.dataset import StateTerrainDataset
            from tgmp_train.eval.report import run_report
            from tgmp_train.eval.rollouts import reference_from_dataset, save_reference

            loaded = [StateTerrainDataset.load(path) for path in datasets]
            dt = float(loaded[0].dt)  # the report resamples the reference to its rollouts' step
            joined: dict[str, list] = {}
            for dataset in loaded:
                for kind, clips in reference_from_dataset(dataset, dt).items():
                    joined.setdefault(kind, []).extend(clips)
            reference = directory / "reference.npz"
            save_reference(reference, joined, dt)
            c = copy.deepcopy(report)
            c.reference = reference
            c.output_dir = directory
            files = run_report(c)
            return [files.markdown, files.results, *files.figures.values(), reference]

        return Stage("evaluation", report, exports + datasets, run)

    def _write_summary(self) -> None:
        lines = [f"{'stage':24s} {'status':8s} {'wall':>9s}  outputs"]
        for r in self.results:
            lines.append(f"{r.name:24s} {r.status:8s} {r.wall_time_s:8.1f}s  {', '.join(r.outputs)}")
        text = "\n".join(lines)
        print(text)
        (self.root / "summary.json").write_text(
            json.dumps([dataclasses.asdict(r) for r in self.results], indent=2) + "\n"
        )

    def _supersede(self, directory: Path, why: str) -> None:
        n = 1
        while (aside := directory.with_name(f"{directory.name}.superseded-{n}")).exists():
            n += 1
        shutil.move(directory, aside)
        logger.info("%s: moved aside to %s (%s)", directory.relative_to(self.root), aside.name, why)

    def _write_manifest(
        self, path: Path, key: dict, status: str, config: Any, outputs: list[Path], wall: float
    ) -> None:
        manifest = {
            "status": status,
            "key": key,
            "wall_time_s": wall,
            "outputs": [str(o.relative_to(path.parent)) for o in outputs],
            "output_hashes": {str(o.relative_to(path.parent)): file_hash(o) for o in outputs if o.is_file()},
            "config": dataclasses.asdict(config),
        }
        partial = path.with_name(path.name + ".partial")
        partial.write_text(json.dumps(manifest, indent=2, default=str) + "\n")
        partial.replace(path)

    def _report(self, name: str, status: str, wall: float, outputs: list[Path]) -> None:
        result = StageResult(name, status, wall, [str(o.relative_to(self.root)) for o in outputs])
        self.results.append(result)
        logger.info("[%d] %s: %s in %.1f s", len(self.results), name, status, wall)


class _Stopped(Exception):
    """The stage named by ``--stop-after`` is done."""


#: Row names of the methods in the evaluation report (the paper's).
METHOD_NAMES: dict[str, str] = {
    "ours": "Ours",
    "amp": "AMP",
    "baseline-rl": "Baseline RL",
    "ours-no-cvae": "Ours w/o CVAE",
    "ours-no-condition": "Ours w/o Condition",
    "ours-no-foothold": "Ours w/o Foothold",
}


def _policy_dt(env: EnvConfig) -> float:
    return env.sim.timestep * env.sim.decimation


def _train_in(config: Any, directory: Path, build: Callable[[Any], Any]) -> list[Path]:
    """Trains a copy of ``config`` with its run directory ``directory``, resuming from the newest
    checkpoint there; returns that run's newest checkpoint."""
    c = copy.deepcopy(config)
    c.runner.log_dir = directory
    if latest_checkpoint(directory) is not None:
        c.runner.resume = directory
    runner = build(c)
    runner.learn()
    runner.close()
    return [_newest(directory)]


def _newest(directory: Path) -> Path:
    found = latest_checkpoint(directory)
    if found is None:
        raise RuntimeError(f"{directory}: the stage finished without a checkpoint")
    return found


def _retarget_args(cfg: PipelineConfig, bvh: Path, where: str) -> Any:
    from tgmp_train.data.retarget import RetargetArgs

    return _build(RetargetArgs, cfg.retarget, f"{where}: [retarget]", bvh=bvh, output=Path(bvh.stem + ".pkl"))


@dataclass
class MotionsStage:
    """The ``motions`` stage's config: the files and how BVH clips are retargeted."""

    files: tuple[Path, ...]
    retarget: dict[str, Any]


def _expert_config(
    cfg: PipelineConfig, kind: str, motions: tuple[Path, ...], where: str
) -> TrainExpertConfig:
    _check_nested(cfg.expert, "expert", where)
    expert = _build(
        TrainExpertConfig,
        cfg.expert,
        f"{where}: [expert]",
        terrain=kind,
        motions=motions,
        com_constraint=kind in COM_TERRAINS,
        arm_balance_constraint=kind in ARM_BALANCE_TERRAINS,
    )
    expert.runner.log_dir = Path("expert") / kind
    expert.runner.init_from = cfg.init_from
    return expert


def _collect_config(cfg: PipelineConfig, kind: str, checkpoint: Path, where: str) -> CollectConfig:
    return _build(
        CollectConfig,
        cfg.collect,
        f"{where}: [collect]",
        checkpoint=checkpoint,
        output=Path(f"{kind}.mcap"),
        terrain=kind,
    )


def _prior_config(cfg: PipelineConfig, datasets: tuple[Path, ...], where: str) -> Any:
    from tgmp_train.runners.prior import PriorConfig

    _check_nested(cfg.prior, "prior", where)
    prior = _build(PriorConfig, cfg.prior, f"{where}: [prior]", datasets=list(datasets))
    prior.run_dir = Path("prior")
    return prior


def _policy_config(
    cfg: PipelineConfig, method: str, prior: Path | None, datasets: tuple[Path, ...], where: str
) -> TrainPolicyConfig:
    _check_nested(cfg.policy, "policy", where)
    policy = _build(TrainPolicyConfig, cfg.policy, f"{where}: [policy]", method=method)
    spec = policy.spec
    policy.prior = prior if spec.experts == "decoder" else None
    policy.datasets = datasets if spec.experts == "dataset" else ()
    policy.env.terrain.kinds = cfg.terrains
    policy.runner.log_dir = Path("policy") / method
    return policy


def _report_config(
    cfg: PipelineConfig,
    policies: tuple[Path, ...],
    names: tuple[str, ...],
    reference: Path | None,
    where: str,
) -> Any:
    from tgmp_train.eval.report import ReportConfig

    _check_nested(cfg.evaluation, "evaluation", where)
    report = _build(ReportConfig, cfg.evaluation, f"{where}: [evaluation]", policies=policies, names=names)
    report.reference = reference
    report.output_dir = Path("evaluation")
    return report


def execute(args: PipelineArgs) -> list[StageResult]:
    """``tgmp-train pipeline``: loads the config and runs it."""
    cfg = load_pipeline_config(resolve_config_path(args.config))
    output = args.output_dir or runs_root() / "pipeline" / cfg.name
    logger.info("pipeline %s -> %s", cfg.name, output)
    return Pipeline(cfg, output.expanduser()).run(args.stop_after)
