"""Type stubs of the compiled module `tgmp._tgmp` (checked against the built module in CI)."""

import os
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

ArrayF = npt.NDArray[np.float32] | npt.NDArray[np.float64]

class TgmpError(Exception): ...
class UrdfError(TgmpError): ...
class TerrainError(TgmpError): ...
class PerceptionError(TgmpError): ...

# --- layout: the sizes, names and defaults that training, export and the runtime share ---

NUM_ACTIONS: int
NUM_MOTORS: int
ACTOR_FRAME_DIM: int
FRAME_TERMS: list[tuple[str, int]]
"""The terms of one actor frame in order: (name, size)."""
HISTORY_LEN: int
HISTORY_DIM: int
COMMAND_DIM: int
GAIT_CLOCK_DIM: int
PROPRIO_DIM: int
SCAN_SHAPE: tuple[int, int]
SCAN_LEN: int
NUM_END_EFFECTORS: int
EXPERT_STATE_DIM: int
OBS_CLIP: float
HEIGHT_SCAN_CLIP: tuple[float, float]
POLICY_JOINTS: list[str]
HEAD_JOINTS: list[str]
BASE_LINK: str
FOOT_LINKS: list[str]
HAND_LINKS: list[str]
SOLE_CENTER: list[float]
DEFAULT_Q0: list[float]
DEFAULT_BASE_HEIGHT: float
DEFAULT_HEAD_PITCH: float
PRIVILEGED_TERMS: list[tuple[str, int, float, str]]
"""The critic's privileged terms in order: (name, size, scale from SI units, SI unit)."""
PRIVILEGED_DIM: int
PRIVILEGED_CLIP: float

# --- robot (tgmp.RobotModel) ---

class RobotModel:
    """A kinematic tree read from a URDF (revolute, continuous, prismatic and fixed joints)."""

    @staticmethod
    def from_urdf(path: str | os.PathLike[str]) -> RobotModel:
        """Reads the URDF file at `path`. Raises UrdfError (unreadable file or malformed URDF)."""
    @staticmethod
    def from_urdf_string(text: str) -> RobotModel:
        """Parses URDF text. Raises UrdfError naming the bad element."""
    @property
    def name(self) -> str: ...
    @property
    def joint_names(self) -> list[str]:
        """Movable joints in file order (the order of q)."""
    @property
    def link_names(self) -> list[str]:
        """Links in file order (the order of forward-kinematics results)."""
    @property
    def root_link(self) -> str: ...
    @property
    def dof(self) -> int: ...
    @property
    def num_links(self) -> int: ...
    @property
    def joint_limits(self) -> npt.NDArray[np.float64]:
        """(n, 2) [lower, upper] position limits; infinite for continuous joints."""
    @property
    def effort_limits(self) -> npt.NDArray[np.float64]:
        """(n,) effort limits, N m or N."""
    @property
    def velocity_limits(self) -> npt.NDArray[np.float64]:
        """(n,) velocity limits, rad/s or m/s."""
    def link_index(self, name: str) -> int: ...
    def joint_index(self, name: str) -> int: ...
    def forward_kinematics(self, q: ArrayF) -> npt.NDArray[np.float64]:
        """q (n,) or (N, n) -> (N, n_links, 7) poses [x, y, z, qw, qx, qy, qz] in the root frame (qw >= 0)."""
    def end_effector_positions(self, q: ArrayF) -> npt.NDArray[np.float64]:
        """q (n,) or (N, n) -> (N, 4, 3): left sole centre, right sole centre, left hand, right hand."""
    def point_positions(self, links: Sequence[str], points: ArrayF, q: ArrayF) -> npt.NDArray[np.float64]:
        """points (P, 3) fixed to `links` (P names), q (n,) or (N, n) -> (N, P, 3) in the root frame."""

class ObservationBuilder:
    """Actor observations of N robots: scaled frames, a 5-frame history, a gait clock and proprio (N, 425)."""

    def __init__(
        self,
        num_envs: int,
        *,
        q0: ArrayF | None = None,
        ang_vel_scale: float = 0.25,
        gravity_scale: float = 1.0,
        joint_pos_scale: float = 1.0,
        joint_vel_scale: float = 0.05,
        last_action_scale: float = 1.0,
        command_scale: tuple[float, float, float] = (2.0, 2.0, 0.25),
        clip: float = 100.0,
        height_scan_clip: tuple[float, float] = (-1.5, 0.5),
        height_scan_scale: float = 1.0,
        gait_period_steps: int = 0,
    ) -> None: ...
    @property
    def num_envs(self) -> int: ...
    @property
    def config(self) -> dict[str, Any]:
        """The scales and clips (q0, *_scale, command_scale, clip, height_scan_clip, height_scan_scale) and
        gait_period_steps."""
    def gait_phase(self) -> npt.NDArray[np.float64] | None:
        """(N,) gait phase in [0, 1) each robot's next proprio row encodes; None without a clock."""
    def push(
        self,
        base_ang_vel: ArrayF,
        projected_gravity: ArrayF,
        q: ArrayF,
        qdot: ArrayF,
        last_action: ArrayF,
    ) -> None:
        """Appends one frame per robot: (N, 3), (N, 3), (N, 26), (N, 26), (N, 26)."""
    def reset(
        self,
        env_ids: Sequence[int],
        base_ang_vel: ArrayF,
        projected_gravity: ArrayF,
        q: ArrayF,
        qdot: ArrayF,
        last_action: ArrayF,
    ) -> None:
        """Fills the history of robots env_ids (M) with their frame: arrays of M rows."""
    def proprio(self, command: ArrayF, out: npt.NDArray[np.float64] | None = None) -> npt.NDArray[np.float64]:
        """command (N, 3) -> proprio (N, 425) = [history oldest first, scaled command, clock]; into `out`."""
    def height_scan(self, raw: ArrayF, out: npt.NDArray[np.float64] | None = None) -> npt.NDArray[np.float64]:
        """raw (N, 9, 7) or (N, 63) terrain z minus base z -> clipped, scaled (N, 63); into `out`."""

def base_frame(
    base_quat: ArrayF, lin_vel_world: ArrayF
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """base_quat (N, 4) (w, x, y, z), lin_vel_world (N, 3) -> projected gravity (N, 3), yaw (N,),
    base-frame linear velocity (N, 3); each quaternion is normalised first (a zero one raises)."""

class ExpertStateBuilder:
    """Expert states s_t = [q (26), qdot (26), p_ee (4 x 3, root frame)] of the Kuavo 4Pro."""

    def __init__(self, model: RobotModel) -> None: ...
    @property
    def state_dim(self) -> int: ...
    def build(self, q: ArrayF, qdot: ArrayF) -> npt.NDArray[np.float64]:
        """q (N, 26), qdot (N, 26) -> (N, 64); the head joints are held at 0."""

# --- terrain (tgmp.Terrain, tgmp.HeightScanner, foothold) ---

DEFAULT_TOE_THRESHOLD: float
DEFAULT_SOLE_THRESHOLD: float

class TileInfo:
    """Start pose and goal line of a generated tile (world frame)."""

    @property
    def kind(self) -> str: ...
    @property
    def command(self) -> str: ...
    @property
    def origin(self) -> tuple[float, float]: ...
    @property
    def size(self) -> tuple[float, float]: ...
    @property
    def start(self) -> tuple[float, float, float]: ...
    @property
    def heading(self) -> float: ...
    @property
    def goal(self) -> tuple[float, float, float]: ...
    @property
    def goal_direction(self) -> tuple[float, float]: ...
    def reached(self, xy: ArrayF) -> list[bool]:
        """Whether base positions `xy` (N, 2) lie on or beyond the goal line."""

class Terrain:
    """A static terrain of rotated boxes and height fields, with batched ray casts and MJCF export."""

    @staticmethod
    def from_boxes(centers: ArrayF, half_extents: ArrayF, yaw: ArrayF | None = None) -> Terrain:
        """Boxes from centres (M, 3), half extents (M, 3) (each > 0) and optional yaws (M,) in radians."""
    @staticmethod
    def from_heightfield(
        heights: ArrayF,
        cell_size: float,
        origin: tuple[float, float] = (0.0, 0.0),
        base_depth: float = 1.0,
    ) -> Terrain:
        """A height field (R, C): heights[i, j] at (x0 + i * cell_size, y0 + j * cell_size)."""
    @staticmethod
    def generate(kind: str, seed: int = 0, **params: float | str) -> Terrain:
        """Generates a tile of `kind` (see `kinds()`); raises TerrainError naming a bad kind or parameter."""
    @staticmethod
    def kinds() -> list[str]: ...
    @staticmethod
    def kind_params(kind: str) -> dict[str, tuple[float, float, float, str] | tuple[str, list[str], str]]:
        """`{name: (default, min, max, doc)}` for numbers, `{name: (default, choices, doc)}` for words."""
    @staticmethod
    def union(parts: list[tuple[Terrain, tuple[float, float, float]]]) -> Terrain:
        """One terrain of every (terrain, (dx, dy, dz)) part moved by its offset."""
    @staticmethod
    def grid(rows: list[list[Terrain]], pitch: tuple[float, float]) -> Terrain:
        """Tile rows[r][c] moved so its tile origin lands at (r * pitch[0], c * pitch[1])."""
    def translated(self, offset: tuple[float, float, float]) -> Terrain: ...
    def ray_cast(
        self, origins: ArrayF, directions: ArrayF, max_distance: float = ...
    ) -> npt.NDArray[np.float64]:
        """Distances (N,) along the unit directions (N, 3) from origins (N, 3); inf on a miss."""
    def to_mjcf(self) -> str:
        """The MJCF document with the same surfaces (for mujoco.MjSpec.from_string)."""
    @property
    def tiles(self) -> list[TileInfo]: ...
    @property
    def tile_info(self) -> TileInfo | None: ...
    @property
    def num_boxes(self) -> int: ...
    @property
    def num_heightfields(self) -> int: ...
    @property
    def bounds(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]: ...

class HeightScanner:
    """The yaw-aligned height scan: values are surface z minus base z, clipped to `clip`."""

    def __init__(
        self,
        size: tuple[float, float] = (0.8, 0.6),
        resolution: float = 0.1,
        offset: tuple[float, float] = (-0.1, -0.3),
        clip: tuple[float, float] = (-1.5, 0.5),
    ) -> None: ...
    @property
    def shape(self) -> tuple[int, int]: ...
    @property
    def size(self) -> tuple[float, float]: ...
    @property
    def resolution(self) -> float: ...
    @property
    def offset(self) -> tuple[float, float]: ...
    @property
    def clip(self) -> tuple[float, float]: ...
    @property
    def ray_start_height(self) -> float: ...
    @property
    def pattern_offsets(self) -> npt.NDArray[np.float64]:
        """The points in the base yaw frame, (nx, ny, 2)."""
    def points(self, base_pos: ArrayF, base_yaw: ArrayF) -> npt.NDArray[np.float64]:
        """Ray start points (N, nx, ny, 3) for base positions (N, 3) and yaws (N,)."""
    def scan(self, terrain: Terrain, base_pos: ArrayF, base_yaw: ArrayF) -> npt.NDArray[np.float64]:
        """Clipped surface heights relative to the base, (N, nx, ny)."""

class FootGeometry:
    """Toe ray origins/directions and sole sample points of a foot, in the foot-link frame."""

    def __init__(
        self,
        toe_origins: ArrayF,
        toe_directions: ArrayF,
        sole_points: ArrayF,
        toe_max_distance: float = 0.3,
        sole_max_distance: float = 1.0,
        sole_lift: float = 0.02,
    ) -> None: ...
    @staticmethod
    def kuavo() -> FootGeometry: ...
    @property
    def toe_origins(self) -> npt.NDArray[np.float64]: ...
    @property
    def toe_directions(self) -> npt.NDArray[np.float64]: ...
    @property
    def sole_points(self) -> npt.NDArray[np.float64]: ...
    @property
    def toe_max_distance(self) -> float: ...
    @property
    def sole_max_distance(self) -> float: ...
    @property
    def sole_lift(self) -> float: ...
    def sole_points_world(self, foot_pos: ArrayF, foot_quat: ArrayF) -> npt.NDArray[np.float64]:
        """(N, S, 3) world positions of the sole points of feet at (N, 3) with quaternions (N, 4)."""

def foothold_distances(
    terrain: Terrain, foot_pos: ArrayF, foot_quat: ArrayF, geometry: FootGeometry | None = None
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """(d_toe (N,), d_sole (N,)) for feet at positions (N, 3) with quaternions (N, 4) (w, x, y, z)."""

def foothold_reward(
    d_toe: ArrayF,
    d_sole: ArrayF,
    contact: ArrayF | npt.NDArray[np.bool_],
    d_toe_thr: float = 0.03,
    d_sole_thr: float = 0.02,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """(r_toe (N,), r_sole (N,)) of the Foothold Penalty."""

# --- perception (tgmp.ElevationMap, tgmp.Lidar, tgmp.fill_nan_min) ---

class ElevationMap:
    """A robot-centred elevation map fused from LiDAR point clouds (NaN = unknown cell).

    Cell (i, j) of `heights()` is centred at `origin + (i, j) * resolution`, i along x.
    """

    def __init__(
        self,
        resolution: float = 0.05,
        size: tuple[float, float] = (10.0, 10.0),
        min_range: float = 0.3,
        max_range: float = 8.0,
        min_height: float = -3.0,
        max_height: float = 0.3,
        height_noise: float = 0.02,
        gate_sigmas: float = 4.0,
        min_points: int = 2,
        max_points_per_cloud: int = 65536,
        quaternion_tolerance: float = 1e-3,
    ) -> None:
        """A map of `size` (x, y) metres, all unknown; raises PerceptionError on a bad config."""
    @property
    def shape(self) -> tuple[int, int]:
        """Cells (rows along x, cols along y)."""
    @property
    def resolution(self) -> float:
        """Cell edge, metres."""
    @property
    def origin(self) -> tuple[float, float]:
        """Centre (x, y) of cell (0, 0) in the map frame, metres."""
    @property
    def stats(self) -> dict[str, int]:
        """Counters: clouds integrated/empty/rejected, points fused/skipped per filter."""
    def integrate(self, points: ArrayF, sensor_pose: ArrayF) -> dict[str, int]:
        """Fuses `points` (N, 3), sensor frame, seen from `sensor_pose` (7,) = [x, y, z, qw, qx, qy, qz].

        NaN/inf rows are skipped and counted; a bad pose or a cloud above capacity raises
        PerceptionError and leaves the map unchanged. Returns the cloud's report.
        """
    def move_to(self, x: float, y: float) -> None:
        """Slides the window (whole cells) so the cell holding (x, y) is its centre cell."""
    def clear(self) -> None:
        """Forgets every cell."""
    def heights(self) -> npt.NDArray[np.float64]:
        """The window's heights (rows, cols), NaN = unknown."""
    def filled(self, window: int = 5, passes: int = 1) -> npt.NDArray[np.float64]:
        """`fill_nan_min(self.heights(), window, passes)`, (rows, cols)."""
    def sample_patch(
        self,
        base_pos: ArrayF,
        base_yaw: ArrayF,
        scanner: HeightScanner | None = None,
        window: int = 5,
        passes: int = 1,
    ) -> npt.NDArray[np.float64]:
        """Patches (N, nx, ny) for `base_pos` (N, 3), `base_yaw` (N,) from the filled map."""

class Lidar:
    """A simulated Livox Mid-360-like LiDAR: 360 deg azimuth, non-repetitive R2 pattern, seeded."""

    def __init__(
        self,
        points_per_second: float = 200000.0,
        min_elevation_deg: float = -7.0,
        max_elevation_deg: float = 52.0,
        min_range: float = 0.1,
        max_range: float = 40.0,
        range_noise: float = 0.02,
        dropout: float = 0.02,
        seed: int = 0,
    ) -> None:
        """A sensor; raises PerceptionError on a bad config."""
    def scan(self, terrain: Terrain, sensor_pose: ArrayF, duration: float = 0.1) -> npt.NDArray[np.float64]:
        """Points (M, 3) in the sensor frame from `sensor_pose` (7,) = [x, y, z, qw, qx, qy, qz]."""

def fill_nan_min(grid: ArrayF, window: int = 5, passes: int = 1) -> npt.NDArray[np.float64]:
    """Each NaN cell of `grid` (H, W) takes the minimum of the finite cells of its input window.

    A window without a finite cell leaves the cell NaN; `passes` repeats the rule on the output.
    Raises ValueError for an even or zero window, zero passes, or an infinite cell.
    """

def sample_patch(
    grid: ArrayF,
    origin: tuple[float, float],
    resolution: float,
    base_pos: ArrayF,
    base_yaw: ArrayF,
    scanner: HeightScanner | None = None,
) -> npt.NDArray[np.float64]:
    """Patches (N, nx, ny) sampled bilinearly from `grid` (H, W), cell (i, j) at origin + (i, j) * res.

    Values are surface z minus base z clipped to the scanner's clip; unknown points read clip[0].
    """

def kuavo_lidar_mount(
    head_yaw: float = 0.0, head_pitch: float = 0.0, inverted: bool = True
) -> npt.NDArray[np.float64]:
    """The Kuavo LiDAR sensor frame in base_link, (7,) = [x, y, z, qw, qx, qy, qz] (URDF `radar`;
    inverted = sensor rolled 180 degrees, the default)."""

# --- policy ---

class PolicyError(TgmpError): ...

class Policy:
    """An exported ONNX policy run with the runtime's own inference (batch-1 plan per row)."""

    @staticmethod
    def load(path: str, inference: str = "native") -> Policy:
        """Loads a policy run by `inference` ("native" or "tract"); PolicyError without a valid contract."""
    @property
    def executor(self) -> str:
        """The executor that runs the policy and, for tract, why."""
    @property
    def contract(self) -> dict[str, object]:
        """The `tgmp.contract` metadata as a dict."""
    @staticmethod
    def contract_template(
        kp: float = 100.0, kd: float = 2.0, action_scale: float = 0.25
    ) -> dict[str, object]:
        """The Kuavo 4Pro default contract with uniform gains."""
    def run(self, proprio: ArrayF, height_scan: ArrayF) -> npt.NDArray[np.float32]:
        """Actions (B, 26) float32 for `proprio` (B, 425) and `height_scan` (B, 63)."""

# --- the policy contract (tgmp.PolicyContract) ---

class ContractError(TgmpError): ...

CONTRACT_KEY: str
"""The ONNX metadata key of the contract JSON."""
CONTRACT_VERSION: int
"""The contract version written (versions 1 and 2 are read)."""

class PolicyContract:
    """The runtime's policy contract: built by training, written by the export, checked at load."""

    def __init__(
        self,
        *,
        q0: Sequence[float],
        kp: Sequence[float],
        kd: Sequence[float],
        action_scale: float,
        policy_dt: float,
        head_pitch: float,
        height_scan_resolution: float,
        height_scan_offset: tuple[float, float],
        ang_vel_scale: float = ...,
        gravity_scale: float = 1.0,
        joint_pos_scale: float = ...,
        joint_vel_scale: float = ...,
        last_action_scale: float = 1.0,
        command_scale: Sequence[float] = ...,
        clip: float = ...,
        height_scan_clip: Sequence[float] = ...,
        height_scan_scale: float = 1.0,
        gait_period_steps: int = 0,
    ) -> None:
        """The contract of a policy trained with these values (ObservationBuilder.config fits the
        observation keywords); the layout's values come from Rust. Not validated."""
    @staticmethod
    def from_json(text: str) -> PolicyContract:
        """Parses the JSON (CONTRACT_VERSION only). Raises ContractError. Not validated."""
    def to_json(self) -> str:
        """The JSON text of the current version."""
    def validate(self) -> None:
        """Raises ContractError naming the first bad field."""
    def check(
        self,
        robot: str | os.PathLike[str] | RobotModel,
        *,
        policy_dt: float | None = None,
        height_scan_resolution: float | None = None,
        height_scan_offset: tuple[float, float] | None = None,
        head_pitch: float | None = None,
    ) -> None:
        """Checks against a robot and the runtime's settings (default: the runtime config's).
        Raises ContractError naming the first difference, UrdfError for an unreadable robot."""
    @property
    def version(self) -> int: ...
    @property
    def joint_names(self) -> list[str]: ...
    @property
    def q0(self) -> list[float]: ...
    @property
    def kp(self) -> list[float]: ...
    @property
    def kd(self) -> list[float]: ...
    @property
    def action_scale(self) -> float: ...
    @property
    def action_clip(self) -> float: ...
    @property
    def policy_dt(self) -> float: ...
    @property
    def head_pitch(self) -> float: ...
    @property
    def gait_period_steps(self) -> int:
        """Period of the gait clock in policy ticks (0: none)."""
    def __eq__(self, other: object) -> bool: ...

# --- the robot side of the runtime's services (tgmp.RobotLink) ---

class LinkError(TgmpError): ...

POINT_CAPACITY: int

class RobotLink:
    """The robot side of the runtime's iceoryx2 services, for simulators (sim2sim)."""

    def __init__(self, config: str | os.PathLike[str] | None = None, name: str = "tgmp-sim") -> None:
        """Opens the services of the runtime TOML `config` (default names when None) as node `name`."""
    def publish_state(
        self,
        time_ns: int,
        q: ArrayF,
        qdot: ArrayF,
        tau: ArrayF,
        base_quat: ArrayF,
        gyro: ArrayF,
        accel: ArrayF,
        base_pos: ArrayF | None = None,
        base_lin_vel: ArrayF | None = None,
    ) -> None:
        """Publishes tgmp/robot/state: joints (28,) in wire order, base_quat (4,) w x y z, gyro/accel (3,)."""
    def publish_points(self, time_ns: int, sensor_pos: ArrayF, sensor_quat: ArrayF, points: ArrayF) -> None:
        """Publishes tgmp/perception/points: points (N, 3) in the sensor frame, N <= POINT_CAPACITY."""
    def send_operator(self, time_ns: int, velocity: ArrayF, request: str = "none") -> None:
        """Publishes tgmp/operator/command; request is one of none, start, stop, damp."""
    def receive_command(self) -> dict[str, Any] | None:
        """The newest fresh tgmp/robot/command since the last call (q_target, kp, kd, ..., mode), or None."""
    def command_expired(self) -> bool:
        """The command watchdog: a command arrived but no fresh one within command_timeout_s; damp."""
    @property
    def command_timeout_s(self) -> float:
        """safety.robot-command-timeout-s of the config."""
    @property
    def damping_kd(self) -> float:
        """gains.damping-kd of the config: the damping the driver applies when the watchdog expires."""
    def receive_status(self) -> dict[str, Any] | None:
        """The newest tgmp/runtime/status since the last call, or None."""
