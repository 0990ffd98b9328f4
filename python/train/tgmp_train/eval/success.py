"""Success rates with the paper's protocol and Wilson score confidence intervals.

Protocol (paper, "Success Rate Configurations"): a trial succeeds when the robot traverses the whole
evaluation tile within the time limit. It fails when a body part other than the feet touches the terrain, a
joint passes its position limits, a joint acceleration exceeds the allowed bound, or the time limit runs out
first (:data:`PAPER_FAILURES`). The environment also ends a trial on a fall (base too low or too tilted),
which is not a failure cause of the paper: it is kept apart (:data:`OTHER_FAILURES`). The physics, the
per-step checks and the outcome of every trial belong to the environment's evaluation mode
(``tgmp_train.envs.terminations.Outcome``); this module turns the per-trial outcomes of a terrain, as
lower-case outcome names (``"success"``, ``"non_foot_contact"``, ``"timeout"``, ...), into a rate with a
confidence interval. Names rather than codes keep the metrics and the rollout files
independent of the environment's enum.

The interval is the Wilson score interval
``(p + z^2 / 2n +- z sqrt(p (1 - p) / n + z^2 / 4n^2)) / (1 + z^2 / n)`` with ``z`` the two-sided normal
quantile of the confidence level (1.959964 for 95 %); unlike the normal approximation it stays inside
[0, 1] and is sensible at 0 % and 100 %.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from statistics import NormalDist
from types import MappingProxyType

import numpy as np
import numpy.typing as npt

from tgmp_train.eval.errors import EvalInputError

#: Outcome name of a successful trial (``Outcome.SUCCESS.name.lower()``).
SUCCESS: str = "success"
#: Outcome name of a trial that has not ended; never a valid final outcome.
RUNNING: str = "running"
#: The paper's failure causes, in its order: outcome name -> header.
PAPER_FAILURES: Mapping[str, str] = MappingProxyType(
    {
        "non_foot_contact": "Non-foot contact",
        "joint_limit": "Joint limit",
        "joint_acc": "Joint acceleration",
        "timeout": "Time-out",
    }
)
#: Failure causes of the environment that the paper does not have: outcome name -> header.
OTHER_FAILURES: Mapping[str, str] = MappingProxyType({"fall": "Fall (base too low or too tilted)"})


def wilson_interval(successes: int, trials: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion.

    Args:
        successes: Number of successes, ``0 <= successes <= trials``.
        trials: Number of trials, ``> 0``.
        confidence: Two-sided confidence level in (0, 1).

    Returns:
        ``(low, high)``, both in [0, 1].

    Raises:
        EvalInputError: Counts out of range or confidence outside (0, 1).
    """
    if trials <= 0:
        raise EvalInputError(f"trials must be positive, got {trials}")
    if not 0 <= successes <= trials:
        raise EvalInputError(f"successes must be in [0, {trials}], got {successes}")
    if not 0.0 < confidence < 1.0:
        raise EvalInputError(f"confidence must be in (0, 1), got {confidence}")
    z = NormalDist().inv_cdf(0.5 + confidence / 2.0)
    n = float(trials)
    p = successes / n
    z2 = z * z
    denom = 1.0 + z2 / n
    centre = (p + z2 / (2.0 * n)) / denom
    half = z * math.sqrt(p * (1.0 - p) / n + z2 / (4.0 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


@dataclass(frozen=True)
class SuccessRate:
    """The success rate of one method on one terrain.

    Attributes:
        trials: Number of trials.
        successes: Number of successful trials.
        rate: ``successes / trials``, in [0, 1].
        ci_low: Lower end of the Wilson score interval, in [0, 1].
        ci_high: Upper end of the Wilson score interval, in [0, 1].
        confidence: Confidence level of the interval.
        failures: Number of trials per failure cause that occurred (outcome name -> count).
    """

    trials: int
    successes: int
    rate: float
    ci_low: float
    ci_high: float
    confidence: float
    failures: Mapping[str, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "failures", MappingProxyType(dict(self.failures)))

    def to_dict(self) -> dict[str, object]:
        """JSON-ready form of the record."""
        return {
            "trials": self.trials,
            "successes": self.successes,
            "rate": self.rate,
            "ci_low": self.ci_low,
            "ci_high": self.ci_high,
            "confidence": self.confidence,
            "failures": dict(self.failures),
        }


def check_outcomes(outcomes: npt.ArrayLike) -> npt.NDArray[np.str_]:
    """Validates per-trial outcome names.

    Args:
        outcomes: One lower-case outcome name per trial, shape (N,), N > 0.

    Returns:
        The names as a numpy string array, shape (N,).

    Raises:
        EvalInputError: Wrong shape, not strings, an empty name, or ``"running"`` (an unfinished trial).
    """
    names = np.asarray(outcomes)
    if names.ndim != 1 or names.size == 0:
        raise EvalInputError(f"outcomes must have shape (N,) with N > 0, got {names.shape}")
    if names.dtype.kind != "U":
        raise EvalInputError(f"outcomes must be outcome names (str), got dtype {names.dtype}")
    bad = (names == "") | (names == RUNNING)
    if bad.any():
        trial = int(np.flatnonzero(bad)[0])
        raise EvalInputError(
            f"outcome {names[trial]!r} of trial {trial} is not the outcome of a finished trial"
        )
    return names


def success_rate(outcomes: npt.ArrayLike, confidence: float = 0.95) -> SuccessRate:
    """Aggregates per-trial outcomes into a success rate with its Wilson interval.

    Args:
        outcomes: One outcome name per trial (``"success"`` or a failure cause), shape (N,), str.
        confidence: Confidence level of the interval.

    Returns:
        The success rate and the count of every failure cause that occurred.

    Raises:
        EvalInputError: See :func:`check_outcomes`.
    """
    names = check_outcomes(outcomes)
    successes = int(np.count_nonzero(names == SUCCESS))
    trials = int(names.size)
    low, high = wilson_interval(successes, trials, confidence)
    causes, counts = np.unique(names[names != SUCCESS], return_counts=True)
    failures = {str(c): int(k) for c, k in zip(causes, counts, strict=True)}
    return SuccessRate(trials, successes, successes / trials, low, high, confidence, failures)
