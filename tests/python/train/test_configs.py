"""The named configurations, the privileged expert, collection, the CLI, and the real Kuavo environment.

Smoke runs of every named method use ``LinearTrackingEnv`` (a constructed test environment with
the project's observation sizes, NOT the robot) so that all six run in seconds; the T-GMP prior and
the datasets they read are real files written by the project's own code. One method ("ours"), the
privileged expert and the collection also run a few iterations on the real MuJoCo Kuavo
environment.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import torch

tgmp = pytest.importorskip("tgmp", reason="the tgmp bindings are not built (maturin develop)")

from tgmp_train.algorithms.amp import DatasetExpertSource, DecoderExpertSource  # noqa: E402
from tgmp_train.algorithms.ppo import PPOConfig  # noqa: E402
from tgmp_train.cli import Command  # noqa: E402
from tgmp_train.configs import (  # noqa: E402
    METHODS,
    CollectConfig,
    ExportConfig,
    TrainExpertConfig,
    TrainPolicyConfig,
)
from tgmp_train.data.dataset import DatasetWriter, StateTerrainDataset, TerrainInfo  # noqa: E402
from tgmp_train.envs.config import EnvConfig  # noqa: E402
from tgmp_train.export import export_onnx, verify_export  # noqa: E402
from tgmp_train.modules.cvae import TGMPCVAE, CVAEConfig  # noqa: E402
from tgmp_train.runners.on_policy import PolicyConfig, RewardGroupWeights, RunnerConfig  # noqa: E402
from tgmp_train.runners.testing import LinearTrackingEnv  # noqa: E402
from tgmp_train.runners.train import (  # noqa: E402
    build_expert_runner,
    build_policy_runner,
    collect,
    load_actor_critic,
)

SHARED = Path(__file__).resolve().parents[3].parent / "shared"
URDF = Path(__file__).resolve().parents[3] / "assets" / "robots" / "kuavo_s45" / "kuavo_s45.urdf"
SMALL_POLICY = PolicyConfig(actor_hidden_dims=(32,), critic_hidden_dims=(32,))
SMALL_PPO = PPOConfig(num_steps_per_env=6, num_mini_batches=2, num_learning_epochs=1)


pytestmark = pytest.mark.usefixtures("single_thread")


@pytest.fixture(scope="module")
def artefacts(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A T-GMP checkpoint (untrained CVAE) and a small state-terrain dataset, written by project code."""
    root = tmp_path_factory.mktemp("artefacts")
    gen = torch.Generator().manual_seed(0)
    states = torch.randn(200, 64, generator=gen)
    maps = torch.randn(200, 9, 7, generator=gen) * 0.1
    cvae = TGMPCVAE.from_data(CVAEConfig(), states, maps, -torch.ones(26) * 2, torch.ones(26) * 2)
    prior = root / "prior.pt"
    torch.save(cvae.checkpoint(), prior)
    dataset = root / "data.mcap"
    with DatasetWriter(dataset, 0.02) as writer:
        for episode, kind in enumerate(("flat", "stairs_up")):
            writer.begin_episode(TerrainInfo(kind, {}, episode))
            writer.add_steps(
                states[episode * 50 : (episode + 1) * 50], maps[episode * 50 : (episode + 1) * 50]
            )
            writer.end_episode()
    return prior, dataset


def _test_env(weights: RewardGroupWeights) -> LinearTrackingEnv:
    groups = {"task": weights.task, "reg": weights.reg, "foothold": weights.foothold}
    return LinearTrackingEnv(num_envs=4, max_episode_length=10, group_weights=groups)


@pytest.mark.parametrize("method", sorted(METHODS))
def test_every_named_method_runs_a_smoke_training(
    method: str, artefacts: tuple[Path, Path], tmp_path: Path
) -> None:
    prior, dataset = artefacts
    cfg = TrainPolicyConfig(
        method=method,  # type: ignore[arg-type]
        prior=prior,
        datasets=(dataset,),
        policy=SMALL_POLICY,
        ppo=SMALL_PPO,
        runner=RunnerConfig(log_dir=tmp_path, progress=False, tensorboard=False),
    )
    runner = build_policy_runner(cfg, _test_env)
    spec = METHODS[method]
    assert runner.env.group_weights["foothold"] == (1.0 if spec.foothold else 0.0)
    if spec.style:
        assert runner.amp is not None and runner.amp.disc.conditioned == spec.conditioned
        expected = DecoderExpertSource if spec.experts == "decoder" else DatasetExpertSource
        assert isinstance(runner.amp.expert_source, expected)
    else:
        assert runner.amp is None
    history = runner.learn(2)
    assert len(history) == 2 and ("reward/amp" in history[-1]) == spec.style
    assert (tmp_path / "model_2.pt").exists()


def test_methods_that_need_artefacts_say_so() -> None:
    with pytest.raises(ValueError, match="--prior"):
        build_policy_runner(TrainPolicyConfig(method="ours"), _test_env)
    with pytest.raises(ValueError, match="--datasets"):
        build_policy_runner(TrainPolicyConfig(method="amp"), _test_env)


def test_cli_parses_every_subcommand() -> None:
    import tyro

    cfg = tyro.cli(
        Command, args=["train-policy", "--method", "ours-no-cvae", "--datasets", "a.mcap", "b.mcap"]
    )
    assert isinstance(cfg, TrainPolicyConfig) and cfg.method == "ours-no-cvae" and len(cfg.datasets) == 2
    assert cfg.ppo.num_steps_per_env == 24 and cfg.ppo.num_mini_batches == 4 and cfg.ppo.entropy_coef == 0.005
    cfg = tyro.cli(Command, args=["train-expert", "--terrain", "beam", "--arm-balance-constraint"])
    assert isinstance(cfg, TrainExpertConfig) and cfg.arm_balance_constraint and cfg.policy.actor_privileged
    cfg = tyro.cli(Command, args=["collect", "--checkpoint", "x.pt", "--output", "y.mcap"])
    assert isinstance(cfg, CollectConfig)
    cfg = tyro.cli(Command, args=["export", "--checkpoint", "x.pt", "--output", "y.onnx"])
    assert isinstance(cfg, ExportConfig)
    assert type(tyro.cli(Command, args=["train-prior", "--datasets", "d.mcap"])).__name__ == "PriorConfig"


def _real_env_config() -> EnvConfig:
    cfg = EnvConfig(num_envs=4)
    cfg.terrain.num_rows = 1
    cfg.terrain.tile_size = 4.0
    cfg.sim.nthread = 1
    return cfg


def test_ours_on_the_kuavo_environment_and_export(artefacts: tuple[Path, Path], tmp_path: Path) -> None:
    prior, _ = artefacts
    env_cfg = _real_env_config()
    env_cfg.terrain.kinds = ("flat", "stairs_up")
    cfg = TrainPolicyConfig(
        method="ours",
        prior=prior,
        env=env_cfg,
        policy=SMALL_POLICY,
        ppo=dataclasses.replace(SMALL_PPO, num_steps_per_env=4),
        runner=RunnerConfig(log_dir=tmp_path, progress=False, tensorboard=False),
    )
    runner = build_policy_runner(cfg)
    history = runner.learn(2)
    assert "reward/lin_vel_tracking" in history[-1] and "reward/foothold_sole" in history[-1]
    contract = runner.env.policy_contract()
    # The environment's contract is one the runtime accepts for the Kuavo and its default config.
    tgmp.PolicyContract.from_json(json.dumps(contract)).check(URDF)
    assert contract["head_pitch"] == env_cfg.robot.head_pitch
    path = export_onnx(runner.actor_critic, contract, tmp_path / "policy.onnx")
    report = verify_export(runner.actor_critic, path)
    assert report.onnxruntime <= 1e-5
    assert report.tract <= 1e-5 and report.native <= 1e-5, report
    ac, state = load_actor_critic(tmp_path / "model_2.pt")
    for a, b in zip(ac.parameters(), runner.actor_critic.parameters(), strict=True):
        assert torch.equal(a, b)
    runner.env.close()


def test_privileged_expert_on_real_motions_then_collection(tmp_path: Path) -> None:
    motion = SHARED / "motions" / "kuavo45_dance_rbd_states_0314_5deg_ik_8.csv"
    if not motion.exists():
        pytest.skip(f"../shared is absent: {motion} not found")
    cfg = TrainExpertConfig(
        terrain="flat",
        motions=(motion,),
        com_constraint=True,
        arm_balance_constraint=True,
        env=_real_env_config(),
        policy=dataclasses.replace(SMALL_POLICY, actor_privileged=True),
        ppo=dataclasses.replace(SMALL_PPO, num_steps_per_env=4),
        runner=RunnerConfig(log_dir=tmp_path / "expert", progress=False, tensorboard=False),
    )
    runner = build_expert_runner(cfg)
    assert isinstance(runner.amp.expert_source, DatasetExpertSource) and not runner.amp.disc.conditioned
    stats = runner.learn(1)[-1]
    assert {"reward/com", "reward/arm_balance", "reward/amp"} <= set(stats)
    runner.env.close()
    with pytest.raises(ValueError, match="privileged"):
        export_onnx(runner.actor_critic, {}, tmp_path / "x.onnx")

    out = tmp_path / "flat.mcap"
    steps = collect(
        CollectConfig(
            checkpoint=tmp_path / "expert" / "model_1.pt", output=out, steps=6, env=_real_env_config()
        )
    )
    data = StateTerrainDataset.load(out)
    assert steps == data.num_steps == 6 * 4
    assert {t.kind for t in data.terrains} == {"flat"}
    assert np.isfinite(data.states).all() and data.height_maps.shape[1:] == (9, 7)
