"""Configuration of the Kuavo training environment: one dataclass per concern, tyro-parsable.

Every field carries its unit and meaning in the docstring under it. `EnvConfig.from_dict` builds a
config from nested mappings (a TOML/JSON file, a sweep) and rejects unknown keys, so a typo is an
error rather than a silent default. The defaults are the paper's settings where the paper gives one
(reward weights, terrain levels, 50 Hz policy) and otherwise documented engineering choices.
"""

from __future__ import annotations

import dataclasses
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import tgmp

from tgmp_train.robot_assets import KUAVO_URDF

#: The project's robot description (docs/specification.md, "Robot"), installed with the package.
DEFAULT_URDF = KUAVO_URDF

#: Policy joints in policy order (tgmp-core `kuavo::POLICY_JOINTS`).
POLICY_JOINTS: tuple[str, ...] = tuple(tgmp.POLICY_JOINTS)

#: Head joints (yaw, pitch): in the model, held by a stiff PD at (0, `RobotConfig.head_pitch`).
HEAD_JOINTS: tuple[str, ...] = tuple(tgmp.HEAD_JOINTS)

NUM_ACTIONS = tgmp.NUM_ACTIONS

# Per-leg (hip roll, hip yaw, hip pitch, knee, ankle pitch, ankle roll) and per-arm (7) figures.
# Gains: what Leju deploys on the Kuavo 4Pro with its own AMP walking policy (LejuLab-Deploy,
# config 46 `config_amp.yaml`); the runtime sends the contract's gains with every command, so
# these are the gains the robot runs.
_LEG_KP = (100.0, 100.0, 80.0, 80.0, 30.0, 30.0)
_LEG_KD = (4.0,) * 6
_ARM_KP = (30.0, 30.0, 30.0, 20.0, 10.0, 10.0, 10.0)
_ARM_KD = (3.0,) * 7
_LEG_ARMATURE = (0.12, 0.0508, 0.0508, 0.12, 0.05, 0.05)
_LEG_DAMPING = (2.0, 0.5, 0.5, 2.0, 1.0, 1.0)
_LEG_FRICTIONLOSS = (0.05, 0.02, 0.02, 0.05, 0.05, 0.05)
_ARM_ARMATURE = (0.05,) * 7
_ARM_DAMPING = (0.2,) * 7
_ARM_FRICTIONLOSS = (0.02,) * 7


def _legs_arms(leg: tuple[float, ...], arm_l: tuple[float, ...], arm_r: tuple[float, ...]) -> list[float]:
    return [*leg, *leg, *arm_l, *arm_r]


@dataclass
class RobotConfig:
    """The robot model, its standing pose and its joint-space PD controller."""

    urdf: Path = DEFAULT_URDF
    """URDF of the robot; its base link gets a free joint, its joints get PD position actuators."""
    base_link: str = "base_link"
    """Name of the floating-base link."""
    foot_links: tuple[str, str] = ("leg_l6_link", "leg_r6_link")
    """Left and right foot links (ankle-roll links); their contacts are allowed, all others terminate."""
    sole_center: tuple[float, float, float] = tuple(tgmp.SOLE_CENTER)  # type: ignore[assignment]
    """Sole centre in the foot link frame, m (tgmp-core `kuavo::SOLE_CENTER`)."""
    q0: list[float] = field(default_factory=lambda: list(tgmp.DEFAULT_Q0))
    """Default pose of the 26 policy joints, rad (tgmp-core `kuavo::DEFAULT_Q0`)."""
    base_height: float = tgmp.DEFAULT_BASE_HEIGHT
    """Base height above the sole plane at q0 with flat feet, m (tgmp-core `kuavo::DEFAULT_BASE_HEIGHT`)."""
    spawn_clearance: float = 0.01
    """Extra height above the terrain at which robots are spawned, m."""
    kp: list[float] = field(default_factory=lambda: _legs_arms(_LEG_KP, _ARM_KP, _ARM_KP))
    """PD stiffness of the 26 policy joints, Nm/rad: Leju's deployed Kuavo 4Pro gains (legs
    [100, 100, 80, 80, 30, 30], arms [30, 30, 30, 20, 10, 10, 10]). With these the robot does not
    stand at zero action (the ankle pitch would need about m g h / 2 ~ 220 Nm/rad to hold it):
    the policy balances it, as RL humanoids on their deployed gains do."""
    kd: list[float] = field(default_factory=lambda: _legs_arms(_LEG_KD, _ARM_KD, _ARM_KD))
    """PD damping of the 26 policy joints, Nm s/rad."""
    head_kp: float = 20.0
    """PD stiffness holding the head joints, Nm/rad (the runtime's `gains.head-kp`)."""
    head_pitch: float = tgmp.DEFAULT_HEAD_PITCH
    """Pitch the head is held at, rad (yaw at 0): where the runtime holds it on the robot
    (tgmp-core `kuavo::DEFAULT_HEAD_PITCH`), so the simulated LiDAR and the mass distribution
    match deployment."""
    head_kd: float = 1.0
    """PD damping of the head joints, Nm s/rad."""
    action_scale: float = 0.25
    """Joint targets are q* = q0 + action_scale * a, rad per unit action."""
    effort_limits: list[float] | None = None
    """Opt-in: torque limits of the 26 policy joints, Nm, in place of the URDF's efforts (None:
    the URDF's). The runtime clamps at the URDF's, so a policy trained with other limits runs
    with them only where the runtime's URDF carries them too."""
    armature: list[float] = field(
        default_factory=lambda: _legs_arms(_LEG_ARMATURE, _ARM_ARMATURE, _ARM_ARMATURE)
    )
    """Reflected rotor inertia of each policy joint, kg m^2 (docs/specification.md section 8)."""
    damping: list[float] = field(default_factory=lambda: _legs_arms(_LEG_DAMPING, _ARM_DAMPING, _ARM_DAMPING))
    """Passive viscous joint damping, Nm s/rad (docs/specification.md section 8)."""
    frictionloss: list[float] = field(
        default_factory=lambda: _legs_arms(_LEG_FRICTIONLOSS, _ARM_FRICTIONLOSS, _ARM_FRICTIONLOSS)
    )
    """Dry joint friction, Nm (docs/specification.md section 8)."""
    self_collision: bool = False
    """Whether robot links collide with each other (terrain contacts are always on)."""


@dataclass
class SimConfig:
    """Physics integration and the batched stepping backend."""

    timestep: float = 0.005
    """Physics step, s."""
    decimation: int = 4
    """Physics steps per policy step (0.005 s x 4 = 20 ms: the policy runs at 50 Hz)."""
    nthread: int = 0
    """Threads of the rollout pool; 0 uses every CPU core."""
    integrator: str = "implicitfast"
    """MuJoCo integrator (`euler`, `implicit`, `implicitfast`, `rk4`)."""
    iterations: int = 10
    """Constraint solver iterations per physics step."""
    ls_iterations: int = 10
    """Line-search iterations of the constraint solver."""
    max_model_variants: int = 64
    """Most distinct MjModel copies (domain-randomised mass/friction/CoM); robots share them round-robin."""
    backend: str = "rollout"
    """Physics backend: `rollout` (`mujoco.rollout` on the CPU) or `warp` (MuJoCo Warp on
    `warp_device`; needs the `warp` extra)."""
    warp_device: str | None = None
    """Warp device of the `warp` backend ("cuda:0", "cpu", ...); None: warp's default (the first
    GPU when there is one)."""
    warp_nconmax: int = 64
    """Contacts allocated per world by the `warp` backend."""
    warp_njmax: int = 512
    """Constraint rows allocated per world by the `warp` backend."""

    def __post_init__(self) -> None:
        if self.backend not in ("rollout", "warp"):
            raise ValueError(f"SimConfig.backend must be 'rollout' or 'warp', got {self.backend!r}")
        if self.warp_nconmax < 1 or self.warp_njmax < 1:
            raise ValueError(
                "SimConfig.warp_nconmax and warp_njmax must be >= 1, "
                f"got {self.warp_nconmax} and {self.warp_njmax}"
            )


@dataclass
class TerrainConfig:
    """The training terrain: a grid of tiles, rows by difficulty, columns by kind, with a curriculum."""

    kinds: tuple[str, ...] = (
        "flat",
        "gap",
        "beam",
        "stage",
        "stairs_up",
        "stairs_down",
        "slope_up",
        "slope_down",
    )
    """Terrain kind of each column (docs/specification.md section 4)."""
    levels: dict[str, list[dict[str, Any]]] = field(
        default_factory=lambda: {
            "flat": [{}],
            "gap": [{"width": w} for w in (0.1, 0.2, 0.3, 0.4)],
            "beam": [{"width": w} for w in (0.4, 0.3, 0.2)],
            "stage": [{"height": h} for h in (0.1, 0.2, 0.3)],
            "stairs_up": [{"step_height": h} for h in (0.05, 0.10, 0.15, 0.20)],
            "stairs_down": [{"step_height": h} for h in (0.05, 0.10, 0.15, 0.20)],
            "slope_up": [{"angle": a} for a in (5.0, 10.0, 15.0, 20.0)],
            "slope_down": [{"angle": a} for a in (5.0, 10.0, 15.0, 20.0)],
        }
    )
    """`tgmp.Terrain.generate` parameters of each difficulty row per kind, easiest first (the paper's
    training values; slope angles in degrees); a kind with fewer levels repeats its hardest one in
    the upper rows. Tile size comes from `tile_size`."""
    num_rows: int = 4
    """Difficulty rows of the grid."""
    tile_size: float = 8.0
    """Tile edge length, m (the paper's 8 m x 8 m evaluation area)."""
    seed: int = 0
    """Seed of the terrain generators (same seed -> same geometry)."""
    curriculum: bool = True
    """Move a robot a row up when it got far, down when it fell short (at each reset)."""
    promote_fraction: float = 0.5
    """Promote when the distance walked exceeds this fraction of the tile length."""
    demote_fraction: float = 0.5
    """Demote when the distance walked is below this fraction of the commanded distance."""
    initial_max_row: int = 0
    """Highest row a robot may start in."""
    friction: float = 1.0
    """Nominal ground friction coefficient (overridden per robot by domain randomisation)."""


#: The command modes of flat tiles (`CommandConfig.flat_modes`).
FLAT_MODES = ("forward", "backward", "turn_left", "turn_right")


@dataclass
class CommandConfig:
    """Velocity commands c_t = [v_x, v_y, w_z], sampled per robot in the base frame."""

    lin_vel_x: tuple[float, float] = (-0.5, 1.0)
    """Range of the forward velocity command, m/s."""
    lin_vel_y: tuple[float, float] = (-0.3, 0.3)
    """Range of the lateral velocity command, m/s."""
    ang_vel_z: tuple[float, float] = (-0.8, 0.8)
    """Range of the yaw-rate command, rad/s."""
    traverse_speed: tuple[float, float] = (0.4, 0.8)
    """Forward speed on traversal tiles (all but flat), m/s: the robot walks across the obstacle."""
    flat_modes: tuple[str, ...] = FLAT_MODES
    """Command modes on flat tiles (the paper's flat-ground settings), each one of `FLAT_MODES`;
    one entry is drawn per robot, uniformly, so a mode named twice is drawn twice as often.
    Forward draws v_x from [0, lin_vel_x[1]] and backward from [lin_vel_x[0], 0], each with a
    lateral v_y from `lin_vel_y`; a turn draws w_z from [0, ang_vel_z[1]] (left) or
    [ang_vel_z[0], 0] (right) with v_x from `turn_lin_vel_x`."""
    turn_lin_vel_x: tuple[float, float] = (0.0, 0.5)
    """Range of the forward velocity command of a turn on a flat tile, m/s ((0, 0): turns on the
    spot, as the evaluation's turn commands)."""
    heading_gain: float = 1.0
    """Yaw-rate command per radian of heading error on traversal tiles, 1/s (holds the tile heading)."""
    resample_time: float = 10.0
    """Seconds between command resamplings on flat tiles."""
    standing_fraction: float = 0.0
    """Fraction of flat-tile commands that are zero (stand still)."""

    def __post_init__(self) -> None:
        self.flat_modes = tuple(self.flat_modes)
        unknown = sorted(set(self.flat_modes) - set(FLAT_MODES))
        if not self.flat_modes or unknown:
            raise ValueError(
                f"CommandConfig.flat_modes must name modes of {FLAT_MODES}, got {self.flat_modes!r}"
            )
        for name in ("lin_vel_x", "lin_vel_y", "ang_vel_z", "traverse_speed", "turn_lin_vel_x"):
            lo, hi = getattr(self, name)
            if not lo <= hi:
                raise ValueError(f"CommandConfig.{name} must be a range [low, high], got {(lo, hi)}")
            setattr(self, name, (float(lo), float(hi)))
        for name in ("lin_vel_x", "ang_vel_z"):
            lo, hi = getattr(self, name)
            if not lo <= 0.0 <= hi:
                raise ValueError(f"CommandConfig.{name} must contain 0, got {(lo, hi)}")
        if not 0.0 <= self.standing_fraction <= 1.0:
            raise ValueError(
                f"CommandConfig.standing_fraction must lie in [0, 1], got {self.standing_fraction}"
            )
        if not self.resample_time > 0.0:
            raise ValueError(f"CommandConfig.resample_time must be > 0 s, got {self.resample_time}")


@dataclass
class DomainRandConfig:
    """Domain randomisation, drawn per robot (mass, friction, CoM on the robot's model variant)."""

    enabled: bool = True
    """Master switch; off gives the nominal robot (used by evaluation and tests)."""
    added_mass: tuple[float, float] = (-2.0, 5.0)
    """Mass added to the base link, kg."""
    friction: tuple[float, float] = (0.4, 1.2)
    """Ground friction coefficient."""
    com_offset: tuple[float, float] = (-0.03, 0.03)
    """Offset of the base link's centre of mass along each axis, m."""
    kp_scale: tuple[float, float] = (0.8, 1.2)
    """Factor on every policy joint's PD stiffness, one draw per model variant."""
    kd_scale: tuple[float, float] = (0.8, 1.2)
    """Factor on every policy joint's PD damping, one draw per model variant."""
    action_delay_steps: tuple[int, int] = (0, 2)
    """Action delay in physics steps (inclusive range, at most `decimation`)."""
    push_interval: float = 8.0
    """Mean seconds between pushes (exponential waiting times); <= 0 disables pushes."""
    push_duration: float = 0.2
    """Duration of one push, s."""
    push_force: tuple[float, float] = (0.0, 150.0)
    """Magnitude of the horizontal push force on the base, N."""
    push_torque: tuple[float, float] = (0.0, 20.0)
    """Magnitude of the push torque on the base (random axis), Nm."""
    noise_ang_vel: float = 0.2
    """Uniform noise half-width on the base angular velocity, rad/s."""
    noise_gravity: float = 0.05
    """Uniform noise half-width on the projected gravity."""
    noise_q: float = 0.01
    """Uniform noise half-width on joint positions, rad."""
    noise_qdot: float = 1.5
    """Uniform noise half-width on joint velocities, rad/s."""
    noise_height: float = 0.02
    """Uniform noise half-width on the height scan, m."""


#: The groups of the paper's total reward that environment terms belong to.
REWARD_GROUPS = ("task", "reg", "foothold")


def term(weight: float, group: str) -> Any:
    """A field of `RewardTermWeights`: the term's default weight and its reward group."""
    if group not in REWARD_GROUPS:
        raise ValueError(f"reward group must be one of {REWARD_GROUPS}, got {group!r}")
    return field(default=weight, metadata={"group": group})


def term_group(name: str) -> str:
    """The reward group (`REWARD_GROUPS`) the term ``name`` of `RewardTermWeights` declares.

    Raises:
        KeyError: No such term, or a term declared without its group.
    """
    for f in dataclasses.fields(RewardTermWeights):
        if f.name == name:
            if "group" not in f.metadata:
                raise KeyError(f"reward term {name!r} declares no group: declare it with term(weight, group)")
            return f.metadata["group"]
    raise KeyError(f"no reward term {name!r}")


@dataclass
class RewardTermWeights:
    """The one table of reward weights (the paper's reward table; foothold terms added).

    Each term declares its group in the paper's total reward beside its weight: ``task`` (w1),
    ``reg`` (w2, regularisation and termination) or ``foothold`` (w4); `term_group` reads it and
    the runner scales each group by its weight in `RewardGroupWeights`."""

    lin_vel_tracking: float = term(5.0, "task")
    """exp(-|v_xy - v_xy^cmd|^2)."""
    ang_vel_tracking: float = term(3.0, "task")
    """exp(-(w_z - w_z^cmd)^2)."""
    lin_vel_tracking_mean: float = term(0.0, "task")
    """Opt-in, not in the paper: exp(-|mean v_xy - v_xy^cmd|^2 / `RewardConfig.tracking_sigma_mean`)
    with the planar base velocity averaged over the last `RewardConfig.velocity_window` policy
    steps: the stride's own oscillation averages out, so a sharp kernel can see the error of the
    mean speed (a stand's 0.05 m/s creep costs 2.5 % of `lin_vel_tracking` at sigma 0.1 and 22 %
    here at 0.01; 0 = off)."""
    joint_vel: float = term(-2.0e-3, "reg")
    """|qdot|^2."""
    joint_acc: float = term(-2.5e-7, "reg")
    """|qddot|^2."""
    joint_torque: float = term(-1.0e-5, "reg")
    """|tau|^2."""
    joint_power: float = term(-2.0e-5, "reg")
    """|tau . qdot|."""
    action_rate: float = term(-0.005, "reg")
    """|a_t - a_{t-1}|^2."""
    action_smoothness: float = term(-0.01, "reg")
    """|(a_t - a_{t-1}) - (a_{t-1} - a_{t-2})|^2."""
    joint_limit: float = term(-1.0, "reg")
    """sum_j max(0, q - q_max) + max(0, q_min - q)."""
    feet_slide: float = term(-0.1, "reg")
    """sum_feet |v_xy^foot|^2 * 1[contact]."""
    contact_force: float = term(-0.001, "reg")
    """sum_feet max(0, |f| - f_threshold)."""
    termination: float = term(-200.0, "reg")
    """1[reset by a termination, not a time-out]."""
    foothold_toe: float = term(1.0, "foothold")
    """r_toe = -max(0, ((d_toe_thr - d_toe) / d_toe_thr)^3), summed over feet (already negative)."""
    foothold_sole: float = term(1.0, "foothold")
    """r_sole = -clip(d_sole - d_sole_thr, 0, 1) * contact, summed over feet (already negative)."""
    feet_air_time: float = term(0.0, "reg")
    """Opt-in, not in the paper: sum_feet (t_air - air_time_target) * 1[touchdown], while the
    commanded planar speed exceeds `moving_command` (legged_gym's stepping term; 0 = off)."""
    single_stance: float = term(0.0, "reg")
    """Opt-in, not in the paper: min over feet of the time in the current contact mode, capped at
    `air_time_target`, while exactly one foot is in contact and the command moves (Isaac Lab's
    biped air-time term: positive from a step's start, where `feet_air_time` is negative until
    a step lasts `air_time_target`; 0 = off)."""
    orientation: float = term(0.0, "reg")
    """Opt-in, not in the paper: |g_xy|^2 of the projected gravity (0 = off)."""
    base_height: float = term(0.0, "reg")
    """Opt-in, not in the paper: (h - `RewardConfig.base_height_target`)^2 of the base's height
    above the terrain (legged_gym's base-height term; weight negative; 0 = off)."""
    gait_contact: float = term(0.0, "reg")
    """Opt-in, not in the paper, needs the gait clock (`EnvConfig.gait_period_steps`): the
    fraction of the feet whose contact matches the clock's schedule (a foot is in stance for the
    first `stance_fraction` of its phase, the right foot half a period after the left;
    unitree_rl_gym's contact term; 0 = off)."""
    swing_height: float = term(0.0, "reg")
    """Opt-in, not in the paper, needs the gait clock: sum over the feet the schedule swings and
    that are off the ground of (h_foot - swing_height)^2, m^2 (unitree_rl_gym's swing-height
    term; weight negative; 0 = off)."""
    gait_joint_ref: float = term(0.0, "reg")
    """Opt-in, not in the paper, needs the gait clock: exp(-2 e) - 0.2 min(e, 0.5) with e the
    distance of the leg joints from the clock's reference (q0, plus hip, knee and ankle pitch
    flexed by `gait_joint_amplitude` over a foot's swing; humanoid-gym's reference-joint term;
    0 = off)."""
    feet_placement: float = term(0.0, "reg")
    """Opt-in, not in the paper, needs the gait clock: at each touchdown after at least
    `RewardConfig.placement_min_air_time` in the air, exp(-|p_xy - p*_xy|^2 /
    `RewardConfig.placement_sigma`) with p_xy the sole centre relative to the base in the
    heading frame and p*_xy its place at q0 plus half a stance duration times the commanded
    planar velocity (Raibert's foot placement: a stance foot that lands there passes under the
    hip at the commanded speed, as far in front as it ends behind; a backward command asks for a
    landing behind the hip; 0 = off)."""
    stand_still: float = term(0.0, "reg")
    """Opt-in, not in the paper: sum_feet |v^foot| (the sole centre's speed, m/s) while the
    command asks for no motion (`RewardConfig.moving_command`, as the gait terms' still stance):
    a robot told to stand is charged for every foot it moves, so it stands on planted feet
    instead of stepping in place (a stepping stand wanders; weight negative; 0 = off)."""
    stand_position: float = term(0.0, "reg")
    """Opt-in, not in the paper: exp(-|p_xy - p*_xy|^2 / `RewardConfig.stand_sigma`) while the
    command asks for no motion, with p_xy the base's planar position and p*_xy where it was on
    the first policy step of that command (`StepState.stand_offset`): what the walking
    milestone's stand measures, the drift from where the stand began (0 = off)."""
    stand_velocity: float = term(0.0, "reg")
    """Opt-in, not in the paper: exp(-|mean v_xy|^2 / `RewardConfig.stand_velocity_sigma`) while
    the command asks for no motion, with mean v_xy the base's planar velocity averaged over the
    last `RewardConfig.velocity_window` steps (`StepState.mean_lin_vel`): a stand that creeps a few
    cm/s in one direction (what makes its drift, and what the tracking kernels' sigma hardly
    sees) is paid less than one that stays (0 = off)."""


@dataclass
class RewardConfig:
    """Reward weights and the parameters inside the terms."""

    weights: RewardTermWeights = field(default_factory=RewardTermWeights)
    """Weight of each `reward_<name>` term."""
    scale_by_dt: bool = True
    """Multiply every weighted term by the policy step (Isaac Lab's reward-manager convention)."""
    tracking_sigma: float = 1.0
    """Denominator of the tracking exponentials, (m/s)^2 and (rad/s)^2 (1 = the paper's form)."""
    tracking_sigma_mean: float = 0.01
    """Denominator of the `lin_vel_tracking_mean` exponential, (m/s)^2."""
    stand_sigma: float = 0.01
    """Denominator of the `stand_position` exponential, m^2 (a 10 cm drift keeps exp(-1) of it)."""
    stand_velocity_sigma: float = 0.0025
    """Denominator of the `stand_velocity` exponential, (m/s)^2 (a 5 cm/s creep keeps exp(-1) of it)."""
    velocity_window: int = 40
    """Policy steps over which `lin_vel_tracking_mean` averages the planar base velocity (40: the
    walking recipes' gait period, one stride)."""
    contact_force_threshold: float = 500.0
    """Foot contact force above which the contact-force term penalises, N."""
    contact_threshold: float = 1.0
    """Foot contact-force norm above which a foot counts as in contact, N."""
    toe_threshold: float = 0.03
    """d_toe threshold of the foothold penalty, m (tgmp-core `foothold::DEFAULT_TOE_THRESHOLD`)."""
    sole_threshold: float = 0.02
    """d_sole threshold of the foothold penalty, m (tgmp-core `foothold::DEFAULT_SOLE_THRESHOLD`)."""
    air_time_target: float = 0.4
    """Swing duration at which the feet-air-time term turns positive, s."""
    moving_command: float = 0.1
    """Commanded planar speed above which the robot is asked to step, m/s."""
    gait_still_stance: bool = False
    """Opt-in, not in the paper: on a command that asks for no motion (planar speed and |w_z| at
    most `moving_command`, m/s and rad/s) the gait terms schedule both feet for stance: the
    `gait_contact` term pays both feet down, `swing_height` asks for no swing and the
    `gait_joint_ref` reference is q0, so a zero command is a stand, not stepping in place."""
    gait_stride: bool = False
    """Opt-in, not in the paper: the `gait_joint_ref` reference also strides with the commanded
    forward speed (each stance foot sweeps from in front of the hip to behind it at that speed,
    the swing brings it back; `rewards.gait_joint_reference`), so a faster or a backward command
    asks for a matching stride instead of the clock's stepping in place."""
    stance_fraction: float = 0.55
    """Part of each foot's gait phase scheduled for stance (the `gait_contact` and `swing_height` terms)."""
    swing_height: float = 0.08
    """Sole height above the terrain the `swing_height` term asks of a swinging foot, m."""
    placement_sigma: float = 0.01
    """Denominator of the `feet_placement` exponential, m^2 (a 10 cm miss keeps exp(-1) of it)."""
    placement_min_air_time: float = 0.1
    """Time in the air before a touchdown that the `feet_placement` term pays for, s (a foot's
    contact that flickers within a stance is no step)."""
    gait_joint_amplitude: float = 0.25
    """Peak hip-pitch flexion of the `gait_joint_ref` reference in mid-swing, rad (the knee flexes
    twice as much, the ankle as much as the hip)."""
    base_height_target: float = 0.80
    """Base height above the terrain the `base_height` term asks for, m (q0 stands at 0.853 m;
    walking gaits bend the knees a little more)."""
    soft_joint_limit: float = 1.0
    """The `joint_limit` term penalises joint positions outside the middle fraction of each range
    (legged_gym's soft limits, 0.9 there); 1 penalises only beyond the hard limits (the paper's
    term)."""
    style_weight: float = 0.0
    """Weight of the style reward hook (set by the training code together with the hook)."""

    def __post_init__(self) -> None:
        if not 0.0 < self.soft_joint_limit <= 1.0:
            raise ValueError(f"RewardConfig.soft_joint_limit must lie in (0, 1], got {self.soft_joint_limit}")
        if not self.velocity_window >= 1:
            raise ValueError(
                f"RewardConfig.velocity_window must be >= 1 policy step, got {self.velocity_window}"
            )
        if not self.placement_sigma > 0.0:
            raise ValueError(f"RewardConfig.placement_sigma must be > 0 m^2, got {self.placement_sigma}")
        if not self.placement_min_air_time > 0.0:
            raise ValueError(
                f"RewardConfig.placement_min_air_time must be > 0 s, got {self.placement_min_air_time}"
            )
        if not self.tracking_sigma_mean > 0.0:
            raise ValueError(f"RewardConfig.tracking_sigma_mean must be > 0, got {self.tracking_sigma_mean}")
        if not self.stand_sigma > 0.0:
            raise ValueError(f"RewardConfig.stand_sigma must be > 0 m^2, got {self.stand_sigma}")
        if not self.stand_velocity_sigma > 0.0:
            raise ValueError(
                f"RewardConfig.stand_velocity_sigma must be > 0 (m/s)^2, got {self.stand_velocity_sigma}"
            )


@dataclass
class TerminationConfig:
    """When an episode ends."""

    episode_length: float = 20.0
    """Time-out, s (a truncation: no termination penalty)."""
    non_foot_contact: bool = True
    """Terminate on any contact of a non-foot robot body with the terrain."""
    joint_limit_margin: float = 0.0
    """Terminate when a joint is beyond its position limit by more than this, rad."""
    max_joint_acc: float = 1500.0
    """Terminate when any joint acceleration exceeds this, rad/s^2 (measured over a policy step)."""
    min_base_height: float = 0.45
    """Fall: base height above the terrain under it below this, m."""
    max_tilt: float = 1.0
    """Fall: angle between base z and world z above this, rad."""
    terrain_margin: float = 1.0
    """Training: a base closer than this to the terrain grid's outer edge (in x or y) ends its
    episode as a time-out (a truncation: leaving the terrain is no failure of the policy, and
    without it a robot walking off the edge falls off the world), m."""

    def __post_init__(self) -> None:
        if not self.terrain_margin >= 0.0:
            raise ValueError(f"TerminationConfig.terrain_margin must be >= 0 m, got {self.terrain_margin}")


@dataclass
class ReferenceInitConfig:
    """Reference state initialisation (opt-in, off by default; not in the paper's method): a share of
    the training resets starts the robot in a frame of robot motions instead of at rest at q0 (see
    `tgmp_train.envs.reference_init`). Evaluation starts are never affected."""

    motions: tuple[Path, ...] = ()
    """Robot motion files (GMR ``.pkl`` from ``tgmp-train retarget``, or Leju ``.csv``)."""
    fraction: float = 0.0
    """Probability that a training reset starts from a motion frame, in [0, 1] (0: off)."""
    min_speed: float = 0.25
    """Only frames whose base moves at least this fast horizontally are start states, m/s (0: all
    frames; the default keeps the walking and drops the standing of start-walk-stop clips)."""
    max_speed: float = float("inf")
    """Only frames whose base moves at most this fast horizontally are start states, m/s (the default
    keeps every speed; a lower one keeps the start and stop of a clip and its slower walks)."""
    time_reversed: bool = False
    """Every kept frame also enters time-reversed: the same pose with the joint and base velocities
    negated, the state of the motion played backwards. A forward walk then also gives start states of a
    backward one (human backward walking is close to forward walking run in reverse: Thorstensson
    1986, Grasso et al. 1998); with `match_command` a reversed frame's robot is commanded backward at
    the frame's speed."""
    max_joint_vel: float = 10.0
    """A frame is kept only if no joint moves faster than this towards either neighbouring frame, rad/s
    (drops retargeting glitches)."""
    max_ang_vel: float = 3.0
    """A frame is kept only if the base turns no faster than this towards either neighbouring frame,
    rad/s."""
    match_command: bool = False
    """A robot started from a frame on a flat tile is commanded to walk on: forward at the frame's
    forward speed (clipped to `CommandConfig.lin_vel_x`), no lateral or yaw command, until its next
    resampling. Off, it keeps the command drawn for it, which half the time asks it to brake or
    turn back."""

    def __post_init__(self) -> None:
        if not 0.0 <= self.fraction <= 1.0:
            raise ValueError(f"ReferenceInitConfig.fraction must lie in [0, 1], got {self.fraction}")
        if self.fraction > 0.0 and not self.motions:
            raise ValueError("ReferenceInitConfig.fraction > 0 needs ReferenceInitConfig.motions")
        for name in ("min_speed", "max_joint_vel", "max_ang_vel"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"ReferenceInitConfig.{name} must be >= 0, got {getattr(self, name)}")
        if not self.max_speed >= self.min_speed:
            raise ValueError(
                f"ReferenceInitConfig.max_speed ({self.max_speed}) must be >= min_speed ({self.min_speed})"
            )
        self.motions = tuple(Path(p) for p in self.motions)


@dataclass
class AssistConfig:
    """The training assistant (opt-in, off by default; not in the paper's method): a wrench on the
    base that holds it upright and pushes it along the command, scaled by a level that a curriculum
    lowers while the robots track their commands (see `tgmp_train.envs.assist`). Never active in
    evaluation."""

    level: float = 0.0
    """Start level in [0, 1] (0: off); the curriculum keeps the level in [0, start]."""
    kp_tilt: float = 1000.0
    """Torque per radian of base tilt at level 1, N m/rad (the robot's gravity torque about its
    feet, m g h, is about 460 N m/rad: 52 kg, centre of mass about 0.9 m up)."""
    kd_tilt: float = 100.0
    """Torque per rad/s of the base's roll and pitch rates at level 1, N m s/rad."""
    kv_yaw: float = 50.0
    """Torque per rad/s of yaw-rate error at level 1, N m s/rad."""
    kv_propel: float = 200.0
    """Horizontal force per m/s of planar velocity error at level 1, N s/m."""
    max_propel: float = 150.0
    """Cap on the horizontal force's magnitude at level 1, N."""
    kp: tuple[float, ...] = ()
    """PD stiffness of the 26 policy joints at level 1, Nm/rad (empty: the gains get no help);
    at level k the joints run `RobotConfig.kp + k (kp - RobotConfig.kp)`, so the curriculum hands
    the robot over from these gains to the deployed ones (times each model variant's randomised
    factor)."""
    kd: tuple[float, ...] = ()
    """PD damping at level 1, Nm s/rad (empty: `RobotConfig.kd` at every level)."""
    window_steps: int = 240
    """Policy steps between level updates."""
    level_step: float = 0.05
    """Change of the level per update."""
    lower_error: float = 0.2
    """Lower the level when the window's mean |v_xy - v_xy^cmd| is at most this, m/s ..."""
    lower_terminations: float = 0.004
    """... and at most this share of the window's robot steps ended in a termination."""
    raise_terminations: float = 0.008
    """Raise the level (up to the start level) when more than this share did."""
    modes: tuple[str, ...] = ()
    """Flat-tile command modes (of `FLAT_MODES`) whose robots the wrench helps, say
    ``("backward",)`` to teach one gait to a policy that walks the others on its own; empty: every
    robot. A robot's mode is read off its current command (`CommandGenerator.in_modes`: backward
    v_x < 0, ...); a stand and a traversal tile get no help, and the curriculum's window counts
    the helped robots only. The gain help acts on every robot's model
    variant, so it cannot be limited to some robots: `kp` and `kd` must then be empty."""

    joint_reference: float = 0.0
    """Stepping help (0: none): at level k the leg joints' PD targets get k joint_reference times
    the gait clock's reference offset q_ref - q0 added (`rewards.scheduled_joint_reference`: the
    swing's lift, the stride with the command, nothing on a still command), so at level 1 with
    1.0 a zero action steps the reference and the policy learns the rest; the curriculum hands
    the stepping over to the policy. Where the base wrench alone never made a backward step
    (docs/walking_campaign.md, "U1-U2"), this enforces the schedule instead of only rewarding
    it. Needs a gait clock; `modes` limits it like the wrench."""

    def __post_init__(self) -> None:
        if not 0.0 <= self.level <= 1.0:
            raise ValueError(f"AssistConfig.level must lie in [0, 1], got {self.level}")
        if self.window_steps < 1:
            raise ValueError(f"AssistConfig.window_steps must be >= 1, got {self.window_steps}")
        for name in ("kp", "kd"):
            gains = tuple(float(g) for g in getattr(self, name))
            if len(gains) not in (0, NUM_ACTIONS) or not all(g >= 0.0 for g in gains):
                raise ValueError(
                    f"AssistConfig.{name} must be empty or {NUM_ACTIONS} gains >= 0, got {len(gains)} values"
                )
            setattr(self, name, gains)
        for name in (
            "kp_tilt",
            "kd_tilt",
            "kv_yaw",
            "kv_propel",
            "max_propel",
            "level_step",
            "lower_error",
            "joint_reference",
        ):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"AssistConfig.{name} must be >= 0, got {getattr(self, name)}")
        if not 0.0 <= self.lower_terminations <= self.raise_terminations:
            raise ValueError(
                "AssistConfig needs 0 <= lower_terminations <= raise_terminations, got "
                f"{self.lower_terminations} and {self.raise_terminations}"
            )
        self.modes = tuple(self.modes)
        unknown = sorted(set(self.modes) - set(FLAT_MODES))
        if unknown:
            raise ValueError(f"AssistConfig.modes must name modes of {FLAT_MODES}, got {unknown}")
        if self.modes and (self.kp or self.kd):
            raise ValueError(
                "AssistConfig.modes helps some robots with the wrench only; the gain help (kp, kd) "
                "acts on every robot's model variant: leave kp and kd empty (--env.assist.kp --env.assist.kd)"
            )


@dataclass
class EvalConfig:
    """The paper's success-rate protocol: cross an 8 m x 8 m tile within a time limit."""

    kinds: tuple[str, ...] = (
        "stage",
        "stairs_up",
        "stairs_down",
        "slope_up",
        "slope_down",
        "gap",
        "beam",
        "flat",
    )
    """The evaluation tiles: the seven terrains of the paper's success-rate table, then flat ground
    (walked forward across at `forward_speed` like the others; its trials feed the naturalness and
    diversity metrics, which the paper computes over all terrains, flat included, and its success rate
    is not a column of the paper's table)."""
    params: dict[str, dict[str, Any]] = field(
        default_factory=lambda: {
            "stage": {"height": 0.3},
            "stairs_up": {"step_height": 0.13},
            "stairs_down": {"step_height": 0.13},
            "slope_up": {"angle": 15.0},
            "slope_down": {"angle": 15.0},
            "gap": {"width": 0.4},
            "beam": {"width": 0.35},
            "flat": {"mode": "forward"},
        }
    )
    """Generator parameters of each evaluation terrain (docs/specification.md section 4)."""
    time_limit: float = 20.0
    """Time allowed to traverse a tile, s."""
    forward_speed: float = 0.6
    """Forward velocity command during evaluation, m/s."""
    start_jitter_longitudinal: float = 0.1
    """Half-width of the uniform start-position offset along the tile heading, m. Every trial starts
    at the tile's `TileInfo.start` plus this offset (drawn per trial), so a deterministic policy
    meets a different start each trial; with the generators' default 1.5 m start platform, 0.1 m
    keeps the robot well on it (the environment checks the jittered footprint lies on the platform
    and raises otherwise). 0 starts every trial at the tile's start."""
    start_jitter_lateral: float = 0.1
    """Half-width of the uniform start-position offset across the tile heading, m (0: none)."""
    start_jitter_yaw: float = 0.1
    """Half-width of the uniform offset of the start yaw from the tile heading, rad (0: none; the
    heading-hold command steers the robot back to the tile heading)."""
    start_joint_noise: float = 0.02
    """Half-width of the uniform noise on the 26 start joint positions around `RobotConfig.q0`, rad
    (clipped to the joint limits; the PD targets stay at q0; 0: none). Start offsets come from a
    random stream of their own seeded by `EnvConfig.seed`: same seed, same sequence of starts."""


@dataclass
class EnvConfig:
    """Everything the training environment needs."""

    num_envs: int = 64
    """Robots simulated in parallel."""
    seed: int = 0
    """Seed of every random draw of the environment (commands, randomisation, resets)."""
    robot: RobotConfig = field(default_factory=RobotConfig)
    """Robot model and PD controller."""
    sim: SimConfig = field(default_factory=SimConfig)
    """Physics."""
    terrain: TerrainConfig = field(default_factory=TerrainConfig)
    """Training terrain grid and curriculum."""
    commands: CommandConfig = field(default_factory=CommandConfig)
    """Velocity commands."""
    domain_rand: DomainRandConfig = field(default_factory=DomainRandConfig)
    """Domain randomisation."""
    rewards: RewardConfig = field(default_factory=RewardConfig)
    """Reward weights and parameters."""
    termination: TerminationConfig = field(default_factory=TerminationConfig)
    """Terminations."""
    reference_init: ReferenceInitConfig = field(default_factory=ReferenceInitConfig)
    """Reference state initialisation of training resets (off by default)."""
    assist: AssistConfig = field(default_factory=AssistConfig)
    """Training assistant and its curriculum (off by default)."""
    gait_period_steps: int = 0
    """Opt-in, not in the paper: period of the gait clock in policy steps (40 = 0.8 s at 50 Hz),
    which the observation builder adds to `proprio` as [sin, cos] of the phase and the policy
    contract carries to the runtime; 0 = no clock (the two entries are zero: the paper's
    observation)."""
    evaluation: EvalConfig = field(default_factory=EvalConfig)
    """Success-rate protocol (used when the environment is built with `evaluation=True`)."""

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> EnvConfig:
        """Build a config from nested mappings, rejecting unknown keys at every level.

        Args:
            data: Mapping of field names to values; nested configs are mappings too.

        Returns:
            The config, with defaults for absent keys.

        Raises:
            ValueError: A key names no field (the message names the key and the config).
        """
        return from_dict(cls, data)


T = TypeVar("T")


def from_dict(cls: type[T], data: Mapping[str, Any]) -> T:
    """Build dataclass `cls` from a mapping, recursing into dataclass fields.

    Args:
        cls: A dataclass type.
        data: Field values; unknown keys are an error.

    Returns:
        An instance of `cls`.

    Raises:
        ValueError: `data` has a key that is not a field of `cls`.
    """
    if not isinstance(data, Mapping):
        raise ValueError(f"{cls.__name__}: expected a mapping, got {type(data).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ValueError(f"{cls.__name__}: unknown key(s) {unknown}; known: {sorted(fields)}")
    hints = typing.get_type_hints(cls)
    kwargs: dict[str, Any] = {}
    for name, value in data.items():
        hint = hints[name]
        if dataclasses.is_dataclass(hint) and isinstance(hint, type):
            kwargs[name] = from_dict(hint, value)
        else:
            kwargs[name] = _coerce(hint, value)
    return cls(**kwargs)


def _coerce(hint: Any, value: Any) -> Any:
    """Turn lists from a file into the tuples/paths a field declares."""
    if hint is Path:
        return Path(value)
    if typing.get_origin(hint) is tuple and isinstance(value, list):
        return tuple(value)
    return value
