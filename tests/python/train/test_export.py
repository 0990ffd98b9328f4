"""ONNX export with the tgmp.contract metadata (tgmp_train.export), checked with onnxruntime and tract."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import onnx
import pytest
import torch
from tgmp_train.export import (
    CONTRACT_KEY,
    ONNX_OPSET,
    ContractError,
    PolicyContract,
    export_onnx,
    read_contract,
    verify_export,
)
from tgmp_train.modules.actor_critic import ActorCritic
from tgmp_train.runners.protocol import NUM_ACTIONS, PROPRIO_DIM, SCAN_SHAPE

JOINTS = [f"leg_{s}{i}_joint" for s in "lr" for i in range(1, 7)] + [
    f"zarm_{s}{i}_joint" for s in "lr" for i in range(1, 8)
]
FRAME = [
    ("base_ang_vel", 3),
    ("projected_gravity", 3),
    ("joint_pos", 26),
    ("joint_vel", 26),
    ("last_action", 26),
]


def kuavo_contract() -> dict:
    """The runtime's default Kuavo contract (tgmp.Policy.contract_template when the bindings exist)."""
    try:
        import tgmp

        return dict(tgmp.Policy.contract_template(kp=100.0, kd=2.0, action_scale=0.25))
    except (ImportError, AttributeError):
        pass
    return {
        "version": 1,
        "joint_names": JOINTS,
        "q0": [0.0, 0.0, -0.28, 0.62, -0.34, 0.0] * 2
        + [0.0, 0.1, 0.0, -0.3, 0.0, 0.0, 0.0]
        + [0.0, -0.1, 0.0, -0.3, 0.0, 0.0, 0.0],
        "action_scale": 0.25,
        "action_clip": 100.0,
        "kp": [100.0] * 26,
        "kd": [2.0] * 26,
        "policy_dt": 0.02,
        "observation": {
            "history_len": 5,
            "frame": [{"name": n, "size": s, "scale": 1.0} for n, s in FRAME],
            "command_scale": [1.0, 1.0, 1.0],
            "clip": 100.0,
        },
        "height_scan": {
            "nx": 9,
            "ny": 7,
            "resolution": 0.1,
            "x_min": -0.1,
            "y_min": -0.3,
            "clip": [-2.0, 1.0],
            "scale": 1.0,
        },
    }


@pytest.fixture(scope="module")
def actor_critic() -> ActorCritic:
    torch.manual_seed(0)
    ac = ActorCritic(PROPRIO_DIM, SCAN_SHAPE, 5, NUM_ACTIONS)
    with torch.no_grad():  # move away from the initialisation so that every layer matters
        for p in ac.parameters():
            p.add_(0.05 * torch.randn_like(p))
    return ac


def test_export_round_trip_matches_torch(actor_critic: ActorCritic, tmp_path: Path) -> None:
    path = export_onnx(actor_critic, kuavo_contract(), tmp_path / "policy.onnx")
    model = onnx.load(str(path))
    assert [i.name for i in model.graph.input] == ["proprio", "height_scan"]
    assert [o.name for o in model.graph.output] == ["action"]
    assert max(op.version for op in model.opset_import if op.domain in ("", "ai.onnx")) == ONNX_OPSET <= 18
    report = verify_export(actor_critic, path, batches=(1, 3, 16))
    assert report.onnxruntime <= 1e-5
    if report.tract is None or report.native is None:
        pytest.skip(f"runtime comparison skipped: {report.runtime_skip_reason}")
    assert report.tract <= 1e-5 and report.native <= 1e-5
    assert report.executor.startswith("native"), report.executor


def test_tract_accepts_the_file_and_agrees_with_torch(actor_critic: ActorCritic, tmp_path: Path) -> None:
    tgmp = pytest.importorskip("tgmp", reason="the tgmp bindings are not built in this environment")
    if not hasattr(tgmp, "Policy"):
        pytest.skip("the installed tgmp bindings have no Policy class")
    path = export_onnx(actor_critic, kuavo_contract(), tmp_path / "policy.onnx")
    policy = tgmp.Policy.load(str(path))
    assert policy.contract == json.loads(PolicyContract.from_dict(kuavo_contract()).to_json())
    gen = np.random.default_rng(0)
    proprio = gen.standard_normal((4, PROPRIO_DIM)).astype(np.float32)
    scan = (0.3 * gen.standard_normal((4, 63))).astype(np.float32)
    with torch.no_grad():
        expected = actor_critic.act_inference(torch.from_numpy(proprio), torch.from_numpy(scan)).numpy()
    np.testing.assert_allclose(policy.run(proprio, scan), expected, atol=1e-5)


def test_contract_metadata_round_trips(actor_critic: ActorCritic, tmp_path: Path) -> None:
    path = export_onnx(actor_critic, kuavo_contract(), tmp_path / "policy.onnx")
    entries = {e.key: e.value for e in onnx.load(str(path)).metadata_props}
    assert json.loads(entries[CONTRACT_KEY]) == json.loads(
        PolicyContract.from_dict(kuavo_contract()).to_json()
    )
    assert read_contract(path) == PolicyContract.from_dict(kuavo_contract())


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda c: c.update(extra=1), r"unknown field\(s\) \['extra'\]"),
        (lambda c: c.pop("kd"), r"lacks field\(s\) \['kd'\]"),
        (lambda c: c["q0"].pop(), "`q0` has 25 entries"),
        (lambda c: c["kp"].__setitem__(5, float("nan")), r"`kp`\[5\] = nan"),
        (lambda c: c["observation"]["frame"].reverse(), "observation.frame is"),
        (lambda c: c["height_scan"].update(nx=11), "height_scan is 11 x 7"),
        (lambda c: c["observation"]["frame"][0].update(bias=0.0), r"observation.frame\[0\].bias"),
    ],
)
def test_bad_contracts_are_refused(actor_critic: ActorCritic, tmp_path: Path, edit, message: str) -> None:
    contract = copy.deepcopy(kuavo_contract())
    edit(contract)
    with pytest.raises(ContractError, match=message):
        export_onnx(actor_critic, contract, tmp_path / "bad.onnx")
    assert not (tmp_path / "bad.onnx").exists()


def test_privileged_experts_cannot_be_exported(tmp_path: Path) -> None:
    ac = ActorCritic(PROPRIO_DIM, SCAN_SHAPE, 5, NUM_ACTIONS, actor_privileged=True)
    with pytest.raises(ValueError, match="privileged"):
        export_onnx(ac, kuavo_contract(), tmp_path / "expert.onnx")


def test_file_without_contract_is_refused(actor_critic: ActorCritic, tmp_path: Path) -> None:
    path = export_onnx(actor_critic, kuavo_contract(), tmp_path / "policy.onnx")
    model = onnx.load(str(path))
    del model.metadata_props[:]
    onnx.save(model, str(tmp_path / "bare.onnx"))
    with pytest.raises(ContractError, match="no `tgmp.contract`"):
        read_contract(tmp_path / "bare.onnx")
