"""The terrain curriculum: a robot that crossed most of its tile moves one difficulty row up, one
that covered much less than its command asked moves one row down, and one past the hardest row
restarts on a random row (legged_gym's game-inspired curriculum on the paper's terrains). Torch on
the environment's device; the random rows come from the environment's numpy generator."""

from __future__ import annotations

import numpy as np
import torch

from tgmp_train.envs.config import TerrainConfig
from tgmp_train.envs.terrain_grid import TileTable


def next_rows(
    cfg: TerrainConfig,
    tiles: TileTable,
    num_rows: int,
    row: torch.Tensor,
    tile: torch.Tensor,
    progress_xy: torch.Tensor,
    commanded_distance: torch.Tensor,
    rng: np.random.Generator,
) -> torch.Tensor:
    """The difficulty rows of robots whose episodes just ended.

    Args:
        cfg: Promotion and demotion fractions.
        tiles: The grid's tile table, as tensors on the device of ``row`` (`TileTable.to`).
        num_rows: Number of difficulty rows.
        row: (K,) each robot's current row.
        tile: (K,) each robot's tile id.
        progress_xy: (K, 2) base displacement from the spawn point, m.
        commanded_distance: (K,) distance the forward command asked for over the episode, m.
        rng: Draws the rows of robots that solved the hardest row.

    Returns:
        (K,) the new rows, in [0, num_rows).
    """
    heading = torch.stack([torch.cos(tiles.heading[tile]), torch.sin(tiles.heading[tile])], dim=1)
    progress = torch.sum(progress_xy * heading, dim=1)
    length = torch.sum(torch.abs(tiles.size[tile] * heading), dim=1)
    traversal = tiles.traversal[tile]
    up = traversal & (progress > cfg.promote_fraction * length)
    down = traversal & (progress < cfg.demote_fraction * commanded_distance) & ~up
    new = row + up.to(torch.int64) - down.to(torch.int64)
    solved = new >= num_rows
    draws = rng.integers(0, num_rows, size=int(solved.sum()))
    new[solved] = torch.from_numpy(draws).to(new.device)
    return torch.clamp(new, 0, num_rows - 1)
