"""Motion smoothness: mean and standard deviation of joint torques and joint accelerations.

Per policy step the 26 joint values are reduced to one magnitude, by default the Euclidean norm over the
joints (``||tau_t||`` in N m, ``||qddot_t||`` in rad/s^2; the paper's reward terms penalise the squares of
the same norms); ``reduction="abs"`` instead pools the absolute value of every joint at every step.
Statistics are taken over all valid steps of all trials, per terrain and over all terrains together (every
step weighted equally).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt

from tgmp_train.eval.errors import EvalInputError

FloatArray = npt.NDArray[np.float64]
Reduction = Literal["norm", "abs"]


def step_magnitudes(values: npt.ArrayLike, reduction: Reduction = "norm") -> FloatArray:
    """Reduces per-joint values to magnitudes.

    Args:
        values: Torques or accelerations, shape (T, J).
        reduction: ``"norm"``: Euclidean norm over the J joints, shape (T,); ``"abs"``: absolute values,
            flattened to shape (T * J,).

    Returns:
        The magnitudes.

    Raises:
        EvalInputError: Wrong rank, non-finite values or an unknown reduction.
    """
    array = np.asarray(values, dtype=np.float64)
    if array.ndim != 2:
        raise EvalInputError(f"values must have shape (T, J), got {array.shape}")
    if not np.isfinite(array).all():
        raise EvalInputError("values hold NaN or inf")
    if reduction == "norm":
        return np.linalg.norm(array, axis=1)
    if reduction == "abs":
        return np.abs(array).reshape(-1)
    raise EvalInputError(f"reduction must be 'norm' or 'abs', got {reduction!r}")


@dataclass(frozen=True)
class MeanStd:
    """Mean and (population) standard deviation of a set of magnitudes.

    Attributes:
        mean: Mean.
        std: Standard deviation (ddof = 0).
        count: Number of values.
    """

    mean: float
    std: float
    count: int

    def to_dict(self) -> dict[str, float | int]:
        """JSON-ready form of the record."""
        return {"mean": self.mean, "std": self.std, "count": self.count}


def mean_std(values: npt.ArrayLike) -> MeanStd:
    """Mean and standard deviation of a 1-D array of magnitudes (non-empty)."""
    array = np.asarray(values, dtype=np.float64).reshape(-1)
    if array.size == 0:
        raise EvalInputError("no values to average")
    return MeanStd(float(array.mean()), float(array.std()), int(array.size))


@dataclass(frozen=True)
class SmoothnessResult:
    """Torque and acceleration statistics of one method.

    Attributes:
        torque: Over all terrains, N m.
        acceleration: Over all terrains, rad/s^2.
        torque_per_terrain: Terrain key -> statistics, N m.
        acceleration_per_terrain: Terrain key -> statistics, rad/s^2.
        reduction: How joints were reduced per step (``"norm"`` or ``"abs"``).
    """

    torque: MeanStd
    acceleration: MeanStd
    torque_per_terrain: Mapping[str, MeanStd]
    acceleration_per_terrain: Mapping[str, MeanStd]
    reduction: str

    def to_dict(self) -> dict[str, object]:
        """JSON-ready form of the record."""
        return {
            "reduction": self.reduction,
            "torque": self.torque.to_dict(),
            "acceleration": self.acceleration.to_dict(),
            "torque_per_terrain": {k: v.to_dict() for k, v in self.torque_per_terrain.items()},
            "acceleration_per_terrain": {k: v.to_dict() for k, v in self.acceleration_per_terrain.items()},
        }


def smoothness(
    torques: Mapping[str, Sequence[npt.ArrayLike]],
    accelerations: Mapping[str, Sequence[npt.ArrayLike]],
    reduction: Reduction = "norm",
) -> SmoothnessResult:
    """Torque and acceleration statistics per terrain and over all terrains.

    Args:
        torques: Terrain key -> per-trial joint torques, each (T_i, J), N m.
        accelerations: Terrain key -> per-trial joint accelerations, each (T_i, J), rad/s^2 (same keys).
        reduction: See :func:`step_magnitudes`.

    Returns:
        The statistics.

    Raises:
        EvalInputError: Different terrain keys, no data, or bad arrays.
    """
    if set(torques) != set(accelerations) or not torques:
        raise EvalInputError(
            f"torques and accelerations need the same non-empty terrain keys, got {sorted(torques)} and "
            f"{sorted(accelerations)}"
        )
    tau_terrain: dict[str, MeanStd] = {}
    acc_terrain: dict[str, MeanStd] = {}
    tau_all: list[FloatArray] = []
    acc_all: list[FloatArray] = []
    for key in torques:
        tau = [step_magnitudes(t, reduction) for t in torques[key]]
        acc = [step_magnitudes(a, reduction) for a in accelerations[key]]
        if not tau or not acc:
            raise EvalInputError(f"terrain {key!r} has no trials")
        tau_terrain[key] = mean_std(np.concatenate(tau))
        acc_terrain[key] = mean_std(np.concatenate(acc))
        tau_all.extend(tau)
        acc_all.extend(acc)
    return SmoothnessResult(
        mean_std(np.concatenate(tau_all)),
        mean_std(np.concatenate(acc_all)),
        tau_terrain,
        acc_terrain,
        reduction,
    )
