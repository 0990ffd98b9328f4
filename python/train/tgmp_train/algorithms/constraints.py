"""Terrain-specific style constraints of the privileged experts (paper appendix, "Privileged Policy
Training"): centre-of-mass regulation on stairs and slopes, arm balancing on gaps and beams.

Both are functions of the AMP expert state ``s = [q (26), qdot (26), p_ee (4 x 3, root frame)]``
only, so they need nothing from the environment beyond what the AMP already uses:

- The CoM height is represented by the base height above the stance: the mean height of the two
  sole centres below the base, ``-(p_lsole_z + p_rsole_z) / 2`` in the root frame.
- The arm span is the lateral distance between the hands, ``p_lhand_y - p_rhand_y`` in the root frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

#: Start of the end-effector block p_ee inside the expert state (after q and qdot).
EE_OFFSET: int = 52
#: Rows of p_ee (3 numbers each): left sole, right sole, left hand, right hand.
LEFT_SOLE, RIGHT_SOLE, LEFT_HAND, RIGHT_HAND = 0, 1, 2, 3


def _ee(state: torch.Tensor, which: int, axis: int) -> torch.Tensor:
    return state[..., EE_OFFSET + 3 * which + axis]


def base_height_above_soles(state: torch.Tensor) -> torch.Tensor:
    """Base height above the mean of the sole centres, in the root frame.

    Args:
        state: Expert states, shape (N, 64).

    Returns:
        Heights, shape (N,), metres.
    """
    return -0.5 * (_ee(state, LEFT_SOLE, 2) + _ee(state, RIGHT_SOLE, 2))


def hand_span(state: torch.Tensor) -> torch.Tensor:
    """Lateral distance from the right hand to the left hand, in the root frame.

    Args:
        state: Expert states, shape (N, 64).

    Returns:
        Spans, shape (N,), metres (positive when the left hand is to the left of the right one).
    """
    return _ee(state, LEFT_HAND, 1) - _ee(state, RIGHT_HAND, 1)


@dataclass
class CoMConstraint:
    """Keeps the base at a lowered height above the stance (stairs, slopes)."""

    target_height: float = 0.78
    """Target base height above the soles, m (q0 stands at about 0.85 m)."""
    sigma: float = 0.05
    """Width of the exponential kernel, m."""

    def reward(self, state: torch.Tensor) -> torch.Tensor:
        """``exp(-((h - h*) / sigma)^2)`` with h from :func:`base_height_above_soles`.

        Args:
            state: Expert states, shape (N, 64).

        Returns:
            Rewards in (0, 1], shape (N,).
        """
        return torch.exp(-((base_height_above_soles(state) - self.target_height) / self.sigma).square())


@dataclass
class ArmBalanceConstraint:
    """Rewards spreading the arms sideways for balance (gaps, beams)."""

    target_span: float = 1.0
    """Hand span at and above which the reward is 1, m (q0 holds the hands about 0.6 m apart)."""
    sigma: float = 0.15
    """Width of the one-sided exponential kernel, m."""

    def reward(self, state: torch.Tensor) -> torch.Tensor:
        """``exp(-(max(0, w* - w) / sigma)^2)`` with w from :func:`hand_span`.

        Args:
            state: Expert states, shape (N, 64).

        Returns:
            Rewards in (0, 1], shape (N,).
        """
        short = torch.clamp(self.target_span - hand_span(state), min=0.0)
        return torch.exp(-(short / self.sigma).square())
