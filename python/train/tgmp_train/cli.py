"""``tgmp-train``: one entry point with a subcommand per stage of the pipeline.

    tgmp-train train-expert --terrain stairs_up --motions m1.pkl m2.pkl --com-constraint
    tgmp-train collect --checkpoint runs/expert/model_1500.pt --terrain stairs_up --output stairs_up.mcap
    tgmp-train train-prior --datasets flat.mcap stairs_up.mcap ...
    tgmp-train train-policy --method ours --prior runs/prior/model_20000.pt
    tgmp-train export --checkpoint runs/policy/model_1500.pt --output policy.onnx
    tgmp-train train-policy --recipe walk_flat --runner.log-dir ~/runs/walk   # a shipped recipe
    tgmp-train retarget --bvh walk.bvh --output walk.pkl
    tgmp-train collect-motions --motions walk.pkl --terrain-kind flat --out flat.mcap
    tgmp-train eval --policies ours.onnx amp.onnx --names Ours AMP --output-dir report
    tgmp-train eval-walking --policy runs/walk/model_500.pt --trials 64
    tgmp-train sim2sim --policy policy.onnx
    tgmp-train render --out clip.mp4
    tgmp-train curves --run-dirs runs/a runs/b --labels A B
    tgmp-train pipeline --config small     # every stage above in order, resumable (tgmp_train/pipelines)

Each subcommand parses its configuration dataclass with tyro and calls one function. The training
subcommands also take ``--recipe NAME_OR_TOML``: a TOML file of config fields (or the name of one
shipped in ``tgmp_train/recipes``) that replaces the defaults; flags after it override the file.
"""

from __future__ import annotations

import functools
import logging
import operator
from pathlib import Path
from typing import Annotated, Any

import tomllib
import tyro

from tgmp_train import pipeline, sim2sim
from tgmp_train.configs import CollectConfig, ExportConfig, TrainExpertConfig, TrainPolicyConfig
from tgmp_train.data import collect as motion_collect
from tgmp_train.data import retarget
from tgmp_train.envs import render
from tgmp_train.envs.config import from_dict
from tgmp_train.eval import report, walking
from tgmp_train.runners import curves
from tgmp_train.runners.prior import PriorConfig

#: Recipes shipped with the package.
RECIPES_DIR = Path(__file__).resolve().parent / "recipes"

#: Subcommands that take ``--recipe``, with their config classes.
RECIPE_COMMANDS: dict[str, type] = {"train-policy": TrainPolicyConfig, "train-expert": TrainExpertConfig}

logger = logging.getLogger("tgmp_train")

#: Every subcommand: its name, its config class and what `tgmp-train --help` says it does.
SUBCOMMANDS: tuple[tuple[str, type, str], ...] = (
    (
        "train-expert",
        TrainExpertConfig,
        "a privileged expert on one terrain, AMP-styled by that terrain's motions",
    ),
    ("collect", CollectConfig, "roll out a privileged expert and write its state-terrain dataset"),
    (
        "train-prior",
        PriorConfig,
        "train the T-GMP prior (the conditional beta-VAE) on state-terrain datasets",
    ),
    (
        "train-policy",
        TrainPolicyConfig,
        "train the unified terrain-conditioned policy, or a baseline or ablation",
    ),
    ("export", ExportConfig, "write a trained policy to ONNX with its tgmp.contract"),
    ("retarget", retarget.RetargetArgs, "retarget a human BVH clip to the robot, written as a GMR pickle"),
    (
        "collect-motions",
        motion_collect.CollectConfig,
        "play motion files back kinematically on a terrain and write a dataset",
    ),
    (
        "eval",
        report.ReportConfig,
        "evaluate policies on the evaluation terrains: the paper's tables and figures",
    ),
    (
        "eval-walking",
        walking.WalkingEvalConfig,
        "the flat-ground walking milestone: stay up and track five commands",
    ),
    (
        "sim2sim",
        sim2sim.Sim2SimConfig,
        "the MuJoCo robot over iceoryx2, with the runtime started by --runtime",
    ),
    ("render", render.RenderArgs, "render a policy rollout (or zero actions) to MP4 or PNG frames"),
    ("curves", curves.CurvesConfig, "plot training curves of one or more runs"),
    ("pipeline", pipeline.PipelineArgs, "run (or continue) a pipeline config: experts to evaluation report"),
)

#: The union tyro parses: one member per `SUBCOMMANDS` entry.
Command = functools.reduce(
    operator.or_,
    (Annotated[cls, tyro.conf.subcommand(name, description=text)] for name, cls, text in SUBCOMMANDS),
)

#: The subcommands that are a module's own command, by config class: the handler runs it.
TOOL_COMMANDS: dict[type, Any] = {
    retarget.RetargetArgs: retarget.retarget_file,
    motion_collect.CollectConfig: motion_collect.execute,
    report.ReportConfig: report.execute,
    walking.WalkingEvalConfig: walking.execute,
    sim2sim.Sim2SimConfig: sim2sim.execute,
    render.RenderArgs: render.execute,
    curves.CurvesConfig: curves.execute,
    pipeline.PipelineArgs: pipeline.execute,
}


def run(command: Any) -> None:
    """Runs one parsed subcommand.

    Args:
        command: The parsed configuration; its type selects the stage.
    """
    from tgmp_train.runners import train

    tool = TOOL_COMMANDS.get(type(command))
    if tool is not None:
        tool(command)
    elif isinstance(command, TrainExpertConfig):
        _train(command, train.build_expert_runner)
    elif isinstance(command, CollectConfig):
        steps = train.collect(command)
        logger.info("wrote %d steps to %s", steps, command.output)
    elif isinstance(command, PriorConfig):
        from tgmp_train.runners.prior import PriorRunner

        result = PriorRunner(command).learn()
        logger.info("held-out reconstruction %s; checkpoint %s", result["final"], result["checkpoint"])
    elif isinstance(command, TrainPolicyConfig):
        _train(command, train.build_policy_runner)
    else:
        from tgmp_train.export import export_onnx, verify_export

        actor_critic, state = train.load_actor_critic(command.checkpoint)
        export_onnx(actor_critic, state["policy_contract"], command.output)
        if command.verify:
            report = verify_export(actor_critic, command.output)
            logger.info("exported %s: %s", command.output, report)


def _train(command: TrainExpertConfig | TrainPolicyConfig, build: Any) -> None:
    """Builds and runs a training runner; under ``torchrun`` as one rank of a data-parallel run
    (its own GPU, environment seed and random streams: see `tgmp_train.distributed`)."""
    from tgmp_train import distributed

    rank, size, device = distributed.init_from_environment(command.runner.device)
    if size > 1:
        command.runner.device = device
        command.runner.seed += rank
        command.env.seed += rank
        if device.startswith("cuda") and command.env.sim.warp_device is None:
            command.env.sim.warp_device = device  # each rank's worlds on its own GPU
        logger.info("data-parallel rank %d of %d on %s", rank, size, device)
    try:
        runner = build(command)
        runner.learn()
        runner.close()
    finally:
        distributed.shutdown()


def load_recipe(name: str, cls: type) -> Any:
    """A config of class ``cls`` from a recipe: a TOML path, or the name of a shipped recipe.

    A recipe may start from another: ``base = "walk_flat"`` takes that recipe's entries and lets
    this file's entries replace them (tables merged key by key, everything else replaced).

    Args:
        name: ``path/to/file.toml`` or ``walk_flat`` (``tgmp_train/recipes/walk_flat.toml``).
        cls: The config dataclass.

    Returns:
        The config, with the defaults of ``cls`` for every field the recipes do not set.

    Raises:
        FileNotFoundError: No such file and no shipped recipe of that name (lists the shipped ones).
        ValueError: A file is not valid TOML, sets a field ``cls`` does not have (names it), or the
            chain of bases returns to a recipe already in it.
    """
    data, path = _recipe_data(name, ())
    try:
        return from_dict(cls, data)
    except ValueError as err:
        raise ValueError(f"recipe {path}: {err}") from err


def _recipe_data(name: str, chain: tuple[Path, ...]) -> tuple[dict, Path]:
    """The entries of recipe ``name`` with its bases merged in, and the recipe's path."""
    path = Path(name)
    if not path.is_file():
        path = RECIPES_DIR / f"{name}.toml"
    if not path.is_file():
        shipped = sorted(p.stem for p in RECIPES_DIR.glob("*.toml"))
        raise FileNotFoundError(
            f"recipe {name!r}: no such file, and no shipped recipe of that name ({shipped})"
        )
    path = path.resolve()
    if path in chain:
        raise ValueError(f"recipe {path}: its bases return to it ({' -> '.join(map(str, (*chain, path)))})")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as err:
        raise ValueError(f"recipe {path}: not valid TOML: {err}") from err
    base = data.pop("base", None)
    if base is None:
        return data, path
    if not isinstance(base, str):
        raise ValueError(f"recipe {path}: base must be a recipe name or file, got {base!r}")
    merged, _ = _recipe_data(base, (*chain, path))
    return _merge(merged, data), path


def _merge(base: dict, over: dict) -> dict:
    """``base`` with ``over``'s entries: tables merged recursively, other values replaced."""
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


def parse(args: list[str]) -> Any:
    """Parses a command line; a training subcommand's ``--recipe`` supplies its defaults.

    Args:
        args: Command-line arguments without the program name.

    Returns:
        The parsed configuration of the subcommand.
    """
    if args and args[0] in RECIPE_COMMANDS and "--recipe" in args:
        at = args.index("--recipe")
        if at + 1 >= len(args):
            raise SystemExit("--recipe needs a recipe name or a TOML file")
        cls = RECIPE_COMMANDS[args[0]]
        default = load_recipe(args[at + 1], cls)
        rest = args[1:at] + args[at + 2 :]
        return tyro.cli(cls, args=rest, default=default, prog=f"tgmp-train {args[0]}")
    return tyro.cli(Command, args=args)  # type: ignore[arg-type]


def main(args: list[str] | None = None) -> None:
    """Console-script entry point (``tgmp-train``).

    Args:
        args: Command-line arguments (``sys.argv[1:]`` when None).
    """
    import sys

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    run(parse(sys.argv[1:] if args is None else args))


if __name__ == "__main__":
    main()
