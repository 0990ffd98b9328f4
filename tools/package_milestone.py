"""Commit-ready copy of a training run's newest checkpoint: ``models/<name>/``.

    python tools/package_milestone.py ~/.cache/tgmp/runs/walk_flat models/walk_flat [--curves PNG]

Writes ``model_<iteration>.pt.xz`` (xz-compressed; `tgmp-train --runner.resume models/<name>`,
`tgmp_train.eval.walking` and `tgmp-train export` read it as it is) and the run's
``manifest.json``, replacing an older milestone of the same name. Refuses a result over 30 MB.
"""

from __future__ import annotations

import argparse
import json
import lzma
import shutil
from pathlib import Path

from tgmp_train.runners.on_policy import latest_checkpoint

#: Largest committed milestone, bytes.
MAX_BYTES = 30 * 1024 * 1024


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("output", type=Path)
    args = parser.parse_args()
    checkpoint = latest_checkpoint(args.run_dir)
    if checkpoint is None or checkpoint.suffix != ".pt":
        raise SystemExit(f"{args.run_dir}: no model_<iteration>.pt checkpoint")
    manifest = json.loads((args.run_dir / "manifest.json").read_text())
    if manifest.get("checkpoint") != checkpoint.name:
        raise SystemExit(
            f"{args.run_dir}: manifest.json describes {manifest.get('checkpoint')}, not {checkpoint.name}"
        )
    args.output.mkdir(parents=True, exist_ok=True)
    for old in args.output.glob("model_*.pt.xz"):
        old.unlink()
    target = args.output / f"{checkpoint.name}.xz"
    with lzma.open(target, "wb", preset=9) as f:
        f.write(checkpoint.read_bytes())
    size = target.stat().st_size
    if size > MAX_BYTES:
        target.unlink()
        raise SystemExit(f"{target}: {size} bytes, over the {MAX_BYTES} byte limit")
    shutil.copyfile(args.run_dir / "manifest.json", args.output / "manifest.json")
    print(
        f"{target} ({target.stat().st_size / 1e6:.1f} MB), iteration {manifest['iteration']}, "
        f"{manifest['env_steps']} env steps, {manifest['wall_time_s'] / 3600:.2f} h"
    )


if __name__ == "__main__":
    main()
