"""The terrain curriculum: a robot that crossed most of its tile moves one difficulty row up, one
that covered much less than its command asked moves one row down, and one past the hardest row
restarts on a random row (legged_gym's game-inspired curriculum on the paper's terrains)."""

from __future__ import annotations

import numpy as np

from tgmp_train.envs.config import TerrainConfig
from tgmp_train.envs.terrain_grid import TileTable


def next_rows(
    cfg: TerrainConfig,
    tiles: TileTable,
    num_rows: int,
    row: np.ndarray,
    tile: np.ndarray,
    progress_xy: np.ndarray,
    commanded_distance: np.ndarray,
    rng: np.random.Generator,
) -> np.ndarray:
    """The difficulty rows of robots whose episodes just ended.

    Args:
        cfg: Promotion and demotion fractions.
        tiles: The grid's tile table.
        num_rows: Number of difficulty rows.
        row: (K,) each robot's current row.
        tile: (K,) each robot's tile id.
        progress_xy: (K, 2) base displacement from the spawn point, m.
        commanded_distance: (K,) distance the forward command asked for over the episode, m.
        rng: Draws the rows of robots that solved the hardest row.

    Returns:
        (K,) the new rows, in [0, num_rows).
    """
    heading = np.stack([np.cos(tiles.heading[tile]), np.sin(tiles.heading[tile])], axis=1)
    progress = np.sum(progress_xy * heading, axis=1)
    length = np.sum(np.abs(tiles.size[tile] * heading), axis=1)
    traversal = tiles.traversal[tile]
    up = traversal & (progress > cfg.promote_fraction * length)
    down = traversal & (progress < cfg.demote_fraction * commanded_distance) & ~up
    new = row + up.astype(np.int64) - down.astype(np.int64)
    solved = new >= num_rows
    new[solved] = rng.integers(0, num_rows, size=int(solved.sum()))
    return np.clip(new, 0, num_rows - 1)
