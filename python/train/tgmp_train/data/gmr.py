"""GMR motion pickles: a restricted reader and a writer.

GMR (General Motion Retargeting) stores a robot motion as a pickled dict with ``fps``,
``root_pos`` (T, 3), ``root_rot`` (T, 4) as (x, y, z, w), ``dof_pos`` (T, n) and optionally
``local_body_pos`` (T, B, 3) with ``link_body_list`` (B names). The project's convention is
(w, x, y, z): the conversion happens here, at the boundary. GMR's Kuavo model has 28 joints (the
26 policy joints then the two head joints); a 28-column ``dof_pos`` is read as that layout and the
head columns are dropped. Files written here have 26 columns and an extra ``joint_names`` key,
which GMR's own readers ignore.

Reading never executes code from the file: the unpickler builds only numpy arrays, numpy dtypes
and scalars, plain builtin containers and numbers (and ``_codecs.encode``, which protocol-2 pickles
use for array bytes), and refuses any other global with :class:`UnsafePickleError`.
"""

from __future__ import annotations

import io
import pickle
import struct
from pathlib import Path
from typing import Any

import numpy as np

from tgmp_train.data.errors import (
    EmptyMotionError,
    FrameRateError,
    MotionFormatError,
    UnsafePickleError,
    WrongRobotError,
)
from tgmp_train.data.motion import Motion
from tgmp_train.data.robot import NUM_JOINTS, POLICY_JOINT_NAMES

#: Columns of GMR's Kuavo ``dof_pos``: the policy joints then the head yaw and pitch.
GMR_KUAVO_DOF = NUM_JOINTS + 2

_ALLOWED_GLOBALS: frozenset[tuple[str, str]] = frozenset(
    {
        ("numpy.core.multiarray", "_reconstruct"),
        ("numpy._core.multiarray", "_reconstruct"),
        ("numpy.core.multiarray", "scalar"),
        ("numpy._core.multiarray", "scalar"),
        ("numpy.core.numeric", "_frombuffer"),
        ("numpy._core.numeric", "_frombuffer"),
        ("numpy", "ndarray"),
        ("_codecs", "encode"),
        ("numpy", "dtype"),
        *(
            ("builtins", name)
            for name in (
                "list",
                "dict",
                "tuple",
                "set",
                "frozenset",
                "int",
                "float",
                "complex",
                "str",
                "bytes",
            )
        ),
    }
)
_ALLOWED_DTYPE_CLASSES = "numpy.dtypes"


class _RestrictedUnpickler(pickle._Unpickler):
    """Unpickler that resolves only the globals a numpy motion dict needs.

    It is the pure-Python unpickler: on hostile bytes the C one can fail inside the interpreter
    (``SystemError``) or allocate what a corrupt length field asks for; this one reads only the
    bytes that are there and fails with the ordinary exceptions `safe_unpickle` turns into a
    `MotionFormatError` (numpy's C ``__setstate__`` can still answer a corrupt array or dtype
    state with ``SystemError``, which is caught too)."""

    def find_class(self, module: str, name: str) -> Any:
        if (module, name) in _ALLOWED_GLOBALS or (
            module == _ALLOWED_DTYPE_CLASSES and name.endswith("DType")
        ):
            return super().find_class(module, name)
        raise UnsafePickleError(
            f"refusing to load {module}.{name}: a motion pickle may only hold numpy arrays and builtins"
        )


def safe_unpickle(data: bytes) -> Any:
    """Unpickles bytes with the restricted unpickler.

    Args:
        data: Pickle bytes.

    Returns:
        The unpickled object.

    Raises:
        UnsafePickleError: The pickle references a global outside the allowed set.
        MotionFormatError: The bytes are not a valid pickle.
    """
    try:
        return _RestrictedUnpickler(io.BytesIO(data)).load()
    except UnsafePickleError:
        raise
    except (
        pickle.UnpicklingError,
        EOFError,
        AttributeError,
        ImportError,
        IndexError,
        KeyError,
        TypeError,
        ValueError,
        OverflowError,
        struct.error,
        SystemError,
    ) as err:
        raise MotionFormatError(f"not a valid pickle: {err}") from err
    except MemoryError as err:
        raise MotionFormatError(
            f"not a valid pickle: it declares an object of more memory than there is ({len(data)}-byte file)"
        ) from err


def load_gmr_pickle(path: str | Path) -> Motion:
    """Reads a GMR motion pickle.

    Args:
        path: The ``.pkl`` file.

    Returns:
        The motion (root quaternion converted to w, x, y, z), not clamped.

    Raises:
        EmptyMotionError: Empty file or no frames.
        UnsafePickleError: The pickle asks for anything but numpy arrays and builtins.
        MotionFormatError: Not a dict with the GMR keys, or arrays of the wrong shape.
        FrameRateError: ``fps`` missing, zero or not finite.
        WrongRobotError: Wrong joint count or joint names.
        NonFiniteFrameError: A frame holds NaN or inf.
    """
    path = Path(path)
    data = path.read_bytes()
    if not data:
        raise EmptyMotionError(f"{path} is empty")
    content = safe_unpickle(data)
    if not isinstance(content, dict):
        raise MotionFormatError(f"{path}: expected a dict, got {type(content).__name__}")
    if "fps" not in content:
        raise FrameRateError(f"{path} has no 'fps'")
    missing = [key for key in ("root_pos", "root_rot", "dof_pos") if key not in content]
    if missing:
        raise MotionFormatError(f"{path} lacks the keys {missing}")
    dof = np.asarray(content["dof_pos"], dtype=np.float64)
    if dof.ndim != 2:
        raise MotionFormatError(f"{path}: dof_pos has shape {dof.shape}, expected (T, {NUM_JOINTS})")
    if dof.shape[0] == 0:
        raise EmptyMotionError(f"{path} has no frames")
    names = content.get("joint_names")
    if names is not None:
        names = tuple(str(n) for n in names)
        if len(names) != dof.shape[1]:
            raise MotionFormatError(f"{path}: {len(names)} joint_names for {dof.shape[1]} dof_pos columns")
        if names[:NUM_JOINTS] == POLICY_JOINT_NAMES:
            dof, names = dof[:, :NUM_JOINTS], names[:NUM_JOINTS]
    elif dof.shape[1] == GMR_KUAVO_DOF:
        dof, names = dof[:, :NUM_JOINTS], POLICY_JOINT_NAMES
    elif dof.shape[1] == NUM_JOINTS:
        names = POLICY_JOINT_NAMES
    else:
        raise WrongRobotError(
            f"{path}: dof_pos has {dof.shape[1]} joints, the Kuavo has {NUM_JOINTS} "
            f"(or {GMR_KUAVO_DOF} with the head)"
        )
    rot = np.asarray(content["root_rot"], dtype=np.float64)
    if rot.ndim != 2 or rot.shape[1] != 4:
        raise MotionFormatError(f"{path}: root_rot has shape {rot.shape}, expected (T, 4)")
    body = content.get("local_body_pos")
    links = content.get("link_body_list")
    return Motion(
        fps=content["fps"],
        root_pos=np.asarray(content["root_pos"], dtype=np.float64),
        root_quat=rot[:, [3, 0, 1, 2]],
        dof_pos=dof,
        joint_names=names,
        local_body_pos=None if body is None else np.asarray(body, dtype=np.float64),
        link_body_list=None if links is None else tuple(str(n) for n in links),
    )


def save_gmr_pickle(motion: Motion, path: str | Path) -> None:
    """Writes a motion in GMR's pickle layout (root quaternion as x, y, z, w).

    Args:
        motion: The motion.
        path: Destination ``.pkl`` file.
    """
    content: dict[str, Any] = {
        "fps": float(motion.fps),
        "root_pos": motion.root_pos.astype(np.float64),
        "root_rot": motion.root_quat[:, [1, 2, 3, 0]].astype(np.float64),
        "dof_pos": motion.dof_pos.astype(np.float64),
        "local_body_pos": None if motion.local_body_pos is None else motion.local_body_pos.astype(np.float64),
        "link_body_list": None if motion.link_body_list is None else list(motion.link_body_list),
        "joint_names": list(motion.joint_names),
    }
    with Path(path).open("wb") as f:
        pickle.dump(content, f, protocol=4)
