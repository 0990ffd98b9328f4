"""The on-policy rollout buffer: one iteration's transitions, GAE, and shuffled mini-batches.

Layout is time-major, shape (T, N, ...) for T steps of N robots. Besides what PPO needs, every
transition keeps the AMP policy transition ``(s_t, s_t+1)`` and its height map ``h_t`` so that
the discriminator trains on exactly the transitions the policy was rewarded for.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import torch

from tgmp_train import distributed


@dataclass
class MiniBatch:
    """A shuffled subset of the buffer, flattened over (T, N) to B rows.

    Attributes:
        proprio: (B, 425). height_scan: (B, 63). privileged: (B, P).
        actions: (B, 26). old_log_probs: (B,). old_mean: (B, 26). old_std: (B, 26).
        old_values: (B,). returns: (B,). advantages: (B,), normalised over the whole buffer.
        expert_state: ``s_t``, (B, 64). next_expert_state: ``s_t+1``, (B, 64).
    """

    proprio: torch.Tensor
    height_scan: torch.Tensor
    privileged: torch.Tensor
    actions: torch.Tensor
    old_log_probs: torch.Tensor
    old_mean: torch.Tensor
    old_std: torch.Tensor
    old_values: torch.Tensor
    returns: torch.Tensor
    advantages: torch.Tensor
    expert_state: torch.Tensor
    next_expert_state: torch.Tensor


class RolloutStorage:
    """Fixed-size buffer of T steps x N robots.

    Args:
        num_steps: T, policy steps per robot and iteration (24 in the paper).
        num_envs: N.
        proprio_dim: Actor proprioceptive input size (425).
        scan_dim: Flattened height-scan size (63).
        privileged_dim: Critic extras size P.
        state_dim: AMP state size (64).
        action_dim: Action size (26).
        device: Device of the buffers.
    """

    def __init__(
        self,
        num_steps: int,
        num_envs: int,
        proprio_dim: int,
        scan_dim: int,
        privileged_dim: int,
        state_dim: int,
        action_dim: int,
        device: torch.device | str = "cpu",
    ) -> None:
        self.num_steps = num_steps
        self.num_envs = num_envs
        self.device = torch.device(device)

        def buf(*shape: int) -> torch.Tensor:
            return torch.zeros(num_steps, num_envs, *shape, device=self.device)

        self.proprio = buf(proprio_dim)
        self.height_scan = buf(scan_dim)
        self.privileged = buf(privileged_dim)
        self.expert_state = buf(state_dim)
        self.next_expert_state = buf(state_dim)
        self.actions = buf(action_dim)
        self.mean = buf(action_dim)
        self.std = buf(action_dim)
        self.log_probs = buf()
        self.values = buf()
        self.rewards = buf()
        self.dones = buf()
        self.returns = buf()
        self.advantages = buf()
        self.step = 0

    def add(
        self,
        *,
        proprio: torch.Tensor,
        height_scan: torch.Tensor,
        privileged: torch.Tensor,
        expert_state: torch.Tensor,
        next_expert_state: torch.Tensor,
        actions: torch.Tensor,
        mean: torch.Tensor,
        std: torch.Tensor,
        log_probs: torch.Tensor,
        values: torch.Tensor,
        rewards: torch.Tensor,
        dones: torch.Tensor,
    ) -> None:
        """Stores one step of N transitions (shapes as the buffers without the leading T).

        Raises:
            OverflowError: The buffer already holds T steps (call :meth:`clear`).
        """
        if self.step >= self.num_steps:
            raise OverflowError(f"rollout storage is full ({self.num_steps} steps); clear it first")
        t = self.step
        self.proprio[t].copy_(proprio)
        self.height_scan[t].copy_(height_scan)
        self.privileged[t].copy_(privileged)
        self.expert_state[t].copy_(expert_state)
        self.next_expert_state[t].copy_(next_expert_state)
        self.actions[t].copy_(actions)
        self.mean[t].copy_(mean)
        self.std[t].copy_(std)
        self.log_probs[t].copy_(log_probs)
        self.values[t].copy_(values)
        self.rewards[t].copy_(rewards)
        self.dones[t].copy_(dones.float())
        self.step += 1

    def clear(self) -> None:
        """Empties the buffer (the tensors are reused)."""
        self.step = 0

    def compute_returns(self, last_values: torch.Tensor, gamma: float, lam: float) -> None:
        """Generalised advantage estimation over the stored steps.

        ``delta_t = r_t + gamma (1 - done_t) V_t+1 - V_t``,
        ``A_t = delta_t + gamma lam (1 - done_t) A_t+1``, ``R_t = A_t + V_t``; the advantages are then
        normalised to zero mean and unit variance over the whole buffer (over every rank's buffer in a
        data-parallel run).

        Args:
            last_values: Values of the observations after the last step, shape (N,).
            gamma: Discount factor.
            lam: GAE lambda.
        """
        advantage = torch.zeros_like(last_values)
        for t in reversed(range(self.num_steps)):
            next_values = last_values if t == self.num_steps - 1 else self.values[t + 1]
            not_done = 1.0 - self.dones[t]
            delta = self.rewards[t] + gamma * not_done * next_values - self.values[t]
            advantage = delta + gamma * lam * not_done * advantage
            self.advantages[t] = advantage
        self.returns.copy_(self.advantages + self.values)
        count, mean, var = distributed.moments(self.advantages.reshape(-1, 1))
        std = torch.sqrt(var * count / (count - 1.0))  # the unbiased standard deviation
        self.advantages.copy_((self.advantages - mean) / (std + 1e-8))

    def mini_batches(
        self, num_mini_batches: int, num_epochs: int, generator: torch.Generator | None = None
    ) -> Iterator[MiniBatch]:
        """Yields ``num_epochs`` passes over the buffer, each split into shuffled mini-batches.

        Args:
            num_mini_batches: Mini-batches per epoch (T N must be divisible by it).
            num_epochs: Passes over the data.
            generator: Random generator of the shuffles (CPU).

        Yields:
            Mini-batches of T N / num_mini_batches rows.

        Raises:
            ValueError: T N is not divisible by ``num_mini_batches``.
        """
        total = self.num_steps * self.num_envs
        if total % num_mini_batches != 0:
            raise ValueError(
                f"batch of {total} transitions does not split into {num_mini_batches} equal mini-batches"
            )
        size = total // num_mini_batches

        def flat(x: torch.Tensor) -> torch.Tensor:
            return x.reshape(total, *x.shape[2:])

        data = [
            flat(x)
            for x in (
                self.proprio,
                self.height_scan,
                self.privileged,
                self.actions,
                self.log_probs,
                self.mean,
                self.std,
                self.values,
                self.returns,
                self.advantages,
                self.expert_state,
                self.next_expert_state,
            )
        ]
        for _ in range(num_epochs):
            order = torch.randperm(total, generator=generator).to(self.device)
            for i in range(num_mini_batches):
                index = order[i * size : (i + 1) * size]
                yield MiniBatch(*(x[index] for x in data))
