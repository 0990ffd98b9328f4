"""``tgmp-train``: one entry point with a subcommand per stage of the pipeline.

    tgmp-train train-expert --terrain stairs_up --motions m1.pkl m2.pkl --com-constraint
    tgmp-train collect --checkpoint runs/expert/model_1500.pt --terrain stairs_up --output stairs_up.mcap
    tgmp-train train-prior --datasets flat.mcap stairs_up.mcap ...
    tgmp-train train-policy --method ours --prior runs/prior/model_20000.pt
    tgmp-train export --checkpoint runs/policy/model_1500.pt --output policy.onnx

Each subcommand parses its configuration dataclass with tyro and calls one function.
"""

from __future__ import annotations

import logging
from typing import Annotated

import tyro

from tgmp_train.configs import CollectConfig, ExportConfig, TrainExpertConfig, TrainPolicyConfig
from tgmp_train.runners.prior import PriorConfig

logger = logging.getLogger("tgmp_train")

Command = (
    Annotated[TrainExpertConfig, tyro.conf.subcommand("train-expert")]
    | Annotated[CollectConfig, tyro.conf.subcommand("collect")]
    | Annotated[PriorConfig, tyro.conf.subcommand("train-prior")]
    | Annotated[TrainPolicyConfig, tyro.conf.subcommand("train-policy")]
    | Annotated[ExportConfig, tyro.conf.subcommand("export")]
)


def run(command: TrainExpertConfig | CollectConfig | PriorConfig | TrainPolicyConfig | ExportConfig) -> None:
    """Runs one parsed subcommand.

    Args:
        command: The parsed configuration; its type selects the stage.
    """
    from tgmp_train.runners import train

    if isinstance(command, TrainExpertConfig):
        runner = train.build_expert_runner(command)
        runner.learn()
        runner.close()
    elif isinstance(command, CollectConfig):
        steps = train.collect(command)
        logger.info("wrote %d steps to %s", steps, command.output)
    elif isinstance(command, PriorConfig):
        from tgmp_train.runners.prior import PriorRunner

        result = PriorRunner(command).learn()
        logger.info("held-out reconstruction %s; checkpoint %s", result["final"], result["checkpoint"])
    elif isinstance(command, TrainPolicyConfig):
        runner = train.build_policy_runner(command)
        runner.learn()
        runner.close()
    else:
        from tgmp_train.export import export_onnx, verify_export

        actor_critic, state = train.load_actor_critic(command.checkpoint)
        export_onnx(actor_critic, state["policy_contract"], command.output)
        if command.verify:
            report = verify_export(actor_critic, command.output)
            logger.info("exported %s: %s", command.output, report)


def main(args: list[str] | None = None) -> None:
    """Console-script entry point (``tgmp-train``).

    Args:
        args: Command-line arguments (``sys.argv[1:]`` when None).
    """
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    run(tyro.cli(Command, args=args))  # type: ignore[arg-type]


if __name__ == "__main__":
    main()
