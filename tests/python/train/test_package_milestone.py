"""tools/package_milestone.py on a real (tiny) training run: the newest or an older checkpoint,
compressed, with a manifest that describes that checkpoint."""

from __future__ import annotations

import importlib.util
import json
import lzma
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from tgmp_train.algorithms.ppo import PPOConfig
from tgmp_train.runners.on_policy import OnPolicyRunner, PolicyConfig, RewardGroupWeights, RunnerConfig
from tgmp_train.runners.testing import LinearTrackingEnv

TOOL = Path(__file__).resolve().parents[3] / "tools" / "package_milestone.py"


def _package(*args: Path | str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, TOOL, *map(str, args)], capture_output=True, text=True)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("package")
    cfg = RunnerConfig(log_dir=root / "run", save_interval=2, progress=False, keep_checkpoints=3)
    runner = OnPolicyRunner(
        LinearTrackingEnv(num_envs=8, max_episode_length=20),
        PolicyConfig(actor_hidden_dims=(32,), critic_hidden_dims=(32,)),
        PPOConfig(num_steps_per_env=8, num_mini_batches=2, num_learning_epochs=2),
        RewardGroupWeights(),
        cfg,
    )
    runner.learn(6)
    runner.close()
    return root / "run"


def test_the_newest_checkpoint_is_packaged_with_the_runs_manifest(run_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "milestone"
    result = _package(run_dir, out)
    assert result.returncode == 0, result.stderr
    assert json.loads((out / "manifest.json").read_text()) == json.loads(
        (run_dir / "manifest.json").read_text()
    )
    with lzma.open(out / "model_6.pt.xz") as f:
        assert f.read() == (run_dir / "model_6.pt").read_bytes()


def test_an_older_checkpoint_gets_its_own_counters_and_metrics(run_dir: Path, tmp_path: Path) -> None:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    out = tmp_path / "milestone"
    out.mkdir()
    (out / "model_9.pt.xz").write_bytes(b"an older milestone of the same name")
    result = _package(run_dir, out, "--checkpoint", "model_4.pt")
    assert result.returncode == 0, result.stderr
    assert [p.name for p in out.glob("model_*.pt.xz")] == ["model_4.pt.xz"]
    manifest = json.loads((out / "manifest.json").read_text())
    state = torch.load(run_dir / "model_4.pt", map_location="cpu", weights_only=False)
    newest = json.loads((run_dir / "manifest.json").read_text())
    assert manifest["checkpoint"] == "model_4.pt" and manifest["iteration"] == 4 == state["iteration"]
    assert manifest["env_steps"] == state["env_steps"] < newest["env_steps"]
    assert manifest["wall_time_s"] == pytest.approx(state["wall_time"])
    assert manifest["config"] == newest["config"] and manifest["git_commit"] == newest["git_commit"]
    events = EventAccumulator(str(run_dir), size_guidance={"scalars": 0})
    events.Reload()
    tag = "reward/total"
    (value,) = [e.value for e in events.Scalars(tag) if e.step == state["env_steps"]]
    assert manifest["metrics"][tag] == pytest.approx(value)
    assert manifest["metrics"][tag] != newest["metrics"][tag]


def test_a_result_over_the_limit_is_refused_and_the_older_milestone_kept(
    run_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    spec = importlib.util.spec_from_file_location("package_milestone", TOOL)
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    out = tmp_path / "milestone"
    out.mkdir()
    (out / "model_9.pt.xz").write_bytes(b"an older milestone of the same name")
    (out / "manifest.json").write_text("{}")
    monkeypatch.setattr(tool, "MAX_BYTES", 100)
    monkeypatch.setattr(sys, "argv", ["package_milestone.py", str(run_dir), str(out)])
    with pytest.raises(SystemExit, match="over the 100 byte limit"):
        tool.main()
    assert sorted(p.name for p in out.iterdir()) == ["manifest.json", "model_9.pt.xz"]
    assert (out / "model_9.pt.xz").read_bytes() == b"an older milestone of the same name"


def test_a_missing_checkpoint_is_refused_naming_it(run_dir: Path, tmp_path: Path) -> None:
    result = _package(run_dir, tmp_path / "m", "--checkpoint", "model_5.pt")
    assert result.returncode != 0 and "no checkpoint model_5.pt" in result.stderr
    assert not (tmp_path / "m").exists()
