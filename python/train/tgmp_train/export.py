"""Export of a trained actor to ONNX with the ``tgmp.contract`` metadata the runtime checks.

The ONNX graph has inputs ``proprio`` (B, 423) and ``height_scan`` (B, 63) and the output
``action`` (B, 26): the deterministic policy (Gaussian mean), opset 17. The metadata entry
``tgmp.contract`` holds the JSON of :class:`PolicyContract`, field for field the Rust struct
``tgmp_runtime::contract::PolicyContract`` (serde ``deny_unknown_fields``): the runtime refuses a
file whose contract is missing, malformed or different from its robot and configuration.

:func:`verify_export` reloads the file with onnxruntime and, when the ``tgmp`` bindings are
installed, with the runtime's own inference (``tgmp.Policy.load``: the native executor the robot
runs, and tract) and compares each with torch on random inputs.
"""

from __future__ import annotations

import copy
import dataclasses
import io
import json
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import onnx
import torch
from torch import nn

from tgmp_train.modules.actor_critic import ActorCritic
from tgmp_train.runners.protocol import (
    HISTORY_LEN,
    NUM_ACTIONS,
    PROPRIO_DIM,
    SCAN_DIM,
    SCAN_SHAPE,
)

#: The ONNX metadata key of the contract JSON (Rust ``contract::CONTRACT_KEY``).
CONTRACT_KEY: str = "tgmp.contract"
#: The contract version written (Rust ``contract::CONTRACT_VERSION``).
CONTRACT_VERSION: int = 1
#: ONNX opset of the exported graph (the runtime reads opset <= 18).
ONNX_OPSET: int = 17
#: The actor-frame terms and sizes, in order (Rust ``contract::FRAME_TERMS``).
FRAME_TERMS: tuple[tuple[str, int], ...] = (
    ("base_ang_vel", 3),
    ("projected_gravity", 3),
    ("joint_pos", NUM_ACTIONS),
    ("joint_vel", NUM_ACTIONS),
    ("last_action", NUM_ACTIONS),
)
#: Largest tolerated difference between torch and an ONNX backend in :func:`verify_export`.
DEFAULT_TOLERANCE: float = 1e-5


class ContractError(ValueError):
    """A policy contract is malformed: names the field, index and value."""


@dataclass
class ObservationTerm:
    """One actor-frame term: ``raw * scale``, then clipped by the observation's ``clip``."""

    name: str
    """Term name (one of FRAME_TERMS, in order)."""
    size: int
    """Number of values."""
    scale: float
    """Multiplier applied to the raw value."""


@dataclass
class ObservationContract:
    """Layout of the ``proprio`` input."""

    history_len: int
    """Frames in the history, oldest first (5)."""
    frame: list[ObservationTerm]
    """The terms of one actor frame, in order."""
    command_scale: list[float]
    """Per-component scale of the command [v_x, v_y, w_z]."""
    clip: float
    """Every scaled ``proprio`` entry (frame terms and command) is clipped to [-clip, clip]."""


@dataclass
class HeightScanContract:
    """The height-scan pattern and value range."""

    nx: int
    """Points along x (9)."""
    ny: int
    """Points along y (7)."""
    resolution: float
    """Spacing of the points, m."""
    x_min: float
    """Smallest x in the yaw-aligned base frame, m."""
    y_min: float
    """Smallest y in the yaw-aligned base frame, m."""
    clip: list[float]
    """Values (surface z minus base z, m) are clipped to [clip[0], clip[1]]."""
    scale: float
    """The clipped values are multiplied by ``scale``."""


@dataclass
class PolicyContract:
    """The ``tgmp.contract`` JSON (mirror of the Rust ``PolicyContract``, fields in the same order)."""

    version: int
    """Contract version (CONTRACT_VERSION)."""
    joint_names: list[str]
    """The 26 policy joints in action order."""
    q0: list[float]
    """Default pose (26), rad."""
    action_scale: float
    """Joint targets are q0 + action_scale * action."""
    action_clip: float
    """The action is clipped to [-action_clip, action_clip] before scaling."""
    kp: list[float]
    """PD position gains the policy was trained with (26), N m/rad."""
    kd: list[float]
    """PD velocity gains the policy was trained with (26), N m s/rad."""
    policy_dt: float
    """Control period, s."""
    observation: ObservationContract
    """The observation layout, scales and clips."""
    height_scan: HeightScanContract
    """The height-scan pattern and value range."""

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> PolicyContract:
        """Builds and validates a contract from its JSON object.

        Args:
            data: The decoded JSON (unknown or missing keys are errors, as in the runtime).

        Returns:
            The validated contract.

        Raises:
            ContractError: A key is unknown or missing, or :meth:`validate` fails.
        """
        top = _fields(data, cls, "")
        obs = _fields(top["observation"], ObservationContract, "observation.")
        frame = obs["frame"]
        if not isinstance(frame, list):
            raise ContractError("contract field `observation.frame` must be a list")
        obs["frame"] = [
            ObservationTerm(**_fields(term, ObservationTerm, f"observation.frame[{i}]."))
            for i, term in enumerate(frame)
        ]
        top["observation"] = ObservationContract(**obs)
        top["height_scan"] = HeightScanContract(
            **_fields(top["height_scan"], HeightScanContract, "height_scan.")
        )
        contract = cls(**top)
        contract.validate()
        return contract

    def to_json(self) -> str:
        """The contract as compact JSON text (the metadata value)."""
        return json.dumps(asdict(self), separators=(",", ":"))

    def validate(self) -> None:
        """Checks sizes, finiteness and ranges as the runtime's ``PolicyContract::validate`` does.

        Raises:
            ContractError: The first problem, naming the field (and index) and value.
        """
        if self.version != CONTRACT_VERSION:
            raise ContractError(f"contract version {self.version}, the runtime reads {CONTRACT_VERSION}")
        for name in ("joint_names", "q0", "kp", "kd"):
            if len(getattr(self, name)) != NUM_ACTIONS:
                raise ContractError(
                    f"contract field `{name}` has {len(getattr(self, name))} entries, expected 26"
                )
        _check_all("q0", self.q0, np.isfinite, "must be finite")
        _check_all("kp", self.kp, lambda v: np.isfinite(v) and v >= 0.0, "must be >= 0")
        _check_all("kd", self.kd, lambda v: np.isfinite(v) and v >= 0.0, "must be >= 0")
        for name in ("action_scale", "action_clip", "policy_dt"):
            _check_all(name, [getattr(self, name)], _positive, "must be > 0")
        obs = self.observation
        if obs.history_len != HISTORY_LEN:
            raise ContractError(
                f"contract observation.history_len = {obs.history_len}, expected {HISTORY_LEN}"
            )
        got = [(t.name, t.size) for t in obs.frame]
        if got != list(FRAME_TERMS):
            raise ContractError(f"contract observation.frame is {got}, expected {list(FRAME_TERMS)}")
        _check_all("observation.frame.scale", [t.scale for t in obs.frame], np.isfinite, "must be finite")
        if len(obs.command_scale) != 3:
            raise ContractError(
                f"contract observation.command_scale has {len(obs.command_scale)} entries, expected 3"
            )
        _check_all("observation.command_scale", obs.command_scale, np.isfinite, "must be finite")
        _check_all("observation.clip", [obs.clip], _positive, "must be > 0")
        scan = self.height_scan
        if (scan.nx, scan.ny) != SCAN_SHAPE:
            raise ContractError(f"contract height_scan is {scan.nx} x {scan.ny}, expected {SCAN_SHAPE}")
        _check_all("height_scan.resolution", [scan.resolution], _positive, "must be > 0")
        if len(scan.clip) != 2 or not (np.isfinite(scan.clip).all() and scan.clip[0] < scan.clip[1]):
            raise ContractError(
                f"contract height_scan.clip = {scan.clip} must be finite with clip[0] < clip[1]"
            )
        _check_all("height_scan.scale", [scan.scale], _positive, "must be > 0")


def _positive(v: float) -> bool:
    return bool(np.isfinite(v) and v > 0.0)


def _check_all(name: str, values: Sequence[float], ok: Any, reason: str) -> None:
    for i, v in enumerate(values):
        if not ok(v):
            raise ContractError(f"contract field `{name}`[{i}] = {v} is invalid: {reason}")


def _fields(data: Any, cls: type, prefix: str) -> dict[str, Any]:
    """The keys of a JSON object checked against a dataclass: none unknown, none required missing."""
    if not isinstance(data, Mapping):
        raise ContractError(f"contract `{prefix.rstrip('.') or 'root'}` must be an object")
    fields = dataclasses.fields(cls)
    unknown = sorted(set(data) - {f.name for f in fields})
    if unknown:
        raise ContractError(f"contract has unknown field(s) {[prefix + k for k in unknown]}")
    required = {f.name for f in fields if f.default is dataclasses.MISSING}
    missing = sorted(required - set(data))
    if missing:
        raise ContractError(f"contract lacks field(s) {[prefix + k for k in missing]}")
    return dict(data)


class DeployedPolicy(nn.Module):
    """The exported function: ``action = actor(proprio, height_scan)`` (the Gaussian mean).

    Args:
        actor_critic: A trained actor-critic whose actor takes no privileged inputs.

    Raises:
        ValueError: The actor is a privileged expert's (it needs inputs the robot lacks).
    """

    def __init__(self, actor_critic: ActorCritic) -> None:
        super().__init__()
        if actor_critic.actor_privileged:
            raise ValueError(
                "a privileged expert's actor needs privileged observations and cannot be deployed"
            )
        self.actor = actor_critic.actor

    def forward(self, proprio: torch.Tensor, height_scan: torch.Tensor) -> torch.Tensor:
        """Actions.

        Args:
            proprio: (B, 423). height_scan: (B, 63).

        Returns:
            Actions, shape (B, 26).
        """
        return self.actor(proprio, height_scan)


def export_onnx(actor_critic: ActorCritic, contract: PolicyContract | Mapping[str, Any], path: Path) -> Path:
    """Writes the deployed policy to ONNX with the contract as metadata.

    Args:
        actor_critic: The trained networks (moved to the CPU copy for export; the original is kept).
        contract: The contract, or its JSON object (validated first).
        path: Destination ``.onnx`` file (parent directories are created).

    Returns:
        ``path``.

    Raises:
        ContractError: The contract is invalid.
        ValueError: The actor is a privileged expert's.
    """
    module = DeployedPolicy(copy.deepcopy(actor_critic).to("cpu")).eval()
    if not isinstance(contract, PolicyContract):
        contract = PolicyContract.from_dict(contract)
    contract.validate()
    example = (torch.zeros(1, PROPRIO_DIM), torch.zeros(1, SCAN_DIM))
    buffer = io.BytesIO()
    # The torch.export-based exporter needs onnxscript, which the project does not depend on; the
    # TorchScript exporter announces its deprecation with DeprecationWarnings.
    with warnings.catch_warnings(), torch.no_grad():
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.onnx.export(
            module,
            example,
            buffer,
            input_names=["proprio", "height_scan"],
            output_names=["action"],
            dynamic_axes={"proprio": {0: "batch"}, "height_scan": {0: "batch"}, "action": {0: "batch"}},
            opset_version=ONNX_OPSET,
            dynamo=False,
        )
    model = onnx.load_from_string(buffer.getvalue())
    entry = model.metadata_props.add()
    entry.key = CONTRACT_KEY
    entry.value = contract.to_json()
    onnx.checker.check_model(model)
    path.parent.mkdir(parents=True, exist_ok=True)
    onnx.save(model, str(path))
    return path


def read_contract(path: Path) -> PolicyContract:
    """Reads and validates the contract of an exported file.

    Args:
        path: An ``.onnx`` file.

    Returns:
        The contract.

    Raises:
        ContractError: No ``tgmp.contract`` entry, or an invalid one.
    """
    model = onnx.load(str(path), load_external_data=False)
    for entry in model.metadata_props:
        if entry.key == CONTRACT_KEY:
            return PolicyContract.from_dict(json.loads(entry.value))
    raise ContractError(f"{path} has no `{CONTRACT_KEY}` metadata entry")


@dataclass
class VerifyReport:
    """Largest absolute differences between torch and each ONNX backend."""

    onnxruntime: float
    """max |torch - onnxruntime| over the random inputs."""
    native: float | None
    """max |torch - tgmp.Policy| with the runtime's default executor (``executor``); None when the
    ``tgmp`` bindings lack ``Policy``."""
    tract: float | None
    """max |torch - tgmp.Policy| with ``inference="tract"``; None as for ``native``."""
    executor: str = ""
    """What runs the file in the runtime (``tgmp.Policy.executor``)."""
    runtime_skip_reason: str = ""
    """Why the runtime's inference was not compared (empty when it was)."""
    batches: list[int] = field(default_factory=list)
    """Batch sizes compared."""


def verify_export(
    actor_critic: ActorCritic,
    path: Path,
    batches: Sequence[int] = (1, 7),
    seed: int = 0,
    tolerance: float = DEFAULT_TOLERANCE,
) -> VerifyReport:
    """Compares an exported file with the torch actor on random inputs.

    Args:
        actor_critic: The networks the file was exported from.
        path: The ``.onnx`` file.
        batches: Batch sizes to try.
        seed: Seed of the random inputs.
        tolerance: Largest allowed absolute difference.

    Returns:
        The differences.

    Raises:
        AssertionError: A backend differs by more than ``tolerance``.
    """
    import onnxruntime as ort

    module = DeployedPolicy(copy.deepcopy(actor_critic).to("cpu")).eval()
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    runtime, reason = _runtime_policies(path)
    generator = torch.Generator().manual_seed(seed)
    worst = {"onnxruntime": 0.0} | dict.fromkeys(runtime, 0.0)
    for batch in batches:
        proprio = torch.randn(batch, PROPRIO_DIM, generator=generator)
        scan = 0.3 * torch.randn(batch, SCAN_DIM, generator=generator)
        with torch.no_grad():
            expected = module(proprio, scan).numpy()
        feeds = {"proprio": proprio.numpy(), "height_scan": scan.numpy()}
        outputs = {"onnxruntime": session.run(["action"], feeds)[0]}
        for name, policy in runtime.items():
            outputs[name] = np.asarray(policy.run(feeds["proprio"], feeds["height_scan"]))
        for name, got in outputs.items():
            worst[name] = max(worst[name], float(np.abs(got - expected).max()))
    for name, value in worst.items():
        if value > tolerance:
            raise AssertionError(f"{name} differs from torch by {value:.3g} > {tolerance:.1g}")
    return VerifyReport(
        onnxruntime=worst["onnxruntime"],
        native=worst.get("native"),
        tract=worst.get("tract"),
        executor=runtime["native"].executor if runtime else "",
        runtime_skip_reason=reason,
        batches=list(batches),
    )


def _runtime_policies(path: Path) -> tuple[dict[str, Any], str]:
    """``tgmp.Policy`` with the default and the tract executor, or why there is none."""
    try:
        import tgmp
    except ImportError as err:
        return {}, f"the tgmp bindings are not installed ({err})"
    if not hasattr(tgmp, "Policy"):
        return {}, "the installed tgmp bindings have no Policy class"
    return {name: tgmp.Policy.load(str(path), inference=name) for name in ("native", "tract")}, ""
