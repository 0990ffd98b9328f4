"""Leju's whole-body motion CSV (kuavo-ros-opensource ``full_body_demo``).

No header; one row per frame at 100 Hz; 66 comma-separated columns: 0 contact phase (0 both,
1 left, 2 right), 1-3 base position, 4-7 base quaternion (w, x, y, z), 8-33 the 26 policy joints
in policy order, 34-36 base linear velocity, 37-39 base angular velocity, 40-65 joint velocities.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tgmp_train.data.errors import EmptyMotionError, MotionFormatError, WrongRobotError, read_text
from tgmp_train.data.motion import Motion
from tgmp_train.data.robot import NUM_JOINTS

#: Columns of a Leju motion CSV.
LEJU_COLUMNS = 66
#: Frame rate of Leju's motion CSVs, Hz.
LEJU_FPS = 100.0
_POS = slice(1, 4)
_QUAT = slice(4, 8)
_DOF = slice(8, 8 + NUM_JOINTS)


def load_leju_csv(path: str | Path, fps: float = LEJU_FPS) -> Motion:
    """Reads a Leju motion CSV.

    Args:
        path: The ``.csv`` file.
        fps: Frame rate of the file, Hz (the format does not store it).

    Returns:
        The motion, not clamped.

    Raises:
        EmptyMotionError: No rows.
        MotionFormatError: A row that is not numbers.
        WrongRobotError: A column count other than 66 (another robot's layout).
        FrameRateError: ``fps`` not finite and positive.
        NonFiniteFrameError: A frame holds NaN or inf.
    """
    path = Path(path)
    text = read_text(path)
    rows = [line for line in text.splitlines() if line.strip()]
    if not rows:
        raise EmptyMotionError(f"{path} is empty")
    widths = sorted({line.count(",") + 1 for line in rows})
    if widths != [LEJU_COLUMNS]:
        raise WrongRobotError(
            f"{path}: rows have {widths} columns, the Kuavo 4Pro layout has {LEJU_COLUMNS} "
            f"({NUM_JOINTS} joints)"
        )
    try:
        data = np.array([[float(v) for v in line.split(",")] for line in rows], dtype=np.float64)
    except ValueError as err:
        raise MotionFormatError(f"{path}: a value is not a number ({err})") from err
    return Motion(fps=fps, root_pos=data[:, _POS], root_quat=data[:, _QUAT], dof_pos=data[:, _DOF])
