"""Proximal policy optimisation with value clipping and a KL-adaptive learning rate (as rsl_rl).

Per mini-batch: the clipped surrogate ``-min(r A, clip(r, 1 - e, 1 + e) A)``, the clipped value loss
``max((V - R)^2, (V_old + clip(V - V_old, -e, e) - R)^2)``, minus the entropy bonus; one Adam step
with the global gradient norm clipped. The learning rate is divided by 1.5 when the mean KL
divergence between the old and new Gaussian exceeds twice the target, and multiplied by 1.5 when it
falls below half of it. When an :class:`~tgmp_train.algorithms.amp.AMP` is given, each mini-batch
also makes one discriminator step on its policy transitions (all of them, or a random
``AMPConfig.step_batch`` of them). With ``symmetry`` on, every mini-batch
is joined by its mirror image (:mod:`tgmp_train.algorithms.symmetry`: mirrored observations and
actions with the same advantages, returns and old log-probabilities, as rsl_rl's symmetry
augmentation), so both sides of a gait learn from each transition.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import torch
from torch import nn

from tgmp_train import distributed
from tgmp_train.algorithms.amp import AMP
from tgmp_train.algorithms.checks import check_finite, check_gradients
from tgmp_train.algorithms.symmetry import Mirrors, TorchMirror
from tgmp_train.envs.observations import privileged_term
from tgmp_train.modules.actor_critic import ActorCritic
from tgmp_train.storage.rollout import MiniBatch, RolloutStorage


@dataclass
class PPOConfig:
    """PPO hyperparameters (defaults: the paper's table "PPO Hyperparameters")."""

    num_steps_per_env: int = 24
    """Policy steps per robot and iteration: the batch is num_steps_per_env x num_envs (24 x 2048)."""
    num_mini_batches: int = 4
    """Mini-batches per epoch (12288 = 49152 / 4 in the paper)."""
    num_learning_epochs: int = 5
    """Passes over the batch per iteration."""
    clip_param: float = 0.2
    """Clip range of the probability ratio and of the value change."""
    entropy_coef: float = 0.005
    """Weight of the entropy bonus."""
    value_loss_coef: float = 1.0
    """Weight of the value loss."""
    use_clipped_value_loss: bool = True
    """Clip the value change per update as rsl_rl does."""
    gamma: float = 0.99
    """Discount factor."""
    lam: float = 0.95
    """GAE lambda."""
    learning_rate: float = 1e-3
    """Initial Adam learning rate."""
    schedule: str = "adaptive"
    """``adaptive`` (KL-driven) or ``fixed`` learning rate."""
    desired_kl: float = 0.01
    """Target KL divergence of the adaptive schedule."""
    min_learning_rate: float = 1e-5
    """Floor of the adaptive learning rate."""
    max_learning_rate: float = 1e-2
    """Ceiling of the adaptive learning rate."""
    max_grad_norm: float = 1.0
    """Global gradient-norm clip."""
    symmetry: bool = False
    """Opt-in, not in the paper: augment every mini-batch with its left/right mirror image."""
    estimation_coef: float = 1.0
    """Weight of the velocity estimator's regression loss (mean squared error against the
    privileged base velocity, (m/s)^2), for an actor with an estimator
    (`PolicyConfig.velocity_estimator`); no effect without one."""
    estimation_learning_rate: float = 1e-3
    """Adam learning rate of the velocity estimator, fixed (its own parameter group and gradient
    clip: a regression, not a policy step that the KL schedule sizes)."""

    def __post_init__(self) -> None:
        if self.schedule not in ("adaptive", "fixed"):
            raise ValueError(f"schedule must be 'adaptive' or 'fixed', got {self.schedule!r}")


def gaussian_kl(
    old_mean: torch.Tensor, old_std: torch.Tensor, mean: torch.Tensor, std: torch.Tensor
) -> torch.Tensor:
    """KL(old || new) of diagonal Gaussians, summed over action dimensions.

    Args:
        old_mean: (B, A). old_std: (B, A). mean: (B, A). std: (B, A).

    Returns:
        KL divergences, shape (B,).
    """
    return torch.sum(
        torch.log(std / old_std)
        + (old_std.square() + (old_mean - mean).square()) / (2.0 * std.square())
        - 0.5,
        dim=-1,
    )


class PPO:
    """The PPO update of an :class:`ActorCritic`.

    Args:
        actor_critic: The networks.
        config: Hyperparameters.
        generator: Random generator of the mini-batch shuffles (CPU), for reproducible runs.
    """

    def __init__(
        self,
        actor_critic: ActorCritic,
        config: PPOConfig,
        generator: torch.Generator | None = None,
        mirrors: Mirrors | None = None,
    ) -> None:
        self.actor_critic = actor_critic
        self.config = config
        if config.symmetry and mirrors is None:
            raise ValueError("PPOConfig.symmetry needs the robot's mirrors")
        self.mirrors = mirrors if config.symmetry else None
        device = next(actor_critic.parameters()).device
        self._torch_mirrors = (
            {name: getattr(mirrors, name).torch(device) for name in Mirrors.__dataclass_fields__}
            if self.mirrors is not None
            else {}
        )
        self.learning_rate = config.learning_rate
        # The velocity estimator is a regression with its own rate and gradient clip; the policy
        # and value parameters are the first group, the one the schedule sets.
        estimator = actor_critic.actor.estimator
        self._estimator_params = list(estimator.parameters()) if estimator is not None else []
        own = {id(p) for p in self._estimator_params}
        self._policy_params = [p for p in actor_critic.parameters() if id(p) not in own]
        groups = [{"params": self._policy_params, "lr": self.learning_rate}]
        if self._estimator_params:
            groups.append({"params": self._estimator_params, "lr": config.estimation_learning_rate})
        self.optimizer = torch.optim.Adam(groups)
        self.generator = generator

    def set_learning_rate(self, rate: float) -> None:
        """The policy and value networks' learning rate (the estimator keeps its own)."""
        self.learning_rate = rate
        self.optimizer.param_groups[0]["lr"] = rate

    def load_optimizer(self, state: dict, rate: float) -> None:
        """Restores a checkpoint's Adam state with the policy rate `rate` and the configured
        estimator rate (the ones the checkpoint's groups held are not kept)."""
        self.optimizer.load_state_dict(state)
        self.set_learning_rate(rate)
        for group in self.optimizer.param_groups[1:]:
            group["lr"] = self.config.estimation_learning_rate

    def _adapt_learning_rate(self, kl: float) -> None:
        cfg = self.config
        if kl > 2.0 * cfg.desired_kl:
            self.set_learning_rate(max(cfg.min_learning_rate, self.learning_rate / 1.5))
        elif 0.0 < kl < 0.5 * cfg.desired_kl:
            self.set_learning_rate(min(cfg.max_learning_rate, self.learning_rate * 1.5))

    def losses(self, batch: MiniBatch) -> tuple[dict[str, torch.Tensor], torch.Tensor]:
        """The three PPO loss terms on one mini-batch.

        Args:
            batch: The mini-batch.

        Returns:
            ``surrogate``, ``value`` and ``entropy`` (scalars), ``estimation`` (the velocity
            estimator's mean squared error, for an actor with one), and the per-row KL divergence
            between the rollout policy and the current one, shape (B,) (no gradient).
        """
        cfg = self.config
        ac = self.actor_critic
        dist, estimate = ac.distribution_and_estimate(batch.proprio, batch.height_scan, batch.privileged)
        log_probs = dist.log_prob(batch.actions).sum(dim=-1)
        values = ac.evaluate(batch.proprio, batch.height_scan, batch.privileged)
        ratio = torch.exp(log_probs - batch.old_log_probs)
        surrogate = -torch.min(
            ratio * batch.advantages,
            torch.clamp(ratio, 1.0 - cfg.clip_param, 1.0 + cfg.clip_param) * batch.advantages,
        ).mean()
        if cfg.use_clipped_value_loss:
            clipped = batch.old_values + (values - batch.old_values).clamp(-cfg.clip_param, cfg.clip_param)
            value_loss = torch.max(
                (values - batch.returns).square(), (clipped - batch.returns).square()
            ).mean()
        else:
            value_loss = (values - batch.returns).square().mean()
        entropy = dist.entropy().sum(dim=-1).mean()
        with torch.no_grad():
            kl = gaussian_kl(batch.old_mean, batch.old_std, dist.mean, dist.stddev)
        terms = {"surrogate": surrogate, "value": value_loss, "entropy": entropy}
        if estimate is not None:
            target = privileged_term(batch.privileged, "base_lin_vel")
            terms["estimation"] = (estimate - target).square().sum(dim=-1).mean()
        return terms, kl

    def update(self, storage: RolloutStorage, amp: AMP | None = None) -> dict[str, float]:
        """Runs the epochs of mini-batch updates on a full buffer (returns already computed).

        Args:
            storage: The rollout buffer after :meth:`RolloutStorage.compute_returns`.
            amp: Discriminator to train on the same mini-batches, or None.

        Returns:
            Means over the mini-batches: ``loss/surrogate``, ``loss/value``, ``loss/entropy``,
            ``loss/estimation`` (an actor with a velocity estimator: squared error, (m/s)^2),
            ``policy/kl`` (on the rollout's rows, not their mirror images), ``policy/learning_rate``,
            ``policy/std``, and the discriminator's ``disc/*`` statistics when ``amp`` is given.

        Raises:
            NonFiniteError: A loss term or a gradient is NaN or inf (names which).
        """
        cfg = self.config
        sums: dict[str, float] = {}
        count = 0
        for batch in storage.mini_batches(cfg.num_mini_batches, cfg.num_learning_epochs, self.generator):
            rows = batch.actions.shape[0]
            if self._torch_mirrors:
                batch = mirror_augment(batch, self._torch_mirrors)
            terms, kl = self.losses(batch)
            for name, value in terms.items():
                check_finite(f"PPO loss term '{name}'", value)
            # The KL of the rollout policy and the current one, on the rollout's own rows: a
            # mirrored row's "old" distribution is the mirror of the rollout policy's, which the
            # policy matches only as far as it is symmetric, so its KL would add that gap to every
            # step (rsl_rl's symmetry augmentation measures the KL on the original rows too).
            mean_kl = distributed.mean(float(kl[:rows].mean()), kl.device)
            if cfg.schedule == "adaptive":
                self._adapt_learning_rate(mean_kl)
            loss = (
                terms["surrogate"]
                + cfg.value_loss_coef * terms["value"]
                - cfg.entropy_coef * terms["entropy"]
            )
            if "estimation" in terms:
                loss = loss + cfg.estimation_coef * terms["estimation"]
            self.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            distributed.average_gradients(self.actor_critic.parameters())
            check_gradients("actor-critic", self.actor_critic.named_parameters())
            nn.utils.clip_grad_norm_(self._policy_params, cfg.max_grad_norm)
            if self._estimator_params:
                nn.utils.clip_grad_norm_(self._estimator_params, cfg.max_grad_norm)
            self.optimizer.step()
            self.actor_critic.clamp_noise()
            stats = {f"loss/{name}": value.item() for name, value in terms.items()}
            stats["policy/kl"] = mean_kl
            if amp is not None:
                state, next_state, scan = batch.expert_state, batch.next_expert_state, batch.height_scan
                if 0 < amp.config.step_batch < state.shape[0]:
                    pick = torch.randperm(state.shape[0], generator=self.generator)[: amp.config.step_batch]
                    pick = pick.to(state.device)
                    state, next_state, scan = state[pick], next_state[pick], scan[pick]
                for name, value in amp.update(state, next_state, scan).items():
                    stats[f"disc/{name}"] = value
            for name, value in stats.items():
                sums[name] = sums.get(name, 0.0) + value
            count += 1
        result = {name: total / count for name, total in sums.items()}
        result["policy/learning_rate"] = self.learning_rate
        result["policy/std"] = self.actor_critic.std.mean().item()
        return result


def mirror_augment(batch: MiniBatch, mirrors: dict[str, TorchMirror]) -> MiniBatch:
    """The mini-batch followed by its mirror image (2 B rows).

    Observations, actions, the old mean and the expert states are mirrored; the old standard
    deviation is permuted only (it is positive); log-probabilities, values, returns and advantages
    are repeated.

    Args:
        batch: The mini-batch.
        mirrors: The torch mirrors by :class:`Mirrors` field name.

    Returns:
        The augmented mini-batch.
    """
    act = mirrors["actions"]

    def both(x: torch.Tensor, mirrored: torch.Tensor) -> torch.Tensor:
        return torch.cat([x, mirrored])

    return replace(
        batch,
        proprio=both(batch.proprio, mirrors["proprio"](batch.proprio)),
        height_scan=both(batch.height_scan, mirrors["height_scan"](batch.height_scan)),
        privileged=both(batch.privileged, mirrors["privileged"](batch.privileged)),
        actions=both(batch.actions, act(batch.actions)),
        old_mean=both(batch.old_mean, act(batch.old_mean)),
        old_std=both(batch.old_std, batch.old_std.index_select(-1, act.index)),
        old_log_probs=batch.old_log_probs.repeat(2),
        old_values=batch.old_values.repeat(2),
        returns=batch.returns.repeat(2),
        advantages=batch.advantages.repeat(2),
        expert_state=both(batch.expert_state, mirrors["expert_state"](batch.expert_state)),
        next_expert_state=both(batch.next_expert_state, mirrors["expert_state"](batch.next_expert_state)),
    )
