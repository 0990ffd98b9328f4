"""Velocity commands c_t = [v_x, v_y, w_z]: drawn per robot, held on flat tiles for
`CommandConfig.resample_time`, and on traversal tiles a forward speed with a yaw rate that holds the
tile's heading."""

from __future__ import annotations

import numpy as np

from tgmp_train.envs.config import CommandConfig


class CommandGenerator:
    """The commands of N robots, drawn from the environment's random stream.

    Args:
        cfg: Command ranges, modes and timing.
        num_envs: Number of robots.
        dt: Policy step, s.
        rng: The environment's generator (draws interleave with its other draws).
        traverse_speed: Fixed forward speed on traversal tiles (evaluation), m/s; None draws it
            from `cfg.traverse_speed`.
    """

    def __init__(
        self,
        cfg: CommandConfig,
        num_envs: int,
        dt: float,
        rng: np.random.Generator,
        traverse_speed: float | None = None,
    ) -> None:
        self.cfg = cfg
        self.dt = dt
        self.rng = rng
        self.traverse_speed = traverse_speed
        self.commands = np.zeros((num_envs, 3))
        """(N, 3) the current commands, base frame (m/s, m/s, rad/s)."""
        self.flat_mode = np.zeros(num_envs, dtype=np.int64)
        """(N,) index into `cfg.flat_modes` of each robot's last flat-tile draw."""
        self.timer = np.zeros(num_envs)
        """(N,) seconds until the next flat-tile resampling."""

    def resample(self, ids: np.ndarray, traversal: np.ndarray) -> None:
        """New commands for robots ``ids``.

        Args:
            ids: (K,) robot indices.
            traversal: (K,) whether each robot's tile is a traversal tile.
        """
        cfg, k = self.cfg, ids.size
        if self.traverse_speed is not None:
            speed = np.full(k, self.traverse_speed)
        else:
            speed = self.rng.uniform(*cfg.traverse_speed, size=k)
        mode = self.rng.integers(0, len(cfg.flat_modes), size=k)
        vx_max, vx_min = cfg.lin_vel_x[1], cfg.lin_vel_x[0]
        vx = self.rng.uniform(0.0, 1.0, size=k)
        vy = self.rng.uniform(*cfg.lin_vel_y, size=k)
        wz = self.rng.uniform(0.0, 1.0, size=k)
        names = np.array(cfg.flat_modes)[mode]
        straight = (names == "forward") | (names == "backward")
        flat_vx = np.select(
            [names == "forward", names == "backward"], [vx * vx_max, vx * vx_min], default=0.5 * vx * vx_max
        )
        flat_vy = np.where(straight, vy, 0.0)
        flat_wz = np.select(
            [names == "turn_left", names == "turn_right"],
            [wz * cfg.ang_vel_z[1], wz * cfg.ang_vel_z[0]],
            default=0.0,
        )
        stand = self.rng.uniform(size=k) < cfg.standing_fraction
        self.commands[ids, 0] = np.where(traversal, speed, np.where(stand, 0.0, flat_vx))
        self.commands[ids, 1] = np.where(traversal, 0.0, np.where(stand, 0.0, flat_vy))
        self.commands[ids, 2] = np.where(traversal, 0.0, np.where(stand, 0.0, flat_wz))
        self.flat_mode[ids] = mode
        self.timer[ids] = cfg.resample_time

    def update(self, traversal: np.ndarray, heading_error: np.ndarray) -> None:
        """One policy step: traversal tiles steer towards the tile heading, flat tiles whose timer
        ran out draw new commands.

        Args:
            traversal: (N,) whether each robot's tile is a traversal tile.
            heading_error: (N,) tile heading minus base yaw, wrapped to [-pi, pi), rad.
        """
        cfg = self.cfg
        hold = np.clip(cfg.heading_gain * heading_error, *cfg.ang_vel_z)
        self.commands[:, 2] = np.where(traversal, hold, self.commands[:, 2])
        self.timer -= self.dt
        due = np.flatnonzero(~traversal & (self.timer <= 0.0))
        if due.size:
            self.resample(due, traversal[due])
