"""Terminations and the paper's success-rate protocol.

Training episodes end on a non-foot contact with the terrain, a joint past its position limits, an
excessive joint acceleration, a fall (base too low or too tilted), or the time-out (a truncation).
In evaluation a trial succeeds when the robot's base crosses the tile's goal line (from the
generator's `TileInfo`) within the time limit, and fails on the first of the failure causes above
or on time-out (the paper's appendix "Success Rate Configurations"). Everything here is torch on
the environment's device.
"""

from __future__ import annotations

from enum import IntEnum

import torch

from tgmp_train.envs.config import TerminationConfig
from tgmp_train.envs.rewards import StepState


class Outcome(IntEnum):
    """Result of one evaluation trial (0 while it is still running)."""

    RUNNING = 0
    SUCCESS = 1
    NON_FOOT_CONTACT = 2
    JOINT_LIMIT = 3
    JOINT_ACC = 4
    FALL = 5
    TIMEOUT = 6


def fallen(
    base_height: torch.Tensor, projected_gravity: torch.Tensor, cfg: TerminationConfig
) -> torch.Tensor:
    """The fall rule: the base closer than ``min_base_height`` to the terrain below it, or tilted
    past ``max_tilt``.

    Args:
        base_height: Base height above the terrain below it, (N,).
        projected_gravity: Unit gravity in the base frame, (N, 3).
        cfg: Thresholds.

    Returns:
        (N,) bool.
    """
    tilt = torch.arccos(torch.clamp(-projected_gravity[:, 2], -1.0, 1.0))
    return (base_height < cfg.min_base_height) | (tilt > cfg.max_tilt)


def termination_flags(s: StepState, cfg: TerminationConfig) -> dict[str, torch.Tensor]:
    """Each termination cause as an (N,) bool tensor, keyed by name.

    Args:
        s: State after the step (`non_foot_contact`, `q`, `qdd`, `base_height`, `projected_gravity`).
        cfg: Thresholds.

    Returns:
        `non_foot_contact`, `joint_limit`, `joint_acc`, `fall`.
    """
    lower = s.joint_limits[:, 0] - cfg.joint_limit_margin
    upper = s.joint_limits[:, 1] + cfg.joint_limit_margin
    return {
        "non_foot_contact": s.non_foot_contact & cfg.non_foot_contact,
        "joint_limit": torch.any((s.q < lower) | (s.q > upper), dim=1),
        "joint_acc": torch.any(torch.abs(s.qdd) > cfg.max_joint_acc, dim=1),
        "fall": fallen(s.base_height, s.projected_gravity, cfg),
    }


_FAILURE_ORDER = (
    ("non_foot_contact", Outcome.NON_FOOT_CONTACT),
    ("joint_limit", Outcome.JOINT_LIMIT),
    ("joint_acc", Outcome.JOINT_ACC),
    ("fall", Outcome.FALL),
)


def evaluation_outcome(
    flags: dict[str, torch.Tensor], reached: torch.Tensor, elapsed: torch.Tensor, time_limit: float
) -> torch.Tensor:
    """Outcome of each trial after a step, per the paper's protocol.

    A failure in the same step as reaching the goal counts as a failure.

    Args:
        flags: Termination flags of this step (`termination_flags`).
        reached: (N,) whether the base has crossed the tile's goal line.
        elapsed: (N,) trial time, s.
        time_limit: Time allowed, s.

    Returns:
        (N,) int `Outcome` values (`RUNNING` where the trial goes on).
    """
    outcome = torch.full(reached.shape, int(Outcome.RUNNING), dtype=torch.int64, device=reached.device)
    done = torch.zeros_like(reached)
    for name, code in _FAILURE_ORDER:
        hit = flags[name] & ~done
        outcome[hit] = int(code)
        done |= hit
    success = reached & ~done
    outcome[success] = int(Outcome.SUCCESS)
    done |= success
    timeout = (elapsed >= time_limit) & ~done
    outcome[timeout] = int(Outcome.TIMEOUT)
    return outcome
