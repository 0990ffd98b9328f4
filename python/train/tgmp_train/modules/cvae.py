"""The T-GMP prior: a terrain-conditioned beta-VAE over T-step expert state sequences.

Architecture (paper section "Terrain-conditioned Generative Motion Priors"):

- terrain encoder ``f_cnn^c``: two convolution layers on the 9 x 7 height map, then a linear
  projection to the terrain embedding ``h_emb``; shared by the encoder and the decoder;
- encoder ``q(z | s_{t:t+T}, h_{t:t+T})``: an MLP over the normalised states and the per-step
  terrain embeddings of the window, giving the mean and log-variance of a diagonal Gaussian;
- decoder ``s_{t:t+T} = Decoder(z, h_emb(h_t))``: an MLP from the latent and the embedding of
  the single current height map to the whole window;
- loss ``||s - s_hat||^2 + beta * KL(q || N(0, I))``, the squared error summed over the window in
  normalised state units (mean over the batch), the KL summed over latent dimensions. The paper
  gives no beta or latent size; the defaults here (beta 1, decayed from 100 during a warm-up, see
  :class:`tgmp_train.runners.prior.PriorConfig`; 32 latents) are this project's choice.

States are normalised by per-dimension mean and standard deviation of the training data
(buffers, saved with the weights; the deviation is floored per part, see ``MIN_*_STD``), height
maps by one scalar mean and standard deviation. Joint positions leave the decoder through
``q = mid + half_range * tanh(u)``, so every sample lies inside the joint limits (held as buffers
from the URDF); a final clamp only removes the float32 rounding of ``mid + half_range`` where tanh
saturates.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import torch
from torch import nn

#: Smallest standard deviation used for normalising a joint position, radians.
MIN_JOINT_STD = 0.05
#: Smallest standard deviation used for normalising a joint velocity, rad/s.
MIN_JOINT_VEL_STD = 0.5
#: Smallest standard deviation used for normalising an end-effector coordinate, metres.
MIN_EE_STD = 0.02
#: Smallest standard deviation used for normalising height maps, metres.
MIN_HEIGHT_STD = 0.05


@dataclass(frozen=True)
class CVAEConfig:
    """Sizes of the T-GMP CVAE."""

    state_dim: int = 64
    """Expert state size (q 26, qdot 26, end effectors 12)."""
    num_joints: int = 26
    """Joint positions at the front of the state (squashed into the limits)."""
    horizon: int = 16
    """Window length T (the paper's T = 16)."""
    height_map_shape: tuple[int, int] = (9, 7)
    """Height-map grid (x points, y points)."""
    latent_dim: int = 32
    """Size of z."""
    conv_channels: tuple[int, int] = (16, 32)
    """Channels of the two convolution layers of the terrain encoder."""
    terrain_embedding_dim: int = 32
    """Size of the terrain embedding h_emb."""
    encoder_hidden: tuple[int, ...] = (512, 256)
    """Hidden layer sizes of the encoder MLP."""
    decoder_hidden: tuple[int, ...] = (256, 512)
    """Hidden layer sizes of the decoder MLP."""


def _mlp(sizes: list[int]) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:], strict=True)):
        layers.append(nn.Linear(a, b))
        if i < len(sizes) - 2:
            layers.append(nn.ELU())
    return nn.Sequential(*layers)


class TerrainEncoder(nn.Module):
    """Two-layer CNN ``f_cnn^c`` on the height map, then a linear projection.

    Args:
        height_map_shape: Grid (H, W) = (9, 7).
        channels: Output channels of the two 3 x 3 convolutions (the second has stride 2).
        embedding_dim: Size of the embedding.
    """

    def __init__(
        self, height_map_shape: tuple[int, int], channels: tuple[int, int], embedding_dim: int
    ) -> None:
        super().__init__()
        h, w = height_map_shape
        self.conv = nn.Sequential(
            nn.Conv2d(1, channels[0], kernel_size=3, padding=1),
            nn.ELU(),
            nn.Conv2d(channels[0], channels[1], kernel_size=3, stride=2, padding=1),
            nn.ELU(),
        )
        flat = channels[1] * ((h + 1) // 2) * ((w + 1) // 2)
        self.head = nn.Sequential(nn.Flatten(), nn.Linear(flat, embedding_dim), nn.ELU())
        self.height_map_shape = height_map_shape

    def forward(self, height_maps: torch.Tensor) -> torch.Tensor:
        """Embeds height maps.

        Args:
            height_maps: Normalised maps, shape (..., 9, 7).

        Returns:
            Embeddings, shape (..., embedding_dim).
        """
        lead = height_maps.shape[:-2]
        x = height_maps.reshape(-1, 1, *self.height_map_shape)
        return self.head(self.conv(x)).reshape(*lead, -1)


@dataclass
class CVAEOutput:
    """Result of a forward pass.

    Attributes:
        states: Reconstructed states in physical units, shape (B, T, 64).
        states_normalized: The same in normalised units, shape (B, T, 64).
        mean: Posterior mean, shape (B, latent_dim).
        log_var: Posterior log-variance, shape (B, latent_dim).
    """

    states: torch.Tensor
    states_normalized: torch.Tensor
    mean: torch.Tensor
    log_var: torch.Tensor


class TGMPCVAE(nn.Module):
    """The terrain-conditioned CVAE; its decoder, via :meth:`sample`, is the motion prior T-GMP.

    Args:
        config: Network sizes.
        state_mean: Per-dimension state mean, shape (64,).
        state_std: Per-dimension state standard deviation, shape (64,), floored at ``MIN_JOINT_STD``,
            ``MIN_JOINT_VEL_STD`` and ``MIN_EE_STD`` so that near-constant dimensions (a joint the data
            never moves) do not turn their noise into unit-variance targets.
        joint_lower: Lower joint limits, shape (26,), radians.
        joint_upper: Upper joint limits, shape (26,), radians.
        height_mean: Mean height-map value, metres.
        height_std: Height-map standard deviation, metres (floored at ``MIN_HEIGHT_STD``).
    """

    def __init__(
        self,
        config: CVAEConfig,
        state_mean: torch.Tensor,
        state_std: torch.Tensor,
        joint_lower: torch.Tensor,
        joint_upper: torch.Tensor,
        height_mean: float = 0.0,
        height_std: float = 1.0,
    ) -> None:
        super().__init__()
        self.config = config
        d, n, t = config.state_dim, config.num_joints, config.horizon
        if state_mean.shape != (d,) or state_std.shape != (d,):
            raise ValueError(f"state_mean and state_std must have shape ({d},)")
        if (
            joint_lower.shape != (n,)
            or joint_upper.shape != (n,)
            or not bool((joint_upper > joint_lower).all())
        ):
            raise ValueError(f"joint limits must have shape ({n},) with upper > lower")
        self.register_buffer("state_mean", state_mean.detach().float().clone())
        floor = torch.full((d,), MIN_EE_STD)
        floor[:n] = MIN_JOINT_STD
        floor[n : 2 * n] = MIN_JOINT_VEL_STD
        self.register_buffer("state_std", torch.maximum(state_std.detach().float(), floor))
        self.register_buffer("joint_lower", joint_lower.detach().float().clone())
        self.register_buffer("joint_upper", joint_upper.detach().float().clone())
        self.register_buffer("joint_mid", (0.5 * (joint_lower + joint_upper)).detach().float())
        self.register_buffer("joint_half_range", (0.5 * (joint_upper - joint_lower)).detach().float())
        self.register_buffer("height_mean", torch.tensor(float(height_mean)))
        self.register_buffer("height_std", torch.tensor(max(float(height_std), MIN_HEIGHT_STD)))
        self.terrain_encoder = TerrainEncoder(
            config.height_map_shape, config.conv_channels, config.terrain_embedding_dim
        )
        e, z = config.terrain_embedding_dim, config.latent_dim
        self.encoder = _mlp([t * (d + e), *config.encoder_hidden, 2 * z])
        self.decoder = _mlp([z + e, *config.decoder_hidden, t * d])

    @classmethod
    def from_data(
        cls,
        config: CVAEConfig,
        states: torch.Tensor,
        height_maps: torch.Tensor,
        joint_lower: torch.Tensor,
        joint_upper: torch.Tensor,
    ) -> TGMPCVAE:
        """A fresh model whose normalisation is the mean and standard deviation of training data.

        Args:
            config: Network sizes.
            states: Training states, shape (N, 64), physical units.
            height_maps: Training height maps, shape (N, 9, 7), metres.
            joint_lower: Lower joint limits, shape (26,). joint_upper: Upper limits, shape (26,).
        """
        return cls(
            config,
            state_mean=states.mean(dim=0),
            state_std=states.std(dim=0),
            joint_lower=joint_lower,
            joint_upper=joint_upper,
            height_mean=float(height_maps.mean()),
            height_std=float(height_maps.std()),
        )

    def normalize_states(self, states: torch.Tensor) -> torch.Tensor:
        """Physical states (..., 64) -> normalised units."""
        return (states - self.state_mean) / self.state_std

    def denormalize_states(self, states: torch.Tensor) -> torch.Tensor:
        """Normalised states (..., 64) -> physical units."""
        return states * self.state_std + self.state_mean

    def embed_terrain(self, height_maps: torch.Tensor) -> torch.Tensor:
        """Terrain embeddings of height maps (..., 9, 7) in metres -> (..., embedding_dim)."""
        return self.terrain_encoder((height_maps - self.height_mean) / self.height_std)

    def encode(self, states: torch.Tensor, height_maps: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Posterior ``q(z | s_{t:t+T}, h_{t:t+T})``.

        Args:
            states: Physical states, shape (B, T, 64).
            height_maps: Height maps, shape (B, T, 9, 7), metres.

        Returns:
            ``(mean, log_var)``, each of shape (B, latent_dim).
        """
        x = torch.cat([self.normalize_states(states), self.embed_terrain(height_maps)], dim=-1)
        mean, log_var = self.encoder(x.flatten(1)).chunk(2, dim=-1)
        return mean, log_var

    def decode(self, z: torch.Tensor, height_map: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Generates a window from a latent and the current height map.

        Args:
            z: Latents, shape (B, latent_dim).
            height_map: The single-frame height map ``h_t``, shape (B, 9, 7), metres.

        Returns:
            ``(states, states_normalized)``, each of shape (B, T, 64); joint positions inside the limits.
        """
        cfg = self.config
        raw = self.decoder(torch.cat([z, self.embed_terrain(height_map)], dim=-1))
        raw = raw.reshape(-1, cfg.horizon, cfg.state_dim)
        q = self.joint_mid + self.joint_half_range * torch.tanh(raw[..., : cfg.num_joints])
        q = torch.minimum(torch.maximum(q, self.joint_lower), self.joint_upper)
        rest = self.denormalize_states(raw)[..., cfg.num_joints :]
        states = torch.cat([q, rest], dim=-1)
        return states, self.normalize_states(states)

    def forward(self, states: torch.Tensor, height_maps: torch.Tensor) -> CVAEOutput:
        """Encodes a window, samples z by reparameterisation, and decodes it from ``h_t``.

        Args:
            states: Physical states, shape (B, T, 64).
            height_maps: Height maps, shape (B, T, 9, 7), metres.
        """
        mean, log_var = self.encode(states, height_maps)
        z = mean + torch.randn_like(mean) * torch.exp(0.5 * log_var)
        recon, recon_norm = self.decode(z, height_maps[:, 0])
        return CVAEOutput(recon, recon_norm, mean, log_var)

    def loss(self, states: torch.Tensor, height_maps: torch.Tensor, beta: float) -> dict[str, torch.Tensor]:
        """The CVAE loss ``||s - s_hat||^2 + beta * KL``.

        Args:
            states: Physical states, shape (B, T, 64).
            height_maps: Height maps, shape (B, T, 9, 7), metres.
            beta: KL weight.

        Returns:
            ``loss`` (scalar to minimise), ``recon`` (summed squared error per window), ``kl``
            (nats per window) and ``recon_mse`` (mean squared error per element), all normalised units.
        """
        out = self(states, height_maps)
        err = (out.states_normalized - self.normalize_states(states)).square()
        recon = err.sum(dim=(1, 2)).mean()
        kl = 0.5 * (out.mean.square() + out.log_var.exp() - 1.0 - out.log_var).sum(dim=-1).mean()
        return {"loss": recon + beta * kl, "recon": recon, "kl": kl, "recon_mse": err.mean()}

    @torch.no_grad()
    def reconstruct(self, states: torch.Tensor, height_maps: torch.Tensor) -> torch.Tensor:
        """Deterministic reconstruction through the posterior mean.

        Args:
            states: Shape (B, T, 64). height_maps: Shape (B, T, 9, 7).

        Returns:
            Physical states, shape (B, T, 64).
        """
        mean, _ = self.encode(states, height_maps)
        return self.decode(mean, height_maps[:, 0])[0]

    @torch.no_grad()
    def sample(self, height_map: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
        """Draws expert windows ``s_{t:t+T}`` conditioned on the current height maps (z ~ N(0, I)).

        Args:
            height_map: Shape (B, 9, 7), metres.
            generator: Random generator on the model's device, for reproducible draws.

        Returns:
            Physical states, shape (B, T, 64).
        """
        z = torch.randn(
            height_map.shape[0],
            self.config.latent_dim,
            device=height_map.device,
            dtype=height_map.dtype,
            generator=generator,
        )
        return self.decode(z, height_map)[0]

    def checkpoint(self) -> dict[str, Any]:
        """Everything needed to rebuild the model: config and weights (normalisation included)."""
        return {"cvae_config": asdict(self.config), "model": self.state_dict()}

    @classmethod
    def from_checkpoint(cls, checkpoint: dict[str, Any] | str | Path, map_location: str = "cpu") -> TGMPCVAE:
        """Rebuilds a model saved by :meth:`checkpoint` (or a runner checkpoint file).

        Args:
            checkpoint: The dict, or a path to a ``torch.save``-d dict holding it.
            map_location: Device to load tensors onto.
        """
        if not isinstance(checkpoint, dict):
            checkpoint = torch.load(checkpoint, map_location=map_location, weights_only=True)
        raw = checkpoint["cvae_config"]
        config = CVAEConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in raw.items()})
        state = checkpoint["model"]
        n = config.num_joints
        model = cls(
            config,
            state_mean=torch.zeros(config.state_dim),
            state_std=torch.ones(config.state_dim),
            joint_lower=-torch.ones(n),
            joint_upper=torch.ones(n),
        )
        model.load_state_dict(state)
        return model.to(map_location)
