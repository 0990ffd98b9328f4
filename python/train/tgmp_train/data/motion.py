"""The robot motion every loader returns, its validation, and joint-limit clamping with a report."""

from __future__ import annotations

import logging
from dataclasses import dataclass, field, replace

import numpy as np
import numpy.typing as npt
from scipy.spatial.transform import Rotation, Slerp

from tgmp_train.data.errors import (
    EmptyMotionError,
    FrameRateError,
    MotionFormatError,
    NonFiniteFrameError,
    WrongRobotError,
)
from tgmp_train.data.robot import NUM_JOINTS, POLICY_JOINT_NAMES, RobotSpec

logger = logging.getLogger(__name__)

#: Excess over a joint limit below which a value counts as on the limit (float round-off), radians.
LIMIT_TOLERANCE = 1e-9

FloatArray = npt.NDArray[np.float64]


def _check_shape(name: str, array: FloatArray, shape: tuple[int | None, ...]) -> None:
    if array.ndim != len(shape) or any(
        s is not None and s != a for s, a in zip(shape, array.shape, strict=False)
    ):
        expected = "(" + ", ".join("T" if s is None else str(s) for s in shape) + ")"
        raise MotionFormatError(f"{name} has shape {array.shape}, expected {expected}")


@dataclass(frozen=True)
class Motion:
    """A kinematic robot motion in the project's conventions.

    Attributes:
        fps: Frame rate, Hz (> 0).
        root_pos: Base position in the world, shape (T, 3), metres.
        root_quat: Base orientation in the world, unit quaternions (w, x, y, z), shape (T, 4).
        dof_pos: Policy joint positions, shape (T, 26), radians, policy order.
        joint_names: Names of the ``dof_pos`` columns (the 26 policy joints).
        local_body_pos: Optional body positions in the root frame, shape (T, B, 3) (GMR's key).
        link_body_list: Names of the ``local_body_pos`` bodies, length B.

    Raises:
        EmptyMotionError: No frames.
        FrameRateError: ``fps`` is not a finite positive number.
        MotionFormatError: An array has the wrong shape.
        WrongRobotError: ``joint_names`` are not the 26 policy joints.
        NonFiniteFrameError: A frame holds NaN or inf.
    """

    fps: float
    root_pos: FloatArray
    root_quat: FloatArray
    dof_pos: FloatArray
    joint_names: tuple[str, ...] = POLICY_JOINT_NAMES
    local_body_pos: FloatArray | None = None
    link_body_list: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        try:
            fps = float(self.fps)
        except (TypeError, ValueError) as err:
            raise FrameRateError(f"fps must be a number, got {self.fps!r}") from err
        if not np.isfinite(fps) or fps <= 0.0:
            raise FrameRateError(f"fps must be finite and positive, got {self.fps!r}")
        object.__setattr__(self, "fps", fps)
        for name in ("root_pos", "root_quat", "dof_pos"):
            object.__setattr__(self, name, np.ascontiguousarray(getattr(self, name), dtype=np.float64))
        if self.dof_pos.ndim == 2 and self.dof_pos.shape[0] == 0:
            raise EmptyMotionError("the motion has no frames")
        if self.dof_pos.ndim == 2 and self.dof_pos.shape[1] != NUM_JOINTS:
            raise WrongRobotError(
                f"dof_pos has {self.dof_pos.shape[1]} joints per frame, the Kuavo policy has {NUM_JOINTS}"
            )
        _check_shape("dof_pos", self.dof_pos, (None, NUM_JOINTS))
        frames = self.dof_pos.shape[0]
        _check_shape("root_pos", self.root_pos, (frames, 3))
        _check_shape("root_quat", self.root_quat, (frames, 4))
        names = tuple(self.joint_names)
        object.__setattr__(self, "joint_names", names)
        if names != POLICY_JOINT_NAMES:
            first = next(
                (i for i, (a, b) in enumerate(zip(names, POLICY_JOINT_NAMES, strict=False)) if a != b),
                min(len(names), NUM_JOINTS),
            )
            got = names[first] if first < len(names) else "<missing>"
            raise WrongRobotError(
                f"joint {first} is {got!r}, the Kuavo policy joint there is "
                f"{POLICY_JOINT_NAMES[first] if first < NUM_JOINTS else '<none>'!r}"
            )
        if self.local_body_pos is not None:
            body = np.ascontiguousarray(self.local_body_pos, dtype=np.float64)
            _check_shape("local_body_pos", body, (frames, None, 3))
            object.__setattr__(self, "local_body_pos", body)
            if self.link_body_list is None or len(self.link_body_list) != body.shape[1]:
                raise MotionFormatError("link_body_list must name every body of local_body_pos")
            object.__setattr__(self, "link_body_list", tuple(self.link_body_list))
        arrays = {"root_pos": self.root_pos, "root_quat": self.root_quat, "dof_pos": self.dof_pos}
        if self.local_body_pos is not None:
            arrays["local_body_pos"] = self.local_body_pos
        for name, array in arrays.items():
            bad = ~np.isfinite(array.reshape(frames, -1)).all(axis=1)
            if bad.any():
                rows = np.flatnonzero(bad)
                raise NonFiniteFrameError(
                    f"{name} is not finite in {rows.size} frames (first: frame {rows[0]})"
                )
        with np.errstate(over="ignore"):
            norms = np.linalg.norm(self.root_quat, axis=1)
        bad = ~np.isfinite(norms) | (norms < 1e-6)
        if bad.any():
            raise NonFiniteFrameError(
                f"root_quat is zero or too large to normalise at frame {int(np.flatnonzero(bad)[0])}"
            )
        object.__setattr__(self, "root_quat", self.root_quat / norms[:, None])

    @property
    def num_frames(self) -> int:
        """Number of frames T."""
        return int(self.dof_pos.shape[0])

    @property
    def dt(self) -> float:
        """Time between frames, seconds."""
        return 1.0 / self.fps

    @property
    def duration(self) -> float:
        """Length of the motion, seconds ((T - 1) * dt)."""
        return (self.num_frames - 1) * self.dt

    def dof_vel(self) -> FloatArray:
        """Joint velocities by central finite differences (one-sided at the ends).

        Returns:
            Shape (T, 26), rad/s; zeros for a single-frame motion.
        """
        if self.num_frames < 2:
            return np.zeros_like(self.dof_pos)
        return np.gradient(self.dof_pos, self.dt, axis=0)

    def subsample(self, step: int) -> Motion:
        """Every ``step``-th frame, at ``fps / step``.

        Args:
            step: Positive integer stride.

        Returns:
            The subsampled motion.
        """
        if step < 1:
            raise ValueError(f"step must be >= 1, got {step}")
        body = None if self.local_body_pos is None else self.local_body_pos[::step]
        return replace(
            self,
            fps=self.fps / step,
            root_pos=self.root_pos[::step],
            root_quat=self.root_quat[::step],
            dof_pos=self.dof_pos[::step],
            local_body_pos=body,
        )

    def resample(self, fps: float) -> Motion:
        """The motion at another frame rate: linear in positions, spherical-linear in orientation.

        Args:
            fps: New frame rate, Hz.

        Returns:
            Frames at ``k / fps`` for every ``k`` with ``k / fps <= duration``.

        Raises:
            FrameRateError: ``fps`` not finite and positive.
        """
        if not np.isfinite(fps) or fps <= 0:
            raise FrameRateError(f"fps must be finite and positive, got {fps!r}")
        if self.num_frames < 2:
            return replace(self, fps=fps)
        times = np.arange(self.num_frames) * self.dt
        new_times = np.arange(int(np.floor(self.duration * fps + 1e-9)) + 1) / fps

        def lerp(values: FloatArray) -> FloatArray:
            flat = values.reshape(self.num_frames, -1)
            out = np.stack([np.interp(new_times, times, flat[:, k]) for k in range(flat.shape[1])], axis=1)
            return out.reshape(new_times.size, *values.shape[1:])

        rotations = Rotation.from_quat(self.root_quat, scalar_first=True)
        quat = Slerp(times, rotations)(new_times).as_quat(scalar_first=True)
        body = None if self.local_body_pos is None else lerp(self.local_body_pos)
        return replace(
            self,
            fps=fps,
            root_pos=lerp(self.root_pos),
            root_quat=quat,
            dof_pos=lerp(self.dof_pos),
            local_body_pos=body,
        )

    def root_yaw(self) -> FloatArray:
        """Heading of the base about the world z axis, shape (T,), radians."""
        w, x, y, z = self.root_quat.T
        return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


@dataclass(frozen=True)
class ClampReport:
    """What clamping to the joint limits changed.

    Attributes:
        num_frames: Frames in the motion.
        frames_clamped: Frames with at least one joint outside its limits.
        values_clamped: Joint values moved onto a limit, over all frames.
        max_excess: Largest distance of a value beyond its limit, radians (0 when none).
        per_joint: For each joint that was clamped: (values clamped, largest excess in radians).
    """

    num_frames: int
    frames_clamped: int
    values_clamped: int
    max_excess: float
    per_joint: dict[str, tuple[int, float]] = field(default_factory=dict)

    @property
    def clamped(self) -> bool:
        """Whether any value was changed."""
        return self.values_clamped > 0

    def __str__(self) -> str:
        if not self.clamped:
            return f"joint limits: all {self.num_frames} frames within limits"
        worst = sorted(self.per_joint.items(), key=lambda kv: -kv[1][1])
        joints = ", ".join(f"{name} {count}x up to {excess:.4f} rad" for name, (count, excess) in worst)
        return (
            f"joint limits: clamped {self.values_clamped} values in {self.frames_clamped} of "
            f"{self.num_frames} frames (max excess {self.max_excess:.4f} rad): {joints}"
        )


def clamp_to_limits(motion: Motion, robot: RobotSpec) -> tuple[Motion, ClampReport]:
    """Clamps joint positions into the robot's limits and reports what changed.

    The report is also logged as a warning when anything was clamped.

    Args:
        motion: The motion.
        robot: Robot whose limits apply.

    Returns:
        The clamped motion (the input when nothing changed) and the report.
    """
    q = motion.dof_pos
    below = np.maximum(robot.lower[None, :] - q, 0.0)
    above = np.maximum(q - robot.upper[None, :], 0.0)
    excess = np.maximum(below, above)
    outside = excess > LIMIT_TOLERANCE
    per_joint = {
        name: (int(outside[:, j].sum()), float(excess[:, j].max()))
        for j, name in enumerate(robot.joint_names)
        if outside[:, j].any()
    }
    report = ClampReport(
        num_frames=motion.num_frames,
        frames_clamped=int(outside.any(axis=1).sum()),
        values_clamped=int(outside.sum()),
        max_excess=float(np.where(outside, excess, 0.0).max(initial=0.0)),
        per_joint=per_joint,
    )
    if report.clamped:
        logger.warning("%s", report)
    if not (excess > 0.0).any():
        return motion, report
    return replace(motion, dof_pos=np.clip(q, robot.lower, robot.upper)), report
