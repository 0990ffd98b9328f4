"""Batched physics backends: N robots advanced by one policy step in one call.

`PhysicsBackend` is the interface the environment uses; `MujocoRolloutBackend` implements it on
the CPU with `mujoco.rollout`, whose C++ thread pool steps the N states of one single-robot scene
model (see `scene.py`) without a Python loop over robots. Each robot refers to one of a few copies
of the model that carry its domain-randomised mass, centre of mass and friction.

One policy step is `decimation` physics steps with an open-loop control per physics step: the PD
targets of the 26 policy joints (+ 2 head joints) and the external wrench on every body
(`xfrc_applied`, used for pushes). Action delay is expressed in that control sequence: the first
`delay` physics steps still hold the previous targets.

`warp_backend.MujocoWarpBackend` (`SimConfig.backend = "warp"`) implements the same interface with
MuJoCo Warp: the robots are the worlds of one model on a GPU (or warp's CPU device), the variants'
fields batched per world. `make_backend` builds the one a `SimConfig` names.

Both expose their state as torch tensors on their `device` (the rollout backend: zero-copy views of
its float64 numpy buffers on the CPU; the warp backend: views of its float32 device arrays) and
take states, controls and wrenches as torch tensors, so the environment's arithmetic above them is
one torch implementation on the backend's device.
"""

from __future__ import annotations

import os
from typing import Protocol

import mujoco
import numpy as np
import torch
from mujoco import rollout

from tgmp_train.envs.config import SimConfig

_STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS
_CONTROL_SPEC = mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_XFRC_APPLIED


class PhysicsBackend(Protocol):
    """What the environment needs from a batched simulator.

    Every array comes out as a torch tensor on `device` and goes in as one (``ids`` and
    ``variants`` int64; floating inputs of any floating dtype, cast to the backend's); numpy
    arrays are taken too (tests, benchmarks).

    Attributes:
        num_envs: N, the number of robots.
        decimation: Physics steps per `step` call.
        device: The torch device of the state tensors (and of every tensor passed in).
        qpos: (N, nq) positions after the last step (a view of the backend's state).
        qvel: (N, nv) velocities after the last step (a view of the backend's state).
        sensordata: (N, decimation, nsensordata) sensor values after each physics step of the last call.
    """

    num_envs: int
    decimation: int
    device: torch.device
    qpos: torch.Tensor
    qvel: torch.Tensor
    sensordata: torch.Tensor

    def set_state(self, ids: torch.Tensor, qpos: torch.Tensor, qvel: torch.Tensor) -> None:
        """Overwrite the state of robots `ids` ((K,) ints) with qpos (K, nq), qvel (K, nv); zero time."""
        ...

    def set_variants(self, ids: torch.Tensor, variants: torch.Tensor) -> None:
        """Let robots `ids` ((K,)) use model variants `variants` ((K,) ints)."""
        ...

    def refresh_variants(self) -> None:
        """Take up the variant models' fields after they were edited in place."""
        ...

    def forward(self, ids: torch.Tensor, ctrl: torch.Tensor) -> None:
        """Recompute the sensors of robots `ids` at their state with controls `ctrl` ((K, nu))."""
        ...

    def step(self, ctrl: torch.Tensor, xfrc: torch.Tensor) -> None:
        """Advance every robot by `decimation` physics steps.

        Args:
            ctrl: (N, decimation, nu) actuator controls (PD position targets) per physics step.
            xfrc: (N, decimation, nbody, 6) external force and torque on each body, world frame.
        """
        ...


class MujocoRolloutBackend:
    """CPU physics: N states of one model family stepped by `mujoco.rollout` on a thread pool.

    The state lives in float64 numpy arrays (what `mujoco.rollout` reads and writes); `qpos`,
    `qvel` and `sensordata` are zero-copy torch views of them on the CPU.

    Args:
        models: Model variants (same size signature: copies of one scene with other parameters).
        decimation: Physics steps per `step`.
        num_envs: N.
        nthread: Pool threads; 0 uses every CPU core.
    """

    def __init__(self, models: list[mujoco.MjModel], decimation: int, num_envs: int, nthread: int = 0):
        if not models:
            raise ValueError("MujocoRolloutBackend needs at least one model")
        if decimation < 1:
            raise ValueError(f"decimation must be >= 1, got {decimation}")
        self.models = models
        self.num_envs = num_envs
        self.decimation = decimation
        base = models[0]
        self._nq, self._nv, self._nu, self._nbody = base.nq, base.nv, base.nu, base.nbody
        nthread = nthread or (os.cpu_count() or 1)
        self._pool = rollout.Rollout(nthread=nthread)
        self._datas = [mujoco.MjData(base) for _ in range(nthread)]
        self._scratch = mujoco.MjData(base)
        self._models = np.empty(len(models), dtype=object)
        self._models[:] = models
        self._model_list = [base] * num_envs
        nstate = mujoco.mj_stateSize(base, _STATE_SPEC)
        scratch = mujoco.MjData(base)
        initial = np.empty(nstate)
        mujoco.mj_getState(base, scratch, initial, _STATE_SPEC)
        self.device = torch.device("cpu")
        self.state = np.tile(initial, (num_envs, 1))
        self._out_state = np.empty((num_envs, decimation, nstate))
        self._sensordata = np.zeros((num_envs, decimation, base.nsensordata))
        self._control = np.zeros((num_envs, decimation, self._nu + 6 * self._nbody))
        # Offsets of qpos / qvel inside a FULLPHYSICS state vector: [time, qpos, qvel, act, ...].
        self._qpos_slice = slice(1, 1 + self._nq)
        self._qvel_slice = slice(1 + self._nq, 1 + self._nq + self._nv)
        state = torch.from_numpy(self.state)
        self.qpos = state[:, self._qpos_slice]
        """(N, nq) positions (a view into the state array)."""
        self.qvel = state[:, self._qvel_slice]
        """(N, nv) velocities (a view into the state array)."""
        self.sensordata = torch.from_numpy(self._sensordata)
        """(N, decimation, nsensordata) sensors of the last call (a view of rollout's output array)."""

    @property
    def robot_models(self) -> list[mujoco.MjModel]:
        """(N,) the model variant each robot is stepped with."""
        return self._model_list

    @property
    def nthread(self) -> int:
        """Threads of the rollout pool."""
        return len(self._datas)

    def set_state(self, ids: torch.Tensor, qpos: torch.Tensor, qvel: torch.Tensor) -> None:
        """Overwrite the state of robots `ids` with qpos (K, nq), qvel (K, nv); zero time and activations."""
        ids = np.asarray(ids)
        self.state[ids] = 0.0
        self.state[ids, self._qpos_slice] = np.asarray(qpos)
        self.state[ids, self._qvel_slice] = np.asarray(qvel)

    def set_variants(self, ids: torch.Tensor, variants: torch.Tensor) -> None:
        """Let robots `ids` use model variants `variants`."""
        chosen = np.empty(self.num_envs, dtype=object)
        chosen[:] = self._model_list
        chosen[np.asarray(ids)] = self._models[np.asarray(variants)]
        self._model_list = chosen.tolist()

    def refresh_variants(self) -> None:
        """Nothing to do: `mujoco.rollout` steps the variant models themselves."""

    def forward(self, ids: torch.Tensor, ctrl: torch.Tensor) -> None:
        """Recompute the sensors of robots `ids` at their state (`mj_forward` with `ctrl`, no pushes).

        This loops over `ids` in Python: it runs for reset or placed robots only, never in `step`.
        """
        data = self._scratch
        ctrl = np.asarray(ctrl)
        for k, i in enumerate(np.asarray(ids).tolist()):
            model = self._model_list[i]
            mujoco.mj_setState(model, data, self.state[i], _STATE_SPEC)
            data.ctrl[:] = ctrl[k]
            data.xfrc_applied[:] = 0.0
            mujoco.mj_forward(model, data)
            self._sensordata[i, :] = data.sensordata

    def step(self, ctrl: torch.Tensor, xfrc: torch.Tensor) -> None:
        """Advance every robot by `decimation` physics steps (see `PhysicsBackend.step`)."""
        self._control[:, :, : self._nu] = np.asarray(ctrl)
        self._control[:, :, self._nu :] = np.asarray(xfrc).reshape(self.num_envs, self.decimation, -1)
        self._pool.rollout(
            self._model_list,
            self._datas,
            self.state,
            self._control,
            control_spec=_CONTROL_SPEC,
            skip_checks=True,
            nstep=self.decimation,
            state=self._out_state,
            sensordata=self._sensordata,
        )
        self.state[:] = self._out_state[:, -1]

    def close(self) -> None:
        """Stop the thread pool."""
        self._pool.close()


def make_backend(models: list[mujoco.MjModel], cfg: SimConfig, num_envs: int) -> PhysicsBackend:
    """The physics backend `cfg.backend` names, over the model variants `models`.

    Raises:
        ImportError: `warp` was asked for without `mujoco-warp` installed.
    """
    if cfg.backend == "warp":
        from tgmp_train.envs.warp_backend import MujocoWarpBackend

        return MujocoWarpBackend(
            models, cfg.decimation, num_envs, cfg.warp_device, cfg.warp_nconmax, cfg.warp_njmax
        )
    return MujocoRolloutBackend(models, cfg.decimation, num_envs, cfg.nthread)
