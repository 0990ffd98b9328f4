"""Reward terms of the paper's reward table plus the Foothold Penalty, one function per term.

The foothold terms call the Rust formulas (`tgmp.foothold_reward`), the others are one line of
numpy each. Each `reward_<name>(s, cfg)` maps a `StepState` to an (N,) float64 array of unweighted values; the
weights come from the one table `RewardConfig.weights` (field names = term names), and
`compute_rewards` sums `weight * value` (times the policy step when `RewardConfig.scale_by_dt`,
Isaac Lab's convention, which the paper used). The style reward of the training code plugs in as
an extra term through `KuavoEnv.set_style_reward`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import tgmp

from tgmp_train.envs.config import RewardConfig


@dataclass
class StepState:
    """Everything the reward and termination terms read after a policy step (numpy, N robots).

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
        q0: (26,) the default joint positions, rad.
        gait_phase: (N,) the gait phase in [0, 1) of the observation the action was chosen on,
            None without a gait clock.
    """

    base_lin_vel: np.ndarray
    base_ang_vel: np.ndarray
    projected_gravity: np.ndarray
    base_height: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray
    joint_limits: np.ndarray
    action: np.ndarray
    last_action: np.ndarray
    last_last_action: np.ndarray
    command: np.ndarray
    foot_vel: np.ndarray
    foot_force: np.ndarray
    foot_contact: np.ndarray
    d_toe: np.ndarray
    d_sole: np.ndarray
    touchdown_air_time: np.ndarray
    feet_air_time: np.ndarray
    feet_contact_time: np.ndarray
    non_foot_contact: np.ndarray
    terminated: np.ndarray
    feet_height: np.ndarray
    q0: np.ndarray
    gait_phase: np.ndarray | None = None

    def gait_phase_or_raise(self) -> np.ndarray:
        """The gait phase; ValueError naming the fix when the environment has no clock."""
        if self.gait_phase is None:
            raise ValueError("the gait reward terms need a gait clock: set EnvConfig.gait_period_steps")
        return self.gait_phase


RewardFn = Callable[[StepState, RewardConfig], np.ndarray]


def reward_lin_vel_tracking(s: StepState, cfg: RewardConfig) -> np.ndarray:
    """exp(-|v_xy - v_xy^cmd|^2 / sigma)."""
    err = np.sum((s.base_lin_vel[:, :2] - s.command[:, :2]) ** 2, axis=1)
    return np.exp(-err / cfg.tracking_sigma)


def reward_ang_vel_tracking(s: StepState, cfg: RewardConfig) -> np.ndarray:
    """exp(-(w_z - w_z^cmd)^2 / sigma)."""
    return np.exp(-((s.base_ang_vel[:, 2] - s.command[:, 2]) ** 2) / cfg.tracking_sigma)


def reward_joint_vel(s: StepState, cfg: RewardConfig) -> np.ndarray:
    """|qdot|^2."""
    return np.sum(s.qd**2, axis=1)


def reward_joint_acc(s: StepState, cfg: RewardConfig) -> np.ndarray:
    """|qddot|^2."""
    return np.sum(s.qdd**2, axis=1)


def reward_joint_torque(s: StepState, cfg: RewardConfig) -> np.ndarray:
    """|tau|^2."""
    return np.sum(s.tau**2, axis=1)


def reward_joint_power(s: StepState, cfg: RewardConfig) -> np.ndarray:
    """|tau . qdot| (the absolute value of the mechanical power)."""
    return np.abs(np.sum(s.tau * s.qd, axis=1))


def reward_action_rate(s: StepState, cfg: RewardConfig) -> np.ndarray:
    """|a_t - a_{t-1}|^2."""
    return np.sum((s.action - s.last_action) ** 2, axis=1)


def reward_action_smoothness(s: StepState, cfg: RewardConfig) -> np.ndarray:
    """|(a_t - a_{t-1}) - (a_{t-1} - a_{t-2})|^2."""
    return np.sum((s.action - 2.0 * s.last_action + s.last_last_action) ** 2, axis=1)


def soft_joint_limits(joint_limits: np.ndarray, fraction: float) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) of the middle ``fraction`` of each joint's range (legged_gym's soft limits;
    1 gives the hard limits)."""
    middle = joint_limits.mean(axis=1)
    half = 0.5 * fraction * (joint_limits[:, 1] - joint_limits[:, 0])
    return middle - half, middle + half


def reward_joint_limit(s: StepState, cfg: RewardConfig) -> np.ndarray:
    """sum_j max(0, q - q_max) + max(0, q_min - q), rad, with the limits narrowed to the middle
    `RewardConfig.soft_joint_limit` of each range (1: the hard limits, the paper's term)."""
    lower, upper = soft_joint_limits(s.joint_limits, cfg.soft_joint_limit)
    return np.sum(np.maximum(0.0, s.q - upper) + np.maximum(0.0, lower - s.q), axis=1)


def reward_feet_slide(s: StepState, cfg: RewardConfig) -> np.ndarray:
    """sum_feet |v_xy^foot|^2 * 1[contact]."""
    return np.sum(np.sum(s.foot_vel[:, :, :2] ** 2, axis=2) * s.foot_contact, axis=1)


def reward_contact_force(s: StepState, cfg: RewardConfig) -> np.ndarray:
    """sum_feet max(0, |f| - f_threshold), N."""
    force = np.linalg.norm(s.foot_force, axis=2)
    return np.sum(np.maximum(0.0, force - cfg.contact_force_threshold), axis=1)


def reward_termination(s: StepState, cfg: RewardConfig) -> np.ndarray:
    """1[reset by a termination]; time-outs are not penalised."""
    return s.terminated.astype(np.float64)


def _foothold(s: StepState, cfg: RewardConfig) -> tuple[np.ndarray, np.ndarray]:
    """(r_toe, r_sole), each (N,) summed over both feet, from `tgmp.foothold_reward`."""
    n = s.d_toe.shape[0]
    r_toe, r_sole = tgmp.foothold_reward(
        np.ascontiguousarray(s.d_toe.reshape(-1)),
        np.ascontiguousarray(s.d_sole.reshape(-1)),
        np.ascontiguousarray(s.foot_contact.reshape(-1)),
        d_toe_thr=cfg.toe_threshold,
        d_sole_thr=cfg.sole_threshold,
    )
    return r_toe.reshape(n, -1).sum(axis=1), r_sole.reshape(n, -1).sum(axis=1)


def reward_foothold_toe(s: StepState, cfg: RewardConfig) -> np.ndarray:
    """sum_feet -max(0, ((d_toe_thr - d_toe) / d_toe_thr)^3) (docs/specification.md section 3, via tgmp)."""
    return _foothold(s, cfg)[0]


def reward_foothold_sole(s: StepState, cfg: RewardConfig) -> np.ndarray:
    """sum_feet -clip(d_sole - d_sole_thr, 0, 1) * 1[contact] (docs/specification.md section 3, via tgmp)."""
    return _foothold(s, cfg)[1]


def reward_feet_air_time(s: StepState, cfg: RewardConfig) -> np.ndarray:
    """sum_feet (t_air - target) * 1[touchdown], while the planar command exceeds `moving_command`, s."""
    touchdown = s.touchdown_air_time > 0.0
    steps = np.sum((s.touchdown_air_time - cfg.air_time_target) * touchdown, axis=1)
    moving = np.linalg.norm(s.command[:, :2], axis=1) > cfg.moving_command
    return steps * moving


def reward_single_stance(s: StepState, cfg: RewardConfig) -> np.ndarray:
    """min(min_feet t_mode, target) * 1[one foot in contact], while the planar command exceeds
    `moving_command`, s: t_mode is a foot's time in its current mode (contact or air), so the
    term grows from the first moment of a step and double support or a hop earn nothing (Isaac
    Lab's biped air-time term)."""
    in_mode = np.where(s.foot_contact, s.feet_contact_time, s.feet_air_time)
    single = np.sum(s.foot_contact, axis=1) == 1
    moving = np.linalg.norm(s.command[:, :2], axis=1) > cfg.moving_command
    return np.minimum(np.min(in_mode, axis=1), cfg.air_time_target) * single * moving


def gait_stance(phase: np.ndarray, stance_fraction: float) -> np.ndarray:
    """(N, 2) whether the gait clock schedules each foot (left, right) for stance: the left foot's
    phase is the clock's, the right foot's half a period later, and a foot stands for the first
    `stance_fraction` of its phase."""
    legs = np.stack([phase, (phase + 0.5) % 1.0], axis=1)
    return legs < stance_fraction


def _stance(s: StepState, cfg: RewardConfig) -> np.ndarray:
    return gait_stance(s.gait_phase_or_raise(), cfg.stance_fraction)


def reward_gait_contact(s: StepState, cfg: RewardConfig) -> np.ndarray:
    """mean_feet 1[contact == stance scheduled by the gait clock]."""
    return np.mean(s.foot_contact == _stance(s, cfg), axis=1)


def reward_swing_height(s: StepState, cfg: RewardConfig) -> np.ndarray:
    """sum_feet (h_foot - swing_height)^2 * 1[swing scheduled] * 1[off the ground], m^2 (the
    height capped at 1 m, so a foot above a gap costs a bounded amount)."""
    swing = ~_stance(s, cfg) & ~s.foot_contact
    err = (np.minimum(s.feet_height, 1.0) - cfg.swing_height) ** 2
    return np.sum(err * swing, axis=1)


#: Per leg (left joints 0-5, right 6-11): hip pitch, knee and ankle pitch flex in the ratio
#: -1 : 2 : -1 rad (the signs of the crouch q0), which shortens the leg with the sole kept level.
LEG_FLEX = np.zeros(12)
LEG_FLEX[[2, 3, 4, 8, 9, 10]] = [-1.0, 2.0, -1.0, -1.0, 2.0, -1.0]


def gait_joint_reference(phase: np.ndarray, q0: np.ndarray, cfg: RewardConfig) -> np.ndarray:
    """(N, 12) leg joint targets of the gait clock: q0 plus, for a foot in its swing part of the
    phase, `gait_joint_amplitude` times a half sine over the swing times `LEG_FLEX`."""
    legs = np.stack([phase, (phase + 0.5) % 1.0], axis=1)
    swing = np.clip((legs - cfg.stance_fraction) / (1.0 - cfg.stance_fraction), 0.0, 1.0)
    lift = cfg.gait_joint_amplitude * np.sin(np.pi * swing)
    offset = np.repeat(lift, 6, axis=1) * LEG_FLEX
    return q0[:12] + offset


def reward_gait_joint_ref(s: StepState, cfg: RewardConfig) -> np.ndarray:
    """exp(-2 |q_legs - q_ref|) - 0.2 min(|q_legs - q_ref|, 0.5), q_ref from `gait_joint_reference`
    (humanoid-gym's reference-joint term; |.| the Euclidean norm over the 12 leg joints, rad)."""
    err = np.linalg.norm(s.q[:, :12] - gait_joint_reference(s.gait_phase_or_raise(), s.q0, cfg), axis=1)
    return np.exp(-2.0 * err) - 0.2 * np.minimum(err, 0.5)


def reward_base_height(s: StepState, cfg: RewardConfig) -> np.ndarray:
    """(h - base_height_target)^2 of the base's height above the terrain under it, m^2 (the
    error capped at 1 m, so a base above a gap costs a bounded amount)."""
    return np.minimum(np.abs(s.base_height - cfg.base_height_target), 1.0) ** 2


def reward_orientation(s: StepState, cfg: RewardConfig) -> np.ndarray:
    """|g_xy|^2: the squared tilt of the base, from the projected gravity."""
    return np.sum(s.projected_gravity[:, :2] ** 2, axis=1)


#: Every term, by name (= the field of `RewardTermWeights` that weights it).
REWARD_TERMS: dict[str, RewardFn] = {
    "lin_vel_tracking": reward_lin_vel_tracking,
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
}


def compute_rewards(s: StepState, cfg: RewardConfig, dt: float) -> tuple[np.ndarray, dict[str, np.ndarray]]:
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
    total = np.zeros(s.q.shape[0])
    terms: dict[str, np.ndarray] = {}
    for name, fn in REWARD_TERMS.items():
        weight = weights[name]
        if weight == 0.0:
            continue
        value = weight * scale * fn(s, cfg)
        terms[name] = value
        total += value
    return total, terms
