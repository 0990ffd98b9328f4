"""ONNX export with the tgmp.contract metadata (tgmp_train.export), checked with onnxruntime and tract."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import onnx
import pytest
import tgmp
import torch
from tgmp_train.export import ONNX_OPSET, export_onnx, read_contract, verify_export
from tgmp_train.modules.actor_critic import ActorCritic
from tgmp_train.runners.protocol import NUM_ACTIONS, PROPRIO_DIM, SCAN_SHAPE


def kuavo_contract() -> dict:
    """The runtime's default Kuavo contract (JSON object)."""
    return dict(tgmp.Policy.contract_template(kp=100.0, kd=2.0, action_scale=0.25))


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
    assert report.tract <= 1e-5 and report.native <= 1e-5
    assert report.executor.startswith("native"), report.executor


def test_tract_accepts_the_file_and_agrees_with_torch(actor_critic: ActorCritic, tmp_path: Path) -> None:
    path = export_onnx(actor_critic, kuavo_contract(), tmp_path / "policy.onnx")
    policy = tgmp.Policy.load(str(path))
    assert policy.contract == kuavo_contract()
    gen = np.random.default_rng(0)
    proprio = gen.standard_normal((4, PROPRIO_DIM)).astype(np.float32)
    scan = (0.3 * gen.standard_normal((4, 63))).astype(np.float32)
    with torch.no_grad():
        expected = actor_critic.act_inference(torch.from_numpy(proprio), torch.from_numpy(scan)).numpy()
    np.testing.assert_allclose(policy.run(proprio, scan), expected, atol=1e-5)


def test_contract_metadata_round_trips(actor_critic: ActorCritic, tmp_path: Path) -> None:
    path = export_onnx(actor_critic, kuavo_contract(), tmp_path / "policy.onnx")
    entries = {e.key: e.value for e in onnx.load(str(path)).metadata_props}
    assert json.loads(entries[tgmp.CONTRACT_KEY]) == kuavo_contract()
    assert read_contract(path) == tgmp.PolicyContract.from_json(json.dumps(kuavo_contract()))


def test_a_version_1_checkpoint_contract_exports_as_version_2_with_the_head_at_zero(
    actor_critic: ActorCritic, tmp_path: Path
) -> None:
    v1 = kuavo_contract()
    v1["version"] = 1
    del v1["head_pitch"]
    path = export_onnx(actor_critic, v1, tmp_path / "policy.onnx")
    contract = tgmp.Policy.load(str(path)).contract
    assert contract == kuavo_contract() | {"head_pitch": 0.0}


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda c: c.update(extra=1), "unknown field `extra`"),
        (lambda c: c.pop("kd"), "missing field `kd`"),
        (lambda c: c["q0"].pop(), "`q0` has 25 entries"),
        (lambda c: c["kp"].__setitem__(5, -1.0), r"`kp`\[5\] = -1 is invalid"),
        (lambda c: c["observation"]["frame"].reverse(), "observation term 0 is `last_action`"),
        (lambda c: c["height_scan"].update(nx=11), "`height_scan.nx` has 11 entries"),
        (lambda c: c["observation"]["frame"][0].update(bias=0.0), "unknown field `bias`"),
        (lambda c: c.update(version=3), "contract version 3"),
    ],
)
def test_bad_contracts_are_refused(actor_critic: ActorCritic, tmp_path: Path, edit, message: str) -> None:
    contract = copy.deepcopy(kuavo_contract())
    edit(contract)
    with pytest.raises(tgmp.ContractError, match=message):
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
    with pytest.raises(tgmp.ContractError, match="no `tgmp.contract`"):
        read_contract(tmp_path / "bare.onnx")
