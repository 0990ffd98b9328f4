"""What the training runners need from an environment and from a motion prior.

The runners are written against these protocols, not against a concrete class: the MuJoCo
environment of ``tgmp_train.envs`` implements :class:`VecEnv`, the T-GMP decoder of
``tgmp_train.modules.cvae`` implements :class:`MotionPrior`, and the tests use small constructed
environments that implement the same methods.

Shapes use N for the number of parallel robots. Every tensor is ``torch.float32`` on
``VecEnv.device`` unless stated otherwise; flags are ``torch.bool``.

Sizes (docs/specification.md sections 2 and 5):

- ``proprio`` (N, 425): the actor history ``O_t = [o_{t-4} .. o_t]`` (5 x 84, oldest first) then the
  velocity command ``c_t = [v_x, v_y, w_z]`` (3); already scaled and clipped as the exported
  contract says (the runtime builds exactly the same vector).
- ``height_scan`` (N, 63): the 9 x 7 scan flattened row-major (x index first), terrain z minus base
  z, clipped; the same values the runtime feeds the exported policy.
- ``privileged`` (N, P): the critic's extra observations (paper table "Observation Terms"); P is
  ``VecEnv.num_privileged_obs``.
- ``expert_state`` (N, 64): the AMP state ``s_t = [q (26), qdot (26), p_ee (4 x 3, root frame)]``,
  unscaled SI values, the same quantity the state-terrain dataset stores.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
import tgmp
import torch

#: Policy joints = action size (tgmp-core ``obs::NUM_ACTIONS``; every size here is tgmp's).
NUM_ACTIONS: int = tgmp.NUM_ACTIONS
#: One actor frame o_t.
ACTOR_FRAME_DIM: int = tgmp.ACTOR_FRAME_DIM
#: Frames in the actor history.
HISTORY_LEN: int = tgmp.HISTORY_LEN
#: The velocity command c_t.
COMMAND_DIM: int = tgmp.COMMAND_DIM
#: The gait clock g_t [sin, cos] of the gait phase (zeros for a policy without one).
GAIT_CLOCK_DIM: int = tgmp.GAIT_CLOCK_DIM
#: The actor's proprioceptive input [O_t, c_t, g_t].
PROPRIO_DIM: int = tgmp.PROPRIO_DIM
#: Height-scan grid (x points, y points).
SCAN_SHAPE: tuple[int, int] = tuple(tgmp.SCAN_SHAPE)  # type: ignore[assignment]
#: Flattened height scan.
SCAN_DIM: int = tgmp.SCAN_LEN
#: Expert state s_t = [q, qdot, p_ee].
EXPERT_STATE_DIM: int = tgmp.EXPERT_STATE_DIM

#: Reward groups of the paper's total reward r = w1 r_task + w2 r_reg + w3 r_amp + w4 r_foothold.
#: The environment computes and weights the first, second and fourth; the runner adds the style
#: term w3 r_amp (and, for the privileged experts, the constraint terms).
ENV_REWARD_GROUPS: tuple[str, ...] = ("task", "reg", "foothold")


@dataclass
class Observations:
    """One batch of observations.

    Attributes:
        proprio: Actor input ``[O_t, c_t, g_t]``, shape (N, 425).
        height_scan: Height scan, shape (N, 63).
        privileged: Critic extras, shape (N, P).
        expert_state: AMP state ``s_t``, shape (N, 64).
    """

    proprio: torch.Tensor
    height_scan: torch.Tensor
    privileged: torch.Tensor
    expert_state: torch.Tensor


@dataclass
class StepResult:
    """What one environment step returns.

    Attributes:
        obs: Observations after the step; for robots that were reset in this step they are the
            first observations of the new episode.
        reward: The environment's part of the total reward, ``w1 r_task + w2 r_reg + w4 r_foothold``
            (every term already weighted by the environment's reward table and the group weights,
            and multiplied by ``VecEnv.reward_scale``), shape (N,).
        dones: Episode ended in this step (termination or time-out), shape (N,), bool.
        time_outs: Episode ended by the time limit only (the value is bootstrapped), shape (N,), bool.
        next_expert_state: AMP state reached by this step *before* any reset, shape (N, 64); equals
            ``obs.expert_state`` for robots that were not reset.
        log: Scalars to log under their own names, at least ``reward/<name>`` (batch mean of every
            weighted reward term), optionally others (``termination/<cause>``, curriculum level).
        episode_sums: For the robots whose episode ended in this step, the episode's sum of each
            weighted reward term (``name -> (K,)``, one value per ended robot); may be empty.
    """

    obs: Observations
    reward: torch.Tensor
    dones: torch.Tensor
    time_outs: torch.Tensor
    next_expert_state: torch.Tensor
    log: Mapping[str, float] = field(default_factory=dict)
    episode_sums: Mapping[str, np.ndarray] = field(default_factory=dict)


@runtime_checkable
class VecEnv(Protocol):
    """A batch of N robots stepped together (the runner's only view of an environment).

    Attributes:
        num_envs: N.
        num_privileged_obs: P, the size of ``Observations.privileged``.
        step_dt: Seconds per policy step (0.02 at 50 Hz).
        max_episode_length: Policy steps after which an episode times out.
        device: Device of every returned tensor.
        reward_scale: Factor the environment applies to every weighted term (``step_dt`` when it
            integrates rewards over the step as Isaac Lab does, else 1); the runner applies it to
            the style and constraint terms too, so that all weights are on one scale.
    """

    num_envs: int
    num_privileged_obs: int
    step_dt: float
    max_episode_length: int
    device: torch.device
    reward_scale: float

    def reset(self) -> Observations:
        """Resets every robot (new episodes, randomised start).

        Returns:
            The first observations.
        """
        ...

    def step(self, actions: torch.Tensor) -> StepResult:
        """Applies one action per robot for one policy step; resets the robots whose episode ended.

        Args:
            actions: Policy outputs ``a``, shape (N, 26); the environment applies
                ``q* = q0 + action_scale * a`` (it may clip ``a`` to a documented range).

        Returns:
            The step's outcome.
        """
        ...

    def policy_contract(self) -> dict:
        """The runtime-facing description of this environment's policy interface.

        Returns:
            The ``tgmp.contract`` JSON object of docs/specification.md section 5 (joint names, q0,
            action_scale, kp, kd, policy_dt, observation layout with scales and clips, height-scan
            pattern) for the current configuration.
        """
        ...


@runtime_checkable
class MotionPrior(Protocol):
    """The T-GMP decoder as the AMP expert source sees it.

    Attributes:
        horizon: States T in each generated window ``s_t .. s_{t+T-1}`` (the CVAE's
            ``CVAEConfig.horizon``, the paper's T = 16).
    """

    horizon: int

    def generate(self, height_scan: torch.Tensor) -> torch.Tensor:
        """Samples expert state windows conditioned on height maps (z drawn from N(0, I)).

        Args:
            height_scan: One height scan per window, shape (B, 63).

        Returns:
            Expert state windows ``s_t .. s_{t+T-1}``, shape (B, horizon, 64), unscaled.
        """
        ...
