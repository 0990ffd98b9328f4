"""Training the T-GMP prior (the terrain-conditioned CVAE) on state-terrain datasets.

``python -m tgmp_train.runners.prior --datasets flat.mcap stairs.mcap --run-dir runs/prior``

Every episode is split in time: ``holdout_fraction`` of its steps, in ``holdout_blocks`` stretches
spread over it, are held out, and held-out windows never overlap training windows. The loop logs
``train/*`` and ``eval/*`` scalars to TensorBoard, shows a tqdm progress bar, writes
``model_<iteration>.pt`` checkpoints (model, optimiser, iteration, RNG state, both configs) and
resumes from one with ``--resume``.
"""

from __future__ import annotations

import logging
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
import tyro
from torch.utils.tensorboard import SummaryWriter
from tqdm import tqdm

from tgmp_train.data.dataset import StateTerrainDataset, WindowSampler
from tgmp_train.data.robot import NUM_JOINTS, RobotSpec
from tgmp_train.modules.cvae import TGMPCVAE, CVAEConfig

logger = logging.getLogger(__name__)


@dataclass
class PriorConfig:
    """Training of the T-GMP CVAE."""

    datasets: list[Path]
    """State-terrain datasets (``.mcap``) to train on, joined."""
    run_dir: Path = Path("runs/prior")
    """Where TensorBoard logs and checkpoints go."""
    iterations: int = 20_000
    """Gradient steps in total (a resumed run continues up to this count)."""
    batch_size: int = 256
    """Windows per gradient step."""
    learning_rate: float = 1e-3
    """Adam learning rate."""
    beta: float = 1.0
    """KL weight of the beta-VAE loss (after the warm-up)."""
    beta_start: float = 100.0
    """KL weight at iteration 0, decayed geometrically to ``beta`` over ``beta_warmup`` iterations.
    Starting with a large weight keeps z nearly uninformative at first, so the decoder learns what
    the terrain alone predicts (the terrain-dependent style) before z takes up the rest; started
    low, z learns everything and the decoder learns to ignore the height map."""
    beta_warmup: int = 2_000
    """Iterations of the KL-weight decay (0: ``beta`` throughout)."""
    max_grad_norm: float = 1.0
    """Gradient-norm clip."""
    holdout_fraction: float = 0.1
    """Fraction of every episode held out for evaluation."""
    holdout_blocks: int = 10
    """Held-out stretches per episode, spread evenly over it (1: only the end of each episode)."""
    eval_every: int = 500
    """Iterations between held-out evaluations."""
    eval_windows: int = 4096
    """Held-out windows per evaluation (all of them when fewer)."""
    checkpoint_every: int = 5_000
    """Iterations between checkpoints (one is always written at the end)."""
    resume: Path | None = None
    """Checkpoint to resume from."""
    urdf: Path | None = None
    """Robot URDF for the joint limits; the project's Kuavo 4Pro model when omitted."""
    model: CVAEConfig = field(default_factory=CVAEConfig)
    """Network sizes."""
    seed: int = 0
    """Seed of torch's generators."""
    device: str = "cpu"
    """Torch device."""
    threads: int | None = None
    """CPU threads for torch's operators (torch's default when omitted; 1 is fastest on a busy machine)."""
    progress: bool = True
    """Show a progress bar."""


class NonFiniteLossError(RuntimeError):
    """The training loss became NaN or infinite."""


class PriorRunner:
    """Owns the model, optimiser, samplers and logging of one prior training run.

    Args:
        config: The run's configuration.
        dataset: Training data; read from ``config.datasets`` when omitted.
    """

    def __init__(self, config: PriorConfig, dataset: StateTerrainDataset | None = None) -> None:
        self.config = config
        self.device = torch.device(config.device)
        if config.threads is not None:
            torch.set_num_threads(config.threads)
        torch.manual_seed(config.seed)
        if dataset is None:
            dataset = StateTerrainDataset.concatenate([StateTerrainDataset.load(p) for p in config.datasets])
        horizon = config.model.horizon
        self.train_data, self.held_out_data = dataset.split(
            config.holdout_fraction, horizon, config.holdout_blocks
        )
        self.train_sampler = WindowSampler(self.train_data, horizon, self.device)
        self.held_out_sampler = WindowSampler(self.held_out_data, horizon, self.device)
        robot = RobotSpec.from_urdf(config.urdf)
        self.model = TGMPCVAE.from_data(
            config.model,
            torch.as_tensor(self.train_data.states),
            torch.as_tensor(self.train_data.height_maps),
            torch.as_tensor(robot.lower, dtype=torch.float32),
            torch.as_tensor(robot.upper, dtype=torch.float32),
        ).to(self.device)
        self.optimizer = torch.optim.Adam(self.model.parameters(), lr=config.learning_rate)
        self.generator = torch.Generator(device=self.device).manual_seed(config.seed)
        self.iteration = 0
        if config.resume is not None:
            self.load(config.resume)

    def save(self, path: Path) -> None:
        """Writes a checkpoint (model with normalisation, optimiser, iteration, RNG, configs)."""
        path.parent.mkdir(parents=True, exist_ok=True)
        torch.save(
            {
                **self.model.checkpoint(),
                "optimizer": self.optimizer.state_dict(),
                "iteration": self.iteration,
                "generator": self.generator.get_state(),
                "train_config": {k: str(v) for k, v in asdict(self.config).items()},
            },
            path,
        )

    def load(self, path: Path) -> None:
        """Restores a checkpoint written by :meth:`save`.

        Raises:
            ValueError: The checkpoint's network sizes differ from this run's.
        """
        checkpoint = torch.load(path, map_location=self.device, weights_only=True)
        saved = CVAEConfig(
            **{k: tuple(v) if isinstance(v, list) else v for k, v in checkpoint["cvae_config"].items()}
        )
        if saved != self.config.model:
            raise ValueError(
                f"{path} holds a model of sizes {saved}, this run is configured for {self.config.model}"
            )
        self.model.load_state_dict(checkpoint["model"])
        self.optimizer.load_state_dict(checkpoint["optimizer"])
        self.generator.set_state(checkpoint["generator"])
        self.iteration = int(checkpoint["iteration"])

    def beta(self) -> float:
        """The KL weight at the current iteration (geometric decay from ``beta_start`` to ``beta``)."""
        cfg = self.config
        if cfg.beta_warmup <= 0 or self.iteration >= cfg.beta_warmup:
            return cfg.beta
        fraction = self.iteration / cfg.beta_warmup
        return float(cfg.beta_start * (cfg.beta / cfg.beta_start) ** fraction)

    @torch.no_grad()
    def evaluate(self) -> dict[str, float]:
        """Reconstruction error (posterior mean, decoded from ``h_t``) on held-out and training windows.

        Returns:
            On held-out windows: ``recon_mse`` (normalised units, per element) and RMSEs in
            physical units, ``q_rmse`` (rad), ``qdot_rmse`` (rad/s), ``ee_rmse`` (m); on training
            windows: ``train_recon_mse``.
        """
        self.model.eval()
        metrics = self._reconstruction(self.held_out_sampler)
        metrics["train_recon_mse"] = self._reconstruction(self.train_sampler)["recon_mse"]
        self.model.train()
        return metrics

    def _reconstruction(self, sampler: WindowSampler) -> dict[str, float]:
        count = min(self.config.eval_windows, sampler.num_windows)
        index = torch.linspace(0, sampler.num_windows - 1, count, device=self.device).long()
        states, heights = sampler.windows(index)
        recon = self.model.reconstruct(states, heights)
        n = NUM_JOINTS
        err = recon - states
        norm_err = self.model.normalize_states(recon) - self.model.normalize_states(states)
        return {
            "recon_mse": float(norm_err.square().mean()),
            "q_rmse": float(err[..., :n].square().mean().sqrt()),
            "qdot_rmse": float(err[..., n : 2 * n].square().mean().sqrt()),
            "ee_rmse": float(err[..., 2 * n :].square().mean().sqrt()),
        }

    def learn(self) -> dict[str, Any]:
        """Trains up to ``config.iterations``.

        Returns:
            ``eval_history`` (list of (iteration, metrics)), ``final`` (metrics at the end) and
            ``checkpoint`` (path of the last checkpoint).

        Raises:
            NonFiniteLossError: The loss became NaN or infinite.
        """
        cfg = self.config
        cfg.run_dir.mkdir(parents=True, exist_ok=True)
        writer = SummaryWriter(log_dir=str(cfg.run_dir))
        history: list[tuple[int, dict[str, float]]] = []
        if self.iteration == 0:
            first = self.evaluate()
            history.append((0, first))
            for key, value in first.items():
                writer.add_scalar(f"eval/{key}", value, 0)
        bar = tqdm(total=cfg.iterations, initial=self.iteration, disable=not cfg.progress, desc="T-GMP prior")
        checkpoint = cfg.run_dir / f"model_{self.iteration}.pt"
        self.model.train()
        while self.iteration < cfg.iterations:
            states, heights = self.train_sampler.sample(cfg.batch_size, self.generator)
            terms = self.model.loss(states, heights, self.beta())
            loss = terms["loss"]
            values = {key: value.detach().item() for key, value in terms.items()}
            if not math.isfinite(values["loss"]):
                raise NonFiniteLossError(f"loss is {values['loss']} at iteration {self.iteration}")
            self.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(self.model.parameters(), cfg.max_grad_norm)
            self.optimizer.step()
            self.iteration += 1
            bar.update(1)
            if self.iteration % 50 == 0 or self.iteration == cfg.iterations:
                for key, value in values.items():
                    writer.add_scalar(f"train/{key}", value, self.iteration)
                writer.add_scalar("train/beta", self.beta(), self.iteration)
                bar.set_postfix(recon=f"{values['recon_mse']:.4f}", kl=f"{values['kl']:.2f}")
            if self.iteration % cfg.eval_every == 0 or self.iteration == cfg.iterations:
                metrics = self.evaluate()
                history.append((self.iteration, metrics))
                for key, value in metrics.items():
                    writer.add_scalar(f"eval/{key}", value, self.iteration)
            if self.iteration % cfg.checkpoint_every == 0 or self.iteration == cfg.iterations:
                checkpoint = cfg.run_dir / f"model_{self.iteration}.pt"
                self.save(checkpoint)
        bar.close()
        writer.close()
        final = history[-1][1] if history else self.evaluate()
        return {"eval_history": history, "final": final, "checkpoint": checkpoint}


def main() -> None:
    """Command-line entry point."""
    logging.basicConfig(level=logging.INFO)
    config = tyro.cli(PriorConfig)
    result = PriorRunner(config).learn()
    logger.info("held-out reconstruction: %s; checkpoint %s", result["final"], result["checkpoint"])


if __name__ == "__main__":
    np.set_printoptions(precision=4)
    main()
