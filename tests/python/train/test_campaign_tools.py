"""tools/eval_table.py on files `tgmp-train eval-walking` writes, and tools/evaluate_arms.sh against
a real background process standing in for a training run (paused while an evaluation runs,
resumed after), with a stand-in evaluation command."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from tgmp_train.eval import walking
from tgmp_train.eval.walking import COMMANDS, CommandResult, WalkingEvalConfig

TOOLS = Path(__file__).resolve().parents[3] / "tools"


def _write_eval(path: Path, monkeypatch: pytest.MonkeyPatch, backward_falls: bool = False) -> None:
    """An evaluation file written by eval-walking's own writer, with constructed figures."""
    results = {
        "forward": CommandResult(1.0, 20.0, 0.12, 0.02, 0.01, 4.1, False, 0.55, 0.38),
        "backward": CommandResult(0.75, 17.0, 0.27, 0.01, 0.0, 0.9, False, 0.5, -0.03),
        "turn_left": CommandResult(1.0, 20.0, 0.05, 0.01, 0.125, 1.0, True, 0.5, 0.05),
        "turn_right": CommandResult(0.984375, 19.9, 0.05, 0.01, 0.25, 1.0, False, 0.5, 0.05),
        "stand": CommandResult(1.0, 20.0, 0.07, 0.01, 0.0, 1.234, False, 0.42, 0.07),
    }
    if backward_falls:
        nan = math.nan
        results["backward"] = CommandResult(0.0, 3.5, nan, nan, nan, nan, False, 0.0, nan)
    assert set(results) == set(COMMANDS)
    monkeypatch.setattr(walking, "evaluate", lambda cfg: results)
    walking.execute(WalkingEvalConfig(policy=Path("model_100.pt"), output=path))


def _table(*args: Path | str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, TOOLS / "eval_table.py", *map(str, args)], capture_output=True, text=True
    )


def test_a_row_holds_the_milestone_figures_of_an_evaluation(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    _write_eval(tmp_path / "eval_t9_100.json", monkeypatch)
    _write_eval(tmp_path / "eval_t9_150.json", monkeypatch, backward_falls=True)
    out = _table(tmp_path / "eval_t9_100.json", tmp_path / "eval_t9_150.json")
    assert out.returncode == 0, out.stderr
    header, rule, first, second = out.stdout.strip().splitlines()
    assert header.startswith("| evaluation |") and rule.startswith("|---")
    assert first == "| t9_100 | 0.380, 0.020 | -0.030, 75% | 0.125, 0.250 | 1.23 m, 42% | 75.0% | no |"
    # Nobody survived the backward command: its figures are null in the file, "-" in the row.
    assert second == "| t9_150 | 0.380, 0.020 | -, 0% | 0.125, 0.250 | 1.23 m, 42% | 0.0% | no |"
    rows_only = _table("--no-header", tmp_path / "eval_t9_100.json")
    assert rows_only.stdout.strip() == first


def test_a_file_that_is_no_walking_evaluation_is_named_and_refused(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    good = tmp_path / "eval_good.json"
    _write_eval(good, monkeypatch)
    payload = json.loads(good.read_text())
    del payload["commands"]["stand"]["drift"]
    cases = {
        "eval_broken.json": ("{not json", "not a readable JSON file"),
        "eval_other.json": (json.dumps({"rows": []}), "no 'commands' object"),
        "eval_nodrift.json": (json.dumps(payload), "the 'stand' command has no number 'drift'"),
    }
    for name, (text, message) in cases.items():
        (tmp_path / name).write_text(text)
        out = _table(good, tmp_path / name)
        assert out.returncode == 2 and message in out.stderr and name in out.stderr, name
        assert out.stdout == ""


def _state(pid: int) -> str:
    """The process state letter of /proc/PID/stat (T: stopped)."""
    stat = Path(f"/proc/{pid}/stat").read_text()
    return stat[stat.rindex(")") + 2]


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads process states from /proc")
def test_the_arms_are_paused_for_each_evaluation_and_resumed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    runs, out = tmp_path / "runs", tmp_path / "evals"
    template = tmp_path / "template.json"
    _write_eval(template, monkeypatch)
    arm = subprocess.Popen(["sleep", "600"])
    try:
        for name in ("a", "b", "c"):
            (runs / name).mkdir(parents=True)
            for n in (50, 75, 100, 150):
                (runs / name / f"model_{n}.pt").write_bytes(b"")
            if name != "c":  # c: seeded with copied checkpoints, its run has written no manifest yet
                (runs / name / "manifest.json").write_text("{}")
        (runs / "a" / "pid").write_text(f"{arm.pid}\n")
        (runs / "b" / "pid").write_text("999999999\n")  # a run that is not training: nothing to pause
        fake = tmp_path / "fake-train"
        fake.write_text(
            textwrap.dedent(
                f"""\
                #!{sys.executable}
                import shutil, sys
                from pathlib import Path
                args = sys.argv[1:]
                policy, output = Path(args[args.index("--policy") + 1]), args[args.index("--output") + 1]
                stat = Path("/proc/{arm.pid}/stat").read_text()
                with open("{tmp_path / "states.txt"}", "a") as log:
                    log.write(policy.parent.name + policy.stem + " " + stat[stat.rindex(")") + 2] + "\\n")
                if policy.parent.name == "b" and policy.stem == "model_150":
                    sys.exit("refused")
                shutil.copy("{template}", output)
                """
            )
        )
        fake.chmod(0o755)
        env = dict(os.environ, TGMP_RUNS=str(runs), TGMP_TRAIN=str(fake), FROM="100", ONCE="1")
        env["PYTHON"] = sys.executable
        script = [str(TOOLS / "evaluate_arms.sh"), str(out), "a", "b", "c"]
        done = subprocess.run(script, env=env, capture_output=True, text=True, timeout=120)
        assert done.returncode == 0, done.stderr
        states = sorted((tmp_path / "states.txt").read_text().split("\n")[:-1])
        # model_50 is below FROM, model_75 no multiple of 50: only 100 and 150 of each run with a
        # manifest, and the training process was stopped (T) during every one of them.
        assert states == ["amodel_100 T", "amodel_150 T", "bmodel_100 T", "bmodel_150 T"]
        assert _state(arm.pid) != "T", "the arm must run again after the evaluations"
        assert sorted(p.name for p in out.glob("eval_*.json")) == [
            "eval_a_100.json", "eval_a_150.json", "eval_b_100.json",
        ]  # fmt: skip
        assert "evaluation of b model_150 failed" in done.stderr
        assert (out / "eval_b_150.failed").exists()
        summary = (out / "summary.md").read_text().splitlines()
        assert [line.split(" | ")[0] for line in summary] == ["| a_100", "| a_150", "| b_100"]
        # A second pass finds nothing new: the failed evaluation is not retried.
        again = subprocess.run(script, env=env, capture_output=True, text=True, timeout=120)
        assert again.returncode == 0 and len((tmp_path / "states.txt").read_text().splitlines()) == 4
    finally:
        arm.send_signal(signal.SIGCONT)
        arm.kill()
        arm.wait()
