"""What an evaluation run records, per method and terrain, and the motion data it is compared with.

A :class:`TerrainRollouts` holds the outcome of every trial of a terrain and, for the first M trials,
the per-step data as a batched environment produces them: arrays padded to the longest trial, with each
trial's length. Files are ``.npz`` archives (no pickles):

* rollouts: ``name`` (str), then for every terrain key ``K``: ``K/dt``, ``K/outcomes`` (N,) outcome
  names, ``K/lengths``
  (M,), ``K/joint_pos``, ``K/torques``, ``K/joint_acc`` (M, T, J); values past a trial's length are
  ignored;
* reference motion data: ``dt`` (the time between frames) and, for every terrain key ``K`` and motion ``i``,
  ``K/i`` (T_i, J) joint positions. The state-terrain dataset of ``tgmp_train.data.dataset`` (``.mcap``)
  is read as reference motion data too.
"""

from __future__ import annotations

import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from tgmp_train.eval.errors import EvalInputError, RolloutFileError
from tgmp_train.eval.naturalness import resample
from tgmp_train.eval.success import check_outcomes

FloatArray = npt.NDArray[np.float64]
_PER_STEP_FIELDS: tuple[str, ...] = ("joint_pos", "torques", "joint_acc")
#: Joint positions are the first entries of the expert state s_t = [q (26), qdot (26), p_ee (12)].
_NUM_JOINTS: int = 26


@dataclass(frozen=True)
class TerrainRollouts:
    """The evaluation trials of one method on one terrain.

    Every trial has an outcome; the per-step data are kept for the first M trials only (enough for the
    naturalness, diversity and smoothness statistics without holding every step of every trial).

    Attributes:
        dt: Policy step, seconds.
        outcomes: Outcome name of every trial (``"success"`` or the failure cause), shape (N,), str.
        lengths: Recorded policy steps of each recorded trial, shape (M,), each in [0, T].
        joint_pos: Joint positions of the recorded trials, shape (M, T, J), radians.
        torques: Applied joint torques, shape (M, T, J), N m.
        joint_acc: Joint accelerations, shape (M, T, J), rad/s^2.

    Raises:
        EvalInputError: Inconsistent shapes, M > N, lengths out of range, outcome names that are not those
            of finished trials, or non-finite values within a trial's length.
    """

    dt: float
    outcomes: npt.NDArray[np.str_]
    lengths: npt.NDArray[np.int64]
    joint_pos: FloatArray
    torques: FloatArray
    joint_acc: FloatArray

    def __post_init__(self) -> None:
        if not float(self.dt) > 0.0:
            raise EvalInputError(f"dt must be positive, got {self.dt}")
        object.__setattr__(self, "dt", float(self.dt))
        outcomes = check_outcomes(self.outcomes)
        lengths = np.asarray(self.lengths)
        if lengths.ndim != 1 or not 1 <= lengths.size <= outcomes.size:
            raise EvalInputError(
                f"lengths must have shape (M,) with 1 <= M <= {outcomes.size}, got {lengths.shape}"
            )
        if not np.issubdtype(lengths.dtype, np.integer):
            raise EvalInputError(f"lengths must be integers, got {lengths.dtype}")
        m = lengths.size
        object.__setattr__(self, "outcomes", outcomes)
        object.__setattr__(self, "lengths", lengths.astype(np.int64))
        shape: tuple[int, ...] | None = None
        for name in _PER_STEP_FIELDS:
            array = np.ascontiguousarray(getattr(self, name), dtype=np.float64)
            if array.ndim != 3 or array.shape[0] != m or (shape is not None and array.shape != shape):
                expected = f"({m}, T, J)" if shape is None else str(shape)
                raise EvalInputError(f"{name} has shape {array.shape}, expected {expected}")
            shape = array.shape
            object.__setattr__(self, name, array)
        assert shape is not None
        if lengths.min() < 0 or lengths.max() > shape[1]:
            raise EvalInputError(
                f"lengths must be in [0, {shape[1]}], got [{lengths.min()}, {lengths.max()}]"
            )
        valid_steps = np.arange(shape[1])[None, :] < self.lengths[:, None]
        for name in _PER_STEP_FIELDS:
            if not np.isfinite(getattr(self, name)[valid_steps]).all():
                raise EvalInputError(f"{name} holds NaN or inf within the trials' lengths")

    @property
    def num_trials(self) -> int:
        """Number of trials N."""
        return int(self.outcomes.shape[0])

    @property
    def num_recorded(self) -> int:
        """Number of trials M with per-step data."""
        return int(self.lengths.shape[0])

    @property
    def num_joints(self) -> int:
        """Joints per frame J."""
        return int(self.joint_pos.shape[2])

    def trials(self, name: str) -> list[FloatArray]:
        """One per-step field cut to each trial's length.

        Args:
            name: ``"joint_pos"``, ``"torques"`` or ``"joint_acc"``.

        Returns:
            M arrays of shape (lengths[i], J) (some may be empty).
        """
        if name not in _PER_STEP_FIELDS:
            raise EvalInputError(f"unknown per-step field {name!r}; known: {', '.join(_PER_STEP_FIELDS)}")
        data = getattr(self, name)
        return [data[i, : self.lengths[i]] for i in range(self.num_recorded)]

    def diversity_trajectory(self, steps: int) -> FloatArray:
        """Up to ``steps`` consecutive-trial joint-position frames: longest trials first, concatenated.

        Args:
            steps: Frames wanted (the paper's 700).

        Returns:
            Shape (min(steps, sum(lengths)), J).

        Raises:
            EvalInputError: No recorded trial holds a step.
        """
        if int(self.lengths.sum()) == 0:
            raise EvalInputError("no recorded trial holds a step")
        order = np.argsort(-self.lengths, kind="stable")
        frames = np.concatenate([self.joint_pos[i, : self.lengths[i]] for i in order if self.lengths[i]])
        return frames[:steps]


@dataclass(frozen=True)
class MethodRollouts:
    """Every evaluation trial of one method.

    Attributes:
        name: Method name (a row of the tables).
        terrains: Terrain key -> that terrain's trials.
    """

    name: str
    terrains: Mapping[str, TerrainRollouts] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "terrains", MappingProxyType(dict(self.terrains)))

    def save(self, path: str | Path) -> None:
        """Writes the rollouts to an ``.npz`` archive (layout in the module docs).

        Args:
            path: Output file.
        """
        arrays: dict[str, npt.NDArray[np.generic]] = {"name": np.array(self.name)}
        for key, rollouts in self.terrains.items():
            arrays[f"{key}/dt"] = np.array(rollouts.dt)
            arrays[f"{key}/outcomes"] = rollouts.outcomes
            arrays[f"{key}/lengths"] = rollouts.lengths
            for name in _PER_STEP_FIELDS:
                arrays[f"{key}/{name}"] = getattr(rollouts, name).astype(np.float32)
        np.savez_compressed(Path(path), **arrays)

    @classmethod
    def load(cls, path: str | Path) -> MethodRollouts:
        """Reads rollouts written by :meth:`save`.

        Args:
            path: An ``.npz`` archive.

        Returns:
            The rollouts.

        Raises:
            RolloutFileError: The file is missing, not an archive, or lacks a field.
            EvalInputError: The arrays are inconsistent.
        """
        with _open_npz(path) as data:
            if "name" not in data.files:
                raise RolloutFileError(f"{path}: no 'name' entry; not a rollouts archive")
            keys = sorted({f.split("/", 1)[0] for f in data.files if "/" in f})
            terrains: dict[str, TerrainRollouts] = {}
            for key in keys:
                needed = ["dt", "outcomes", "lengths", *_PER_STEP_FIELDS]
                missing = [n for n in needed if f"{key}/{n}" not in data.files]
                if missing:
                    raise RolloutFileError(f"{path}: terrain {key!r} lacks {missing}")
                terrains[key] = TerrainRollouts(
                    float(data[f"{key}/dt"]), *(data[f"{key}/{n}"] for n in needed[1:])
                )
            return cls(str(data["name"]), terrains)


class _Npz(Protocol):
    files: list[str]

    def __getitem__(self, key: str) -> npt.NDArray[np.generic]: ...
    def __enter__(self) -> _Npz: ...
    def __exit__(self, *args: object) -> None: ...


def _open_npz(path: str | Path) -> _Npz:
    file = Path(path)
    if not file.is_file():
        raise RolloutFileError(f"{file}: no such file")
    try:
        return np.load(file, allow_pickle=False)
    except (OSError, ValueError, zipfile.BadZipFile) as err:
        raise RolloutFileError(f"{file}: not an npz archive ({err})") from err


class _HasJointPositions(Protocol):
    dof_pos: npt.NDArray[np.float64]
    dt: float


def reference_from_motions(
    motions: Mapping[str, Sequence[_HasJointPositions]], target_dt: float
) -> dict[str, list[FloatArray]]:
    """Motion-data joint positions per terrain, resampled to the policy step.

    Args:
        motions: Terrain key -> motions (anything with ``dof_pos`` (T, J) and ``dt``, e.g.
            ``tgmp_train.data.motion.Motion``).
        target_dt: Policy step, seconds.

    Returns:
        Terrain key -> joint-position trajectories, each (T_i', J), ``target_dt`` apart.
    """
    return {key: [resample(m.dof_pos, m.dt, target_dt) for m in items] for key, items in motions.items()}


def save_reference(path: str | Path, reference: Mapping[str, Sequence[npt.ArrayLike]], dt: float) -> None:
    """Writes per-terrain motion-data joint positions to an ``.npz`` archive.

    Args:
        path: Output file.
        reference: Terrain key -> trajectories, each (T_i, J).
        dt: Time between frames, seconds.
    """
    arrays = {"dt": np.array(float(dt))}
    for key, items in reference.items():
        for i, trajectory in enumerate(items):
            arrays[f"{key}/{i}"] = np.asarray(trajectory, dtype=np.float64)
    np.savez_compressed(Path(path), **arrays)


class _EpisodeDataset(Protocol):
    states: npt.NDArray[np.floating]
    episode_starts: npt.NDArray[np.int64]
    episode_lengths: npt.NDArray[np.int64]
    terrains: Sequence[Any]
    dt: float


def reference_from_dataset(dataset: _EpisodeDataset, target_dt: float) -> dict[str, list[FloatArray]]:
    """Motion-data joint positions per terrain kind from a state-terrain dataset.

    Args:
        dataset: A ``tgmp_train.data.dataset.StateTerrainDataset`` (states ``s_t`` whose first 26 entries
            are the joint positions, episodes with their terrain ``kind``, ``dt``).
        target_dt: Policy step, seconds.

    Returns:
        Terrain kind -> the joint positions of each of its episodes, (T_i', 26), ``target_dt`` apart.
    """
    reference: dict[str, list[FloatArray]] = {}
    for start, length, terrain in zip(
        dataset.episode_starts, dataset.episode_lengths, dataset.terrains, strict=True
    ):
        q = np.asarray(dataset.states[int(start) : int(start) + int(length), :_NUM_JOINTS], dtype=np.float64)
        if q.shape[0]:
            reference.setdefault(str(terrain.kind), []).append(resample(q, float(dataset.dt), target_dt))
    return reference


def load_reference(path: str | Path, target_dt: float) -> dict[str, list[FloatArray]]:
    """Reads per-terrain motion data, resampled to the policy step.

    Args:
        path: A state-terrain dataset (``.mcap``, ``tgmp_train.data.dataset``) or an ``.npz`` archive
            written by :func:`save_reference`.
        target_dt: Policy step, seconds.

    Returns:
        Terrain kind -> trajectories, each (T_i', J), ``target_dt`` apart (``.npz``: in file index order).

    Raises:
        RolloutFileError: Missing or unreadable file, no ``dt``, or an ``.npz`` entry that is not
            ``terrain/index``.
    """
    if Path(path).suffix == ".mcap":
        from tgmp_train.data.dataset import StateTerrainDataset
        from tgmp_train.data.errors import DatasetError

        try:
            dataset = StateTerrainDataset.load(path)
        except (DatasetError, OSError) as err:
            raise RolloutFileError(f"{path}: not a readable state-terrain dataset ({err})") from err
        return reference_from_dataset(dataset, target_dt)
    with _open_npz(path) as data:
        if "dt" not in data.files:
            raise RolloutFileError(f"{path}: no 'dt' entry; not a reference-motion archive")
        dt = float(data["dt"])
        grouped: dict[str, list[tuple[int, FloatArray]]] = {}
        for name in data.files:
            if name == "dt":
                continue
            key, _, index = name.partition("/")
            if not index.isdigit():
                raise RolloutFileError(f"{path}: entry {name!r} is not 'terrain/index'")
            trajectory = np.asarray(data[name], dtype=np.float64)
            grouped.setdefault(key, []).append((int(index), resample(trajectory, dt, target_dt)))
    return {key: [t for _, t in sorted(items, key=lambda p: p[0])] for key, items in grouped.items()}
