"""Commit-ready copy of a training run's checkpoint: ``models/<name>/``.

    python tools/package_milestone.py ~/.cache/tgmp/runs/walk_flat models/walk_flat [--checkpoint NAME]

Writes ``model_<iteration>.pt.xz`` (xz-compressed; `tgmp-train --runner.resume models/<name>`,
`tgmp_train.eval.walking` and `tgmp-train export` read it as it is) and its ``manifest.json``,
replacing an older milestone of the same name. Refuses a result over 30 MB, leaving an older
milestone in place.

The run's ``manifest.json`` describes its newest checkpoint. An older one (``--checkpoint``, when
evaluation picked it) gets the run's manifest with its own counters (iteration, env steps, wall
time, read from the checkpoint) and its own metrics (the run's TensorBoard scalars at its env
step).
"""

from __future__ import annotations

import argparse
import json
import lzma
import math
from pathlib import Path

from tgmp_train.runners.curves import read_scalars
from tgmp_train.runners.on_policy import latest_checkpoint, load_checkpoint

#: Largest committed milestone, bytes.
MAX_BYTES = 30 * 1024 * 1024


def checkpoint_manifest(run_dir: Path, checkpoint: Path) -> dict:
    """The manifest of `checkpoint` in `run_dir` (see the module docstring)."""
    manifest = json.loads((run_dir / "manifest.json").read_text())
    if manifest.get("checkpoint") == checkpoint.name:
        return manifest
    state = load_checkpoint(checkpoint)
    step = int(state["env_steps"])
    metrics = {}
    for tag, (steps, values) in read_scalars(run_dir).items():
        at_step = values[steps == step]
        if at_step.size and math.isfinite(at_step[-1]):
            metrics[tag] = float(at_step[-1])
    if not metrics:
        raise SystemExit(f"{run_dir}: no TensorBoard scalars at env step {step} of {checkpoint.name}")
    manifest.update(
        checkpoint=checkpoint.name,
        iteration=int(state["iteration"]),
        env_steps=step,
        wall_time_s=float(state["wall_time"]),
        metrics=metrics,
    )
    return manifest


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("output", type=Path)
    parser.add_argument("--checkpoint", help="a model_<iteration>.pt of the run (default: its newest)")
    args = parser.parse_args()
    checkpoint = args.run_dir / args.checkpoint if args.checkpoint else latest_checkpoint(args.run_dir)
    if checkpoint is None or checkpoint.suffix != ".pt" or not checkpoint.is_file():
        raise SystemExit(f"{args.run_dir}: no checkpoint {args.checkpoint or 'model_<iteration>.pt'}")
    manifest = checkpoint_manifest(args.run_dir, checkpoint)
    args.output.mkdir(parents=True, exist_ok=True)
    target = args.output / f"{checkpoint.name}.xz"
    partial = target.with_name(target.name + ".part")
    with lzma.open(partial, "wb", preset=9) as f:
        f.write(checkpoint.read_bytes())
    size = partial.stat().st_size
    if size > MAX_BYTES:
        partial.unlink()
        raise SystemExit(
            f"{target}: {size} bytes, over the {MAX_BYTES} byte limit; {args.output} left as it was"
        )
    for old in args.output.glob("model_*.pt.xz"):
        old.unlink()
    partial.replace(target)
    (args.output / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
    print(
        f"{target} ({target.stat().st_size / 1e6:.1f} MB), iteration {manifest['iteration']}, "
        f"{manifest['env_steps']} env steps, {manifest['wall_time_s'] / 3600:.2f} h"
    )


if __name__ == "__main__":
    main()
