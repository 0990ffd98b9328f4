"""Building the AMP expert sources from project artefacts: a T-GMP checkpoint, state-terrain
datasets, or robot motion files (the privileged experts' terrain motions).

The data modules (which need the ``tgmp`` bindings for the robot kinematics) are imported by the
functions that read data files, so that the decoder source works without them.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch

from tgmp_train.algorithms.amp import DatasetExpertSource, DecoderExpertSource
from tgmp_train.modules.cvae import TGMPCVAE
from tgmp_train.runners.protocol import SCAN_SHAPE

if TYPE_CHECKING:
    from tgmp_train.data.motion import Motion
    from tgmp_train.data.robot import RobotSpec


class CVAEPrior:
    """The T-GMP decoder behind the :class:`~tgmp_train.runners.protocol.MotionPrior` interface.

    Args:
        model: A trained CVAE (put in eval mode; its weights are not trained further).
        generator: Random generator of the latents, on the model's device.
    """

    def __init__(self, model: TGMPCVAE, generator: torch.Generator | None = None) -> None:
        self.model = model.eval()
        self.generator = generator
        self.horizon = int(model.config.horizon)

    @classmethod
    def load(cls, path: Path, device: str = "cpu", seed: int = 0) -> CVAEPrior:
        """Loads a checkpoint written by the prior runner (``tgmp-train train-prior``).

        Args:
            path: The ``model_<iteration>.pt`` file.
            device: Torch device of the decoder.
            seed: Seed of the latent draws.

        Returns:
            The prior.
        """
        model = TGMPCVAE.from_checkpoint(path, map_location=device)
        return cls(model, torch.Generator(device=device).manual_seed(seed))

    @torch.no_grad()
    def generate(self, height_scan: torch.Tensor) -> torch.Tensor:
        """Windows ``s_t .. s_t+T-1`` decoded from z ~ N(0, I) and each height map.

        Args:
            height_scan: Flattened scans, shape (B, 63), metres.

        Returns:
            States, shape (B, horizon, 64), physical units.
        """
        return self.model.sample(height_scan.reshape(-1, *SCAN_SHAPE), self.generator)


def decoder_source(path: Path, device: str = "cpu", seed: int = 0) -> DecoderExpertSource:
    """Expert transitions generated online by a trained T-GMP decoder.

    Args:
        path: CVAE checkpoint.
        device: Torch device of the decoder.
        seed: Seed of the latents and of the index draws.

    Returns:
        The expert source.
    """
    return DecoderExpertSource(CVAEPrior.load(path, device, seed), torch.Generator().manual_seed(seed))


def dataset_source(
    paths: Sequence[Path], kinds: Sequence[str] | None = None, device: str = "cpu", seed: int = 0
) -> DatasetExpertSource:
    """Expert transitions drawn at random from state-terrain datasets (AMP, "Ours w/o CVAE").

    Args:
        paths: Dataset ``.mcap`` files, joined.
        kinds: Keep only episodes on these terrain kinds (all when None).
        device: Torch device of the returned tensors.
        seed: Seed of the draws.

    Returns:
        The expert source.

    Raises:
        ValueError: No path given, or no episode of the requested kinds.
    """
    from tgmp_train.data.dataset import StateTerrainDataset

    if not paths:
        raise ValueError("a dataset expert source needs at least one state-terrain dataset")
    data = StateTerrainDataset.concatenate([StateTerrainDataset.load(p) for p in paths])
    sequences = [
        torch.from_numpy(data.states[start : start + length])
        for start, length, terrain in zip(
            data.episode_starts, data.episode_lengths, data.terrains, strict=True
        )
        if kinds is None or terrain.kind in kinds
    ]
    if not sequences:
        raise ValueError(f"no episode of the terrain kinds {list(kinds or [])} in {[str(p) for p in paths]}")
    return DatasetExpertSource(sequences, device, torch.Generator().manual_seed(seed))


def motion_states(motion: Motion, robot: RobotSpec, dt: float) -> torch.Tensor:
    """Expert states ``s = [q, qdot, p_ee]`` of a kinematic motion, resampled to the policy rate.

    Joint positions are interpolated linearly at multiples of ``dt``; velocities are their finite
    differences (``Motion.dof_vel`` after resampling); end effectors come from the Rust kinematics.

    Args:
        motion: A robot motion (policy joint order).
        robot: The robot (kinematics).
        dt: Policy step, s.

    Returns:
        States, shape (L, 64), float32.
    """
    times = np.arange(0.0, motion.duration + 1e-9, dt)
    source = np.arange(motion.num_frames) * motion.dt
    q = np.stack(
        [np.interp(times, source, motion.dof_pos[:, j]) for j in range(motion.dof_pos.shape[1])], axis=1
    )
    qdot = np.gradient(q, dt, axis=0) if len(times) > 1 else np.zeros_like(q)
    ee = robot.end_effector_positions(q).reshape(len(times), -1)
    return torch.from_numpy(np.concatenate([q, qdot, ee], axis=1).astype(np.float32))


def motion_source(
    paths: Sequence[Path], dt: float, device: str = "cpu", seed: int = 0
) -> DatasetExpertSource:
    """Expert transitions from robot motion files (a privileged expert's terrain motions).

    Args:
        paths: Motion files (GMR ``.pkl`` or Leju ``.csv``), clamped into the joint limits on load.
        dt: Policy step, s.
        device: Torch device of the returned tensors.
        seed: Seed of the draws.

    Returns:
        The expert source.

    Raises:
        ValueError: No path given.
        MotionError: A file cannot be read.
    """
    from tgmp_train.data.loaders import load_motion
    from tgmp_train.data.robot import RobotSpec

    if not paths:
        raise ValueError("a motion expert source needs at least one motion file")
    robot = RobotSpec.from_urdf()
    sequences = [motion_states(load_motion(p, robot)[0], robot, dt) for p in paths]
    return DatasetExpertSource(sequences, device, torch.Generator().manual_seed(seed))
