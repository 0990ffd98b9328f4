"""Export of a trained actor to ONNX with the ``tgmp.contract`` metadata the runtime checks.

The ONNX graph has inputs ``proprio`` (B, 425) and ``height_scan`` (B, 63) and the output
``action`` (B, 26): the deterministic policy (Gaussian mean), opset 17. The metadata entry
``tgmp.CONTRACT_KEY`` holds the JSON of a :class:`tgmp.PolicyContract`, the runtime's own contract
(Rust ``tgmp_runtime::contract``): it is built, validated and read by the runtime's code, and the
runtime refuses a file whose contract is missing, malformed or different from its robot and
configuration.

:func:`verify_export` reloads the file with onnxruntime and with the runtime's own inference
(``tgmp.Policy.load``: the native executor the robot runs, and tract) and compares each with
torch on random inputs.
"""

from __future__ import annotations

import copy
import io
import json
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import onnx
import tgmp
import torch
from torch import nn

from tgmp_train.modules.actor_critic import ActorCritic
from tgmp_train.runners.protocol import PROPRIO_DIM, SCAN_DIM

#: ONNX opset of the exported graph (the runtime reads opset <= 18).
ONNX_OPSET: int = 17
#: Largest tolerated difference between torch and an ONNX backend in :func:`verify_export`.
DEFAULT_TOLERANCE: float = 1e-5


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
            proprio: (B, 425). height_scan: (B, 63).

        Returns:
            Actions, shape (B, 26).
        """
        return self.actor(proprio, height_scan)


def export_onnx(
    actor_critic: ActorCritic, contract: tgmp.PolicyContract | Mapping[str, Any], path: Path
) -> Path:
    """Writes the deployed policy to ONNX with the contract as metadata.

    Args:
        actor_critic: The trained networks (moved to the CPU copy for export; the original is kept).
        contract: The contract, or its JSON object (a checkpoint's ``policy_contract``; a version-1
            object reads with ``head_pitch`` 0). Validated first.
        path: Destination ``.onnx`` file (parent directories are created).

    Returns:
        ``path``.

    Raises:
        tgmp.ContractError: The contract is malformed or invalid (the message names the field).
        ValueError: The actor is a privileged expert's.
    """
    module = DeployedPolicy(copy.deepcopy(actor_critic).to("cpu")).eval()
    if not isinstance(contract, tgmp.PolicyContract):
        contract = tgmp.PolicyContract.from_json(json.dumps(dict(contract)))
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
    entry.key = tgmp.CONTRACT_KEY
    entry.value = contract.to_json()
    onnx.checker.check_model(model)
    path.parent.mkdir(parents=True, exist_ok=True)
    onnx.save(model, str(path))
    return path


def read_contract(path: Path) -> tgmp.PolicyContract:
    """Reads and validates the contract of an exported file.

    Args:
        path: An ``.onnx`` file.

    Returns:
        The contract.

    Raises:
        tgmp.ContractError: No ``tgmp.contract`` entry, or an invalid one.
    """
    model = onnx.load(str(path), load_external_data=False)
    for entry in model.metadata_props:
        if entry.key == tgmp.CONTRACT_KEY:
            contract = tgmp.PolicyContract.from_json(entry.value)
            contract.validate()
            return contract
    raise tgmp.ContractError(f"{path} has no `{tgmp.CONTRACT_KEY}` metadata entry")


@dataclass
class VerifyReport:
    """Largest absolute differences between torch and each ONNX backend."""

    onnxruntime: float
    """max |torch - onnxruntime| over the random inputs."""
    native: float
    """max |torch - tgmp.Policy| with the runtime's default executor (``executor``)."""
    tract: float
    """max |torch - tgmp.Policy| with ``inference="tract"``."""
    executor: str
    """What runs the file in the runtime (``tgmp.Policy.executor``)."""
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
    runtime = {name: tgmp.Policy.load(str(path), inference=name) for name in ("native", "tract")}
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
        native=worst["native"],
        tract=worst["tract"],
        executor=runtime["native"].executor,
        batches=list(batches),
    )
