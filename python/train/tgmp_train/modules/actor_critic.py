"""Asymmetric actor-critic with a height-scan CNN in the actor and a Gaussian policy.

Actor input: the terrain embedding ``f_cnn^p(h_t)`` of the 9 x 7 scan (the same architecture as the
T-GMP CVAE's terrain CNN, :class:`tgmp_train.modules.cvae.TerrainEncoder`), joined with
``[O_t, c_t, g_t]`` (425) and, for the privileged experts only, the privileged observations. The actor
MLP [512, 256, 128] (ELU) outputs the action mean; the standard deviation is a learnable
per-joint parameter (state independent).

Opt-in, not in the paper: a **velocity estimator** (Ji et al. 2022, "Concurrent training of a
control policy and a state estimator"), an MLP from ``[O_t, c_t, g_t]`` to the base's linear
velocity in the base frame, which the robot cannot measure. PPO trains it by regression on the
privileged base velocity (`PPOConfig.estimation_coef`), and its estimate (gradient stopped) is the
last input of the actor MLP. It is part of the actor, so the exported policy and the runtime keep
their inputs.

Critic input: ``[O_t, c_t, g_t]``, the raw height scan (63) and the privileged observations; MLP
[512, 256, 128] (ELU) to one value. The privileged observations arrive in SI units (torques,
contact forces, accelerations): they are standardised by running statistics
(:meth:`ActorCritic.update_normalization`, called by the runner on every rollout step) wherever
they enter a network.

The deployed policy is :meth:`ActorCritic.act_inference` (the mean), the function that
:mod:`tgmp_train.export` writes to ONNX.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import torch
from torch import nn
from torch.distributions import Normal

from tgmp_train.modules.cvae import CVAEConfig, TerrainEncoder
from tgmp_train.modules.discriminator import EmpiricalNormalization


def mlp(in_dim: int, hidden_dims: Sequence[int], out_dim: int) -> nn.Sequential:
    """ELU multilayer perceptron.

    Args:
        in_dim: Input size.
        hidden_dims: Hidden layer sizes.
        out_dim: Output size (linear output layer).

    Returns:
        The network, mapping (B, in_dim) to (B, out_dim).
    """
    layers: list[nn.Module] = []
    for width in hidden_dims:
        layers += [nn.Linear(in_dim, width), nn.ELU()]
        in_dim = width
    layers.append(nn.Linear(in_dim, out_dim))
    return nn.Sequential(*layers)


#: Size of the velocity estimator's output: the base's linear velocity in the base frame, m/s.
ESTIMATE_DIM: int = 3


class Actor(nn.Module):
    """The policy mean: height-scan CNN + MLP (and the optional velocity estimator).

    Args:
        proprio_dim: Size of ``[O_t, c_t, g_t]`` (425).
        scan_shape: Height-scan grid (9, 7).
        privileged_dim: Privileged inputs of the actor (0 for the deployable policy).
        num_actions: Action size (26).
        hidden_dims: MLP hidden layers.
        scan_encoder: Sizes of the terrain CNN (the CVAE's :class:`CVAEConfig` fields
            ``conv_channels`` and ``terrain_embedding_dim``; the CVAE's defaults when omitted).
        estimator_dims: Hidden layers of the velocity estimator (empty: no estimator).
    """

    def __init__(
        self,
        proprio_dim: int,
        scan_shape: tuple[int, int],
        privileged_dim: int,
        num_actions: int,
        hidden_dims: Sequence[int],
        scan_encoder: CVAEConfig | None = None,
        estimator_dims: Sequence[int] = (),
    ) -> None:
        super().__init__()
        sizes = scan_encoder or CVAEConfig()
        self.proprio_dim = proprio_dim
        self.scan_shape = scan_shape
        self.privileged_dim = privileged_dim
        self.scan_encoder = TerrainEncoder(scan_shape, sizes.conv_channels, sizes.terrain_embedding_dim)
        self.estimator = mlp(proprio_dim, estimator_dims, ESTIMATE_DIM) if estimator_dims else None
        embed_dim = sizes.terrain_embedding_dim
        estimate_dim = ESTIMATE_DIM if self.estimator is not None else 0
        self.net = mlp(proprio_dim + embed_dim + privileged_dim + estimate_dim, hidden_dims, num_actions)

    def forward(
        self, proprio: torch.Tensor, height_scan: torch.Tensor, privileged: torch.Tensor | None = None
    ) -> torch.Tensor:
        """Action mean.

        Args:
            proprio: ``[O_t, c_t, g_t]``, shape (B, 425).
            height_scan: Flattened scan, shape (B, 63).
            privileged: Privileged observations, shape (B, P); used only when the actor has
                ``privileged_dim > 0``.

        Returns:
            Action mean, shape (B, 26).
        """
        return self.mean_and_estimate(proprio, height_scan, privileged)[0]

    def mean_and_estimate(
        self, proprio: torch.Tensor, height_scan: torch.Tensor, privileged: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Action mean (B, 26) and the velocity estimate (B, 3) it was computed from (None without
        an estimator); arguments as :meth:`forward`. The mean's gradient does not reach the
        estimator: only its regression trains it."""
        parts = [proprio, self.scan_encoder(height_scan.reshape(-1, *self.scan_shape))]
        if self.privileged_dim > 0:
            if privileged is None:
                raise ValueError(f"this actor takes privileged observations of size {self.privileged_dim}")
            parts.append(privileged)
        estimate = None
        if self.estimator is not None:
            estimate = self.estimator(proprio)
            parts.append(estimate.detach())
        return self.net(torch.cat(parts, dim=-1)), estimate


def _hidden_dims(weights: Mapping[str, torch.Tensor], prefix: str) -> tuple[int, ...]:
    """Hidden widths of an `mlp` from its Linear weights ``{prefix}{i}.weight`` (the last one is
    the output layer); empty when there is none."""
    layers = sorted(
        (int(k[len(prefix) :].split(".")[0]), v)
        for k, v in weights.items()
        if k.startswith(prefix) and k.endswith(".weight")
    )
    return tuple(int(w.shape[0]) for _, w in layers[:-1])


def _clamp_noise_after_load(module: ActorCritic, _incompatible_keys: object) -> None:
    """`load_state_dict` post-hook: loaded weights with more noise than the cap come in capped."""
    module.clamp_noise()


class ActorCritic(nn.Module):
    """Gaussian actor and value critic.

    Args:
        proprio_dim: Size of ``[O_t, c_t, g_t]`` (425).
        scan_shape: Height-scan grid (9, 7); the critic takes the flattened scan.
        privileged_dim: Size P of the privileged observations (critic input).
        num_actions: Action size (26).
        actor_privileged: Whether the actor also sees the privileged observations (privileged experts).
        actor_hidden_dims: Actor MLP hidden layers ([512, 256, 128]).
        critic_hidden_dims: Critic MLP hidden layers ([512, 256, 128]).
        init_noise_std: Initial standard deviation of every action dimension.
        max_noise_std: Cap on every action dimension's standard deviation, kept by `clamp_noise`
            (None: no cap).
        estimator_dims: Hidden layers of the actor's velocity estimator (empty: none).
    """

    def __init__(
        self,
        proprio_dim: int,
        scan_shape: tuple[int, int],
        privileged_dim: int,
        num_actions: int,
        actor_privileged: bool = False,
        actor_hidden_dims: Sequence[int] = (512, 256, 128),
        critic_hidden_dims: Sequence[int] = (512, 256, 128),
        init_noise_std: float = 1.0,
        max_noise_std: float | None = None,
        estimator_dims: Sequence[int] = (),
    ) -> None:
        super().__init__()
        if init_noise_std <= 0.0:
            raise ValueError(f"init_noise_std must be positive, got {init_noise_std}")
        if max_noise_std is not None and max_noise_std <= 0.0:
            raise ValueError(f"max_noise_std must be positive, got {max_noise_std}")
        self.max_noise_std = max_noise_std
        self.num_actions = num_actions
        self.actor_privileged = actor_privileged
        self.actor = Actor(
            proprio_dim,
            scan_shape,
            privileged_dim if actor_privileged else 0,
            num_actions,
            actor_hidden_dims,
            estimator_dims=estimator_dims,
        )
        scan_dim = scan_shape[0] * scan_shape[1]
        self.critic = mlp(proprio_dim + scan_dim + privileged_dim, critic_hidden_dims, 1)
        self.log_std = nn.Parameter(torch.full((num_actions,), math.log(init_noise_std)))
        self.privileged_normalizer = EmpiricalNormalization(privileged_dim)
        self.clamp_noise()
        self.register_load_state_dict_post_hook(_clamp_noise_after_load)

    @classmethod
    def from_weights(
        cls, weights: Mapping[str, torch.Tensor], num_privileged_obs: int, actor_privileged: bool
    ) -> ActorCritic:
        """The networks of a checkpoint's ``actor_critic`` state, their layer sizes (actor,
        critic, velocity estimator) read from its weights, loaded.

        Args:
            weights: An ``ActorCritic.state_dict()`` of this project's dimensions.
            num_privileged_obs: The checkpoint's privileged size P.
            actor_privileged: Whether its actor is a privileged expert's.

        Raises:
            RuntimeError: The weights do not fit (torch's message names the parameter).
        """
        from tgmp_train.runners.protocol import NUM_ACTIONS, PROPRIO_DIM, SCAN_SHAPE

        model = cls(
            PROPRIO_DIM,
            SCAN_SHAPE,
            num_privileged_obs,
            NUM_ACTIONS,
            actor_privileged=actor_privileged,
            actor_hidden_dims=_hidden_dims(weights, "actor.net."),
            critic_hidden_dims=_hidden_dims(weights, "critic."),
            estimator_dims=_hidden_dims(weights, "actor.estimator."),
        )
        model.load_state_dict(weights)
        return model

    @torch.no_grad()
    def clamp_noise(self) -> None:
        """Holds every action dimension's standard deviation at or below `max_noise_std` (called at
        construction, after `load_state_dict` and `warm_start`, and by PPO after every optimiser
        step)."""
        if self.max_noise_std is not None:
            self.log_std.clamp_(max=math.log(self.max_noise_std))

    @torch.no_grad()
    def warm_start(self, weights: Mapping[str, torch.Tensor]) -> list[str]:
        """Starts from another actor-critic's weights (a warm start, not a resume).

        The actor must have the same hidden layers. A deployable actor warms a privileged one, and
        an actor without a velocity estimator one with it: its first layer's columns are copied and
        the new inputs' columns start at zero, so the warmed actor acts exactly as the source at
        first (an estimator the source lacks starts fresh). The critic, the action noise and the
        privileged normaliser are copied when their shapes match and start fresh otherwise.

        Args:
            weights: An ``ActorCritic.state_dict()`` (a checkpoint's ``actor_critic``).

        Returns:
            The names of the parameters that were not copied (started fresh).

        Raises:
            ValueError: The source actor's layers differ from this one's (names the first mismatch),
                or the source actor sees inputs this one does not.
        """
        own = self.state_dict()
        first = "actor.net.0.weight"
        fresh = []
        for name, value in own.items():
            source = weights.get(name)
            if not name.startswith("actor.") or (name.startswith("actor.estimator.") and source is None):
                if source is not None and source.shape == value.shape:
                    value.copy_(source)
                else:
                    fresh.append(name)
                continue
            if source is None:
                raise ValueError(f"warm start: the source has no actor parameter {name!r}")
            if name == first and source.shape[1] < value.shape[1] and source.shape[0] == value.shape[0]:
                value.zero_()
                value[:, : source.shape[1]] = source
            elif source.shape != value.shape:
                raise ValueError(
                    f"warm start: actor parameter {name!r} has shape {tuple(source.shape)} in the source "
                    f"and {tuple(value.shape)} here (the actors' layers must match)"
                )
            else:
                value.copy_(source)
        self.clamp_noise()
        return fresh

    @torch.no_grad()
    def update_normalization(self, privileged: torch.Tensor) -> None:
        """Merges a batch of privileged observations into their running statistics.

        Args:
            privileged: (B, P), SI units.
        """
        self.privileged_normalizer.update(privileged)

    @property
    def std(self) -> torch.Tensor:
        """Per-joint action standard deviation, shape (26,)."""
        return self.log_std.exp()

    def distribution(
        self, proprio: torch.Tensor, height_scan: torch.Tensor, privileged: torch.Tensor
    ) -> Normal:
        """The action distribution.

        Args:
            proprio: (B, 425). height_scan: (B, 63). privileged: (B, P).

        Returns:
            A diagonal Gaussian with batch shape (B, 26).
        """
        return self.distribution_and_estimate(proprio, height_scan, privileged)[0]

    def distribution_and_estimate(
        self, proprio: torch.Tensor, height_scan: torch.Tensor, privileged: torch.Tensor
    ) -> tuple[Normal, torch.Tensor | None]:
        """The action distribution and the actor's velocity estimate (B, 3), None without an
        estimator; arguments as :meth:`distribution`."""
        mean, estimate = self.actor.mean_and_estimate(
            proprio, height_scan, self._actor_privileged(privileged)
        )
        return Normal(mean, self.std.expand_as(mean)), estimate

    def _actor_privileged(self, privileged: torch.Tensor | None) -> torch.Tensor | None:
        if not self.actor_privileged or privileged is None:
            return None
        return self.privileged_normalizer(privileged)

    def act_inference(
        self, proprio: torch.Tensor, height_scan: torch.Tensor, privileged: torch.Tensor | None = None
    ) -> torch.Tensor:
        """Deterministic action (the mean), as deployed.

        Args:
            proprio: (B, 425). height_scan: (B, 63). privileged: (B, P), privileged experts only.

        Returns:
            Actions, shape (B, 26).
        """
        return self.actor(proprio, height_scan, self._actor_privileged(privileged))

    def evaluate(
        self, proprio: torch.Tensor, height_scan: torch.Tensor, privileged: torch.Tensor
    ) -> torch.Tensor:
        """State value.

        Args:
            proprio: (B, 425). height_scan: (B, 63). privileged: (B, P).

        Returns:
            Values, shape (B,).
        """
        features = torch.cat([proprio, height_scan, self.privileged_normalizer(privileged)], dim=-1)
        return self.critic(features).squeeze(-1)
