"""Reward terms of the paper's reward table plus the Foothold Penalty, one function per term.

The foothold terms call the Rust formulas (`tgmp.foothold_reward`, on the host, with host copies of
the distances and contacts), the others are one line of torch each, on the environment's device.
Each `reward_<name>(s, cfg)` maps a `StepState` to an (N,) float64 tensor of unweighted values; the
weights come from the one table `RewardConfig.weights` (field names = term names), and
`compute_rewards` sums `weight * value` (times the policy step when `RewardConfig.scale_by_dt`,
Isaac Lab's convention, which the paper used). The style reward of the training code plugs in as
an extra term through `KuavoEnv.set_style_reward`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import tgmp
import torch

from tgmp_train.data.robot import RobotSpec
from tgmp_train.envs.config import RewardConfig
from tgmp_train.envs.geometry import host, to_device


@dataclass
class StepState:
    """Everything the reward and termination terms read after a policy step (torch tensors on
    the environment's device, float64 and bool, N robots).

    Attributes:
        base_lin_vel: (N, 3) base linear velocity in the base frame, m/s.
        base_ang_vel: (N, 3) base angular velocity in the base frame, rad/s.
        projected_gravity: (N, 3) unit gravity direction in the base frame.
        base_height: (N,) base height above the terrain straight below it, m.
        q: (N, 26) joint positions, rad.
        qd: (N, 26) joint velocities, rad/s.
        qdd: (N, 26) joint accelerations over the last policy step, rad/s^2.
        tau: (N, 26) joint torques applied by the PD actuators, Nm.
        joint_limits: (26, 2) lower and upper joint limits, rad.
        action: (N, 26) a_t.
        last_action: (N, 26) a_{t-1}.
        last_last_action: (N, 26) a_{t-2}.
        command: (N, 3) [v_x, v_y, w_z] in the base frame.
        foot_vel: (N, 2, 3) sole-centre linear velocity, world frame, m/s.
        foot_force: (N, 2, 3) net contact force on each foot, world frame, N.
        foot_contact: (N, 2) whether each foot touches the terrain.
        d_toe: (N, 2) toe-to-terrain distance of each foot, m (inf: no terrain in range).
        d_sole: (N, 2) largest sole-to-terrain distance of each foot, m.
        touchdown_air_time: (N, 2) for a foot that touched down in this step, the time it was in
            the air before, s; 0 for every other foot.
        feet_air_time: (N, 2) how long each foot has been in the air, s (0 in contact).
        feet_contact_time: (N, 2) how long each foot has been in contact, s (0 in the air).
        non_foot_contact: (N,) whether a non-foot body touched the terrain during the step.
        terminated: (N,) reset by a termination (not a time-out).
        feet_height: (N, 2) sole-centre height above the terrain below it, m (inf above a gap).
        mean_lin_vel: (N, 2) planar base velocity (base frame) averaged over the robot's last
            `RewardConfig.velocity_window` policy steps (fewer at an episode's start), m/s.
        q0: (26,) the default joint positions, rad.
        gait_phase: (N,) the gait phase in [0, 1) of the observation the action was chosen on,
            None without a gait clock.
        gait_stride_rate: the stride's hip-pitch sweep per m/s of forward command, as the sine of
            the angle (half a stance duration over the leg length, s/m); None when
            `RewardConfig.gait_stride` is off (see `gait_stride_rate`).
        feet_xy: (N, 2, 2) the sole centres (left, right) relative to the base in the heading
            frame (x along the base's yaw), m (None only in states built without it).
        feet_neutral_xy: (2, 2) the same at q0 for a base at rest (`feet_neutral_xy`), m (None
            only in states built without it).
        stance_seconds: a foot's stance duration of the gait clock, s; None without a clock.
        stand_offset: (N, 2) the base's planar position (world frame) less where it was on the
            first policy step of its current still command (`still_command`), m; zero for a
            robot whose command moves (None only in states built without it).
        placement_landed: (N, 2) the landings the `feet_placement` term pays
            (`KuavoEnv.placement_landings`: after `RewardConfig.placement_min_air_time` in the
            air, the first of the foot since its scheduled swing began), None when not tracked.
    """

    base_lin_vel: torch.Tensor
    base_ang_vel: torch.Tensor
    projected_gravity: torch.Tensor
    base_height: torch.Tensor
    q: torch.Tensor
    qd: torch.Tensor
    qdd: torch.Tensor
    tau: torch.Tensor
    joint_limits: torch.Tensor
    action: torch.Tensor
    last_action: torch.Tensor
    last_last_action: torch.Tensor
    command: torch.Tensor
    foot_vel: torch.Tensor
    foot_force: torch.Tensor
    foot_contact: torch.Tensor
    d_toe: torch.Tensor
    d_sole: torch.Tensor
    touchdown_air_time: torch.Tensor
    feet_air_time: torch.Tensor
    feet_contact_time: torch.Tensor
    non_foot_contact: torch.Tensor
    terminated: torch.Tensor
    feet_height: torch.Tensor
    mean_lin_vel: torch.Tensor
    q0: torch.Tensor
    gait_phase: torch.Tensor | None = None
    gait_stride_rate: float | None = None
    feet_xy: torch.Tensor | None = None
    feet_neutral_xy: torch.Tensor | None = None
    stance_seconds: float | None = None
    placement_landed: torch.Tensor | None = None
    stand_offset: torch.Tensor | None = None
    _foothold: dict[tuple[float, float], tuple[torch.Tensor, torch.Tensor]] = field(
        default_factory=dict, init=False, repr=False, compare=False
    )
    """(r_toe, r_sole) per threshold pair, so the two foothold terms share one Rust call
    (`dataclasses.replace` starts a copy with an empty cache)."""

    def gait_phase_or_raise(self) -> torch.Tensor:
        """The gait phase; ValueError naming the fix when the environment has no clock."""
        if self.gait_phase is None:
            raise ValueError("the gait reward terms need a gait clock: set EnvConfig.gait_period_steps")
        return self.gait_phase


RewardFn = Callable[[StepState, RewardConfig], torch.Tensor]


def reward_lin_vel_tracking(s: StepState, cfg: RewardConfig) -> torch.Tensor:
    """exp(-|v_xy - v_xy^cmd|^2 / sigma)."""
    err = torch.sum((s.base_lin_vel[:, :2] - s.command[:, :2]) ** 2, dim=1)
    return torch.exp(-err / cfg.tracking_sigma)


def reward_lin_vel_tracking_mean(s: StepState, cfg: RewardConfig) -> torch.Tensor:
    """exp(-|mean v_xy - v_xy^cmd|^2 / sigma_mean): the error of the mean planar velocity over the
    last `RewardConfig.velocity_window` steps (`StepState.mean_lin_vel`), with
    `RewardConfig.tracking_sigma_mean`."""
    err = torch.sum((s.mean_lin_vel - s.command[:, :2]) ** 2, dim=1)
    return torch.exp(-err / cfg.tracking_sigma_mean)


def reward_ang_vel_tracking(s: StepState, cfg: RewardConfig) -> torch.Tensor:
    """exp(-(w_z - w_z^cmd)^2 / sigma)."""
    return torch.exp(-((s.base_ang_vel[:, 2] - s.command[:, 2]) ** 2) / cfg.tracking_sigma)


def reward_joint_vel(s: StepState, cfg: RewardConfig) -> torch.Tensor:
    """|qdot|^2."""
    return torch.sum(s.qd**2, dim=1)


def reward_joint_acc(s: StepState, cfg: RewardConfig) -> torch.Tensor:
    """|qddot|^2."""
    return torch.sum(s.qdd**2, dim=1)


def reward_joint_torque(s: StepState, cfg: RewardConfig) -> torch.Tensor:
    """|tau|^2."""
    return torch.sum(s.tau**2, dim=1)


def reward_joint_power(s: StepState, cfg: RewardConfig) -> torch.Tensor:
    """|tau . qdot| (the absolute value of the mechanical power)."""
    return torch.abs(torch.sum(s.tau * s.qd, dim=1))


def reward_action_rate(s: StepState, cfg: RewardConfig) -> torch.Tensor:
    """|a_t - a_{t-1}|^2."""
    return torch.sum((s.action - s.last_action) ** 2, dim=1)


def reward_action_smoothness(s: StepState, cfg: RewardConfig) -> torch.Tensor:
    """|(a_t - a_{t-1}) - (a_{t-1} - a_{t-2})|^2."""
    return torch.sum((s.action - 2.0 * s.last_action + s.last_last_action) ** 2, dim=1)


def soft_joint_limits(joint_limits: torch.Tensor, fraction: float) -> tuple[torch.Tensor, torch.Tensor]:
    """(lower, upper) of the middle ``fraction`` of each joint's range (legged_gym's soft limits;
    1 gives the hard limits)."""
    middle = joint_limits.mean(dim=1)
    half = 0.5 * fraction * (joint_limits[:, 1] - joint_limits[:, 0])
    return middle - half, middle + half


def reward_joint_limit(s: StepState, cfg: RewardConfig) -> torch.Tensor:
    """sum_j max(0, q - q_max) + max(0, q_min - q), rad, with the limits narrowed to the middle
    `RewardConfig.soft_joint_limit` of each range (1: the hard limits, the paper's term)."""
    lower, upper = soft_joint_limits(s.joint_limits, cfg.soft_joint_limit)
    return torch.sum(torch.clamp(s.q - upper, min=0.0) + torch.clamp(lower - s.q, min=0.0), dim=1)


def reward_feet_slide(s: StepState, cfg: RewardConfig) -> torch.Tensor:
    """sum_feet |v_xy^foot|^2 * 1[contact]."""
    return torch.sum(torch.sum(s.foot_vel[:, :, :2] ** 2, dim=2) * s.foot_contact, dim=1)


def reward_contact_force(s: StepState, cfg: RewardConfig) -> torch.Tensor:
    """sum_feet max(0, |f| - f_threshold), N."""
    force = torch.linalg.vector_norm(s.foot_force, dim=2)
    return torch.sum(torch.clamp(force - cfg.contact_force_threshold, min=0.0), dim=1)


def reward_termination(s: StepState, cfg: RewardConfig) -> torch.Tensor:
    """1[reset by a termination]; time-outs are not penalised."""
    return s.terminated.to(s.q.dtype)


def _foothold(s: StepState, cfg: RewardConfig) -> tuple[torch.Tensor, torch.Tensor]:
    """(r_toe, r_sole), each (N,) summed over both feet, from one `tgmp.foothold_reward` call (on
    the host) per state and thresholds."""
    key = (cfg.toe_threshold, cfg.sole_threshold)
    if key not in s._foothold:
        n = s.d_toe.shape[0]
        r_toe, r_sole = tgmp.foothold_reward(
            host(s.d_toe.reshape(-1)),
            host(s.d_sole.reshape(-1)),
            host(s.foot_contact.reshape(-1)),
            d_toe_thr=cfg.toe_threshold,
            d_sole_thr=cfg.sole_threshold,
        )
        per_foot = to_device(np.stack([r_toe, r_sole]), s.d_toe.device).reshape(2, n, -1)
        s._foothold[key] = (per_foot[0].sum(dim=1), per_foot[1].sum(dim=1))
    return s._foothold[key]


def reward_foothold_toe(s: StepState, cfg: RewardConfig) -> torch.Tensor:
    """sum_feet -max(0, ((d_toe_thr - d_toe) / d_toe_thr)^3) (docs/specification.md section 3, via tgmp)."""
    return _foothold(s, cfg)[0]


def reward_foothold_sole(s: StepState, cfg: RewardConfig) -> torch.Tensor:
    """sum_feet -clip(d_sole - d_sole_thr, 0, 1) * 1[contact] (docs/specification.md section 3, via tgmp)."""
    return _foothold(s, cfg)[1]


def reward_feet_air_time(s: StepState, cfg: RewardConfig) -> torch.Tensor:
    """sum_feet (t_air - target) * 1[touchdown], while the planar command exceeds `moving_command`, s."""
    touchdown = s.touchdown_air_time > 0.0
    steps = torch.sum((s.touchdown_air_time - cfg.air_time_target) * touchdown, dim=1)
    moving = torch.linalg.vector_norm(s.command[:, :2], dim=1) > cfg.moving_command
    return steps * moving


def reward_single_stance(s: StepState, cfg: RewardConfig) -> torch.Tensor:
    """min(min_feet t_mode, target) * 1[one foot in contact], while the planar command exceeds
    `moving_command`, s: t_mode is a foot's time in its current mode (contact or air), so the
    term grows from the first moment of a step and double support or a hop earn nothing (Isaac
    Lab's biped air-time term)."""
    in_mode = torch.where(s.foot_contact, s.feet_contact_time, s.feet_air_time)
    single = torch.sum(s.foot_contact, dim=1) == 1
    moving = torch.linalg.vector_norm(s.command[:, :2], dim=1) > cfg.moving_command
    return torch.clamp(torch.amin(in_mode, dim=1), max=cfg.air_time_target) * single * moving


def gait_stance(phase: torch.Tensor, stance_fraction: float) -> torch.Tensor:
    """(N, 2) whether the gait clock schedules each foot (left, right) for stance: the left foot's
    phase is the clock's, the right foot's half a period later, and a foot stands for the first
    `stance_fraction` of its phase."""
    legs = torch.stack([phase, (phase + 0.5) % 1.0], dim=1)
    return legs < stance_fraction


def still_command(command: torch.Tensor, cfg: RewardConfig) -> torch.Tensor:
    """(N,) whether a command ((N, 3)) asks for no motion: planar speed and |w_z| at most
    `RewardConfig.moving_command` (the gait terms hold such a robot still under
    `RewardConfig.gait_still_stance`)."""
    planar = torch.linalg.vector_norm(command[:, :2], dim=1)
    return (planar <= cfg.moving_command) & (torch.abs(command[:, 2]) <= cfg.moving_command)


def scheduled_stance(phase: torch.Tensor, command: torch.Tensor, cfg: RewardConfig) -> torch.Tensor:
    """(N, 2) the feet the gait terms schedule for stance: `gait_stance` of the clock, and both
    feet of a robot whose `command` ((N, 3)) asks for no motion under
    `RewardConfig.gait_still_stance`."""
    stance = gait_stance(phase, cfg.stance_fraction)
    return stance | still_command(command, cfg)[:, None] if cfg.gait_still_stance else stance


def _stance(s: StepState, cfg: RewardConfig) -> torch.Tensor:
    return scheduled_stance(s.gait_phase_or_raise(), s.command, cfg)


def reward_gait_contact(s: StepState, cfg: RewardConfig) -> torch.Tensor:
    """mean_feet 1[contact == stance scheduled by the gait clock] (both feet in stance for a robot
    held still, `RewardConfig.gait_still_stance`)."""
    return torch.mean((s.foot_contact == _stance(s, cfg)).to(s.q.dtype), dim=1)


def reward_swing_height(s: StepState, cfg: RewardConfig) -> torch.Tensor:
    """sum_feet (h_foot - swing_height)^2 * 1[swing scheduled] * 1[off the ground], m^2 (the
    height capped at 1 m, so a foot above a gap costs a bounded amount)."""
    swing = ~_stance(s, cfg) & ~s.foot_contact
    err = (torch.clamp(s.feet_height, max=1.0) - cfg.swing_height) ** 2
    return torch.sum(err * swing, dim=1)


#: Per leg (left joints 0-5, right 6-11): hip pitch, knee and ankle pitch flex in the ratio
#: -1 : 2 : -1 rad (the signs of the crouch q0), which shortens the leg with the sole kept level.
LEG_FLEX = np.zeros(12)
LEG_FLEX[[2, 3, 4, 8, 9, 10]] = [-1.0, 2.0, -1.0, -1.0, 2.0, -1.0]


#: Per leg: hip pitch and ankle pitch turn -1 : +1 rad for a stride, which swings the foot forward
#: about the hip pitch axis with the sole kept level.
LEG_STRIDE = np.zeros(12)
LEG_STRIDE[[2, 4, 8, 10]] = [-1.0, 1.0, -1.0, 1.0]

#: The left leg's links whose origins lie on its hip pitch and ankle pitch axes: the foot swings
#: about the one at the distance of the other.
STRIDE_LINKS = ("leg_l3_link", "leg_l5_link")


def gait_stride_rate(robot: RobotSpec, q0: np.ndarray, stance_seconds: float) -> float:
    """`StepState.gait_stride_rate` for a robot: half a stance duration over the leg length,
    s/m, the leg length the distance from the hip pitch axis to the ankle pitch axis at the
    policy-joint pose q0 (tgmp forward kinematics of the URDF, the other joints at 0).

    A stance foot that stays on the ground while the base moves at v passes under the hip from
    v * stance_seconds / 2 in front to as far behind, which is hip pitch asin(v * rate) either
    side of q0."""
    pose = robot.model.forward_kinematics(robot.full_configuration(np.asarray(q0)[None]))[0]
    hip, ankle = (pose[robot.model.link_index(name), :3] for name in STRIDE_LINKS)
    return 0.5 * stance_seconds / float(np.linalg.norm(ankle - hip))


def gait_joint_reference(
    phase: torch.Tensor,
    q0: torch.Tensor,
    cfg: RewardConfig,
    forward: torch.Tensor | None = None,
    stride_rate: float | None = None,
) -> torch.Tensor:
    """(N, 12) leg joint targets of the gait clock: q0 plus, for a foot in its swing part of the
    phase, `gait_joint_amplitude` times a half sine over the swing times `LEG_FLEX`.

    With `forward` ((N,) commanded forward speed, m/s) and `stride_rate` (`gait_stride_rate`), each
    leg also strides (`RewardConfig.gait_stride`): over its stance the foot sweeps at the
    commanded speed from in front of the hip to behind it (hip pitch +-asin(v * rate), at most
    30 degrees, times `LEG_STRIDE`), and over its swing it returns on a half cosine; a backward
    command sweeps the other way."""
    legs = torch.stack([phase, (phase + 0.5) % 1.0], dim=1)
    swing = torch.clamp((legs - cfg.stance_fraction) / (1.0 - cfg.stance_fraction), 0.0, 1.0)
    lift = cfg.gait_joint_amplitude * torch.sin(np.pi * swing)
    offset = torch.repeat_interleave(lift, 6, dim=1) * torch.from_numpy(LEG_FLEX).to(lift.device)
    if forward is not None and stride_rate is not None:
        angle = torch.asin(torch.clamp(forward * stride_rate, -0.5, 0.5))
        stance = legs < cfg.stance_fraction
        sweep = torch.where(stance, 1.0 - 2.0 * legs / cfg.stance_fraction, -torch.cos(np.pi * swing))
        stride = torch.repeat_interleave(sweep * angle[:, None], 6, dim=1)
        offset = offset + stride * torch.from_numpy(LEG_STRIDE).to(lift.device)
    return q0[:12] + offset


def scheduled_joint_reference(
    phase: torch.Tensor,
    q0: torch.Tensor,
    command: torch.Tensor,
    cfg: RewardConfig,
    stride_rate: float | None = None,
) -> torch.Tensor:
    """(N, 12) the leg joint reference the gait terms hold each robot to: `gait_joint_reference`
    of the clock's phase, striding with the forward command under `RewardConfig.gait_stride`
    (which needs `stride_rate`, `gait_stride_rate`), and q0 for a robot held still under
    `RewardConfig.gait_still_stance`."""
    forward, rate = None, None
    if cfg.gait_stride:
        if stride_rate is None:
            raise ValueError("RewardConfig.gait_stride needs StepState.gait_stride_rate (gait_stride_rate)")
        forward, rate = command[:, 0], stride_rate
    ref = gait_joint_reference(phase, q0, cfg, forward, rate)
    if cfg.gait_still_stance:
        ref = torch.where(still_command(command, cfg)[:, None], q0[:12], ref)
    return ref


def reward_gait_joint_ref(s: StepState, cfg: RewardConfig) -> torch.Tensor:
    """exp(-2 |q_legs - q_ref|) - 0.2 min(|q_legs - q_ref|, 0.5), q_ref from
    `scheduled_joint_reference` (humanoid-gym's reference-joint term; |.| the Euclidean norm over
    the 12 leg joints, rad)."""
    ref = scheduled_joint_reference(s.gait_phase_or_raise(), s.q0, s.command, cfg, s.gait_stride_rate)
    err = torch.linalg.vector_norm(s.q[:, :12] - ref, dim=1)
    return torch.exp(-2.0 * err) - 0.2 * torch.clamp(err, max=0.5)


def feet_neutral_xy(robot: RobotSpec, q0: np.ndarray) -> np.ndarray:
    """`StepState.feet_neutral_xy` for a robot: (2, 2) the planar sole centres (left, right) in
    the root frame at the policy-joint pose q0 (tgmp forward kinematics of the URDF)."""
    return robot.end_effector_positions(np.asarray(q0)[None])[0, :2, :2].copy()


def reward_feet_placement(s: StepState, cfg: RewardConfig) -> torch.Tensor:
    """sum_feet 1[a paid landing, `StepState.placement_landed`] exp(-|p_xy - p*_xy|^2 /
    placement_sigma), p*_xy = feet_neutral_xy + stance_seconds / 2 * v_xy^cmd (Raibert's foot
    placement, heading frame; at most one paid landing per foot and gait cycle, so stepping
    faster than the clock earns nothing)."""
    if (
        s.feet_xy is None
        or s.feet_neutral_xy is None
        or s.stance_seconds is None
        or s.placement_landed is None
    ):
        raise ValueError(
            "feet_placement needs StepState.feet_xy, feet_neutral_xy, stance_seconds and "
            "placement_landed (a gait clock)"
        )
    target = s.feet_neutral_xy[None] + 0.5 * s.stance_seconds * s.command[:, None, :2]
    err = torch.sum((s.feet_xy - target) ** 2, dim=2)
    return torch.sum(torch.exp(-err / cfg.placement_sigma) * s.placement_landed, dim=1)


def reward_stand_still(s: StepState, cfg: RewardConfig) -> torch.Tensor:
    """sum_feet |v^foot| * 1[still command] (`still_command`), m/s."""
    speed = torch.sum(torch.linalg.vector_norm(s.foot_vel, dim=2), dim=1)
    return speed * still_command(s.command, cfg)


def reward_stand_position(s: StepState, cfg: RewardConfig) -> torch.Tensor:
    """exp(-|stand_offset|^2 / stand_sigma) * 1[still command]."""
    if s.stand_offset is None:
        raise ValueError(
            "the stand_position term needs StepState.stand_offset (KuavoEnv.step_state builds it)"
        )
    err = torch.sum(s.stand_offset**2, dim=1)
    return torch.exp(-err / cfg.stand_sigma) * still_command(s.command, cfg)


def reward_stand_velocity(s: StepState, cfg: RewardConfig) -> torch.Tensor:
    """exp(-|mean v_xy|^2 / stand_velocity_sigma) * 1[still command] (`StepState.mean_lin_vel`)."""
    err = torch.sum(s.mean_lin_vel**2, dim=1)
    return torch.exp(-err / cfg.stand_velocity_sigma) * still_command(s.command, cfg)


def reward_base_height(s: StepState, cfg: RewardConfig) -> torch.Tensor:
    """(h - base_height_target)^2 of the base's height above the terrain under it, m^2 (the
    error capped at 1 m, so a base above a gap costs a bounded amount)."""
    return torch.clamp(torch.abs(s.base_height - cfg.base_height_target), max=1.0) ** 2


def reward_orientation(s: StepState, cfg: RewardConfig) -> torch.Tensor:
    """|g_xy|^2: the squared tilt of the base, from the projected gravity."""
    return torch.sum(s.projected_gravity[:, :2] ** 2, dim=1)


#: Every term, by name (= the field of `RewardTermWeights` that weights it).
REWARD_TERMS: dict[str, RewardFn] = {
    "lin_vel_tracking": reward_lin_vel_tracking,
    "lin_vel_tracking_mean": reward_lin_vel_tracking_mean,
    "ang_vel_tracking": reward_ang_vel_tracking,
    "joint_vel": reward_joint_vel,
    "joint_acc": reward_joint_acc,
    "joint_torque": reward_joint_torque,
    "joint_power": reward_joint_power,
    "action_rate": reward_action_rate,
    "action_smoothness": reward_action_smoothness,
    "joint_limit": reward_joint_limit,
    "feet_slide": reward_feet_slide,
    "contact_force": reward_contact_force,
    "termination": reward_termination,
    "foothold_toe": reward_foothold_toe,
    "foothold_sole": reward_foothold_sole,
    "feet_air_time": reward_feet_air_time,
    "single_stance": reward_single_stance,
    "orientation": reward_orientation,
    "base_height": reward_base_height,
    "gait_contact": reward_gait_contact,
    "swing_height": reward_swing_height,
    "gait_joint_ref": reward_gait_joint_ref,
    "feet_placement": reward_feet_placement,
    "stand_still": reward_stand_still,
    "stand_position": reward_stand_position,
    "stand_velocity": reward_stand_velocity,
}


def compute_rewards(
    s: StepState, cfg: RewardConfig, dt: float
) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """Weighted sum of every term with a non-zero weight.

    Args:
        s: State after the step.
        cfg: Weights and term parameters.
        dt: Policy step, s (multiplies every weighted term when `cfg.scale_by_dt`).

    Returns:
        total (N,) and, per term name, its weighted contribution (N,).
    """
    scale = dt if cfg.scale_by_dt else 1.0
    weights = dataclasses.asdict(cfg.weights)
    total = torch.zeros_like(s.q[:, 0])
    terms: dict[str, torch.Tensor] = {}
    for name, fn in REWARD_TERMS.items():
        weight = weights[name]
        if weight == 0.0:
            continue
        value = weight * scale * fn(s, cfg)
        terms[name] = value
        total += value
    return total, terms
