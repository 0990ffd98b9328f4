"""The motion-data exception hierarchy: one ``MotionError`` base, one subclass per kind of bad input,
and the text reader every text format shares (so bytes that are not text are a `MotionFormatError`)."""

from __future__ import annotations

from pathlib import Path


class MotionError(Exception):
    """Base class of every error raised while reading, checking or converting motion data."""


class MotionFormatError(MotionError):
    """A file is not in the format its reader expects (bad header, wrong column count, missing key)."""


class EmptyMotionError(MotionError):
    """A file or array holds no frames."""


class FrameRateError(MotionError):
    """The frame rate is missing, zero, negative or not finite."""


class NonFiniteFrameError(MotionError):
    """A frame holds NaN or infinite values."""


class WrongRobotError(MotionError):
    """The motion belongs to another robot: wrong joint count or joint names."""


class UnsafePickleError(MotionError):
    """A pickle asks to build an object outside the small set a motion file needs."""


class DatasetError(MotionError):
    """A state-terrain dataset file is malformed or inconsistent with its schema."""


def read_text(path: Path) -> str:
    """Reads a text motion file (BVH, Leju CSV).

    Raises:
        FileNotFoundError: No such file.
        MotionFormatError: The bytes are not UTF-8 text (names the file and the first bad byte).
    """
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError as err:
        raise MotionFormatError(f"{path}: not UTF-8 text (byte {err.start}: {err.reason})") from err
