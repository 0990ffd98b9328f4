"""Velocity commands c_t = [v_x, v_y, w_z]: drawn per robot, held on flat tiles for
`CommandConfig.resample_time`, and on traversal tiles a forward speed with a yaw rate that holds the
tile's heading. The commands are torch on the environment's device; the draws come from the
environment's numpy generator on the host."""

from __future__ import annotations

import numpy as np
import torch

from tgmp_train.envs.config import CommandConfig
from tgmp_train.envs.geometry import to_device


class CommandGenerator:
    """The commands of N robots, drawn from the environment's random stream.

    Args:
        cfg: Command ranges, modes and timing.
        num_envs: Number of robots.
        dt: Policy step, s.
        rng: The environment's generator (draws interleave with its other draws).
        traverse_speed: Fixed forward speed on traversal tiles (evaluation), m/s; None draws it
            from `cfg.traverse_speed`.
        device: Torch device of the commands.
    """

    def __init__(
        self,
        cfg: CommandConfig,
        num_envs: int,
        dt: float,
        rng: np.random.Generator,
        traverse_speed: float | None = None,
        device: torch.device | str = "cpu",
    ) -> None:
        self.cfg = cfg
        self.dt = dt
        self.rng = rng
        self.traverse_speed = traverse_speed
        self.device = torch.device(device)
        self.commands = torch.zeros((num_envs, 3), dtype=torch.float64, device=device)
        """(N, 3) the current commands, base frame (m/s, m/s, rad/s)."""
        self.flat_mode = torch.zeros(num_envs, dtype=torch.int64, device=device)
        """(N,) index into `cfg.flat_modes` of each robot's last flat-tile draw."""
        self.timer = torch.zeros(num_envs, dtype=torch.float64, device=device)
        """(N,) seconds until the next flat-tile resampling."""

    def resample(self, ids: torch.Tensor, traversal: torch.Tensor) -> None:
        """New commands for robots ``ids``.

        Args:
            ids: (K,) robot indices.
            traversal: (K,) whether each robot's tile is a traversal tile.
        """
        cfg, k = self.cfg, ids.numel()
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
        stand = self.rng.uniform(size=k) < cfg.standing_fraction
        speed, vx, vy, wz, mode = (to_device(x, self.device) for x in (speed, vx, vy, wz, mode))
        masks = (names == "forward", names == "backward", names == "turn_left", names == "turn_right", stand)
        forward, backward, left, right, stand = (to_device(x, self.device) for x in masks)
        zero = torch.zeros_like(vx)
        turn_lo, turn_hi = cfg.turn_lin_vel_x
        turn_vx = turn_lo + vx * (turn_hi - turn_lo)
        flat_vx = torch.where(forward, vx * vx_max, torch.where(backward, vx * vx_min, turn_vx))
        flat_vy = torch.where(forward | backward, vy, zero)
        flat_wz = torch.where(left, wz * cfg.ang_vel_z[1], torch.where(right, wz * cfg.ang_vel_z[0], zero))
        self.commands[ids, 0] = torch.where(traversal, speed, torch.where(stand, zero, flat_vx))
        self.commands[ids, 1] = torch.where(traversal, zero, torch.where(stand, zero, flat_vy))
        self.commands[ids, 2] = torch.where(traversal, zero, torch.where(stand, zero, flat_wz))
        self.flat_mode[ids] = mode
        self.timer[ids] = cfg.resample_time

    def in_modes(self, modes: tuple[str, ...], traversal: torch.Tensor) -> torch.Tensor:
        """(N,) bool: robots on flat tiles whose current command is of one of ``modes`` (names of
        `FLAT_MODES`), read off the command as `resample` draws them: backward v_x < 0, forward
        v_x > 0 with no yaw rate, turn left w_z > 0, turn right w_z < 0; a stand (all zero) is
        of none. A command written by hand (the walking evaluation's) is read the same way.

        Args:
            modes: Mode names.
            traversal: (N,) whether each robot's tile is a traversal tile.
        """
        vx, wz = self.commands[:, 0], self.commands[:, 2]
        of_mode = {
            "forward": (vx > 0.0) & (wz == 0.0),
            "backward": vx < 0.0,
            "turn_left": wz > 0.0,
            "turn_right": wz < 0.0,
        }
        chosen = torch.zeros_like(traversal)
        for name in modes:
            chosen = chosen | of_mode[name]
        return chosen & ~traversal

    def update(self, traversal: torch.Tensor, heading_error: torch.Tensor) -> None:
        """One policy step: traversal tiles steer towards the tile heading, flat tiles whose timer
        ran out draw new commands.

        Args:
            traversal: (N,) whether each robot's tile is a traversal tile.
            heading_error: (N,) tile heading minus base yaw, wrapped to [-pi, pi), rad.
        """
        cfg = self.cfg
        hold = torch.clamp(cfg.heading_gain * heading_error, *cfg.ang_vel_z)
        self.commands[:, 2] = torch.where(traversal, hold, self.commands[:, 2])
        self.timer -= self.dt
        due = torch.nonzero(~traversal & (self.timer <= 0.0)).flatten()
        if due.numel():
            self.resample(due, traversal[due])
