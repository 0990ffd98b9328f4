"""Ground heights under points of the robot, from one batched downward ray cast into the terrain
(`tgmp.Terrain.ray_cast`, the runtime's geometry code)."""

from __future__ import annotations

import numpy as np
import tgmp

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
