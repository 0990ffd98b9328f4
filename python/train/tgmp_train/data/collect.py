"""Collecting state-terrain data: expert states of a motion, and kinematic playback on a terrain.

:func:`expert_states` turns a motion into the 64-number expert states (q, finite-difference qdot,
end effectors from the Rust kinematics). :func:`play_motion_on_terrain` places a motion on a
``tgmp.Terrain``, scans the 9 x 7 height map under the base at every step
(``tgmp.HeightScanner.scan``) and writes one episode. Policy rollouts in the MuJoCo environment
feed the same :class:`~tgmp_train.data.dataset.DatasetWriter` step by step.

Command line (writes one episode per motion file)::

    python -m tgmp_train.data.collect --motions a.csv b.pkl --terrain-kind flat --out flat.mcap
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt
import tgmp
import tyro
from scipy.spatial.transform import Rotation

from tgmp_train.data.dataset import DatasetWriter, TerrainInfo
from tgmp_train.data.loaders import load_motion
from tgmp_train.data.motion import Motion
from tgmp_train.data.robot import RobotSpec

logger = logging.getLogger(__name__)

#: Default step of the dataset: the policy's control period (50 Hz), seconds.
DEFAULT_DT = 0.02


def expert_states(motion: Motion, robot: RobotSpec) -> npt.NDArray[np.float64]:
    """Expert states ``s_t = [q, qdot, p_ee]`` of every frame (assembled by the Rust core).

    Args:
        motion: The motion (at the dataset's frame rate).
        robot: The robot; end effectors come from its Rust kinematics.

    Returns:
        Shape (T, 64): q (26), qdot by central differences (26), left sole, right sole, left hand,
        right hand in the root frame (4 x 3).
    """
    return robot.expert_states(motion.dof_pos, motion.dof_vel())


def place_motion(motion: Motion, x: float, y: float, yaw: float, z_offset: float = 0.0) -> Motion:
    """Moves a motion so its first base position is at (x, y) and its first heading is ``yaw``.

    Args:
        motion: The motion.
        x: World x of the first frame's base, metres.
        y: World y of the first frame's base, metres.
        yaw: World heading of the first frame, radians.
        z_offset: Added to every base height, metres.

    Returns:
        The moved motion (joint positions unchanged).
    """
    turn = yaw - float(motion.root_yaw()[0])
    c, s = np.cos(turn), np.sin(turn)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    rel = motion.root_pos - motion.root_pos[0] * np.array([1.0, 1.0, 0.0])
    pos = rel @ rot.T + np.array([x, y, z_offset])
    quat = (Rotation.from_euler("z", turn) * Rotation.from_quat(motion.root_quat, scalar_first=True)).as_quat(
        scalar_first=True
    )
    return Motion(
        fps=motion.fps,
        root_pos=pos,
        root_quat=quat,
        dof_pos=motion.dof_pos,
        joint_names=motion.joint_names,
        local_body_pos=motion.local_body_pos,
        link_body_list=motion.link_body_list,
    )


def place_on_tile(motion: Motion, terrain: tgmp.Terrain, z_offset: float = 0.0) -> Motion:
    """Moves a motion to the start pose of a generated terrain tile (``terrain.tile_info``).

    Args:
        motion: The motion (base heights above flat ground at z = 0).
        terrain: A terrain from ``tgmp.Terrain.generate``; a hand-built terrain (no tile) leaves
            the motion where it is, apart from ``z_offset``.
        z_offset: Added to the base height on top of the tile's start ground height, metres.

    Returns:
        The moved motion.
    """
    tile = terrain.tile_info
    if tile is None:
        return place_motion(motion, *motion.root_pos[0, :2], float(motion.root_yaw()[0]), z_offset)
    x, y, ground = tile.start
    return place_motion(motion, x, y, tile.heading, ground + z_offset)


def play_motion_on_terrain(
    motion: Motion,
    robot: RobotSpec,
    terrain: tgmp.Terrain,
    terrain_info: TerrainInfo,
    writer: DatasetWriter,
    scanner: tgmp.HeightScanner | None = None,
    stream: int = 0,
) -> int:
    """Plays a motion kinematically on a terrain and writes it as one episode.

    The motion is resampled to the writer's ``dt``; the height map of each step is scanned at
    the base position and heading.

    Args:
        motion: The motion, already placed on the terrain (see :func:`place_motion`).
        robot: The robot.
        terrain: The terrain the height maps are scanned on.
        terrain_info: Kind, parameters and seed recorded with the episode.
        writer: Destination.
        scanner: Height scanner; the contract's default 9 x 7 pattern when omitted.
        stream: Writer stream to use.

    Returns:
        Number of steps written.
    """
    scanner = scanner or tgmp.HeightScanner()
    played = motion.resample(1.0 / writer.dt)
    states = expert_states(played, robot)
    heights = np.asarray(
        scanner.scan(terrain, np.ascontiguousarray(played.root_pos), np.ascontiguousarray(played.root_yaw())),
        dtype=np.float64,
    )
    writer.begin_episode(terrain_info, stream)
    writer.add_steps(states, heights, np.full(played.num_frames, stream))
    return writer.end_episode(stream)


@dataclass
class CollectConfig:
    """Kinematic playback of motion files on a generated terrain, written as a dataset."""

    motions: list[Path]
    """Robot motion files (GMR ``.pkl`` or Leju ``.csv``), one episode each."""
    out: Path
    """Destination ``.mcap`` dataset."""
    terrain_kind: str = "flat"
    """Terrain kind (docs/specification.md section 4)."""
    terrain_params: dict[str, float] = field(default_factory=dict)
    """Terrain parameters passed to ``tgmp.Terrain.generate``."""
    seed: int = 0
    """Terrain seed."""
    start: tuple[float, float, float] | None = None
    """Where each motion starts: base x, y (metres) and heading (radians); the generated tile's
    start pose when omitted (its ground height is then added to the base height)."""
    z_offset: float = 0.0
    """Added to the motion's base height (on top of the tile's ground height), metres."""
    dt: float = DEFAULT_DT
    """Time between dataset steps, seconds."""
    urdf: Path | None = None
    """Robot URDF; the project's Kuavo 4Pro model when omitted."""


def collect(config: CollectConfig) -> int:
    """Runs :class:`CollectConfig`; returns the number of steps written."""
    robot = RobotSpec.from_urdf(config.urdf)
    terrain = tgmp.Terrain.generate(config.terrain_kind, seed=config.seed, **config.terrain_params)
    info = TerrainInfo(config.terrain_kind, dict(config.terrain_params), config.seed)
    total = 0
    with DatasetWriter(
        config.out, config.dt, description=f"kinematic playback on {config.terrain_kind}"
    ) as writer:
        for path in config.motions:
            motion, report = load_motion(path, robot)
            logger.info("%s: %s", path, report)
            if config.start is not None:
                placed = place_motion(motion, *config.start, z_offset=config.z_offset)
            else:
                placed = place_on_tile(motion, terrain, config.z_offset)
            total += play_motion_on_terrain(placed, robot, terrain, info, writer)
    return total


def execute(cfg: CollectConfig) -> None:
    """``tgmp-train collect-motions``: plays the motions and writes the dataset."""
    steps = collect(cfg)
    logger.info("wrote %d steps to %s", steps, cfg.out)


def main() -> None:
    """Command-line entry point."""
    logging.basicConfig(level=logging.INFO)
    execute(tyro.cli(CollectConfig))


if __name__ == "__main__":
    main()
