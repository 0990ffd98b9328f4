"""The walking milestone's figures of `tgmp-train eval-walking` results, one Markdown table row each.

    python tools/eval_table.py docs/walk_flat/eval_walk_flat_t9_*.json

Columns: forward (mean v_x on 0.5 m/s, mean |v_y|), backward (mean v_x on -0.3 m/s, share up for
20 s), the turns' mean |w_z - cmd| (left, right), the stand's drift in 10 s and single-support
share, the lowest share up over the commands, and whether every command passed. A row is named
by its file (``eval_`` and ``.json`` dropped); a figure of a command no trial survived (null in
the file) is shown as "-". The commands and their figures are the evaluation's own
(`tgmp_train.eval.walking`), so this runs in the environment tgmp-train is installed in.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

from tgmp_train.eval.walking import COMMANDS, CommandResult

HEADER = (
    f"| evaluation | forward {COMMANDS['forward'][0]:g}: v_x, abs(v_y) "
    f"| backward {COMMANDS['backward'][0]:g}: v_x, up | turns: abs(w_z - cmd) left, right "
    "| stand: drift, single support | lowest up | passed |\n|---|---|---|---|---|---|---|"
)
#: Every figure eval-walking writes per command.
FIELDS = tuple(field.name for field in dataclasses.fields(CommandResult))


class EvalFileError(ValueError):
    """A file that is not a walking evaluation of `tgmp-train eval-walking`."""


def row(path: Path) -> str:
    """The table row of the evaluation in `path`.

    Raises:
        EvalFileError: Unreadable, not JSON, or without a command or field the row needs.
    """
    try:
        result = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise EvalFileError(f"{path}: not a readable JSON file ({err})") from err
    commands = result.get("commands") if isinstance(result, dict) else None
    if not isinstance(commands, dict):
        raise EvalFileError(f"{path}: no 'commands' object: not a walking evaluation")
    for name in COMMANDS:
        entry = commands.get(name)
        if not isinstance(entry, dict):
            raise EvalFileError(f"{path}: no results for the {name!r} command")
        for field in FIELDS:
            value = entry.get(field, "missing")
            if not (isinstance(value, (int, float)) or (value is None and field != "survival")):
                raise EvalFileError(f"{path}: the {name!r} command has no number {field!r}")
    fwd, bwd, stand = commands["forward"], commands["backward"], commands["stand"]
    left, right = commands["turn_left"], commands["turn_right"]
    label = path.name.removeprefix("eval_").removesuffix(".json")
    lowest = min(commands[name]["survival"] for name in COMMANDS)
    return (
        f"| {label} | {_fig(fwd['lin_vel_x'])}, {_fig(fwd['lin_vel_y'])} "
        f"| {_fig(bwd['lin_vel_x'])}, {bwd['survival']:.0%} "
        f"| {_fig(left['yaw_rate_error'])}, {_fig(right['yaw_rate_error'])} "
        f"| {_fig(stand['drift'], '.2f')} m, {_fig(stand['single_support'], '.0%')} | {lowest:.1%} "
        f"| {'yes' if result.get('passed') is True else 'no'} |"
    )


def _fig(value: float | None, spec: str = ".3f") -> str:
    return "-" if value is None else format(value, spec)


def main(argv: list[str] | None = None) -> int:
    """Prints the rows; 2 when a file is not a walking evaluation (its name and why on stderr)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("results", nargs="+", type=Path, help="eval-walking JSON files")
    parser.add_argument("--no-header", action="store_true", help="rows only")
    args = parser.parse_args(argv)
    try:
        rows = [row(path) for path in args.results]
    except EvalFileError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    if not args.no_header:
        print(HEADER)
    print("\n".join(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
