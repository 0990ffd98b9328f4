"""The training and evaluation terrains: tiles from `tgmp.Terrain.generate`, composed by `tgmp`.

The grid follows `tgmp.Terrain.grid`: rows run along +x, one row per difficulty level (easiest at
x = 0), columns along +y, one column per terrain kind. Every tile carries its `TileInfo` (start
pose, heading, goal line) from the Rust generator, so spawning, the curriculum and the success
protocol use the same geometry facts as MuJoCo and the height scanner. There is no terrain
geometry in Python: this module only chooses parameters and reads tile metadata.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import tgmp
import torch

from tgmp_train.envs.config import EvalConfig, TerrainConfig


@dataclass(frozen=True)
class TileTable:
    """Tile metadata as arrays, indexed by tile id = row * num_cols + col.

    Attributes:
        kinds: (T,) kind name of each tile.
        start: (T, 3) start position (x, y, ground z), m.
        heading: (T,) start yaw, rad.
        goal: (T, 3) a point of the goal line, m.
        goal_direction: (T, 2) unit direction in which the goal line is crossed.
        size: (T, 2) tile extent along x and y, m.
        center: (T, 3) the tile's centre (x, y, from its origin and size) at the start's ground z:
            where a training robot on a tile that is not crossed (flat) spawns, with room to walk
            any way.
        traversal: (T,) whether the tile is crossed forward towards its goal line at the traverse speed
            (every training kind but flat; every evaluation tile, flat included).

    The table built from the terrain holds numpy arrays; `to` gives its numeric columns as torch
    tensors on a device (the environment's per-step lookups).
    """

    kinds: np.ndarray
    start: np.ndarray | torch.Tensor
    heading: np.ndarray | torch.Tensor
    goal: np.ndarray | torch.Tensor
    goal_direction: np.ndarray | torch.Tensor
    size: np.ndarray | torch.Tensor
    center: np.ndarray | torch.Tensor
    traversal: np.ndarray | torch.Tensor

    def to(self, device: torch.device) -> TileTable:
        """The table with every column but `kinds` (names stay numpy) as a tensor on ``device``."""
        columns = {
            f.name: torch.as_tensor(getattr(self, f.name), device=device)
            for f in dataclasses.fields(self)
            if f.name != "kinds"
        }
        return TileTable(kinds=self.kinds, **columns)


class TerrainGrid:
    """One `tgmp.Terrain` holding every tile, with its MJCF and tile table.

    Args:
        rows: rows[r][c] is the (kind, params) of the tile at difficulty r, column c.
        pitch: Tile spacing along x and y, m.
        seed: Generator seed (tile (r, c) uses seed + r * num_cols + c).
        flat_traversal: Flat tiles are crossed forward too (the evaluation tiles) rather than walked
            with the flat-tile command modes (training).
    """

    def __init__(
        self, rows: list[list[tuple[str, dict]]], pitch: float, seed: int, flat_traversal: bool = False
    ):
        self.num_rows = len(rows)
        self.num_cols = len(rows[0])
        tiles = [
            [
                tgmp.Terrain.generate(
                    kind, seed=seed + r * self.num_cols + c, size_x=pitch, size_y=pitch, **params
                )
                for c, (kind, params) in enumerate(row)
            ]
            for r, row in enumerate(rows)
        ]
        self.terrain = tgmp.Terrain.grid(tiles, (pitch, pitch))
        self.tiles = _tile_table(self.terrain.tiles, flat_traversal)
        self.col_kinds = [kind for kind, _ in rows[0]]

    @classmethod
    def training(cls, cfg: TerrainConfig) -> TerrainGrid:
        """The curriculum grid: `cfg.num_rows` difficulty rows by `cfg.kinds` columns.

        Raises:
            ValueError: A kind has no levels configured.
        """
        rows = []
        for r in range(cfg.num_rows):
            row = []
            for kind in cfg.kinds:
                levels = cfg.levels.get(kind)
                if not levels:
                    raise ValueError(f"TerrainConfig.levels has no entry for kind {kind!r}")
                row.append((kind, dict(levels[min(r, len(levels) - 1)])))
            rows.append(row)
        return cls(rows, cfg.tile_size, cfg.seed)

    @classmethod
    def evaluation(cls, cfg: EvalConfig, tile_size: float, seed: int) -> TerrainGrid:
        """One row of the evaluation tiles (the paper's seven terrains and flat ground), each crossed
        forward to its goal line.

        Raises:
            ValueError: An evaluation kind has no parameters configured.
        """
        row = []
        for kind in cfg.kinds:
            if kind not in cfg.params:
                raise ValueError(f"EvalConfig.params has no entry for kind {kind!r}")
            row.append((kind, dict(cfg.params[kind])))
        return cls([row], tile_size, seed, flat_traversal=True)

    def tile_id(self, row: np.ndarray, col: np.ndarray) -> np.ndarray:
        """(K,) tile ids of grid cells (row, col)."""
        return row * self.num_cols + col

    def mjcf(self) -> str:
        """MJCF of the whole grid (`tgmp.Terrain.to_mjcf`)."""
        return self.terrain.to_mjcf()


def _tile_table(tiles: list, flat_traversal: bool) -> TileTable:
    def attr(name: str) -> list:
        return [getattr(t, name) for t in tiles]

    kinds = np.array(attr("kind"))
    start = np.array(attr("start"), dtype=np.float64)
    size = np.array(attr("size"), dtype=np.float64)
    center = start.copy()
    center[:, :2] = np.array(attr("origin"), dtype=np.float64) + 0.5 * size
    return TileTable(
        kinds=kinds,
        start=start,
        heading=np.array(attr("heading"), dtype=np.float64),
        goal=np.array(attr("goal"), dtype=np.float64),
        goal_direction=np.array(attr("goal_direction"), dtype=np.float64),
        size=size,
        center=center,
        traversal=(kinds != "flat") | flat_traversal,
    )
