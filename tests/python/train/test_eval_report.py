"""The evaluation pipeline end to end: trials -> rollouts -> metrics -> report.md, results.json, PNGs.

Two environments drive the trials here:

* ``ScriptedEvalEnv``, **constructed for this test, not a simulation**: each robot's trials last and end
  as a fixed schedule says, and its "joint positions" are the policy's actions scaled, so the test knows
  every outcome and every recorded value independently of the code under test;
* the real MuJoCo ``KuavoEnv`` in evaluation mode with a tiny random-weights exported policy, for a
  handful of short trials (skipped, with the reason, when the ``tgmp`` bindings are not built).
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest
import torch
from sklearn.decomposition import PCA
from sklearn.metrics import silhouette_score as sk_silhouette_score
from tgmp_train.eval.metrics import MetricsConfig, evaluate_rollouts
from tgmp_train.eval.policies import load_policy
from tgmp_train.eval.report import FIGURES, main, write_report
from tgmp_train.eval.rollouts import MethodRollouts, save_reference
from tgmp_train.eval.terrains import ALL_TERRAINS, EVAL_TERRAINS, TABLE_COLUMNS, column_title
from tgmp_train.eval.trials import EvalStep, run_trials
from tgmp_train.modules.actor_critic import ActorCritic
from tgmp_train.runners.on_policy import CHECKPOINT_LAYOUT
from tgmp_train.runners.protocol import NUM_ACTIONS, PROPRIO_DIM, SCAN_DIM, SCAN_SHAPE

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: Every failure cause of the environment: the paper's four, then the fall it does not have.
FAILURES = ("non_foot_contact", "joint_limit", "joint_acc", "timeout", "fall")


@dataclass
class _Obs:
    proprio: torch.Tensor
    height_scan: torch.Tensor


class ScriptedEvalEnv:
    """Constructed evaluation environment (test only, no physics).

    Robot ``i`` stands on terrain ``ALL_TERRAINS[i % 8]`` (the paper's seven and flat). Its k-th trial lasts
    ``12 + (i + 2 k) % 9`` steps and fails when ``(k + i // 8) % (2 + (j + bias) % 5) == 0`` (j: the
    terrain's index, ``bias``: one per method), with cause ``FAILURES[(k + i) % 5]``, and ends with
    ``"success"`` otherwise. Joint positions are ``0.1 * action``,
    torques ``10 * q`` and accelerations ``-100 * q``. Every trial is logged with its start step and its
    per-step joint positions.
    """

    def __init__(self, num_envs: int, bias: int, seed: int = 0) -> None:
        self.num_envs = num_envs
        self.dt = 0.02
        self.time_limit = 1.0
        self.robot_terrains = np.array([ALL_TERRAINS[i % 8] for i in range(num_envs)])
        self.bias = bias
        self.generator = torch.Generator().manual_seed(seed)
        self.clock = 0
        self.trial = np.zeros(num_envs, dtype=int)
        self.step_in_trial = np.zeros(num_envs, dtype=int)
        self.log: list[dict] = []
        self.current: list[dict] = []

    def _duration(self, i: int) -> int:
        return 12 + (i + 2 * int(self.trial[i])) % 9

    def _outcome(self, i: int) -> str:
        j, k = ALL_TERRAINS.index(self.robot_terrains[i]), int(self.trial[i])
        return FAILURES[(k + i) % 5] if (k + i // 8) % (2 + (j + self.bias) % 5) == 0 else "success"

    def _begin(self, i: int) -> dict:
        entry = {"robot": i, "terrain": self.robot_terrains[i], "start": self.clock, "q": []}
        entry["outcome"] = self._outcome(i)
        self.log.append(entry)
        return entry

    def _obs(self) -> _Obs:
        proprio = torch.randn(self.num_envs, PROPRIO_DIM, generator=self.generator)
        index = torch.tensor([ALL_TERRAINS.index(k) for k in self.robot_terrains], dtype=torch.float32)
        return _Obs(proprio, index[:, None].expand(-1, SCAN_DIM).contiguous() * 0.1)

    def reset(self) -> _Obs:
        self.current = [self._begin(i) for i in range(self.num_envs)]
        return self._obs()

    def step(self, actions: torch.Tensor) -> EvalStep:
        q = 0.1 * actions.numpy().astype(np.float64)
        self.clock += 1
        self.step_in_trial += 1
        outcome = np.full(self.num_envs, "running", dtype="<U16")
        for i in range(self.num_envs):
            self.current[i]["q"].append(q[i].copy())
            if self.step_in_trial[i] == self._duration(i):
                outcome[i] = self.current[i]["outcome"]
                self.trial[i] += 1
                self.step_in_trial[i] = 0
                self.current[i] = self._begin(i)
        return EvalStep(self._obs(), outcome, q, 10.0 * q, -100.0 * q)


def tiny_actor_critic(seed: int) -> ActorCritic:
    torch.manual_seed(seed)
    return ActorCritic(
        PROPRIO_DIM, SCAN_SHAPE, 4, NUM_ACTIONS, actor_hidden_dims=(8,), critic_hidden_dims=(8,)
    )


def save_checkpoint(model: ActorCritic, path: Path) -> Path:
    """The entries of ``OnPolicyRunner.save`` that a policy needs."""
    state = {"actor_critic": model.state_dict(), "num_privileged_obs": 4, "actor_privileged": False}
    torch.save(state | {"layout": CHECKPOINT_LAYOUT}, path)
    return path


def test_run_trials_counts_and_records_the_first_trials_per_terrain() -> None:
    env = ScriptedEvalEnv(num_envs=16, bias=0)
    policy = LinearPolicy(0)
    trials, record = 9, 3
    terrains = run_trials(env, policy, trials, record, progress=False)
    assert list(terrains) == list(ALL_TERRAINS)
    finished = [e for e in env.log if len(e["q"]) == 12 + (e["robot"] + 2 * trial_number(env, e)) % 9]
    ordered = sorted(finished, key=lambda e: (e["start"], e["robot"]))
    for kind, rollouts in terrains.items():
        first = [e for e in ordered if e["terrain"] == kind][:trials]
        assert rollouts.num_trials == trials and rollouts.num_recorded == record
        assert sorted(rollouts.outcomes.tolist()) == sorted(e["outcome"] for e in first)
        for row, entry in enumerate(first[:record]):
            steps = len(entry["q"])  # every step, the ending one included
            assert rollouts.lengths[row] == steps
            np.testing.assert_allclose(
                rollouts.joint_pos[row, :steps], np.array(entry["q"][:steps]), rtol=1e-6
            )
            np.testing.assert_allclose(
                rollouts.torques[row, :steps], 10 * np.array(entry["q"][:steps]), rtol=1e-6
            )


def trial_number(env: ScriptedEvalEnv, entry: dict) -> int:
    return sum(1 for e in env.log if e["robot"] == entry["robot"] and e["start"] < entry["start"])


class LinearPolicy:
    """A fixed random linear map of the observations (a stand-in policy for the scripted environment)."""

    def __init__(self, seed: int) -> None:
        generator = torch.Generator().manual_seed(seed)
        self.weight = torch.randn(PROPRIO_DIM + SCAN_DIM, NUM_ACTIONS, generator=generator) / 20.0

    def __call__(self, proprio: torch.Tensor, height_scan: torch.Tensor) -> torch.Tensor:
        return torch.tanh(torch.cat([proprio, height_scan], dim=1) @ self.weight)


def test_checkpoint_and_onnx_policies_agree_with_torch(tmp_path: Path) -> None:
    model = tiny_actor_critic(1)
    proprio, scan = torch.randn(5, PROPRIO_DIM), torch.randn(5, SCAN_DIM)
    expected = model.actor(proprio, scan).detach()
    from_checkpoint = load_policy(save_checkpoint(model, tmp_path / "tiny.pt"))
    torch.testing.assert_close(from_checkpoint(proprio, scan), expected)
    onnx_path = export_tiny(model, tmp_path / "tiny.onnx")
    from_onnx = load_policy(onnx_path, backend="onnxruntime")
    torch.testing.assert_close(from_onnx(proprio, scan), expected, atol=1e-5, rtol=1e-5)


def export_tiny(
    model: ActorCritic,
    path: Path,
    policy_dt: float = 0.02,
    q0: list[float] | None = None,
    action_scale: float = 0.25,
    gait: int = 0,
) -> Path:
    tgmp = pytest.importorskip("tgmp", reason="the tgmp bindings are not built")
    from tgmp_train.export import export_onnx

    # The runtime's own default contract (Rust), adjusted to what the test needs.
    data = tgmp.Policy.contract_template(100.0, 2.0, action_scale)
    data["policy_dt"] = policy_dt
    if q0 is not None:
        data["q0"] = [float(v) for v in q0]
    data["observation"]["gait_period_steps"] = gait
    return export_onnx(model, data, path)


def check_png(path: Path) -> None:
    assert path.is_file(), path
    assert path.read_bytes()[:8] == PNG_SIGNATURE, path
    image = matplotlib.image.imread(path)
    assert image.ndim == 3 and image.shape[0] > 100 and image.shape[1] > 100


def table_rows(markdown: str, heading: str) -> list[list[str]]:
    """The rows of the first Markdown table after a heading, as lists of cells."""
    section = markdown.split(heading, 1)[1]
    lines = [line for line in section.splitlines() if line.startswith("|")]
    block = []
    for line in lines:
        block.append([cell.strip() for cell in line.strip("|").split("|")])
        if len(block) > 2 and not section.split(line, 1)[1].lstrip(" ").startswith("\n|"):
            break
    return block


def constructed_reference(rng: np.random.Generator) -> dict[str, list[np.ndarray]]:
    """Motion data per terrain (constructed sinusoidal joint trajectories, one amplitude per terrain)."""
    t = np.arange(300)[:, None] * 0.02
    return {
        kind: [0.05 * (1 + i) * np.sin(2 * np.pi * t + rng.uniform(0, 6, size=(1, 26))) for _ in range(2)]
        for i, kind in enumerate(ALL_TERRAINS)
    }


def failure_counts(terrains: dict, kinds: tuple[str, ...] | list[str]) -> dict[str, int]:
    """Failed trials per cause over some terrains, counted from the recorded outcomes."""
    outcomes = np.concatenate([terrains[k].outcomes for k in kinds])
    return {c: int(np.sum(outcomes == c)) for c in FAILURES}


def sklearn_silhouette(rollouts: MethodRollouts, steps: int = 700) -> float:
    """The diversity score recomputed with scikit-learn: PCA to 10 dimensions, silhouette by terrain."""
    frames = [rollouts.terrains[k].diversity_trajectory(steps) for k in ALL_TERRAINS]
    labels = np.concatenate([np.full(f.shape[0], k) for f, k in zip(frames, ALL_TERRAINS, strict=True)])
    features = PCA(n_components=10).fit_transform(np.concatenate(frames))
    return float(sk_silhouette_score(features, labels))


def test_report_command_end_to_end_on_constructed_rollouts(tmp_path: Path) -> None:
    """Constructed rollouts (ScriptedEvalEnv, not a simulation) through the CLI to every table and plot."""
    trials, record = 12, 4
    paths, expected_rates, failures, flat_failures, silhouettes = [], {}, {}, {}, {}
    for name, bias, seed in (("Baseline RL", 0, 0), ("AMP", 1, 1), ("Ours", 2, 2)):
        env = ScriptedEvalEnv(num_envs=24, bias=bias, seed=seed)
        terrains = run_trials(env, LinearPolicy(seed), trials, record, progress=False)
        method = MethodRollouts(name, terrains)
        paths.append(tmp_path / f"{name.replace(' ', '_')}.npz")
        method.save(paths[-1])
        expected_rates[name] = {k: float(np.mean(r.outcomes == "success")) for k, r in terrains.items()}
        failures[name] = failure_counts(terrains, EVAL_TERRAINS)
        flat_failures[name] = failure_counts(terrains, ["flat"])
        silhouettes[name] = sklearn_silhouette(MethodRollouts.load(paths[-1]))
    # Every cause occurs on the table's terrains, and fall among them: the breakdown is not vacuous.
    assert all(failures["Ours"][c] > 0 for c in FAILURES)
    reference = tmp_path / "motion.npz"
    save_reference(reference, constructed_reference(np.random.default_rng(0)), dt=0.01)
    out = tmp_path / "report"
    files = main(
        [
            "--policies",
            *map(str, paths),
            "--names",
            "Baseline RL",
            "AMP",
            "Ours",
            "--reference",
            str(reference),
            "--output-dir",
            str(out),
            "--metrics.num-clips",
            "200",
            "--metrics.tsne-points-per-terrain",
            "40",
            "--no-progress",
        ]
    )
    assert set(files.figures) == set(FIGURES)
    for key, name in FIGURES.items():
        check_png(out / name)
        assert files.figures[key] == out / name
    markdown = (out / "report.md").read_text()
    # The paper's table: its seven columns, flat ground not among them.
    rows = table_rows(markdown, "## Success rate (%)")
    assert rows[0] == ["**Method**", *[f"**{TABLE_COLUMNS[k]}**" for k in EVAL_TERRAINS]]
    assert [r[0] for r in rows[2:]] == ["Baseline RL", "AMP", "Ours"]
    for row in rows[2:]:
        assert len(row) == 8
        for kind, cell in zip(EVAL_TERRAINS, row[1:], strict=True):
            value = float(cell.strip("*"))
            assert value == pytest.approx(100 * expected_rates[row[0]][kind], abs=0.005)
    # The best rate of every column is bold.
    for column, kind in enumerate(EVAL_TERRAINS, start=1):
        best = max(expected_rates[name][kind] for name in expected_rates)
        for row in rows[2:]:
            assert row[column].startswith("**") == (expected_rates[row[0]][kind] == best)
    # Failures on the table's terrains: the paper's four causes, then the fall apart, marked as not theirs.
    paper_causes = table_rows(markdown, "### Failed trials by cause")
    assert paper_causes[0] == ["Method", "Non-foot contact", "Joint limit", "Joint acceleration", "Time-out"]
    for row in paper_causes[2:]:
        assert [int(c) for c in row[1:]] == [failures[row[0]][c] for c in FAILURES[:4]]
    others = table_rows(markdown, "Not failure causes of the paper")
    assert others[0] == ["Method", "Fall (base too low or too tilted)"]
    assert {row[0]: int(row[1]) for row in others[2:]} == {n: f["fall"] for n, f in failures.items()}
    # Flat ground: its success rate and failures in a section of their own, after the paper's table.
    flat_section = markdown.split("## Success rate outside the paper's table: Flat", 1)[1]
    flat = table_rows(flat_section, "not in the paper)")
    assert flat[0] == ["Method", "Flat"]
    for row in flat[2:]:
        assert float(row[1].split()[0]) == pytest.approx(100 * expected_rates[row[0]]["flat"], abs=0.005)
    flat_causes = table_rows(flat_section, "The paper's failure causes:")
    for row in flat_causes[2:]:
        assert [int(c) for c in row[1:]] == [flat_failures[row[0]][c] for c in FAILURES[:4]]
    results = json.loads((out / "results.json").read_text())
    assert results["success_table_terrains"] == list(EVAL_TERRAINS) and results["other_terrains"] == ["flat"]
    assert [m["name"] for m in results["methods"]] == ["Baseline RL", "AMP", "Ours"]
    # Naturalness per terrain, flat included, and their mean (the paper's single figure) in the table.
    mmd_rows = table_rows(markdown, "## Naturalness")
    assert mmd_rows[0] == ["Method", *[column_title(k) for k in ALL_TERRAINS], "Mean"]
    for method, row in zip(results["methods"], mmd_rows[2:], strict=True):
        assert list(method["mmd"]) == list(ALL_TERRAINS)
        per_terrain = [method["mmd"][k]["mmd"] for k in ALL_TERRAINS]
        assert method["mean_mmd"] == pytest.approx(np.mean(per_terrain))
        assert [float(c) for c in row[1:]] == pytest.approx([*per_terrain, np.mean(per_terrain)], abs=5e-5)
        # Diversity over all terrains, flat included: scikit-learn's PCA and silhouette on the same frames.
        assert method["silhouette"] == pytest.approx(silhouettes[method["name"]], abs=1e-6)
        assert method["smoothness"]["torque"]["mean"] > 0
        assert math.isfinite(method["smoothness"]["acceleration"]["std"])
        for s in method["success"].values():
            assert s["ci_low"] <= s["rate"] <= s["ci_high"]
            assert s["trials"] == trials
    assert results["motion_data_silhouette"] is not None
    for heading in ("Naturalness", "Diversity", "Smoothness", "Wilson intervals"):
        assert heading in markdown
    assert re.search(r"Gaussian RBF kernel, bandwidth = median pairwise distance", markdown)


def test_report_from_metrics_without_motion_data(tmp_path: Path) -> None:
    """Without motion data the MMD figure and table are skipped, everything else is written."""
    env = ScriptedEvalEnv(num_envs=8, bias=0)
    terrains = run_trials(env, LinearPolicy(3), 4, 2, progress=False)
    report = evaluate_rollouts(
        MethodRollouts("Ours", terrains), None, MetricsConfig(tsne_points_per_terrain=20)
    )
    files = write_report([report], tmp_path, MetricsConfig(tsne_points_per_terrain=20))
    assert "mmd" not in files.figures
    assert set(files.figures) == {"success", "tsne", "smoothness"}
    assert "No motion data given: skipped." in files.markdown.read_text()


def test_mmd_mean_over_fewer_terrains_says_so(tmp_path: Path) -> None:
    """Motion data without flat ground: no flat MMD; the mean covers the other seven, as the table says."""
    env = ScriptedEvalEnv(num_envs=8, bias=0)
    terrains = run_trials(env, LinearPolicy(5), 3, 3, progress=False)
    reference = constructed_reference(np.random.default_rng(1))
    del reference["flat"]
    metrics = MetricsConfig(num_clips=50, tsne_points_per_terrain=10)
    report = evaluate_rollouts(MethodRollouts("Ours", terrains), reference, metrics)
    assert list(report.mmd) == list(EVAL_TERRAINS)
    assert report.mean_mmd == pytest.approx(np.mean([report.mmd[k].mmd for k in EVAL_TERRAINS]))
    files = write_report([report], tmp_path, metrics)
    (row,) = table_rows(files.markdown.read_text(), "## Naturalness")[2:]
    assert row[-2] == "n/a"  # the flat column
    assert row[-1] == f"{report.mean_mmd:.4f} (7 of 8 terrains)"


def test_report_command_through_the_real_environment(tmp_path: Path) -> None:
    """A tiny random-weights exported policy through the MuJoCo environment's evaluation mode, by the CLI."""
    try:
        import tgmp
        from tgmp_train.envs.config import EnvConfig
        from tgmp_train.envs.kuavo_env import KuavoEnv  # noqa: F401
    except ImportError as err:
        pytest.skip(f"the MuJoCo environment cannot be imported ({err}); the tgmp bindings are not built")
    from tgmp_train.eval.errors import PolicySourceError

    backend = "tract" if hasattr(tgmp, "Policy") else "onnxruntime"
    settings = tmp_path / "env.json"
    settings.write_text(json.dumps({"evaluation": {"time_limit": 0.4}}))
    robot = EnvConfig().robot
    q0, scale = [float(v) for v in robot.q0], float(robot.action_scale)
    policy = export_tiny(tiny_actor_critic(4), tmp_path / "tiny.onnx", q0=q0, action_scale=scale)
    out = tmp_path / "report"
    common = ["--env-config", str(settings), "--num-envs", "8", "--trials", "2", "--record-trials", "1"]
    common += ["--onnx-backend", backend, "--output-dir", str(out), "--no-progress"]
    files = main(
        ["--policies", str(policy), "--names", "tiny", *common, "--metrics.tsne-points-per-terrain", "5"]
    )
    for figure in files.figures.values():
        check_png(figure)
    assert {"success", "smoothness"} <= set(files.figures)
    results = json.loads(files.results.read_text())
    (method,) = results["methods"]
    assert list(method["success"]) == list(ALL_TERRAINS)  # flat ground included
    for s in method["success"].values():
        assert s["trials"] == 2
    recorded = MethodRollouts.load(out / "rollouts" / "tiny.npz")
    assert sorted(recorded.terrains) == sorted(ALL_TERRAINS)
    # The silhouette of the report is over all eight terrains' frames, flat included.
    assert method["silhouette"] == pytest.approx(sklearn_silhouette(recorded), abs=1e-6)
    for rollouts in recorded.terrains.values():
        assert set(rollouts.outcomes.tolist()) <= {
            "success",
            "non_foot_contact",
            "joint_limit",
            "joint_acc",
            "fall",
            "timeout",
        }
        assert rollouts.lengths[0] <= math.ceil(0.4 / 0.02) + 1
    rows = table_rows(files.markdown.read_text(), "## Success rate (%)")
    assert [r[0] for r in rows[2:]] == ["tiny"] and len(rows[0]) == 8
    slow = export_tiny(tiny_actor_critic(4), tmp_path / "slow.onnx", 0.01, q0, scale)
    with pytest.raises(PolicySourceError, match="policy_dt"):
        main(["--policies", str(slow), *common])
    clocked = export_tiny(tiny_actor_critic(4), tmp_path / "clocked.onnx", q0=q0, action_scale=scale, gait=40)
    with pytest.raises(PolicySourceError, match="gait_period_steps = 40, the environment uses 0"):
        main(["--policies", str(clocked), *common])


def test_bad_inputs_are_named_errors(tmp_path: Path) -> None:
    from tgmp_train.eval.errors import EvalInputError, PolicySourceError, RolloutFileError

    with pytest.raises(EvalInputError, match="2 names for 1 policies"):
        main(["--policies", str(tmp_path / "a.npz"), "--names", "A", "B", "--output-dir", str(tmp_path)])
    with pytest.raises(RolloutFileError, match="no such file"):
        main(["--policies", str(tmp_path / "a.npz"), "--output-dir", str(tmp_path)])
    (tmp_path / "notes.txt").write_text("not a policy")
    with pytest.raises(PolicySourceError, match="unknown policy type"):
        load_policy(tmp_path / "notes.txt")
    (tmp_path / "broken.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(PolicySourceError, match="torch checkpoint"):
        load_policy(tmp_path / "broken.pt")
    (tmp_path / "broken.npz").write_bytes(b"not an archive")
    with pytest.raises(RolloutFileError, match="not an npz archive"):
        MethodRollouts.load(tmp_path / "broken.npz")
