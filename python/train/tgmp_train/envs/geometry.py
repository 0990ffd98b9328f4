"""Ground heights under points of the robot, from one batched downward ray cast into the terrain
(`tgmp.Terrain.ray_cast`, the runtime's geometry code), and the host/device hand-over of the
values the `tgmp` calls take and give.

The `tgmp` calls run in Rust on the host and take numpy arrays; the environment's state lives in
torch tensors on the physics backend's device. `host` hands a tensor to them (a zero-copy view on
the CPU), `to_device` brings their results back.
"""

from __future__ import annotations

import numpy as np
import tgmp
import torch

#: Rays start this far above the point they measure (so a point slightly below ground still hits), m.
RAY_LIFT = 1.0
#: Longest downward ray, m.
RAY_MAX = 5.0


def ground_below(terrain: tgmp.Terrain, points: np.ndarray) -> np.ndarray:
    """The terrain height under each point.

    Args:
        terrain: The terrain.
        points: (M, 3) world points, m.

    Returns:
        (M,) height of the first terrain surface below each point (from RAY_LIFT above it, down to
        RAY_MAX), m; -inf where no surface is within reach (over a gap).
    """
    origins = points + np.array([0.0, 0.0, RAY_LIFT])
    down = np.tile(np.array([0.0, 0.0, -1.0]), (origins.shape[0], 1))
    dist = terrain.ray_cast(origins, down, RAY_MAX)
    return np.where(np.isfinite(dist), origins[:, 2] - dist, -np.inf)


def host(x: torch.Tensor) -> np.ndarray:
    """A C-contiguous host numpy array of ``x`` for a `tgmp` call (a zero-copy view of a
    contiguous CPU tensor, a copy from any other device)."""
    return x.detach().contiguous().cpu().numpy()


def to_device(x: np.ndarray, on: torch.device) -> torch.Tensor:
    """A host array (a `tgmp` result or a random draw) as a tensor on device ``on`` (shares the
    array's memory on the CPU)."""
    return torch.from_numpy(np.ascontiguousarray(x)).to(on)
