"""The evaluation protocol's geometry: jittered starts on each tile's start platform (checked to
keep the robot's footprint on it), the goal-line test, and success rates per terrain.

The jittered starts are draws of the evaluation start stream, made on the host with the tile table's
numpy columns; the goal-line test runs every step, in torch on the environment's device."""

from __future__ import annotations

import numpy as np
import torch

from tgmp_train.envs.config import EvalConfig
from tgmp_train.envs.geometry import ground_below
from tgmp_train.envs.terminations import Outcome
from tgmp_train.envs.terrain_grid import TerrainGrid, TileTable

#: Half-extent of the robot's standing footprint around the base, m (feet ~0.25 m long, ~0.2 m
#: apart): the part of the start platform a jittered start must keep under the robot.
FOOTPRINT = 0.25
#: Largest height difference to the tile's start z that still counts as the start platform, m.
PLATFORM_TOL = 1e-6


def check_start_jitter(grid: TerrainGrid, ev: EvalConfig) -> None:
    """Check the evaluation start jitter keeps the robot's footprint on every start platform.

    Casts one downward ray at each corner of the footprint-expanded jitter rectangle around each
    tile's start; every corner must hit the ground at the start's height.

    Raises:
        ValueError: A jitter half-width is negative or not finite, or a jittered start can leave
            a tile's start platform (the message names the tile kind).
    """
    widths = {
        "start_jitter_longitudinal": ev.start_jitter_longitudinal,
        "start_jitter_lateral": ev.start_jitter_lateral,
        "start_jitter_yaw": ev.start_jitter_yaw,
        "start_joint_noise": ev.start_joint_noise,
    }
    for name, value in widths.items():
        if not (np.isfinite(value) and value >= 0.0):
            raise ValueError(f"EvalConfig.{name} must be finite and >= 0, got {value}")
    tiles = grid.tiles
    corners = np.array([[1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]])
    half = np.array([ev.start_jitter_longitudinal, ev.start_jitter_lateral]) + FOOTPRINT
    local = corners * half  # (4, 2) along / across the heading
    c, s = np.cos(tiles.heading), np.sin(tiles.heading)
    dx = c[:, None] * local[None, :, 0] - s[:, None] * local[None, :, 1]
    dy = s[:, None] * local[None, :, 0] + c[:, None] * local[None, :, 1]
    points = np.repeat(tiles.start[:, None, :], 4, axis=1)
    points[:, :, 0] += dx
    points[:, :, 1] += dy
    ground = ground_below(grid.terrain, points.reshape(-1, 3)).reshape(-1, 4)
    off = ~(np.abs(ground - tiles.start[:, 2:3]) <= PLATFORM_TOL)  # a miss (-inf) is off
    if np.any(off):
        bad = sorted(set(tiles.kinds[np.any(off, axis=1)].tolist()))
        raise ValueError(
            f"EvalConfig start jitter (longitudinal {ev.start_jitter_longitudinal} m, lateral "
            f"{ev.start_jitter_lateral} m, plus a {FOOTPRINT} m footprint) leaves the start "
            f"platform of the evaluation tile(s) {bad}"
        )


def jittered_starts(
    ev: EvalConfig,
    start: np.ndarray,
    heading: np.ndarray,
    q0: np.ndarray,
    joint_limits: np.ndarray,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Randomised starts of evaluation trials around the tiles' start poses (`EvalConfig`).

    Draws, from ``rng``, a (K, 2) offset uniform in +-(longitudinal, lateral) half-widths in the
    tile-heading frame, a (K,) yaw offset and (K, 26) joint noise, in that order.

    Args:
        ev: Jitter half-widths.
        start: (K, 3) the tiles' start positions (x, y, ground z), m.
        heading: (K,) the tiles' start yaws, rad.
        q0: (26,) the default joint positions, rad.
        joint_limits: (26, 2) joint position limits, rad.
        rng: The evaluation start stream.

    Returns:
        start: (K, 3) jittered start positions (same ground z: the platform is flat).
        heading: (K,) jittered start yaws, rad.
        q: (K, 26) start joint positions, rad, q0 plus noise clipped to the joint limits.
    """
    k = start.shape[0]
    half = np.array([ev.start_jitter_longitudinal, ev.start_jitter_lateral])
    along, across = (rng.uniform(-1.0, 1.0, size=(k, 2)) * half).T
    yaw = rng.uniform(-1.0, 1.0, size=k) * ev.start_jitter_yaw
    noise = rng.uniform(-1.0, 1.0, size=(k, q0.size)) * ev.start_joint_noise
    c, s = np.cos(heading), np.sin(heading)
    start = start.copy()
    start[:, 0] += c * along - s * across
    start[:, 1] += s * along + c * across
    q = np.clip(q0 + noise, joint_limits[:, 0], joint_limits[:, 1])
    return start, heading + yaw, q


def crossed_goal(tiles: TileTable, tile: torch.Tensor, base_xy: torch.Tensor) -> torch.Tensor:
    """(N,) whether each robot's base has crossed its traversal tile's goal line.

    Args:
        tiles: The tile table, as tensors on the device of ``tile`` (`TileTable.to`).
        tile: (N,) each robot's tile id.
        base_xy: (N, 2) base positions, m.
    """
    offset = base_xy - tiles.goal[tile, :2]
    crossed = torch.sum(offset * tiles.goal_direction[tile], dim=1) >= 0.0
    return crossed & tiles.traversal[tile]


def success_rates(outcomes: list[tuple[str, int]]) -> dict[str, float]:
    """Success rate per terrain kind over finished trials given as (kind, `Outcome`) pairs."""
    rates: dict[str, list[int]] = {}
    for kind, outcome in outcomes:
        rates.setdefault(kind, []).append(int(outcome == Outcome.SUCCESS))
    return {kind: float(np.mean(v)) for kind, v in rates.items()}
