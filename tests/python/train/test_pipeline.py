"""`tgmp-train pipeline`: every stage on real outputs, skipped when done, resumed after a kill,
rerun (with the old outputs kept) when its config changes; config errors name the problem."""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import onnxruntime as ort
import pytest
import torch
from tgmp_train import pipeline
from tgmp_train.modules.actor_critic import ActorCritic
from tgmp_train.runners.on_policy import load_checkpoint
from tgmp_train.runners.protocol import NUM_ACTIONS, PROPRIO_DIM, SCAN_SHAPE

REPO = Path(__file__).resolve().parents[3]
WALK = REPO / "assets" / "motions" / "cmu_131_01_start_walk_stop_scaled_m.bvh"
BASELINE = REPO / "models" / "walk_flat_c"

#: A few iterations per stage. The collection's robots never fall (every termination off), so
#: each of its episodes is long enough to hold out 16-step windows for the prior.
TINY = f"""
name = "tiny"
terrains = ["flat"]
methods = ["ours", "amp", "baseline-rl"]
motions = ["{WALK}"]
retarget = {{ config = {{ fps = 25.0 }} }}

[expert]
env = {{ num_envs = 4 }}
ppo = {{ num_steps_per_env = 8, num_mini_batches = 2, num_learning_epochs = 1 }}
runner = {{ max_iterations = 2, save_interval = 1, progress = false, tensorboard = false }}

[collect]
steps = 80
env = {{ num_envs = 2, termination = {{ non_foot_contact = false, min_base_height = 0.0, max_tilt = 4.0, \
joint_limit_margin = 10.0, max_joint_acc = 1e9 }} }}

[prior]
iterations = 10
batch_size = 16
eval_every = 10
eval_windows = 32
checkpoint_every = 10
holdout_blocks = 1
holdout_fraction = 0.4
progress = false

[policy]
env = {{ num_envs = 4 }}
ppo = {{ num_steps_per_env = 8, num_mini_batches = 2, num_learning_epochs = 1 }}
runner = {{ max_iterations = 2, save_interval = 1, progress = false, tensorboard = false }}

[evaluation]
trials = 1
record_trials = 1
num_envs = 8
progress = false
"""


def _write(tmp_path: Path, text: str = TINY, name: str = "tiny.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _run(config: Path, out: Path, stop_after: str | None = None) -> dict[str, str]:
    cfg = pipeline.load_pipeline_config(config)
    return {r.name: r.status for r in pipeline.Pipeline(cfg, out).run(stop_after)}


@pytest.fixture(scope="module")
def finished(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, dict[str, str]]:
    """The tiny pipeline run once to its report."""
    tmp = tmp_path_factory.mktemp("pipeline")
    config = _write(tmp)
    out = tmp / "out"
    return config, out, _run(config, out)


def test_every_stage_runs_in_order_on_the_previous_stages_outputs(finished) -> None:
    config, out, statuses = finished
    assert list(statuses) == [
        "motions",
        "expert/flat",
        "dataset/flat",
        "prior",
        "policy/ours",
        "policy/amp",
        "policy/baseline-rl",
        "export/ours",
        "export/amp",
        "export/baseline-rl",
        "evaluation",
    ]
    assert set(statuses.values()) == {"ran"}
    ours = load_checkpoint(out / "policy" / "ours" / "model_2.pt")
    manifest = json.loads((out / "policy" / "ours" / "manifest.json").read_text())
    assert manifest["config"]["prior"] == str(out / "prior" / "model_10.pt")
    assert manifest["config"]["env"]["terrain"]["kinds"] == ["flat"]
    assert "discriminator" in ours
    amp = json.loads((out / "policy" / "amp" / "manifest.json").read_text())
    assert amp["config"]["datasets"] == [str(out / "dataset" / "flat" / "flat.mcap")]
    stage = json.loads((out / "dataset" / "flat" / "stage.json").read_text())
    assert stage["status"] == "done"
    assert stage["key"]["inputs"] == {
        "<output>/expert/flat/model_2.pt": pipeline.file_hash(out / "expert" / "flat" / "model_2.pt")
    }
    held_out = json.loads((out / "prior" / "held_out.json").read_text())
    assert np.isfinite(held_out["q_rmse"])


def test_the_exports_run_in_onnxruntime_and_the_report_has_every_method(finished) -> None:
    _, out, _ = finished
    for method in ("ours", "amp", "baseline-rl"):
        session = ort.InferenceSession(str(out / "export" / method / f"{method}.onnx"))
        feeds = {
            i.name: np.zeros([d if isinstance(d, int) else 1 for d in i.shape], np.float32)
            for i in session.get_inputs()
        }
        (action,) = session.run(None, feeds)
        assert action.shape == (1, NUM_ACTIONS) and np.all(np.isfinite(action))
        manifest = json.loads((out / "export" / method / f"{method}.json").read_text())
        assert manifest["method"] == method and manifest["env_steps"] == 2 * 8 * 4
    results = json.loads((out / "evaluation" / "results.json").read_text())
    assert {"Ours", "AMP", "Baseline RL"} <= set(json.dumps(results).split('"'))
    assert (out / "evaluation" / "report.md").is_file()


def test_a_second_run_skips_every_stage_and_rewrites_nothing(finished) -> None:
    config, out, _ = finished
    mtimes = {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file() and p.name != "summary.json"}
    statuses = _run(config, out)
    assert set(statuses.values()) == {"skipped"}
    assert {p: p.stat().st_mtime_ns for p in mtimes} == mtimes


def test_a_changed_stage_config_reruns_it_and_what_follows_and_keeps_the_old_outputs(
    finished, tmp_path
) -> None:
    out = tmp_path / "moved"
    shutil.copytree(finished[1], out)
    changed = _write(
        tmp_path,
        TINY.replace("iterations = 10\n", "iterations = 12\n").replace(
            "checkpoint_every = 10", "checkpoint_every = 12"
        ),
    )
    statuses = _run(changed, out)
    unaffected = [
        "motions",
        "expert/flat",
        "dataset/flat",
        "policy/amp",
        "policy/baseline-rl",
        "export/amp",
        "export/baseline-rl",
    ]
    assert [n for n, s in statuses.items() if s == "skipped"] == unaffected
    assert all(s == "ran" for n, s in statuses.items() if n not in unaffected)
    assert (out / "prior.superseded-1" / "model_10.pt").is_file()
    assert (out / "prior" / "model_12.pt").is_file()
    manifest = json.loads((out / "policy" / "ours" / "manifest.json").read_text())
    assert manifest["config"]["prior"] == str(out / "prior" / "model_12.pt")
    assert (out / "policy" / "ours.superseded-1" / "model_2.pt").is_file()


def test_a_run_killed_inside_a_training_stage_resumes_from_its_checkpoint(tmp_path: Path) -> None:
    slow = TINY.replace('methods = ["ours", "amp", "baseline-rl"]', 'methods = ["baseline-rl"]')
    head, policy = slow.split("[policy]")
    policy = policy.replace("max_iterations = 2", "max_iterations = 400")
    config = _write(tmp_path, head + "[policy]" + policy)
    out = tmp_path / "out"
    run_dir = out / "policy" / "baseline-rl"
    command = [
        sys.executable,
        "-m",
        "tgmp_train.cli",
        "pipeline",
        "--config",
        str(config),
        "--output-dir",
        str(out),
    ]

    def saved() -> list[int]:
        return [int(p.stem.removeprefix("model_")) for p in run_dir.glob("model_*.pt")]

    # The runner keeps its newest three checkpoints (one per iteration here), so the test waits
    # for any of them past the third iteration rather than for one that is soon pruned.
    proc = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 600
        while max(saved(), default=0) < 3:
            assert proc.poll() is None, "the pipeline ended before its policy stage checkpointed"
            assert time.monotonic() < deadline, "no policy checkpoint within 10 minutes"
            time.sleep(0.02)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    stage = json.loads((run_dir / "stage.json").read_text())
    assert stage["status"] == "running"
    assert max(saved()) < 400
    statuses = _run(config, out, stop_after="policy")
    assert statuses["policy/baseline-rl"] == "resumed"
    assert all(s == "skipped" for n, s in statuses.items() if n != "policy/baseline-rl")
    manifest = json.loads((run_dir / "manifest.json").read_text())
    assert manifest["iteration"] == 400 and manifest["env_steps"] == 400 * 8 * 4
    assert "export/baseline-rl" not in statuses


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda t: t.replace('terrains = ["flat"]', 'terrains = ["moon"]'), "unknown terrain 'moon'"),
        (lambda t: t.replace(str(WALK), "/no/such/walk.bvh"), "motion file /no/such/walk.bvh does not exist"),
        (
            lambda t: t.replace("steps = 80", "steps = 80\nterrain = 'flat'"),
            "[collect]: ['terrain'] are set by the pipeline",
        ),
        (
            lambda t: t.replace(
                "progress = false\n\n[policy]", "progress = false\nrun_dir = 'x'\n\n[policy]"
            ),
            "sets run_dir",
        ),
        (lambda t: t.replace("batch_size = 16", "batch_sise = 16"), "unknown key(s) ['batch_sise']"),
        (lambda t: t.replace('name = "tiny"', 'name = "tiny"\nmotion = []'), "unknown key(s) ['motion']"),
        (lambda t: t + "\n[[", "not valid TOML"),
    ],
)
def test_a_bad_config_is_refused_with_the_problem_named(tmp_path: Path, edit, message: str) -> None:
    with pytest.raises(pipeline.PipelineConfigError, match=None) as err:
        pipeline.load_pipeline_config(_write(tmp_path, edit(TINY)))
    assert message in str(err.value)


def test_stop_after_must_name_a_stage_or_a_group(tmp_path: Path) -> None:
    cfg = pipeline.load_pipeline_config(_write(tmp_path))
    with pytest.raises(pipeline.PipelineConfigError, match="no such stage or group"):
        pipeline.Pipeline(cfg, tmp_path / "out").run("priors")


def test_the_shipped_configs_load_and_name_the_papers_terrains(tmp_path: Path) -> None:
    paper = pipeline.load_pipeline_config(pipeline.resolve_config_path("paper"))
    assert len(paper.terrains) == 8 and len(paper.methods) == 6
    small = pipeline.load_pipeline_config(
        REPO / "python" / "train" / "tgmp_train" / "pipelines" / "small.toml"
    )
    assert small.init_from == BASELINE.resolve() and "stairs_up" in small.terrains
    expert = pipeline._expert_config(small, "stairs_up", (), "small")
    assert expert.com_constraint and not expert.arm_balance_constraint and expert.env.num_envs == 256
    with pytest.raises(FileNotFoundError, match="shipped config"):
        pipeline.resolve_config_path(str(tmp_path / "none"))


def test_a_deployable_policy_warms_a_privileged_expert_that_acts_as_it_does() -> None:
    state = load_checkpoint(next(BASELINE.glob("model_*.pt.xz")))
    source = ActorCritic(
        PROPRIO_DIM, SCAN_SHAPE, int(state["num_privileged_obs"]), NUM_ACTIONS, critic_hidden_dims=(256, 128)
    )
    source.load_state_dict(state["actor_critic"])
    expert = ActorCritic(
        PROPRIO_DIM, SCAN_SHAPE, int(state["num_privileged_obs"]), NUM_ACTIONS, actor_privileged=True
    )
    fresh = expert.warm_start(state["actor_critic"])
    assert any(name.startswith("critic.") for name in fresh) and "log_std" not in fresh
    gen = torch.Generator().manual_seed(0)
    proprio = torch.randn(16, PROPRIO_DIM, generator=gen)
    scan = torch.randn(16, SCAN_SHAPE[0] * SCAN_SHAPE[1], generator=gen)
    privileged = 10.0 * torch.randn(16, int(state["num_privileged_obs"]), generator=gen)
    with torch.no_grad():
        torch.testing.assert_close(
            expert.act_inference(proprio, scan, privileged), source.act_inference(proprio, scan)
        )
    narrow = ActorCritic(PROPRIO_DIM, SCAN_SHAPE, 8, NUM_ACTIONS, actor_hidden_dims=(64, 32))
    with pytest.raises(ValueError, match="actor parameter 'actor.net.0.weight'"):
        narrow.warm_start(state["actor_critic"])
