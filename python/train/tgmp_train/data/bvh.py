"""BVH human motion: hierarchy and motion parsing, and the skeleton's forward kinematics.

A BVH file has a ``HIERARCHY`` (``ROOT``/``JOINT``/``End Site`` blocks with ``OFFSET`` and
``CHANNELS``) and a ``MOTION`` section (``Frames:``, ``Frame Time:``, one line of channel values
per frame). Rotation channels are Euler angles in degrees applied in the order listed (intrinsic:
``Zrotation Yrotation Xrotation`` means ``R = Rz Ry Rx``). Lengths are converted to metres by
``scale`` and the up axis to the project's z-up at load time, so :meth:`BvhMotion.forward_kinematics`
returns metres in a z-up world.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import numpy.typing as npt
from scipy.spatial.transform import Rotation

from tgmp_train.data.errors import (
    EmptyMotionError,
    FrameRateError,
    MotionFormatError,
    NonFiniteFrameError,
    read_text,
)

FloatArray = npt.NDArray[np.float64]

_POSITION_CHANNELS = {"Xposition": 0, "Yposition": 1, "Zposition": 2}
_ROTATION_CHANNELS = {"Xrotation": "X", "Yrotation": "Y", "Zrotation": "Z"}
#: Change of basis from a y-up file (x right, y up, z forward) to the z-up world: (x, y, z) -> (x, -z, y).
_Y_UP_TO_Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


@dataclass(frozen=True)
class BvhMotion:
    """A parsed BVH skeleton and its motion, lengths in metres, z up.

    Attributes:
        joint_names: Joint names, parents before children; end sites are named ``<parent>_End``.
        parents: Parent index of each joint, -1 for the root.
        offsets: Joint offsets from the parent in the parent's rest frame, shape (J, 3), metres.
        channels: Channel names of each joint (empty for end sites).
        frame_time: Seconds per frame.
        frames: Channel values, shape (F, C), file order; positions in metres, rotations in degrees,
            both still in the file's axes (the change of up axis is applied by forward kinematics).
        basis: Rotation from the file's axes to the z-up world, shape (3, 3).
    """

    joint_names: tuple[str, ...]
    parents: tuple[int, ...]
    offsets: FloatArray
    channels: tuple[tuple[str, ...], ...]
    frame_time: float
    frames: FloatArray
    basis: FloatArray

    @property
    def fps(self) -> float:
        """Frame rate, Hz."""
        return 1.0 / self.frame_time

    @property
    def num_frames(self) -> int:
        """Number of frames F."""
        return int(self.frames.shape[0])

    def index(self, name: str) -> int:
        """Index of a joint by name.

        Raises:
            MotionFormatError: No joint of that name.
        """
        try:
            return self.joint_names.index(name)
        except ValueError as err:
            raise MotionFormatError(f"the skeleton has no joint {name!r}") from err

    def forward_kinematics(self) -> tuple[FloatArray, FloatArray]:
        """Global joint positions and orientations of every frame.

        Returns:
            ``(positions, rotations)``: shapes (F, J, 3) metres and (F, J, 3, 3), in the z-up world.
            At the rest pose (all channels zero) every rotation is the identity.
        """
        num_frames, num_joints = self.num_frames, len(self.joint_names)
        positions = np.zeros((num_frames, num_joints, 3))
        rotations = np.zeros((num_frames, num_joints, 3, 3))
        column = 0
        for j in range(num_joints):
            names = self.channels[j]
            local_pos = np.broadcast_to(self.offsets[j], (num_frames, 3)).copy()
            order, angle_cols = "", []
            for k, channel in enumerate(names):
                if channel in _POSITION_CHANNELS:
                    local_pos[:, _POSITION_CHANNELS[channel]] = self.frames[:, column + k]
                else:
                    order += _ROTATION_CHANNELS[channel]
                    angle_cols.append(column + k)
            column += len(names)
            if order:
                local_rot = Rotation.from_euler(order, self.frames[:, angle_cols], degrees=True).as_matrix()
            else:
                local_rot = np.broadcast_to(np.eye(3), (num_frames, 3, 3))
            parent = self.parents[j]
            if parent < 0:
                positions[:, j] = local_pos
                rotations[:, j] = local_rot
            else:
                positions[:, j] = positions[:, parent] + np.einsum(
                    "fij,fj->fi", rotations[:, parent], local_pos
                )
                rotations[:, j] = rotations[:, parent] @ local_rot
        basis = self.basis
        return positions @ basis.T, basis @ rotations @ basis.T


def _parse_error(path: Path, message: str) -> MotionFormatError:
    return MotionFormatError(f"{path}: {message}")


def load_bvh(path: str | Path, *, scale: float = 1.0, up_axis: Literal["y", "z"] = "y") -> BvhMotion:
    """Reads a BVH file.

    Args:
        path: The ``.bvh`` file.
        scale: Metres per file length unit (1.0 for files in metres, 0.01 for centimetres,
            0.0254 for inches).
        up_axis: The file's up axis; ``"y"`` files are turned to z-up.

    Returns:
        The parsed motion.

    Raises:
        EmptyMotionError: Empty file or no frames.
        MotionFormatError: Malformed hierarchy or motion section.
        FrameRateError: Missing, zero or negative frame time.
        NonFiniteFrameError: A frame holds NaN or inf.
    """
    path = Path(path)
    if not np.isfinite(scale) or scale <= 0:
        raise ValueError(f"scale must be finite and positive, got {scale}")
    text = read_text(path)
    if not text.strip():
        raise EmptyMotionError(f"{path} is empty")
    head, sep, motion_text = text.partition("MOTION")
    if not sep:
        raise _parse_error(path, "no MOTION section")
    tokens = head.split()
    if not tokens or tokens[0] != "HIERARCHY":
        raise _parse_error(path, "does not start with HIERARCHY")
    names: list[str] = []
    parents: list[int] = []
    offsets: list[list[float]] = []
    channels: list[tuple[str, ...]] = []
    stack: list[int] = []
    pending: str | None = None
    i = 1
    try:
        while i < len(tokens):
            token = tokens[i]
            if token in ("ROOT", "JOINT"):
                if token == "ROOT" and names:
                    raise _parse_error(path, "more than one ROOT")
                pending = tokens[i + 1]
                i += 2
            elif token == "End":
                if not stack:
                    raise _parse_error(path, "End Site outside a joint")
                pending = f"{names[stack[-1]]}_End"
                i += 2
            elif token == "{":
                if pending is None:
                    raise _parse_error(path, "'{' without a joint")
                names.append(pending)
                parents.append(stack[-1] if stack else -1)
                offsets.append([0.0, 0.0, 0.0])
                channels.append(())
                stack.append(len(names) - 1)
                pending = None
                i += 1
            elif token == "}":
                if not stack:
                    raise _parse_error(path, "unbalanced '}'")
                stack.pop()
                i += 1
            elif token == "OFFSET":
                offset = [float(v) for v in tokens[i + 1 : i + 4]]
                if len(offset) != 3 or not all(np.isfinite(offset)):
                    raise _parse_error(
                        path, f"OFFSET of {names[stack[-1]]} is not 3 finite numbers: {offset}"
                    )
                offsets[stack[-1]] = offset
                i += 4
            elif token == "CHANNELS":
                count = int(tokens[i + 1])
                names_here = tuple(tokens[i + 2 : i + 2 + count])
                unknown = [
                    c for c in names_here if c not in _POSITION_CHANNELS and c not in _ROTATION_CHANNELS
                ]
                if unknown or len(names_here) != count:
                    raise _parse_error(path, f"bad CHANNELS {names_here} of {names[stack[-1]]}")
                channels[stack[-1]] = names_here
                i += 2 + count
            else:
                raise _parse_error(path, f"unexpected token {token!r} in HIERARCHY")
    except (IndexError, ValueError) as err:
        raise _parse_error(path, f"truncated or malformed HIERARCHY ({err})") from err
    if stack or not names:
        raise _parse_error(path, "unbalanced or empty HIERARCHY")
    lines = [line.strip() for line in motion_text.strip().splitlines() if line.strip()]
    if len(lines) < 2 or not lines[0].startswith("Frames:") or not lines[1].startswith("Frame Time:"):
        raise _parse_error(path, "MOTION must start with 'Frames:' and 'Frame Time:'")
    try:
        declared = int(lines[0].split(":", 1)[1])
        frame_time = float(lines[1].split(":", 1)[1])
    except ValueError as err:
        raise _parse_error(path, f"bad frame count or frame time ({err})") from err
    if not np.isfinite(frame_time) or frame_time <= 0:
        raise FrameRateError(f"{path}: frame time must be positive, got {frame_time}")
    rows = lines[2:]
    if declared == 0 or not rows:
        raise EmptyMotionError(f"{path} has no frames")
    if len(rows) != declared:
        raise _parse_error(path, f"declares {declared} frames, holds {len(rows)}")
    width = sum(len(c) for c in channels)
    try:
        frames = np.array([[float(v) for v in row.split()] for row in rows], dtype=np.float64)
    except ValueError as err:
        raise _parse_error(path, f"a frame value is not a number or rows differ in length ({err})") from err
    if frames.ndim != 2 or frames.shape[1] != width:
        raise _parse_error(path, f"frames have {frames.shape[1:]} values, the channels need {width}")
    bad = ~np.isfinite(frames).all(axis=1)
    if bad.any():
        raise NonFiniteFrameError(
            f"{path}: {int(bad.sum())} frames are not finite (first {np.flatnonzero(bad)[0]})"
        )
    position_cols = [
        column
        for column, channel in enumerate(c for joint in channels for c in joint)
        if channel in _POSITION_CHANNELS
    ]
    frames[:, position_cols] *= scale
    basis = _Y_UP_TO_Z_UP if up_axis == "y" else np.eye(3)
    return BvhMotion(
        joint_names=tuple(names),
        parents=tuple(parents),
        offsets=np.asarray(offsets, dtype=np.float64) * scale,
        channels=tuple(channels),
        frame_time=frame_time,
        frames=frames,
        basis=basis.copy(),
    )
