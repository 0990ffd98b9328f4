"""The AMP discriminator: standard, or conditioned on the height map through a five-layer CNN.

The discriminator scores a state transition ``(s_k, s_{k+1})`` (2 x 64 numbers). The standard
variant (AMP; "Ours w/o Condition") feeds the normalised transition to an MLP [1024, 512, 256]
followed by a linear head. The terrain-conditioned variant (T-GMP) first embeds the height map
``h_t`` (9 x 7) with a five-layer CNN ``f_cnn^d`` and joins the embedding to the transition:
``D(s_k, s_{k+1} | h_emb) = head(mlp([norm(s_k), norm(s_{k+1}), h_emb]))``.

The input ``phi`` of the gradient penalty is this joined vector (the paper's
``phi = (s_k, s_{k+1} | h_emb)``); :meth:`Discriminator.features` builds it and
:meth:`Discriminator.score` maps it to the score, so the penalty can differentiate the score with
respect to exactly ``phi``.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from tgmp_train import distributed

#: Channels of the five convolutions of the terrain CNN f_cnn^d (3 x 3 kernels, padding 1).
DISC_CNN_CHANNELS: tuple[int, ...] = (16, 32, 32, 64, 64)


class EmpiricalNormalization(nn.Module):
    """Running mean and variance of a feature vector, used to standardise inputs.

    The statistics are buffers (saved in checkpoints) and change only through :meth:`update`.

    Args:
        dim: Feature size D.
        eps: Floor of the variance.
    """

    def __init__(self, dim: int, eps: float = 1e-4) -> None:
        super().__init__()
        self.eps = eps
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("var", torch.ones(dim))
        self.register_buffer("count", torch.zeros((), dtype=torch.float64))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Standardises ``x``.

        Args:
            x: Features, shape (B, D).

        Returns:
            ``(x - mean) / sqrt(var + eps)``, shape (B, D).
        """
        return (x - self.mean) / torch.sqrt(self.var + self.eps)

    @torch.no_grad()
    def update(self, x: torch.Tensor) -> None:
        """Merges a batch into the running statistics (parallel Welford update); in a
        data-parallel run the batch is the union of every rank's `x`.

        Args:
            x: Features, shape (B, D), B >= 1.
        """
        if x.shape[0] == 0:
            return
        batch, batch_mean, batch_var = distributed.moments(x)
        total = self.count + batch
        ratio = (batch / total).to(x.dtype)
        delta = batch_mean - self.mean
        new_mean = self.mean + delta * ratio
        new_var = self.var * (1.0 - ratio) + batch_var * ratio + delta.square() * ratio * (1.0 - ratio)
        self.mean.copy_(new_mean)
        self.var.copy_(new_var)
        self.count.copy_(total)


class HeightMapCNN(nn.Module):
    """The discriminator's terrain encoder f_cnn^d: five 3 x 3 convolutions, then a linear embedding.

    Args:
        scan_shape: Height-map grid (X, Y), (9, 7) for the project's scan.
        embed_dim: Size E of the terrain embedding h_emb^d.
        channels: Output channels of the five convolutions.
    """

    def __init__(
        self,
        scan_shape: tuple[int, int] = (9, 7),
        embed_dim: int = 64,
        channels: Sequence[int] = DISC_CNN_CHANNELS,
    ) -> None:
        super().__init__()
        if len(channels) != 5:
            raise ValueError(f"the discriminator CNN has five convolutions, got channels {tuple(channels)}")
        self.scan_shape = scan_shape
        self.embed_dim = embed_dim
        layers: list[nn.Module] = []
        in_channels = 1
        for out_channels in channels:
            layers += [nn.Conv2d(in_channels, out_channels, kernel_size=3, padding=1), nn.ELU()]
            in_channels = out_channels
        self.conv = nn.Sequential(*layers)
        self.project = nn.Linear(in_channels * scan_shape[0] * scan_shape[1], embed_dim)

    def forward(self, height_scan: torch.Tensor) -> torch.Tensor:
        """Embeds height maps.

        Args:
            height_scan: Flattened scans, shape (B, X * Y) (row-major, x first), metres.

        Returns:
            Embeddings, shape (B, E).
        """
        grid = height_scan.reshape(-1, 1, *self.scan_shape)
        return self.project(self.conv(grid).flatten(start_dim=1))


class Discriminator(nn.Module):
    """AMP discriminator D(s_k, s_{k+1} [| h_emb]) -> score.

    Args:
        state_dim: Size S of the expert state (64).
        hidden_dims: Hidden layers of the MLP ([1024, 512, 256] in the paper).
        conditioned: Whether a terrain embedding joins the transition (T-GMP) or not (AMP).
        scan_shape: Height-map grid (X, Y) of the conditioned variant.
        scan_embed_dim: Size E of the terrain embedding of the conditioned variant.
        cnn_channels: Channels of the five convolutions of the conditioned variant.
    """

    def __init__(
        self,
        state_dim: int = 64,
        hidden_dims: Sequence[int] = (1024, 512, 256),
        conditioned: bool = True,
        scan_shape: tuple[int, int] = (9, 7),
        scan_embed_dim: int = 64,
        cnn_channels: Sequence[int] = DISC_CNN_CHANNELS,
    ) -> None:
        super().__init__()
        self.state_dim = state_dim
        self.conditioned = conditioned
        self.normalizer = EmpiricalNormalization(state_dim)
        self.terrain_encoder = HeightMapCNN(scan_shape, scan_embed_dim, cnn_channels) if conditioned else None
        in_dim = 2 * state_dim + (scan_embed_dim if conditioned else 0)
        layers: list[nn.Module] = []
        for width in hidden_dims:
            layers += [nn.Linear(in_dim, width), nn.ReLU()]
            in_dim = width
        self.trunk = nn.Sequential(*layers)
        self.head = nn.Linear(in_dim, 1)

    @property
    def feature_dim(self) -> int:
        """Size of the joined input ``phi`` (2 S, plus E when conditioned)."""
        return self.trunk[0].in_features

    def embed(self, height_scan: torch.Tensor) -> torch.Tensor | None:
        """The terrain embedding ``h_emb`` of the conditioned variant (None for the standard one).

        Args:
            height_scan: ``h_t``, shape (B, 63).

        Returns:
            Embeddings, shape (B, E), or None.
        """
        return None if self.terrain_encoder is None else self.terrain_encoder(height_scan)

    def features(
        self,
        state: torch.Tensor,
        next_state: torch.Tensor,
        height_scan: torch.Tensor,
        embedding: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Builds the discriminator input ``phi = [norm(s_k), norm(s_{k+1}), h_emb]``.

        Args:
            state: ``s_k``, shape (B, S).
            next_state: ``s_{k+1}``, shape (B, S).
            height_scan: The condition ``h_t``, shape (B, 63); ignored by the standard variant.
            embedding: ``embed(height_scan)`` when already computed (transitions scored on the
                same maps share one embedding and its gradient); computed here when None.

        Returns:
            ``phi``, shape (B, feature_dim).
        """
        parts = [self.normalizer(state), self.normalizer(next_state)]
        if self.terrain_encoder is not None:
            parts.append(self.embed(height_scan) if embedding is None else embedding)
        return torch.cat(parts, dim=-1)

    def score(self, phi: torch.Tensor) -> torch.Tensor:
        """Maps joined inputs to scores.

        Args:
            phi: Output of :meth:`features`, shape (B, feature_dim).

        Returns:
            Scores D, shape (B,).
        """
        return self.head(self.trunk(phi)).squeeze(-1)

    def forward(
        self, state: torch.Tensor, next_state: torch.Tensor, height_scan: torch.Tensor
    ) -> torch.Tensor:
        """Scores transitions.

        Args:
            state: ``s_k``, shape (B, S).
            next_state: ``s_{k+1}``, shape (B, S).
            height_scan: ``h_t``, shape (B, 63) (ignored by the standard variant).

        Returns:
            Scores D, shape (B,); the least-squares targets are +1 (expert) and -1 (policy).
        """
        return self.score(self.features(state, next_state, height_scan))
