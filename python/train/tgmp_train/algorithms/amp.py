"""Adversarial motion priors: the discriminator's objective, the style reward, the expert sources.

Objective (paper, "Terrain-conditioned Discriminator"), minimised over the discriminator D:

    E_expert[(D(s_k, s_k+1 | h) - 1)^2] + E_policy[(D(s_t, s_t+1 | h) + 1)^2]
        + w_gp / 2 * E_expert[ || grad_phi D(phi) ||^2 ],   phi = (s_k, s_k+1 | h_emb)

Style reward: ``r_amp = max(0, 1 - (D(s_t, s_t+1 | h) - 1)^2 / 4)``.
Total reward: ``r = w1 r_task + w2 r_reg + w3 r_amp + w4 r_foothold`` (:func:`total_reward`).

Expert transitions come from an :class:`ExpertSource`: the T-GMP decoder generating a window
``s_t .. s_t+T`` conditioned on each robot's current height map and sampling ``(s_k, s_k+1)`` inside
it (:class:`DecoderExpertSource`), or transitions drawn at random from a dataset, paired with the
robot's height map whatever terrain they were recorded on (:class:`DatasetExpertSource`: the AMP
baseline, "Ours w/o CVAE", and the privileged experts with their terrain's motions).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol

import torch
from torch import nn

from tgmp_train import distributed
from tgmp_train.algorithms.checks import check_finite, check_gradients
from tgmp_train.modules.discriminator import Discriminator
from tgmp_train.runners.protocol import MotionPrior


@dataclass
class AMPConfig:
    """Discriminator training."""

    learning_rate: float = 1e-4
    """Adam learning rate of the discriminator (fixed; the PPO learning rate adapts separately)."""
    grad_penalty_weight: float = 10.0
    """w_gp of the gradient penalty (the objective adds w_gp / 2 times the mean squared gradient norm)."""
    weight_decay: float = 1e-4
    """L2 weight decay of the discriminator's Adam optimiser."""
    max_grad_norm: float = 1.0
    """Gradient-norm clip of each discriminator step."""
    hidden_dims: tuple[int, ...] = (1024, 512, 256)
    """Hidden layers of the discriminator MLP (paper: [1024, 512, 256], then a linear head)."""
    scan_embed_dim: int = 64
    """Size of the terrain embedding of the conditioned discriminator."""
    step_batch: int = 0
    """Policy transitions per discriminator step, drawn at random from the PPO mini-batch (as many
    expert ones join them); 0 takes the whole mini-batch. The paper does not say; fewer is cheaper
    (the discriminator's double backward dominates an AMP update on a CPU)."""


def lsgan_loss(expert_scores: torch.Tensor, policy_scores: torch.Tensor) -> torch.Tensor:
    """Least-squares discriminator loss with targets +1 (expert) and -1 (policy).

    Args:
        expert_scores: D on expert transitions, shape (B,).
        policy_scores: D on policy transitions, shape (B',).

    Returns:
        ``mean((D_E - 1)^2) + mean((D_P + 1)^2)``, a scalar.
    """
    return (expert_scores - 1.0).square().mean() + (policy_scores + 1.0).square().mean()


def gradient_penalty(
    disc: Discriminator,
    state: torch.Tensor,
    next_state: torch.Tensor,
    height_scan: torch.Tensor,
    embedding: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Mean squared norm of the score's gradient with respect to ``phi`` on (expert) transitions.

    ``phi`` is the discriminator's joined input (normalised ``s_k``, ``s_k+1`` and, when conditioned,
    the terrain embedding); the gradient flows on into the terrain CNN through the embedding.

    Args:
        disc: The discriminator.
        state: ``s_k``, shape (B, S).
        next_state: ``s_k+1``, shape (B, S).
        height_scan: ``h_t``, shape (B, 63).
        embedding: ``disc.embed(height_scan)`` when already computed (see `Discriminator.features`).

    Returns:
        ``E[||grad_phi D||^2]`` (a scalar, differentiable for the optimiser) and the scores D on
        these transitions, shape (B,).
    """
    phi = disc.features(state, next_state, height_scan, embedding)
    if not phi.requires_grad:
        phi.requires_grad_(True)
    scores = disc.score(phi)
    (grad,) = torch.autograd.grad(scores.sum(), phi, create_graph=True)
    return grad.square().sum(dim=-1).mean(), scores


def style_reward(scores: torch.Tensor) -> torch.Tensor:
    """AMP style reward from discriminator scores.

    Args:
        scores: D on policy transitions, shape (N,).

    Returns:
        ``max(0, 1 - (D - 1)^2 / 4)``, shape (N,), in [0, 1].
    """
    return torch.clamp(1.0 - 0.25 * (scores - 1.0).square(), min=0.0)


def total_reward(groups: Mapping[str, torch.Tensor], weights: Mapping[str, float]) -> torch.Tensor:
    """Weighted sum of reward groups ``w1 r_task + w2 r_reg + w3 r_amp + w4 r_foothold``.

    Args:
        groups: Per-group reward, shape (N,) each, keyed by group name.
        weights: Weight of every group in ``groups``.

    Returns:
        The total reward, shape (N,).

    Raises:
        KeyError: A group has no weight.
    """
    missing = sorted(set(groups) - set(weights))
    if missing:
        raise KeyError(f"reward groups {missing} have no weight; weights are given for {sorted(weights)}")
    return sum(weights[name] * value for name, value in groups.items())  # type: ignore[return-value]


class ExpertSource(Protocol):
    """Where the discriminator's expert transitions come from."""

    def sample(self, height_scan: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Draws one expert transition per height map.

        Args:
            height_scan: The robots' current height maps, shape (B, 63); the transition is scored
                with this map as its condition.

        Returns:
            ``s_k`` and ``s_k+1``, shape (B, 64) each.
        """
        ...


class DecoderExpertSource:
    """Expert transitions generated online by the T-GMP decoder from each robot's height map.

    For each height map the decoder generates a window ``s_t .. s_t+T`` (z ~ N(0, I)); one pair
    ``(s_k, s_k+1)`` with ``t <= k < t + T`` is drawn uniformly inside it.

    Args:
        prior: The decoder (its :meth:`~MotionPrior.generate` runs without gradients).
        generator: Random generator of the index draws (for reproducible runs).
    """

    def __init__(self, prior: MotionPrior, generator: torch.Generator | None = None) -> None:
        if prior.horizon < 2:
            raise ValueError(f"the prior's windows must hold at least 2 states, got horizon {prior.horizon}")
        self.prior = prior
        self.generator = generator

    @torch.no_grad()
    def sample(self, height_scan: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """See :meth:`ExpertSource.sample`."""
        windows = self.prior.generate(height_scan)
        batch, horizon = windows.shape[0], windows.shape[1]
        k = torch.randint(0, horizon - 1, (batch,), generator=self.generator, device=self.generator_device)
        k = k.to(windows.device)
        rows = torch.arange(batch, device=windows.device)
        return windows[rows, k], windows[rows, k + 1]

    @property
    def generator_device(self) -> torch.device:
        """Device the index draws are made on (the generator's)."""
        return self.generator.device if self.generator is not None else torch.device("cpu")


class DatasetExpertSource:
    """Expert transitions drawn uniformly from a set of recorded state sequences.

    The height map a transition is scored with is the robot's current one, not the map it was
    recorded with: this is the "Ours w/o CVAE" ablation (mismatched terrain-state pairs) and, with
    the standard discriminator, plain AMP.

    Args:
        sequences: State sequences ``s_1 .. s_L`` of the dataset, shape (L_i, 64) each, L_i >= 2;
            transitions never cross from one sequence into the next.
        device: Device of the returned tensors.
        generator: Random generator of the draws (on the CPU).

    Raises:
        ValueError: No sequence holds a transition.
    """

    def __init__(
        self,
        sequences: Sequence[torch.Tensor],
        device: torch.device | str = "cpu",
        generator: torch.Generator | None = None,
    ) -> None:
        usable = [torch.as_tensor(seq, dtype=torch.float32) for seq in sequences if len(seq) >= 2]
        if not usable:
            raise ValueError("the expert dataset holds no sequence with at least two states")
        self.states = torch.cat([seq[:-1] for seq in usable]).to(device)
        self.next_states = torch.cat([seq[1:] for seq in usable]).to(device)
        self.generator = generator

    def __len__(self) -> int:
        return int(self.states.shape[0])

    def sample(self, height_scan: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """See :meth:`ExpertSource.sample`."""
        index = torch.randint(0, len(self), (height_scan.shape[0],), generator=self.generator)
        index = index.to(self.states.device)
        return self.states[index], self.next_states[index]


class AMP:
    """The discriminator, its optimiser and the style reward.

    Args:
        disc: The discriminator.
        expert_source: Where expert transitions come from.
        config: Optimiser and penalty settings.
    """

    def __init__(self, disc: Discriminator, expert_source: ExpertSource, config: AMPConfig) -> None:
        self.disc = disc
        self.expert_source = expert_source
        self.config = config
        self.optimizer = torch.optim.Adam(
            disc.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay
        )

    @torch.no_grad()
    def reward(
        self, state: torch.Tensor, next_state: torch.Tensor, height_scan: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Style reward of policy transitions.

        Args:
            state: ``s_t``, shape (N, 64).
            next_state: ``s_t+1``, shape (N, 64).
            height_scan: ``h_t``, shape (N, 63).

        Returns:
            The style reward, shape (N,), and the raw scores D, shape (N,).
        """
        scores = self.disc(state, next_state, height_scan)
        return style_reward(scores), scores

    def update(
        self, state: torch.Tensor, next_state: torch.Tensor, height_scan: torch.Tensor
    ) -> dict[str, float]:
        """One discriminator step on a batch of policy transitions and as many expert ones.

        The expert transitions are drawn for the same height maps, so both batches share one terrain
        embedding (one CNN pass and one backward through it). The state normaliser then takes in
        both batches.

        Args:
            state: Policy ``s_t``, shape (B, 64).
            next_state: Policy ``s_t+1``, shape (B, 64).
            height_scan: ``h_t`` of the policy transitions, shape (B, 63).

        Returns:
            ``loss``, ``grad_penalty``, ``expert_score`` and ``policy_score`` (batch means), and
            ``accuracy`` (fraction of transitions on the right side of 0).

        Raises:
            NonFiniteError: A loss term or a gradient is NaN or inf.
        """
        expert_state, expert_next = self.expert_source.sample(height_scan)
        check_finite("expert state s_k from the expert source", expert_state)
        check_finite("expert state s_k+1 from the expert source", expert_next)
        embedding = self.disc.embed(height_scan)
        penalty, expert_scores = gradient_penalty(
            self.disc, expert_state, expert_next, height_scan, embedding
        )
        policy_scores = self.disc.score(self.disc.features(state, next_state, height_scan, embedding))
        adversarial = lsgan_loss(expert_scores, policy_scores)
        loss = adversarial + 0.5 * self.config.grad_penalty_weight * penalty
        check_finite("discriminator loss (least squares)", adversarial)
        check_finite("discriminator gradient penalty", penalty)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        distributed.average_gradients(self.disc.parameters())
        check_gradients("discriminator", self.disc.named_parameters())
        nn.utils.clip_grad_norm_(self.disc.parameters(), self.config.max_grad_norm)
        self.optimizer.step()
        self.disc.normalizer.update(torch.cat([expert_state, expert_next, state, next_state]))
        accuracy = 0.5 * ((expert_scores > 0).float().mean() + (policy_scores < 0).float().mean())
        return {
            "loss": adversarial.item(),
            "grad_penalty": penalty.item(),
            "expert_score": expert_scores.mean().item(),
            "policy_score": policy_scores.mean().item(),
            "accuracy": accuracy.item(),
        }
