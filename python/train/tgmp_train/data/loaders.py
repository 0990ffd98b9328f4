"""One entry point for robot motion files: format by suffix, then joint-limit clamping with a report."""

from __future__ import annotations

from pathlib import Path

from tgmp_train.data.errors import MotionFormatError
from tgmp_train.data.gmr import load_gmr_pickle
from tgmp_train.data.leju import load_leju_csv
from tgmp_train.data.motion import ClampReport, Motion, clamp_to_limits
from tgmp_train.data.robot import RobotSpec

#: Robot motion formats by file suffix.
MOTION_SUFFIXES = {".pkl": "GMR pickle", ".csv": "Leju CSV"}


def load_motion(path: str | Path, robot: RobotSpec) -> tuple[Motion, ClampReport]:
    """Reads a robot motion file and clamps it into the robot's joint limits.

    Args:
        path: A GMR pickle (``.pkl``) or a Leju CSV (``.csv``). Human BVH files are retargeted
            first (:func:`tgmp_train.data.retarget.retarget_bvh`).
        robot: The robot whose limits apply.

    Returns:
        The clamped motion and the clamping report (also logged when anything was clamped).

    Raises:
        MotionError: Any of its subclasses, for a bad or unsupported file.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".pkl":
        motion = load_gmr_pickle(path)
    elif suffix == ".csv":
        motion = load_leju_csv(path)
    else:
        raise MotionFormatError(
            f"{path}: unknown motion format {suffix!r}; expected one of {sorted(MOTION_SUFFIXES)} "
            "(retarget .bvh files with tgmp_train.data.retarget)"
        )
    return clamp_to_limits(motion, robot)
