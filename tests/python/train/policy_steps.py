"""One rollout step of an actor-critic into a RolloutStorage, for the PPO tests."""

from __future__ import annotations

from collections.abc import Callable

import torch
from tgmp_train.modules.actor_critic import ActorCritic
from tgmp_train.storage.rollout import RolloutStorage


def add_policy_step(
    storage: RolloutStorage,
    ac: ActorCritic,
    proprio: torch.Tensor,
    scan: torch.Tensor,
    privileged: torch.Tensor,
    rewards: Callable[[torch.Tensor], torch.Tensor],
    done: bool,
) -> None:
    """Samples `ac`'s actions on the observations and adds the step, its rewards `rewards(actions)`,
    every robot's episode ending there when `done` (zero expert states)."""
    n = proprio.shape[0]
    with torch.no_grad():
        dist = ac.distribution(proprio, scan, privileged)
        actions = dist.sample()
        values = ac.evaluate(proprio, scan, privileged)
    z = torch.zeros(n, 64)
    storage.add(
        proprio=proprio, height_scan=scan, privileged=privileged, expert_state=z, next_expert_state=z,
        actions=actions, mean=dist.mean, std=dist.stddev, log_probs=dist.log_prob(actions).sum(-1),
        values=values, rewards=rewards(actions), dones=torch.full((n,), done, dtype=torch.bool),
    )  # fmt: skip
