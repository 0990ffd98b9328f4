"""MuJoCo Warp physics: the N robots as the `nworld` worlds of one `mujoco_warp` model.

`MujocoWarpBackend` implements `PhysicsBackend` (see `backend.py`) with `mujoco-warp` on any warp
device: a CUDA GPU for training at scale, warp's CPU device for development and for the tests that
compare it with `MujocoRolloutBackend`. It needs the optional extra `pip install
"./python/train[warp]"` (`mujoco-warp`, `warp-lang`).

One compiled `MjModel` is put on the device once (`mjw.put_model`). The domain-randomised fields
of the model variants (mass and centre of mass of the bodies, geom friction, the position
actuators' gains) become batched model fields with one row per world: `set_variants` copies a
variant's row into the worlds that draw it, so a world is the same robot as a `mujoco.rollout` step
with that variant's model. One `step` loads the open-loop control of each physics step (PD targets
and body wrenches), calls `mjw.step` and stores the sensors, `decimation` times; on a CUDA device
the whole sequence is captured once as a CUDA graph and replayed; torch (which writes states,
controls and variant rows through zero-copy views) and warp share one CUDA stream, so their work
is ordered. `qpos`, `qvel` and `sensordata` are those zero-copy torch views of the device arrays
(float32, warp's precision): the environment's torch arithmetic reads them on the device (it
promotes what it reads to float64, see `KuavoEnv`), and nothing is copied to the host in `step`.
"""

from __future__ import annotations

import contextlib

import mujoco
import numpy as np
import torch

from tgmp_train.envs.randomization import VARIANT_FIELDS

try:
    import mujoco_warp as mjw
    import warp as wp
except ImportError as err:  # pragma: no cover - exercised only without the extra
    raise ImportError(
        'MujocoWarpBackend needs mujoco-warp and warp-lang: pip install "./python/train[warp]"'
    ) from err

# Warp logs every kernel module it compiles or loads at INFO; keep its warnings and errors.
wp.config.log_level = max(wp.config.log_level, wp.LOG_WARNING)


@wp.kernel
def _load_controls(
    ctrl_seq: wp.array3d(dtype=float),
    xfrc_seq: wp.array3d(dtype=wp.spatial_vector),
    substep: int,
    ctrl: wp.array2d(dtype=float),
    xfrc: wp.array2d(dtype=wp.spatial_vector),
):
    world, body = wp.tid()
    xfrc[world, body] = xfrc_seq[world, substep, body]
    if body == 0:
        for k in range(ctrl.shape[1]):
            ctrl[world, k] = ctrl_seq[world, substep, k]


@wp.kernel
def _track_peaks(nacon: wp.array(dtype=int), nefc: wp.array(dtype=int), peak: wp.array(dtype=int)):
    world = wp.tid()
    if world == 0:
        wp.atomic_max(peak, 0, nacon[0])
    wp.atomic_max(peak, 1, nefc[world])


@wp.kernel
def _store_sensors(sensordata: wp.array2d(dtype=float), substep: int, out: wp.array3d(dtype=float)):
    world, k = wp.tid()
    out[world, substep, k] = sensordata[world, k]


class WarpBackendError(RuntimeError):
    """The Warp simulation cannot continue (its contact or constraint buffers overflowed)."""


class MujocoWarpBackend:
    """Physics on a warp device: N worlds of one `mujoco_warp` model.

    Args:
        models: Model variants (copies of one scene that differ only in `VARIANT_FIELDS`); the
            first is put on the device, the others contribute their randomised fields.
        decimation: Physics steps per `step`.
        num_envs: N, the number of worlds.
        device: Warp device ("cpu", "cuda", "cuda:0", ...); None takes warp's default.
        nconmax: Contacts allocated per world (mujoco_warp pools them over the worlds).
        njmax: Constraint rows allocated per world.
        graph: Replay each `step` as a captured CUDA graph (ignored on the CPU device).

    Raises:
        ValueError: No models, a bad decimation or N, or variants that differ in size.
    """

    def __init__(
        self,
        models: list[mujoco.MjModel],
        decimation: int,
        num_envs: int,
        device: str | None = None,
        nconmax: int = 64,
        njmax: int = 512,
        graph: bool = True,
    ):
        if not models:
            raise ValueError("MujocoWarpBackend needs at least one model")
        if decimation < 1:
            raise ValueError(f"decimation must be >= 1, got {decimation}")
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        base = models[0]
        for k, model in enumerate(models):
            sizes = (model.nq, model.nv, model.nu, model.nbody, model.ngeom, model.nsensordata)
            if sizes != (base.nq, base.nv, base.nu, base.nbody, base.ngeom, base.nsensordata):
                raise ValueError(f"model variant {k} differs in size from variant 0")
        self.models = models
        self.num_envs = num_envs
        self.decimation = decimation
        self.warp_device = wp.get_device(device)
        """The warp device the worlds run on."""
        self.device = torch.device(wp.device_to_torch(self.warp_device))
        """The torch device of the state views (`PhysicsBackend.device`)."""
        # One stream for torch's writes and warp's launches (a graph cannot be captured on the
        # legacy default stream that torch uses unless told otherwise).
        self._torch_stream = torch.cuda.Stream(self.device) if self.warp_device.is_cuda else None
        self._nq, self._nv, self._nu, self._nbody = base.nq, base.nv, base.nu, base.nbody
        data = mujoco.MjData(base)
        mujoco.mj_forward(base, data)
        with wp.ScopedDevice(self.warp_device):
            self.model = mjw.put_model(base, batch_sizes={name: num_envs for name in VARIANT_FIELDS})
            self.data = mjw.put_data(
                base,
                data,
                nworld=num_envs,
                nconmax=nconmax,
                njmax=njmax,
            )
            # Peak contact count and constraint rows of the substeps of one `step`.
            self._peak = wp.zeros(2, dtype=int)
            self._ctrl_seq = wp.zeros((num_envs, decimation, base.nu), dtype=float)
            self._xfrc_seq = wp.zeros((num_envs, decimation, base.nbody), dtype=wp.spatial_vector)
            self._sensor_seq = wp.zeros((num_envs, decimation, max(base.nsensordata, 1)), dtype=float)
        self._view = {
            name: wp.to_torch(getattr(self.data, name))
            for name in (
                "qpos",
                "qvel",
                "time",
                "act",
                "qacc_warmstart",
                "ctrl",
                "xfrc_applied",
                "sensordata",
            )
        }
        self._ctrl_seq_t = wp.to_torch(self._ctrl_seq)
        self._xfrc_seq_t = wp.to_torch(self._xfrc_seq).reshape(num_envs, decimation, base.nbody, 6)
        self._sensor_seq_t = wp.to_torch(self._sensor_seq)[:, :, : base.nsensordata]
        self._fields = {name: wp.to_torch(getattr(self.model, name)) for name in VARIANT_FIELDS}
        self._variant_rows: dict[str, torch.Tensor] = {}
        self._variant_of = torch.zeros(num_envs, dtype=torch.int64, device=self.device)
        wp.synchronize_device(self.warp_device)
        self.refresh_variants()

        self.qpos = self._view["qpos"]
        """(N, nq) positions (a view of the device array)."""
        self.qvel = self._view["qvel"]
        """(N, nv) velocities (a view of the device array)."""
        self.sensordata = self._sensor_seq_t
        """(N, decimation, nsensordata) sensors of the last call (a view of the device array)."""
        with self._on_device():
            self.sensordata[:] = self._view["sensordata"][:, None]
        self._graph = None
        self._use_graph = graph and self.warp_device.is_cuda
        wp.synchronize_device(self.warp_device)

    def _on_device(self) -> contextlib.ExitStack:
        """The device, and on CUDA the stream shared by torch and warp, for the calls inside."""
        stack = contextlib.ExitStack()
        stack.enter_context(wp.ScopedDevice(self.warp_device))
        if self._torch_stream is not None:
            stack.enter_context(torch.cuda.stream(self._torch_stream))
            stack.enter_context(wp.ScopedStream(wp.stream_from_torch(self._torch_stream)))
        return stack

    @property
    def robot_models(self) -> list[mujoco.MjModel]:
        """(N,) the model variant each robot is stepped with."""
        return [self.models[k] for k in self._variant_of.tolist()]

    def refresh_variants(self) -> None:
        """Re-reads the randomised fields of the variant models (after they were edited in place,
        as `randomization.set_policy_gains` does) and writes them into every world."""
        with self._on_device():
            for name in VARIANT_FIELDS:
                rows = np.stack([getattr(model, name) for model in self.models])
                self._variant_rows[name] = torch.as_tensor(rows, dtype=torch.float32, device=self.device)
            self._write_variant_rows(torch.arange(self.num_envs, device=self.device))

    def set_variants(self, ids: torch.Tensor, variants: torch.Tensor) -> None:
        """Let worlds `ids` ((K,)) run with the fields of model variants `variants` ((K,))."""
        ids, variants = self._tensor(ids, torch.int64), self._tensor(variants, torch.int64)
        if variants.numel() and not (0 <= int(variants.min()) and int(variants.max()) < len(self.models)):
            raise ValueError(f"model variant ids must lie in [0, {len(self.models)}), got {variants}")
        with self._on_device():
            self._variant_of[ids] = variants
            self._write_variant_rows(ids)

    def _write_variant_rows(self, ids: torch.Tensor) -> None:
        which = self._variant_of[ids]
        for name, field in self._fields.items():
            field[ids] = self._variant_rows[name][which].reshape(field[ids].shape)

    def set_state(self, ids: torch.Tensor, qpos: torch.Tensor, qvel: torch.Tensor) -> None:
        """Overwrite the state of worlds `ids` with qpos (K, nq), qvel (K, nv); zero time,
        activations and the solver's warm start."""
        ids, qpos, qvel = self._tensor(ids, torch.int64), self._tensor(qpos), self._tensor(qvel)
        with self._on_device():
            self.qpos[ids] = qpos
            self.qvel[ids] = qvel
            for name in ("time", "act", "qacc_warmstart"):
                self._view[name][ids] = 0.0

    def forward(self, ids: torch.Tensor, ctrl: torch.Tensor) -> None:
        """Recompute the sensors of worlds `ids` at their state with controls `ctrl` ((K, nu)) and
        no wrenches (`mjw.forward` runs on every world; only the rows of `ids` are kept)."""
        ids, ctrl = self._tensor(ids, torch.int64), self._tensor(ctrl)
        with self._on_device():
            self._view["ctrl"][ids] = ctrl
            self._view["xfrc_applied"][ids] = 0.0
            mjw.forward(self.model, self.data)
            self.sensordata[ids] = self._view["sensordata"][ids][:, None]

    def step(self, ctrl: torch.Tensor, xfrc: torch.Tensor) -> None:
        """Advance every world by `decimation` physics steps (see `PhysicsBackend.step`); the
        state views then hold the new state and the sensors of every physics step.

        Raises:
            WarpBackendError: A world needed more contacts or constraint rows than allocated.
        """
        with self._on_device():
            self._ctrl_seq_t.copy_(self._tensor(ctrl).reshape(self._ctrl_seq_t.shape))
            self._xfrc_seq_t.copy_(self._tensor(xfrc).reshape(self._xfrc_seq_t.shape))
            if not self._use_graph:
                self._substeps()
            else:
                if self._graph is None:
                    with wp.ScopedCapture() as capture:
                        self._substeps()
                    self._graph = capture.graph
                wp.capture_launch(self._graph)
            self._check_overflow()

    def _tensor(self, x: torch.Tensor | np.ndarray, dtype: torch.dtype = torch.float32) -> torch.Tensor:
        """``x`` (a tensor on any device, or an array) as a tensor of ``dtype`` on the device."""
        return torch.as_tensor(x).to(self.device, dtype)

    def _substeps(self) -> None:
        n, d = self.num_envs, self.data
        self._peak.zero_()
        for i in range(self.decimation):
            wp.launch(
                _load_controls,
                dim=(n, self._nbody),
                inputs=[self._ctrl_seq, self._xfrc_seq, i],
                outputs=[d.ctrl, d.xfrc_applied],
            )
            mjw.step(self.model, d)
            wp.launch(_track_peaks, dim=n, inputs=[d.nacon, d.nefc], outputs=[self._peak])
            if d.sensordata.shape[1]:
                wp.launch(
                    _store_sensors,
                    dim=d.sensordata.shape,
                    inputs=[d.sensordata, i],
                    outputs=[self._sensor_seq],
                )

    def _check_overflow(self) -> None:
        d = self.data
        ncon, nefc = (int(v) for v in self._peak.numpy())
        if ncon > d.naconmax:
            raise WarpBackendError(
                f"{ncon} contacts over all worlds exceed the {d.naconmax} allocated: raise nconmax"
            )
        if nefc >= d.njmax:
            raise WarpBackendError(f"a world filled all njmax = {d.njmax} constraint rows: raise njmax")

    def close(self) -> None:
        """Releases the captured graph (the device arrays go with the object)."""
        self._graph = None
