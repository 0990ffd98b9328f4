"""tgmp.Policy (the runtime's native executor and tract) against onnxruntime on the same ONNX model."""

from __future__ import annotations

import importlib.util
import json
import pathlib

import numpy as np
import onnx
import onnxruntime as ort
import pytest
import tgmp

ROOT = pathlib.Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "crates" / "tgmp-runtime" / "tests" / "make_test_policy.py"


def _load_builder():
    spec = importlib.util.spec_from_file_location("make_test_policy", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


make = _load_builder()


@pytest.fixture()
def contract() -> dict:
    """The default Kuavo 4Pro contract, as the runtime writes it."""
    return tgmp.Policy.contract_template(kp=80.0, kd=2.5, action_scale=0.25)


def _write(tmp_path: pathlib.Path, model: onnx.ModelProto, name: str = "policy.onnx") -> pathlib.Path:
    path = tmp_path / name
    onnx.save(model, path)
    return path


BUNDLED = ROOT / "assets" / "sim2sim" / "policy.onnx"


@pytest.mark.parametrize("inference", ["native", "tract"])
def test_executors_match_onnxruntime(tmp_path: pathlib.Path, contract: dict, inference: str) -> None:
    path = _write(tmp_path, make.build_policy(json.dumps(contract), seed=3, hidden=128))
    policy = tgmp.Policy.load(str(path), inference=inference)
    assert policy.executor.startswith(inference), policy.executor
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    rng = np.random.default_rng(0)
    proprio = rng.standard_normal((32, 425)).astype(np.float32)
    scan = rng.uniform(-1.0, 0.2, (32, 63)).astype(np.float32)
    expected = session.run(["action"], {"proprio": proprio, "height_scan": scan})[0]
    got = policy.run(proprio, scan)
    assert got.shape == (32, 26) and got.dtype == np.float32
    np.testing.assert_allclose(got, expected, rtol=0.0, atol=1e-5)
    # float64 inputs are rounded to float32 first, as the network's inputs are float32.
    np.testing.assert_allclose(policy.run(proprio.astype(np.float64), scan), expected, atol=1e-5)


def test_rows_are_independent_and_repeatable(tmp_path: pathlib.Path, contract: dict) -> None:
    policy = tgmp.Policy.load(str(_write(tmp_path, make.build_policy(json.dumps(contract)))))
    rng = np.random.default_rng(1)
    proprio = rng.standard_normal((5, 425)).astype(np.float32)
    scan = rng.standard_normal((5, 63)).astype(np.float32)
    batch = policy.run(proprio, scan)
    for b in range(5):
        single = policy.run(proprio[b : b + 1], scan[b : b + 1])
        assert np.array_equal(single[0], batch[b])
    assert np.array_equal(policy.run(proprio, scan), batch)


def test_contract_is_exposed(tmp_path: pathlib.Path, contract: dict) -> None:
    policy = tgmp.Policy.load(str(_write(tmp_path, make.build_policy(json.dumps(contract)))))
    assert policy.contract == contract
    assert policy.contract["joint_names"][0] == "leg_l1_joint"
    assert len(policy.contract["q0"]) == 26
    assert policy.contract["policy_dt"] == pytest.approx(0.02)


def test_models_without_a_valid_contract_are_refused(tmp_path: pathlib.Path, contract: dict) -> None:
    no_contract = _write(tmp_path, make.build_policy(None), "none.onnx")
    with pytest.raises(tgmp.PolicyError, match="tgmp.contract"):
        tgmp.Policy.load(str(no_contract))
    broken = dict(contract, q0=contract["q0"][:25])
    short = _write(tmp_path, make.build_policy(json.dumps(broken)), "short.onnx")
    with pytest.raises(tgmp.PolicyError, match="q0"):
        tgmp.Policy.load(str(short))
    garbage = tmp_path / "garbage.onnx"
    garbage.write_bytes(b"this is not an onnx model")
    with pytest.raises(tgmp.PolicyError):
        tgmp.Policy.load(str(garbage))
    with pytest.raises(tgmp.PolicyError, match="cannot read"):
        tgmp.Policy.load(str(tmp_path / "missing.onnx"))


def test_a_different_interface_is_refused(tmp_path: pathlib.Path, contract: dict) -> None:
    wide = _write(tmp_path, make.build_policy(json.dumps(contract), proprio_dim=400), "wide.onnx")
    with pytest.raises(tgmp.PolicyError):
        tgmp.Policy.load(str(wide))


def test_bad_shapes_are_value_errors(tmp_path: pathlib.Path, contract: dict) -> None:
    policy = tgmp.Policy.load(str(_write(tmp_path, make.build_policy(json.dumps(contract)))))
    with pytest.raises(ValueError, match=r"\(B, 425\)"):
        policy.run(np.zeros((2, 420), np.float32), np.zeros((2, 63), np.float32))
    with pytest.raises(ValueError, match=r"\(B, 63\)"):
        policy.run(np.zeros((2, 425), np.float32), np.zeros((2, 9, 7), np.float32))
    with pytest.raises(ValueError, match="batch"):
        policy.run(np.zeros((2, 425), np.float32), np.zeros((3, 63), np.float32))
    with pytest.raises(ValueError, match="float32 or float64"):
        policy.run(np.zeros((2, 425), np.int32), np.zeros((2, 63), np.float32))


@pytest.mark.parametrize("inference", ["native", "tract"])
def test_the_trained_cnn_policy_matches_onnxruntime(inference: str) -> None:
    """The bundled policy as training exports it: scan CNN (two convolutions, ELU, flatten, dense
    head), the shape arithmetic torch writes around it, and the 512-256-128 ELU MLP."""
    policy = tgmp.Policy.load(str(BUNDLED), inference=inference)
    assert policy.executor.startswith(inference), policy.executor
    session = ort.InferenceSession(str(BUNDLED), providers=["CPUExecutionProvider"])
    rng = np.random.default_rng(4)
    proprio = rng.uniform(-3.0, 3.0, (64, 425)).astype(np.float32)
    scan = rng.uniform(-1.5, 0.5, (64, 63)).astype(np.float32)
    expected = session.run(["action"], {"proprio": proprio, "height_scan": scan})[0]
    np.testing.assert_allclose(policy.run(proprio, scan), expected, rtol=0.0, atol=1e-5)


def test_a_graph_the_native_executor_lacks_runs_with_tract(tmp_path: pathlib.Path, contract: dict) -> None:
    model = make.build_policy(json.dumps(contract), seed=5, hidden=[64, 32])
    for node in model.graph.node:
        if node.op_type == "Tanh":
            node.op_type = "Sigmoid"
    path = _write(tmp_path, model)
    policy = tgmp.Policy.load(str(path))
    assert policy.executor.startswith("tract (native executor not used"), policy.executor
    assert "Sigmoid" in policy.executor
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    rng = np.random.default_rng(6)
    proprio = rng.standard_normal((8, 425)).astype(np.float32)
    scan = rng.standard_normal((8, 63)).astype(np.float32)
    expected = session.run(["action"], {"proprio": proprio, "height_scan": scan})[0]
    np.testing.assert_allclose(policy.run(proprio, scan), expected, rtol=0.0, atol=1e-5)


def test_an_unknown_executor_is_a_value_error(contract: dict) -> None:
    with pytest.raises(ValueError, match="native"):
        tgmp.Policy.load(str(BUNDLED), inference="cuda")
