"""Random pushes on the base: exponential waiting times, a horizontal force and a torque about a
random axis, each held for `DomainRandConfig.push_duration`."""

from __future__ import annotations

import numpy as np

from tgmp_train.envs.config import DomainRandConfig


class PushSchedule:
    """The pushes of N robots, drawn from the environment's random stream.

    Args:
        cfg: Push interval, duration and magnitudes (and the randomisation switch).
        num_envs: Number of robots.
        rng: The environment's generator (draws interleave with its other draws).
    """

    def __init__(self, cfg: DomainRandConfig, num_envs: int, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self.rng = rng
        self.force = np.zeros((num_envs, 3))
        """(N, 3) force on the base now, world frame, N."""
        self.torque = np.zeros((num_envs, 3))
        """(N, 3) torque on the base now, world frame, Nm."""
        self.start = np.full(num_envs, np.inf)
        """(N,) episode time of the next push, s."""
        self.end = np.zeros(num_envs)
        """(N,) episode time the current push ends, s."""

    @property
    def enabled(self) -> bool:
        """Whether pushes happen at all."""
        return self.cfg.enabled and self.cfg.push_interval > 0.0

    def reset(self, ids: np.ndarray) -> None:
        """Robots ``ids`` start an episode: no push now, the first one drawn.

        Args:
            ids: (K,) robot indices.
        """
        if self.enabled:
            self.start[ids] = self.rng.exponential(self.cfg.push_interval, size=ids.size)
        self.end[ids] = 0.0
        self.force[ids] = 0.0
        self.torque[ids] = 0.0

    def update(self, episode_time: np.ndarray) -> None:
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
        start = np.flatnonzero(t >= self.start)
        if start.size:
            k = start.size
            angle = self.rng.uniform(-np.pi, np.pi, size=k)
            magnitude = self.rng.uniform(*cfg.push_force, size=k)
            self.force[start] = np.stack(
                [magnitude * np.cos(angle), magnitude * np.sin(angle), np.zeros(k)], axis=1
            )
            axis = self.rng.normal(size=(k, 3))
            axis /= np.linalg.norm(axis, axis=1, keepdims=True)
            self.torque[start] = axis * self.rng.uniform(*cfg.push_torque, size=(k, 1))
            self.end[start] = t[start] + cfg.push_duration
            self.start[start] = t[start] + self.rng.exponential(cfg.push_interval, size=k)
