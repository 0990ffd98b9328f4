"""Reference state initialisation: training episodes that start in a frame of a robot motion.

A policy that has learnt to balance on its default pose never produces a step by exploration, so
neither a stepping reward nor a style reward gets a signal (issue 13, runs F and G). Starting a share
of the episodes in mid-stride poses and velocities of retargeted human walking (Peng et al.,
DeepMimic and AMP) puts the robot where stepping is what keeps it up.

Each frame keeps what does not depend on where the motion was recorded: the joint positions and
velocities, the base orientation without its heading, the base velocities in the heading frame.
Placing a frame turns it to the tile's heading and sets the base height so that the lowest sole
sample point of the two feet (`tgmp.FootGeometry.sole_points_world`) is
`RobotConfig.spawn_clearance` above the ground under it, whatever height the motion's base had.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.spatial.transform import Rotation

from tgmp_train.data.loaders import load_motion
from tgmp_train.data.motion import Motion
from tgmp_train.data.robot import RobotSpec
from tgmp_train.envs.config import ReferenceInitConfig

FloatArray = npt.NDArray[np.float64]


class ReferenceInitError(ValueError):
    """The reference-initialisation settings or motions cannot give start states."""


@dataclass(frozen=True)
class ReferenceFrames:
    """Start states taken from robot motions, heading removed.

    Attributes:
        tilt_quat: (F, 4) base orientation with its heading taken out (w, x, y, z).
        lin_vel: (F, 3) base linear velocity in the heading frame (x forward, z up), m/s.
        ang_vel: (F, 3) base angular velocity in the base frame (MuJoCo's free-joint convention), rad/s.
        q: (F, 26) policy joint positions, rad.
        qd: (F, 26) policy joint velocities, rad/s.
    """

    tilt_quat: FloatArray
    lin_vel: FloatArray
    ang_vel: FloatArray
    q: FloatArray
    qd: FloatArray

    @property
    def num_frames(self) -> int:
        """Number of frames F."""
        return int(self.q.shape[0])

    @classmethod
    def from_motions(
        cls,
        motions: list[Motion],
        min_speed: float,
        max_joint_vel: float,
        max_ang_vel: float,
        max_speed: float = float("inf"),
        time_reversed: bool = False,
    ) -> ReferenceFrames:
        """The frames of ``motions`` that move and that move smoothly.

        A frame is kept when its horizontal base speed lies in [``min_speed``, ``max_speed``] and,
        towards both neighbours, no joint moves faster than ``max_joint_vel`` and the base turns no
        faster than ``max_ang_vel``: retargeted clips have single-frame glitches (the base yawed 60
        degrees and back), whose poses and finite-difference velocities are no state of a walk.
        Velocities are central differences (one-sided at the ends) at each motion's rate.

        Args:
            motions: Robot motions with at least two frames each.
            min_speed: Smallest horizontal base speed, m/s (0 keeps the standing frames too).
            max_joint_vel: Largest joint speed towards either neighbour, rad/s.
            max_ang_vel: Largest base turn rate towards either neighbour, rad/s.
            max_speed: Largest horizontal base speed, m/s.
            time_reversed: Append every kept frame time-reversed (velocities negated): the frames of
                the motions played backwards (`ReferenceInitConfig.time_reversed`).

        Returns:
            The kept frames of all motions, in order, then (``time_reversed``) their reversed copies.

        Raises:
            ReferenceInitError: No motion, a motion of one frame, or no frame kept.
        """
        if not motions:
            raise ReferenceInitError("reference initialisation needs at least one motion")
        parts: list[tuple[FloatArray, ...]] = []
        for k, motion in enumerate(motions):
            if motion.num_frames < 2:
                raise ReferenceInitError(f"motion {k} has {motion.num_frames} frame; velocities need two")
            parts.append(_frames(motion, min_speed, max_speed, max_joint_vel, max_ang_vel))
        tilt, lin, ang, q, qd = (np.concatenate(column) for column in zip(*parts, strict=True))
        if q.shape[0] == 0:
            raise ReferenceInitError(
                f"no frame of the {len(motions)} motion(s) moves at {min_speed}-{max_speed} m/s with "
                f"joints under {max_joint_vel} rad/s and the base turning under {max_ang_vel} rad/s"
            )
        if time_reversed:
            tilt, q = np.concatenate([tilt, tilt]), np.concatenate([q, q])
            lin, ang, qd = (np.concatenate([v, -v]) for v in (lin, ang, qd))
        return cls(tilt, lin, ang, q, qd)

    @classmethod
    def load(cls, cfg: ReferenceInitConfig, robot: RobotSpec) -> ReferenceFrames:
        """Reads ``cfg.motions`` (`tgmp_train.data.loaders.load_motion`, clamped to the robot's
        joint limits) and keeps their frames as :meth:`from_motions` does with ``cfg``'s limits.

        Raises:
            MotionError: A file cannot be read as a robot motion.
            ReferenceInitError: As :meth:`from_motions`.
        """
        motions = [load_motion(path, robot)[0] for path in cfg.motions]
        return cls.from_motions(
            motions, cfg.min_speed, cfg.max_joint_vel, cfg.max_ang_vel, cfg.max_speed, cfg.time_reversed
        )

    def place(self, frames: np.ndarray, heading: np.ndarray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Frames ``frames`` turned to the world headings ``heading``.

        Args:
            frames: (K,) frame indices.
            heading: (K,) yaw of the placed base, rad.

        Returns:
            quat (K, 4) world base orientation (w, x, y, z), lin_vel (K, 3) world base velocity,
            ang_vel (K, 3) base-frame angular velocity.
        """
        yaw = Rotation.from_euler("z", np.asarray(heading, dtype=np.float64)[:, None])
        quat = yaw * Rotation.from_quat(self.tilt_quat[frames], scalar_first=True)
        return quat.as_quat(scalar_first=True), yaw.apply(self.lin_vel[frames]), self.ang_vel[frames].copy()


def _frames(
    motion: Motion, min_speed: float, max_speed: float, max_joint_vel: float, max_ang_vel: float
) -> tuple[FloatArray, ...]:
    """(tilt quat, heading-frame lin vel, base-frame ang vel, q, qd) of the frames kept."""
    dt, n = motion.dt, motion.num_frames
    rot = Rotation.from_quat(motion.root_quat, scalar_first=True)
    heading = Rotation.from_euler("z", motion.root_yaw()[:, None])
    tilt = (heading.inv() * rot).as_quat(scalar_first=True)
    vel = np.gradient(motion.root_pos, dt, axis=0)
    lin = heading.inv().apply(vel)
    # Body-frame angular velocity: the rotation from the previous to the next frame over the time
    # between them. Its axis has the same coordinates in both frames' axes (the rotation fixes it),
    # and in this frame's to second order.
    prev = np.r_[0, np.arange(n - 1)]
    nxt = np.r_[np.arange(1, n), n - 1]
    ang = (rot[prev].inv() * rot[nxt]).as_rotvec() / ((nxt - prev) * dt)[:, None]
    joint_step = np.abs(np.diff(motion.dof_pos, axis=0)).max(axis=1) / dt
    turn_step = (rot[:-1].inv() * rot[1:]).magnitude() / dt
    speed = np.linalg.norm(vel[:, :2], axis=1)
    keep = (speed >= min_speed) & (speed <= max_speed)
    for step, limit in ((joint_step, max_joint_vel), (turn_step, max_ang_vel)):
        keep &= (np.r_[step[0], step] <= limit) & (np.r_[step, step[-1]] <= limit)
    return tilt[keep], lin[keep], ang[keep], motion.dof_pos[keep], motion.dof_vel()[keep]
