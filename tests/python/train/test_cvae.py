"""The T-GMP CVAE: loss terms, joint limits, training on the Leju motion, terrain conditioning, runner."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
import tgmp
import torch
from tgmp_train.data.collect import place_on_tile, play_motion_on_terrain
from tgmp_train.data.dataset import DatasetWriter, StateTerrainDataset, TerrainInfo
from tgmp_train.data.leju import load_leju_csv
from tgmp_train.data.motion import clamp_to_limits
from tgmp_train.modules.cvae import TGMPCVAE, CVAEConfig
from tgmp_train.runners import prior
from tgmp_train.runners.prior import PriorConfig, PriorRunner

#: A small network for tests (the paper-sized default trains too slowly for a unit test).
SMALL = CVAEConfig(
    latent_dim=16,
    conv_channels=(8, 16),
    terrain_embedding_dim=16,
    encoder_hidden=(256,),
    decoder_hidden=(256,),
)
DT = 0.02
SWING_HZ = 3.0
#: Extra knee flexion of the constructed style per terrain (hip and ankle pitch share it so the feet
#: stay flat): the robot walks crouched, with a lower centre of mass, on the stage.
CROUCH = {"flat": 0.0, "stage": 0.5}
KNEES = (3, 9)


def model_from_limits(kuavo) -> TGMPCVAE:
    return TGMPCVAE(
        SMALL,
        torch.zeros(64),
        torch.ones(64),
        torch.as_tensor(kuavo.lower, dtype=torch.float32),
        torch.as_tensor(kuavo.upper, dtype=torch.float32),
    )


def config(tmp_path: Path, data: Path, **kw) -> PriorConfig:
    defaults = dict(
        datasets=[data],
        run_dir=tmp_path / "run",
        batch_size=64,
        eval_every=100,
        checkpoint_every=10_000,
        progress=False,
        model=SMALL,
        threads=1,
        holdout_blocks=1,
    )
    return PriorConfig(**{**defaults, **kw})


@pytest.fixture(scope="module")
def leju_dataset(leju_csv: Path, kuavo, tmp_path_factory) -> Path:
    motion, _ = clamp_to_limits(load_leju_csv(leju_csv), kuavo)
    path = tmp_path_factory.mktemp("leju") / "leju_flat.mcap"
    with DatasetWriter(path, DT) as writer:
        terrain = tgmp.Terrain.generate("flat")
        play_motion_on_terrain(place_on_tile(motion, terrain), kuavo, terrain, TerrainInfo("flat"), writer)
    return path


def style_height_map(kind: str) -> np.ndarray:
    """Flat ground, or a 0.2 m stage starting 0.3 m ahead, seen from a base 0.85 m up."""
    x = np.arange(9) * 0.1 - 0.1
    rise = 0.2 * (x >= 0.3) if kind == "stage" else 0.0 * x
    return np.broadcast_to((-0.85 + rise)[:, None], (9, 7)).copy()


@pytest.fixture(scope="module")
def style_dataset(kuavo, tmp_path_factory) -> Path:
    """Walking-like motion whose centre-of-mass height (crouch) is set by the terrain."""
    rng = np.random.default_rng(0)
    path = tmp_path_factory.mktemp("style") / "style.mcap"
    stance = np.array([0.0, 0.0, -0.28, 0.62, -0.34, 0.0] * 2 + [0.0, 0.1, 0.0, -0.3, 0.0, 0.0, 0.0] * 2)
    stance[20] = -0.1
    t = np.arange(200) * DT
    w = 2 * np.pi * SWING_HZ
    with DatasetWriter(path, DT) as writer:
        for episode in range(12):
            kind = ("flat", "stage")[episode % 2]
            phase = rng.uniform(0, 2 * np.pi)
            q = np.tile(stance, (t.size, 1)) + rng.normal(scale=0.005, size=(t.size, 26))
            qdot = np.zeros_like(q)
            for knee in KNEES:
                q[:, knee] += CROUCH[kind]
                q[:, knee - 1] -= 0.5 * CROUCH[kind]
                q[:, knee + 1] -= 0.5 * CROUCH[kind]
            for joint, amplitude in ((2, 0.3), (8, -0.3), (12, -0.3), (19, 0.3)):
                q[:, joint] += amplitude * np.sin(w * t + phase)
                qdot[:, joint] = amplitude * w * np.cos(w * t + phase)
            writer.begin_episode(TerrainInfo(kind, {"height": 0.2} if kind == "stage" else {}))
            writer.add_steps(kuavo.expert_states(q, qdot), np.tile(style_height_map(kind), (t.size, 1, 1)))
            writer.end_episode()
    return path


def sole_depth(states: torch.Tensor) -> torch.Tensor:
    """Mean height of the base above the two sole centres (root frame) in each window, shape (B,)."""
    soles_z = states[..., 52:58].reshape(*states.shape[:-1], 2, 3)[..., 2]
    return -soles_z.mean(dim=(-1, -2))


def test_kl_term_matches_torch_distributions(kuavo) -> None:
    model = model_from_limits(kuavo)
    states = torch.randn(8, 16, 64) * 0.1
    states[..., :26] = torch.as_tensor(0.5 * (kuavo.lower + kuavo.upper), dtype=torch.float32)
    heights = torch.full((8, 16, 9, 7), -0.8)
    mean, log_var = model.encode(states, heights)
    posterior = torch.distributions.Normal(mean, torch.exp(0.5 * log_var))
    prior_z = torch.distributions.Normal(torch.zeros_like(mean), torch.ones_like(mean))
    expected = torch.distributions.kl_divergence(posterior, prior_z).sum(-1).mean()
    terms = model.loss(states, heights, beta=0.5)
    assert torch.allclose(terms["kl"], expected, rtol=1e-5)
    assert torch.allclose(terms["loss"], terms["recon"] + 0.5 * terms["kl"])
    assert torch.allclose(terms["recon"], terms["recon_mse"] * 16 * 64, rtol=1e-5)


def test_samples_respect_the_joint_limits_even_for_extreme_latents(kuavo) -> None:
    model = model_from_limits(kuavo)
    with torch.no_grad():
        for p in model.decoder.parameters():
            p.mul_(50.0)
    heights = torch.full((256, 9, 7), -0.85)
    z = torch.randn(256, SMALL.latent_dim) * 100.0
    states, _ = model.decode(z, heights)
    q = states[..., :26]
    lower = torch.as_tensor(kuavo.lower, dtype=torch.float32)
    upper = torch.as_tensor(kuavo.upper, dtype=torch.float32)
    assert ((q >= lower) & (q <= upper)).all()
    assert (q - lower).abs().min() < 1e-3, "the squash reaches the limits"
    sampled = model.sample(heights, torch.Generator().manual_seed(0))
    assert sampled.shape == (256, 16, 64)
    assert ((sampled[..., :26] >= lower) & (sampled[..., :26] <= upper)).all()


def test_bad_model_inputs_are_refused(kuavo) -> None:
    with pytest.raises(ValueError, match=r"\(64,\)"):
        TGMPCVAE(SMALL, torch.zeros(63), torch.ones(64), torch.zeros(26), torch.ones(26))
    with pytest.raises(ValueError, match="upper > lower"):
        TGMPCVAE(SMALL, torch.zeros(64), torch.ones(64), torch.ones(26), torch.zeros(26))


def test_training_on_the_leju_motion_reduces_held_out_error(leju_dataset: Path, tmp_path: Path) -> None:
    runner = PriorRunner(config(tmp_path, leju_dataset, iterations=300, beta_warmup=150, holdout_blocks=10))
    assert runner.held_out_data.num_steps > 0
    result = runner.learn()
    first, last = result["eval_history"][0][1], result["final"]
    assert last["recon_mse"] < 0.6 * first["recon_mse"], (first, last)
    assert last["q_rmse"] < first["q_rmse"]
    assert list((tmp_path / "run").glob("events.out.tfevents.*")), "no TensorBoard scalars"
    assert result["checkpoint"].is_file()


def test_samples_follow_the_terrain_they_are_conditioned_on(style_dataset: Path, tmp_path: Path) -> None:
    runner = PriorRunner(config(tmp_path, style_dataset, iterations=400, beta_warmup=200, eval_every=400))
    runner.learn()
    data = StateTerrainDataset.load(style_dataset)
    model = runner.model.eval()
    generator = torch.Generator().manual_seed(1)
    sampled, recorded = {}, {}
    for kind in CROUCH:
        heights = torch.as_tensor(np.tile(style_height_map(kind), (512, 1, 1)), dtype=torch.float32)
        sampled[kind] = float(sole_depth(model.sample(heights, generator)).mean())
        rows = [i for i, t in enumerate(data.terrains) if t.kind == kind]
        windows = [
            data.states[data.episode_starts[i] + k : data.episode_starts[i] + k + 16]
            for i in rows
            for k in range(0, int(data.episode_lengths[i]) - 16, 7)
        ]
        recorded[kind] = float(sole_depth(torch.as_tensor(np.stack(windows))).mean())
    gap = abs(recorded["stage"] - recorded["flat"])
    for kind, other in (("flat", "stage"), ("stage", "flat")):
        assert abs(sampled[kind] - recorded[kind]) < 0.25 * gap, (sampled, recorded)
        assert abs(sampled[kind] - recorded[other]) > 0.75 * gap, (sampled, recorded)


def test_checkpoints_resume_and_rebuild_the_model(style_dataset: Path, tmp_path: Path) -> None:
    first = PriorRunner(config(tmp_path, style_dataset, iterations=20, checkpoint_every=10))
    first.learn()
    checkpoint = tmp_path / "run" / "model_20.pt"
    assert (tmp_path / "run" / "model_10.pt").is_file() and checkpoint.is_file()
    resumed = PriorRunner(config(tmp_path, style_dataset, iterations=30, resume=checkpoint))
    assert resumed.iteration == 20
    for a, b in zip(first.model.state_dict().values(), resumed.model.state_dict().values(), strict=True):
        assert torch.equal(a, b)
    resumed.learn()
    assert resumed.iteration == 30 and (tmp_path / "run" / "model_30.pt").is_file()
    rebuilt = TGMPCVAE.from_checkpoint(tmp_path / "run" / "model_30.pt")
    heights = torch.full((4, 9, 7), -0.85)
    a = rebuilt.sample(heights, torch.Generator().manual_seed(3))
    b = resumed.model.sample(heights, torch.Generator().manual_seed(3))
    assert torch.allclose(a, b)
    assert torch.equal(rebuilt.state_mean, resumed.model.state_mean)
    with pytest.raises(ValueError, match="sizes"):
        PriorRunner(config(tmp_path, style_dataset, iterations=30, resume=checkpoint, model=CVAEConfig()))


def test_command_line_entry_point_runs(style_dataset: Path, tmp_path: Path, monkeypatch) -> None:
    args = [
        "prior",
        "--datasets",
        str(style_dataset),
        "--run-dir",
        str(tmp_path / "cli"),
        "--iterations",
        "5",
    ]
    args += [
        "--batch-size",
        "8",
        "--eval-every",
        "5",
        "--no-progress",
        "--threads",
        "1",
        "--holdout-blocks",
        "1",
    ]
    args += ["--model.encoder-hidden", "64", "--model.decoder-hidden", "64"]
    monkeypatch.setattr(sys, "argv", args)
    prior.main()
    assert (tmp_path / "cli" / "model_5.pt").is_file()
