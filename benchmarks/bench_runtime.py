"""Runtime latency figures: policy inference (the native executor vs tract vs onnxruntime vs
torch, batch 1) and the per-stage latency of the control tick with its heap allocations (Rust bench
``tick_latency``).

Usage:
    .venv/bin/python benchmarks/bench_runtime.py [--ticks 10000] [--layers 512,256,128]
    .venv/bin/python benchmarks/bench_runtime.py --policy assets/sim2sim/policy.onnx

The policy is a random MLP with the contract's interface (``crates/tgmp-runtime/tests/
make_test_policy.py``), by default 488 -> 512 -> 256 -> 128 -> 26 with tanh, or an exported policy
(``--policy``: torch then runs ``tgmp_train``'s actor with the file's weights). Needs the ``tgmp``
module (maturin develop) and cargo; the Rust bench builds with ``CARGO_TARGET_DIR`` if set.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import pathlib
import subprocess
import tempfile
import time

import numpy as np
import onnx
import onnxruntime as ort
import tgmp
import torch

ROOT = pathlib.Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "crates" / "tgmp-runtime" / "tests" / "make_test_policy.py"


def _builder():
    spec = importlib.util.spec_from_file_location("make_test_policy", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _stats(ns: list[int]) -> str:
    a = np.sort(np.asarray(ns, dtype=np.float64)) / 1e3
    return f"p50 {np.percentile(a, 50):8.2f} us   p99 {np.percentile(a, 99):8.2f} us   max {a[-1]:9.2f} us"


def _time(fn, runs: int) -> list[int]:
    for _ in range(100):
        fn()
    out = []
    for _ in range(runs):
        t0 = time.perf_counter_ns()
        fn()
        out.append(time.perf_counter_ns() - t0)
    return out


def _torch_mlp(model: onnx.ModelProto) -> torch.nn.Module:
    """The same MLP in torch, weights copied from the ONNX initializers."""
    weights = {t.name: onnx.numpy_helper.to_array(t) for t in model.graph.initializer}
    layers: list[torch.nn.Module] = []
    k = 0
    while f"w{k}" in weights:
        w, b = weights[f"w{k}"], weights[f"b{k}"]
        lin = torch.nn.Linear(w.shape[0], w.shape[1])
        with torch.no_grad():
            lin.weight.copy_(torch.from_numpy(w.T.copy()))
            lin.bias.copy_(torch.from_numpy(b.copy()))
        layers.append(lin)
        if f"w{k + 1}" in weights:
            layers.append(torch.nn.Tanh())
        k += 1
    return torch.nn.Sequential(*layers).eval()


def _hidden(weights: dict[str, torch.Tensor], prefix: str) -> list[int]:
    """The hidden widths of the MLP whose linear layers are ``{prefix}.<i>.weight``: the output
    width of every layer but the last."""
    layers = sorted(
        (int(name.split(".")[1]), w.shape[0])
        for name, w in weights.items()
        if name.startswith(f"{prefix}.") and name.endswith(".weight")
    )
    return [width for _, width in layers[:-1]]


def _torch_actor(model: onnx.ModelProto) -> torch.nn.Module:
    """The training code's actor (scan CNN + MLP, and the velocity estimator when the file has
    one) with the exported file's weights; the widths are read off the weights."""
    from tgmp_train.modules.actor_critic import Actor

    weights = {
        t.name.removeprefix("actor."): torch.from_numpy(onnx.numpy_helper.to_array(t).copy())
        for t in model.graph.initializer
    }
    actor = Actor(
        tgmp.PROPRIO_DIM,
        tgmp.SCAN_SHAPE,
        0,
        tgmp.NUM_ACTIONS,
        _hidden(weights, "net"),
        estimator_dims=_hidden(weights, "estimator"),
    )
    actor.load_state_dict(weights)
    return actor.eval()


def main() -> None:
    """Prints the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=10_000)
    parser.add_argument("--layers", default="512,256,128")
    parser.add_argument(
        "--policy",
        type=pathlib.Path,
        help="an exported policy (e.g. assets/sim2sim/policy.onnx) instead of the random MLP",
    )
    args = parser.parse_args()
    layers = [int(w) for w in args.layers.split(",")]
    with tempfile.TemporaryDirectory() as tmp:
        if args.policy is None:
            path = pathlib.Path(tmp) / "policy.onnx"
            contract = tgmp.Policy.contract_template(kp=80.0, kd=2.0, action_scale=0.25)
            model = _builder().build_policy(json.dumps(contract), seed=0, hidden=layers)
            onnx.save(model, path)
            widths = " -> ".join(map(str, layers))
            inputs = tgmp.PROPRIO_DIM + tgmp.SCAN_LEN
            outputs = tgmp.NUM_ACTIONS
            print(f"policy: MLP {inputs} -> {widths} -> {outputs} (tanh), batch 1, {args.ticks} runs")
        else:
            path = args.policy.resolve()
            model = onnx.load(str(path))
            print(f"policy: {path}, batch 1, {args.ticks} runs")

        rng = np.random.default_rng(0)
        proprio = rng.standard_normal((1, tgmp.PROPRIO_DIM)).astype(np.float32)
        scan = rng.standard_normal((1, tgmp.SCAN_LEN)).astype(np.float32)
        policy = tgmp.Policy.load(str(path))
        tract = tgmp.Policy.load(str(path), inference="tract")
        print(f"executor: {policy.executor}")
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = 1
        opts.inter_op_num_threads = 1
        session = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
        feeds = {"proprio": proprio, "height_scan": scan}
        expected = session.run(["action"], feeds)[0]
        np.testing.assert_allclose(policy.run(proprio, scan), expected, atol=1e-5)
        np.testing.assert_allclose(tract.run(proprio, scan), expected, atol=1e-5)
        runs = args.ticks
        native_ns = _time(lambda: policy.run(proprio, scan), runs)
        tract_ns = _time(lambda: tract.run(proprio, scan), runs)
        ort_ns = _time(lambda: session.run(None, feeds), runs)
        print(f"tgmp.Policy.run (native, via Python) {_stats(native_ns)}")
        print(f"tgmp.Policy.run (tract, via Python)  {_stats(tract_ns)}")
        print(f"onnxruntime (1 thread, via Python)   {_stats(ort_ns)}")
        torch.set_num_threads(1)
        if args.policy is None:
            net = _torch_mlp(model)
            x = (torch.from_numpy(np.concatenate([proprio, scan], axis=1)),)
        else:
            net = _torch_actor(model)
            x = (torch.from_numpy(proprio), torch.from_numpy(scan))
        with torch.no_grad():
            np.testing.assert_allclose(net(*x).numpy(), expected, atol=1e-4)
            torch_ns = _time(lambda: net(*x), runs)
        print(f"torch (1 thread, eager)              {_stats(torch_ns)}")

        env = dict(os.environ)
        bench = subprocess.run(
            [
                "cargo",
                "bench",
                "-q",
                "-p",
                "tgmp-runtime",
                "--bench",
                "tick_latency",
                "--",
                str(path),
                str(args.ticks),
            ],
            cwd=ROOT,
            env=env,
            capture_output=True,
            text=True,
            check=False,
        )
        print("--- Rust control tick (crates/tgmp-runtime/benches/tick_latency.rs, release) ---")
        print(bench.stdout.strip())
        if bench.returncode != 0:
            print(bench.stderr[-2000:])


if __name__ == "__main__":
    main()
