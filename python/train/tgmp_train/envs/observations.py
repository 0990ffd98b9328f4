"""The training side of the one observation path: what the environment hands the learner.

The actor's inputs are built by `tgmp.ObservationBuilder`, the runtime's own code, fed exactly as
the runtime feeds it at every policy tick (docs/specification.md section 2): one frame
[base angular velocity, projected gravity, q, qdot, last action] per tick, the history of a robot
that starts an episode filled with its first frame, the velocity command and the raw height scan
(terrain z minus base z) scaled and clipped by the builder, and the builder's gait clock (zeros unless
the environment sets a gait period). `ObservationPath.observe` takes those
inputs and nothing else, so the parity test (tests/python/test_parity.py) can feed it the states,
maps and commands of a runtime log and compare with what the runtime logged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import tgmp
import torch

#: Length of the privileged critic extras (tgmp-core `obs::PRIVILEGED_TERMS`).
PRIVILEGED_DIM = tgmp.PRIVILEGED_DIM

#: The flattened actor history O_t (tgmp-core `obs::HISTORY_DIM`).
HISTORY_DIM = tgmp.HISTORY_DIM

#: Per-value scale of the privileged extras, from the term table (SI units -> order 1).
PRIVILEGED_SCALE = np.concatenate([np.full(size, scale) for _, size, scale, _ in tgmp.PRIVILEGED_TERMS])


def privileged_term(extras: torch.Tensor, name: str) -> torch.Tensor:
    """Term `name` of `tgmp.PRIVILEGED_TERMS` in SI units, (N, size), from scaled extras
    (N, PRIVILEGED_DIM) as `scale_privileged` writes them (`EnvObs.privileged`).

    Raises:
        KeyError: No such term.
        ValueError: ``extras`` is not PRIVILEGED_DIM wide.
    """
    if extras.shape[-1] != PRIVILEGED_DIM:
        raise ValueError(f"privileged extras are {PRIVILEGED_DIM} wide, got shape {tuple(extras.shape)}")
    start = 0
    for term, size, scale, _ in tgmp.PRIVILEGED_TERMS:
        if term == name:
            return extras[..., start : start + size] / scale
        start += size
    raise KeyError(f"no privileged term {name!r}; the terms are {[t[0] for t in tgmp.PRIVILEGED_TERMS]}")


@dataclass
class EnvObs:
    """Observations of N robots (float32 torch tensors on the environment's device).

    Attributes:
        actor: (N, 420) the actor's history O_t = [o_{t-4} .. o_t], scaled and clipped by
            `tgmp.ObservationBuilder` (docs/specification.md section 2; the runtime's own code).
        command: (N, 3) velocity command c_t = [v_x, v_y, w_z] as the policy sees it (scaled).
        gait_clock: (N, 2) g_t = [sin, cos] of the gait phase (zeros without a clock).
        height_scan: (N, 63) height scan (`tgmp.HeightScanner.scan`: terrain z minus base z, plus
            observation noise), clipped and scaled by `ObservationBuilder.height_scan`, row-major
            (9 x 7, x first).
        critic: (N, 425 + 63 + PRIVILEGED_DIM) [O_t, c_t, g_t, h_t, privileged extras].
        expert_state: (N, 64) s_t = [q, qdot, p_ee (4 x 3, root frame)].
    """

    actor: torch.Tensor
    command: torch.Tensor
    gait_clock: torch.Tensor
    height_scan: torch.Tensor
    critic: torch.Tensor
    expert_state: torch.Tensor

    @property
    def proprio(self) -> torch.Tensor:
        """(N, 425) the exported policy's `proprio` input [O_t, c_t, g_t] (docs/specification.md s. 5)."""
        return torch.cat([self.actor, self.command, self.gait_clock], dim=1)

    @property
    def privileged(self) -> torch.Tensor:
        """(N, PRIVILEGED_DIM) the privileged extras, the tail of `critic` (the critic's and a
        privileged expert's actor's input besides `proprio` and the scan)."""
        return self.critic[:, -PRIVILEGED_DIM:]


@dataclass
class ActorFrame:
    """One tick's actor frame of N robots (host float64 numpy, SI units, unscaled: the builder's
    inputs).

    Attributes:
        base_ang_vel: (N, 3) base angular velocity, base frame, rad/s (the gyro).
        projected_gravity: (N, 3) unit gravity in the base frame.
        q: (N, 26) policy joint positions, rad.
        qdot: (N, 26) policy joint velocities, rad/s.
        last_action: (N, 26) the previous action as the robot executed it.
    """

    base_ang_vel: np.ndarray
    projected_gravity: np.ndarray
    q: np.ndarray
    qdot: np.ndarray
    last_action: np.ndarray

    def arrays(self) -> tuple[np.ndarray, ...]:
        """The five arrays, C-contiguous float64, in the builder's order."""
        return tuple(
            np.ascontiguousarray(x, dtype=np.float64)
            for x in (self.base_ang_vel, self.projected_gravity, self.q, self.qdot, self.last_action)
        )


class ObservationPath:
    """The policy inputs of N robots, tick by tick.

    Args:
        num_envs: Number of robots.
        q0: (26,) the default joint positions the builder subtracts, rad.
        gait_period_steps: Period of the builder's gait clock in ticks (0: no clock).
    """

    def __init__(self, num_envs: int, q0: np.ndarray, gait_period_steps: int = 0) -> None:
        self.builder = tgmp.ObservationBuilder(
            num_envs, q0=np.asarray(q0, dtype=np.float64), gait_period_steps=gait_period_steps
        )
        self._restart = np.zeros(0, dtype=np.int64)

    def restart(self, ids: np.ndarray) -> None:
        """Robots ``ids`` start an episode: their history is filled with their next frame."""
        self._restart = np.union1d(self._restart, ids)

    def gait_phase(self) -> np.ndarray | None:
        """(N,) the gait phase in [0, 1) the last `observe` encoded, None without a clock."""
        return self.builder.gait_phase()

    def observe(
        self, frame: ActorFrame, command: np.ndarray, raw_scan: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Pushes this tick's frame and returns the policy's inputs.

        Args:
            frame: The tick's frame.
            command: (N, 3) velocity commands [v_x, v_y, w_z] (m/s, m/s, rad/s), unscaled.
            raw_scan: (N, 63) or (N, 9, 7) terrain z minus base z, m.

        Returns:
            proprio: (N, 425) float64 [O_t, c_t, g_t] as the exported policy's `proprio` input.
            height_scan: (N, 63) float64 scaled and clipped scan.
        """
        arrays = frame.arrays()
        self.builder.push(*arrays)
        ids = self._restart
        if ids.size:
            self.builder.reset(ids.tolist(), *(np.ascontiguousarray(x[ids]) for x in arrays))
            self._restart = np.zeros(0, dtype=np.int64)
        proprio = self.builder.proprio(np.ascontiguousarray(command, dtype=np.float64))
        n = proprio.shape[0]
        scan = self.builder.height_scan(np.ascontiguousarray(raw_scan, dtype=np.float64).reshape(n, -1))
        return proprio, scan


def scale_privileged(extras: torch.Tensor) -> torch.Tensor:
    """The critic's privileged extras (N, PRIVILEGED_DIM) in SI units scaled by the term table and
    clipped to +-`tgmp.PRIVILEGED_CLIP` (a bound no physical value reaches once scaled); torch, on
    the extras' device."""
    scale = torch.from_numpy(PRIVILEGED_SCALE).to(extras.device)
    return torch.clamp(extras * scale, -tgmp.PRIVILEGED_CLIP, tgmp.PRIVILEGED_CLIP)
