"""ONNX export with the tgmp.contract metadata (tgmp_train.export), checked with onnxruntime and tract."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import onnx
import onnxruntime
import pytest
import tgmp
import torch
from tgmp_train.export import ONNX_OPSET, export_onnx, read_contract, verify_export
from tgmp_train.modules.actor_critic import ActorCritic
from tgmp_train.runners.on_policy import load_checkpoint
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


@pytest.mark.parametrize("version", [1, 2])
def test_a_checkpoint_from_before_the_gait_clock_exports_and_acts_as_it_did(
    tmp_path: Path, version: int
) -> None:
    """A checkpoint with 423-wide networks and a version-1 or -2 contract loads with zero clock
    columns, exports as the current contract without a clock, and the exported policy's actions
    are the old network's (onnxruntime, an independent runtime, against torch)."""
    torch.manual_seed(1)
    old_width = PROPRIO_DIM - tgmp.GAIT_CLOCK_DIM
    old = ActorCritic(old_width, SCAN_SHAPE, tgmp.PRIVILEGED_DIM, NUM_ACTIONS)
    contract = kuavo_contract()
    contract["version"] = version
    del contract["observation"]["gait_period_steps"]
    if version == 1:
        del contract["head_pitch"]
    state = {"actor_critic": old.state_dict(), "policy_contract": contract, "num_privileged_obs": 83}
    torch.save(state, tmp_path / "model_1.pt")
    loaded = load_checkpoint(tmp_path / "model_1.pt")
    assert loaded["pre_clock"]
    new = ActorCritic(PROPRIO_DIM, SCAN_SHAPE, tgmp.PRIVILEGED_DIM, NUM_ACTIONS)
    new.load_state_dict(loaded["actor_critic"])
    path = export_onnx(new, loaded["policy_contract"], tmp_path / "policy.onnx")
    exported = tgmp.Policy.load(str(path)).contract
    head = 0.0 if version == 1 else kuavo_contract()["head_pitch"]
    assert exported == kuavo_contract() | {"head_pitch": head}
    gen = np.random.default_rng(1)
    proprio = gen.standard_normal((8, PROPRIO_DIM)).astype(np.float32)
    proprio[:, old_width:] = 0.0
    scan = (0.3 * gen.standard_normal((8, 63))).astype(np.float32)
    session = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    (actions,) = session.run(None, {"proprio": proprio, "height_scan": scan})
    with torch.no_grad():
        expected = old.act_inference(torch.from_numpy(proprio[:, :old_width]), torch.from_numpy(scan)).numpy()
    np.testing.assert_allclose(actions, expected, atol=1e-5)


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
        (lambda c: c.update(version=2), "contract version 2, this runtime reads version 3"),
        (lambda c: c["observation"].update(gait_period_steps=1), "gait_period_steps"),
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
