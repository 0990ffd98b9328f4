"""Writes a small ONNX MLP with the policy interface of docs/specification.md section 5, for tests.

The network is an MLP on ``[proprio, height_scan]`` with tanh hidden layers (default one layer of
64; ``--layers 512,256,128`` for the size of a real actor) and random weights (fixed seed),
inputs ``proprio`` (B, 425) and ``height_scan`` (B, 63), output ``action`` (B, 26),
opset 17, and the given contract JSON stored under the metadata key ``tgmp.contract``.

Usage:
    python make_test_policy.py --contract CONTRACT.json --out POLICY.onnx [--seed 0]
        [--layers 64] [--nan] [--proprio-dim 425] [--no-contract]
"""

from __future__ import annotations

import argparse
import pathlib

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

PROPRIO_DIM = 425
SCAN_LEN = 63
NUM_ACTIONS = 26


def build_policy(
    contract_json: str | None,
    seed: int = 0,
    hidden: int | list[int] = 64,
    nan: bool = False,
    proprio_dim: int = PROPRIO_DIM,
) -> onnx.ModelProto:
    """Builds the test MLP.

    Args:
        contract_json: The ``tgmp.contract`` metadata, or None to leave it out.
        seed: Seed of the weights.
        hidden: Width of the hidden layer, or the widths of several.
        nan: Put a NaN in the output bias, so that every action has a NaN.
        proprio_dim: Width of the ``proprio`` input (425 for a valid policy).

    Returns:
        The checked ONNX model.
    """
    rng = np.random.default_rng(seed)
    widths = [proprio_dim + SCAN_LEN, *([hidden] if isinstance(hidden, int) else hidden), NUM_ACTIONS]
    inits = []
    nodes = [helper.make_node("Concat", ["proprio", "height_scan"], ["x0"], axis=1)]
    for k, (n_in, n_out) in enumerate(zip(widths[:-1], widths[1:], strict=True)):
        w = (rng.standard_normal((n_in, n_out)) / np.sqrt(n_in)).astype(np.float32)
        b = (0.1 * rng.standard_normal(n_out)).astype(np.float32)
        last = k == len(widths) - 2
        if nan and last:
            b[0] = np.nan
        inits += [numpy_helper.from_array(w, f"w{k}"), numpy_helper.from_array(b, f"b{k}")]
        nodes.append(helper.make_node("MatMul", [f"x{k}", f"w{k}"], [f"m{k}"]))
        out = "action" if last else f"z{k}"
        nodes.append(helper.make_node("Add", [f"m{k}", f"b{k}"], [out]))
        if not last:
            nodes.append(helper.make_node("Tanh", [out], [f"x{k + 1}"]))
    graph = helper.make_graph(
        nodes,
        "tgmp_test_policy",
        [
            helper.make_tensor_value_info("proprio", TensorProto.FLOAT, ["B", proprio_dim]),
            helper.make_tensor_value_info("height_scan", TensorProto.FLOAT, ["B", SCAN_LEN]),
        ],
        [helper.make_tensor_value_info("action", TensorProto.FLOAT, ["B", NUM_ACTIONS])],
        initializer=inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    if contract_json is not None:
        helper.set_model_props(model, {"tgmp.contract": contract_json})
    onnx.checker.check_model(model)
    return model


def main() -> None:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--contract", type=pathlib.Path, required=True)
    parser.add_argument("--out", type=pathlib.Path, required=True)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--layers", default="64", help="hidden widths, comma-separated")
    parser.add_argument("--nan", action="store_true")
    parser.add_argument("--proprio-dim", type=int, default=PROPRIO_DIM)
    parser.add_argument("--no-contract", action="store_true")
    args = parser.parse_args()
    contract = None if args.no_contract else args.contract.read_text()
    layers = [int(w) for w in args.layers.split(",")]
    model = build_policy(contract, args.seed, layers, args.nan, args.proprio_dim)
    onnx.save(model, args.out)


if __name__ == "__main__":
    main()
