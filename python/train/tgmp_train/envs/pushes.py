"""Random pushes on the base: exponential waiting times, a horizontal force and a torque about a
random axis, each held for `DomainRandConfig.push_duration`.

The schedule's state is torch on the environment's device; the draws (waiting times, and each
push's force and torque vectors) come from the environment's numpy generator on the host."""

from __future__ import annotations

import numpy as np
import torch

from tgmp_train.envs.config import DomainRandConfig
from tgmp_train.envs.geometry import to_device


class PushSchedule:
    """The pushes of N robots, drawn from the environment's random stream.

    Args:
        cfg: Push interval, duration and magnitudes (and the randomisation switch).
        num_envs: Number of robots.
        rng: The environment's generator (draws interleave with its other draws).
        device: Torch device of the schedule's tensors.
    """

    def __init__(
        self, cfg: DomainRandConfig, num_envs: int, rng: np.random.Generator, device: torch.device
    ) -> None:
        self.cfg = cfg
        self.rng = rng
        self.device = device
        zeros = torch.zeros(num_envs, dtype=torch.float64, device=device)
        self.force = torch.zeros((num_envs, 3), dtype=torch.float64, device=device)
        """(N, 3) force on the base now, world frame, N."""
        self.torque = torch.zeros_like(self.force)
        """(N, 3) torque on the base now, world frame, Nm."""
        self.start = torch.full_like(zeros, np.inf)
        """(N,) episode time of the next push, s."""
        self.end = zeros
        """(N,) episode time the current push ends, s."""

    @property
    def enabled(self) -> bool:
        """Whether pushes happen at all."""
        return self.cfg.enabled and self.cfg.push_interval > 0.0

    def reset(self, ids: torch.Tensor) -> None:
        """Robots ``ids`` start an episode: no push now, the first one drawn.

        Args:
            ids: (K,) robot indices.
        """
        if self.enabled:
            self.start[ids] = to_device(
                self.rng.exponential(self.cfg.push_interval, size=ids.numel()), self.device
            )
        self.end[ids] = 0.0
        self.force[ids] = 0.0
        self.torque[ids] = 0.0

    def update(self, episode_time: torch.Tensor) -> None:
        """Ends pushes whose time is over and starts the ones that are due.

        Args:
            episode_time: (N,) time into each robot's episode, s.
        """
        if not self.enabled:
            return
        cfg, t = self.cfg, episode_time
        ended = t >= self.end
        self.force[ended] = 0.0
        self.torque[ended] = 0.0
        start = torch.nonzero(t >= self.start).flatten()
        if start.numel():
            k = start.numel()
            force, torque, wait = self._draw(k)
            self.force[start] = force
            self.torque[start] = torque
            self.end[start] = t[start] + cfg.push_duration
            self.start[start] = t[start] + wait

    def _draw(self, k: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``k`` pushes from the generator: (K, 3) horizontal forces of uniform direction and
        magnitude, (K, 3) torques about uniform random axes, (K,) waits until the next push;
        drawn and shaped on the host (one draw each), moved to the device."""
        cfg = self.cfg
        angle = self.rng.uniform(-np.pi, np.pi, size=k)
        magnitude = self.rng.uniform(*cfg.push_force, size=k)
        force = np.stack([magnitude * np.cos(angle), magnitude * np.sin(angle), np.zeros(k)], axis=1)
        axis = self.rng.normal(size=(k, 3))
        axis /= np.linalg.norm(axis, axis=1, keepdims=True)
        torque = axis * self.rng.uniform(*cfg.push_torque, size=(k, 1))
        wait = self.rng.exponential(cfg.push_interval, size=k)
        return to_device(force, self.device), to_device(torque, self.device), to_device(wait, self.device)
