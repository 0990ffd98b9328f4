"""The policies an evaluation runs: an exported ONNX file or a training checkpoint, behind one call.

Every policy is a :class:`PolicyFn`: ``actions = policy(proprio, height_scan)`` on batched torch tensors,
the deterministic action that deployment would send. ONNX files run through the runtime's own inference
(``tgmp.Policy``, tract) by default, or through onnxruntime; checkpoints written by
``tgmp_train.runners.on_policy.OnPolicyRunner.save`` run the actor mean in torch.

A privileged expert's checkpoint (its actor also reads the privileged observations, which a robot
does not have) loads only when asked for (``privileged=True``), as a :class:`PrivilegedPolicy`:
``actions = policy(proprio, height_scan, privileged)``, for the experts' own evaluation and for
diagnostics, never for deployment.
"""

from __future__ import annotations

import lzma
import pickle
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, Literal, Protocol

import numpy as np
import torch

from tgmp_train.eval.errors import PolicySourceError
from tgmp_train.runners.protocol import NUM_ACTIONS

OnnxBackend = Literal["tract", "onnxruntime"]


class PolicyFn(Protocol):
    """A deterministic policy on batches."""

    def __call__(self, proprio: torch.Tensor, height_scan: torch.Tensor) -> torch.Tensor:
        """Actions for a batch of observations.

        Args:
            proprio: ``[O_t, c_t, g_t]``, shape (B, 425), float32.
            height_scan: Flattened 9 x 7 scan, shape (B, 63), float32.

        Returns:
            Actions, shape (B, 26), float32, on the device of ``proprio``.
        """
        ...


class _NumpyPolicy:
    """A numpy function ``(proprio (B, 425), height_scan (B, 63)) -> (B, 26)`` as a :class:`PolicyFn`."""

    def __init__(self, run: Callable[[np.ndarray, np.ndarray], Any]) -> None:
        self._run = run

    def __call__(self, proprio: torch.Tensor, height_scan: torch.Tensor) -> torch.Tensor:
        p = np.ascontiguousarray(proprio.detach().cpu().numpy(), dtype=np.float32)
        h = np.ascontiguousarray(height_scan.detach().cpu().numpy(), dtype=np.float32)
        actions = np.asarray(self._run(p, h), dtype=np.float32)
        if actions.shape != (p.shape[0], NUM_ACTIONS):
            raise PolicySourceError(f"the policy returned shape {actions.shape}, expected ({p.shape[0]}, 26)")
        return torch.from_numpy(actions).to(proprio.device)


def _onnx_policy(path: Path, backend: OnnxBackend) -> PolicyFn:
    if backend == "tract":
        try:
            import tgmp
        except ImportError as err:
            raise PolicySourceError(
                f"{path}: the tract backend needs the `tgmp` bindings (maturin develop -m "
                "crates/tgmp-py/Cargo.toml); or choose the onnxruntime backend"
            ) from err
        try:
            policy = tgmp.Policy.load(str(path))
        except tgmp.TgmpError as err:
            raise PolicySourceError(f"{path}: the runtime refuses the policy: {err}") from err
        return _NumpyPolicy(policy.run)
    if backend == "onnxruntime":
        try:
            import onnxruntime as ort
        except ImportError as err:
            raise PolicySourceError(
                f"{path}: the onnxruntime backend needs the `onnxruntime` package"
            ) from err
        session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
        names = {i.name for i in session.get_inputs()}
        if names != {"proprio", "height_scan"}:
            raise PolicySourceError(
                f"{path}: inputs are {sorted(names)}, expected ['height_scan', 'proprio']"
            )

        def run(proprio: np.ndarray, height_scan: np.ndarray) -> np.ndarray:
            return session.run(["action"], {"proprio": proprio, "height_scan": height_scan})[0]

        return _NumpyPolicy(run)
    raise PolicySourceError(f"unknown ONNX backend {backend!r}; choose 'tract' or 'onnxruntime'")


class _TorchPolicy:
    def __init__(self, actor: torch.nn.Module) -> None:
        self._actor = actor

    @torch.no_grad()
    def __call__(self, proprio: torch.Tensor, height_scan: torch.Tensor) -> torch.Tensor:
        return self._actor(proprio, height_scan)


class PrivilegedPolicy:
    """A privileged expert's actor mean (`ActorCritic.act_inference`, its privileged normaliser
    included) on batches: not deployable, the robot lacks its privileged inputs."""

    def __init__(self, actor_critic: torch.nn.Module) -> None:
        self._actor_critic = actor_critic

    @torch.no_grad()
    def __call__(
        self, proprio: torch.Tensor, height_scan: torch.Tensor, privileged: torch.Tensor
    ) -> torch.Tensor:
        """Actions.

        Args:
            proprio: (B, 425). height_scan: (B, 63). privileged: (B, P), as the environment's
                ``Observations.privileged`` (SI units).

        Returns:
            Actions, shape (B, 26).
        """
        return self._actor_critic.act_inference(proprio, height_scan, privileged)


def _checkpoint_policy(path: Path, device: str, privileged: bool) -> PolicyFn | PrivilegedPolicy:
    from tgmp_train.modules.actor_critic import ActorCritic
    from tgmp_train.runners.on_policy import load_checkpoint

    try:
        # weights_only: tensors, containers and plain values only, so a checkpoint cannot run code.
        state = load_checkpoint(path, device)
    except (OSError, RuntimeError, EOFError, pickle.UnpicklingError, lzma.LZMAError) as err:
        raise PolicySourceError(f"{path}: not a readable torch checkpoint ({err})") from err
    if not isinstance(state, Mapping) or "actor_critic" not in state or "num_privileged_obs" not in state:
        raise PolicySourceError(f"{path}: not a checkpoint of OnPolicyRunner.save (no 'actor_critic' entry)")
    expert = bool(state.get("actor_privileged", False))
    if expert and not privileged:
        raise PolicySourceError(
            f"{path}: a privileged expert's actor needs privileged observations; evaluate deployable "
            "policies (or load it as a privileged expert: privileged=True, eval-walking --privileged)"
        )
    try:
        model = ActorCritic.from_weights(state["actor_critic"], int(state["num_privileged_obs"]), expert)
    except RuntimeError as err:
        raise PolicySourceError(f"{path}: the checkpoint does not fit the actor-critic ({err})") from err
    if expert:
        return PrivilegedPolicy(model.to(device).eval())
    return _TorchPolicy(model.actor.to(device).eval())


def load_policy(
    path: str | Path, backend: OnnxBackend = "tract", device: str = "cpu", privileged: bool = False
) -> PolicyFn | PrivilegedPolicy:
    """Loads a policy for evaluation.

    Args:
        path: An exported ``.onnx`` file, or a ``.pt`` (or xz-compressed ``.pt.xz``) checkpoint of
            the training runner.
        backend: ONNX inference: ``"tract"`` (the runtime's, via ``tgmp.Policy``) or ``"onnxruntime"``.
        device: Torch device of a checkpoint's actor.
        privileged: Also accept a privileged expert's checkpoint (returned as a
            :class:`PrivilegedPolicy`); deployable policies load as without it.

    Returns:
        The policy.

    Raises:
        PolicySourceError: Missing file, unknown suffix, unavailable backend, or a file the backend refuses.
    """
    file = Path(path)
    if not file.is_file():
        raise PolicySourceError(f"{file}: no such file")
    if file.suffix == ".onnx":
        return _onnx_policy(file, backend)
    if file.suffix == ".pt" or file.name.endswith(".pt.xz"):
        return _checkpoint_policy(file, device, privileged)
    raise PolicySourceError(f"{file}: unknown policy type {file.suffix!r}; expected .onnx, .pt or .pt.xz")
