"""The on-policy runner: AMP plumbing, logging, checkpoints, NaN diagnosis.

These tests drive the runner with ``tgmp_train.runners.testing.LinearTrackingEnv``, a constructed
environment with the project's observation sizes (NOT the robot): the runner's behaviour, not the
robot's, is what is checked here. The real Kuavo environment is exercised in test_configs.py.
"""

from __future__ import annotations

import dataclasses
import json
import lzma
import pickle
import subprocess
from pathlib import Path

import numpy as np
import pytest
import torch
from tgmp_train.algorithms.amp import AMP, AMPConfig, DecoderExpertSource
from tgmp_train.algorithms.checks import NonFiniteError
from tgmp_train.algorithms.constraints import (
    ArmBalanceConstraint,
    CoMConstraint,
    base_height_above_soles,
    hand_span,
)
from tgmp_train.algorithms.ppo import PPOConfig
from tgmp_train.modules.cvae import TGMPCVAE, CVAEConfig
from tgmp_train.modules.discriminator import Discriminator
from tgmp_train.runners import on_policy
from tgmp_train.runners.experts import CVAEPrior
from tgmp_train.runners.on_policy import (
    OnPolicyRunner,
    PolicyConfig,
    RewardGroupWeights,
    RunnerConfig,
    _EpisodeTracker,
)
from tgmp_train.runners.protocol import MotionPrior, StepResult, VecEnv
from tgmp_train.runners.testing import LinearTrackingEnv

SMALL_POLICY = PolicyConfig(actor_hidden_dims=(32,), critic_hidden_dims=(32,))
SMALL_PPO = PPOConfig(num_steps_per_env=8, num_mini_batches=2, num_learning_epochs=2)
SMALL_AMP = AMPConfig(learning_rate=1e-3, hidden_dims=(32,), scan_embed_dim=8)


pytestmark = pytest.mark.usefixtures("single_thread")


def _prior() -> CVAEPrior:
    """An (untrained) T-GMP CVAE with the test environment's joint range as limits."""
    torch.manual_seed(0)
    cvae = TGMPCVAE(CVAEConfig(horizon=6), torch.zeros(64), torch.ones(64), -torch.ones(26), torch.ones(26))
    return CVAEPrior(cvae, torch.Generator().manual_seed(0))


def _runner(
    tmp_path: Path,
    env: VecEnv | None = None,
    policy: PolicyConfig = SMALL_POLICY,
    ppo: PPOConfig = SMALL_PPO,
    **kwargs,
) -> OnPolicyRunner:
    env = env or LinearTrackingEnv(num_envs=8, max_episode_length=20)
    disc = Discriminator(hidden_dims=SMALL_AMP.hidden_dims, conditioned=True, scan_embed_dim=8)
    amp = AMP(disc, DecoderExpertSource(_prior(), torch.Generator().manual_seed(0)), SMALL_AMP)
    cfg = RunnerConfig(log_dir=tmp_path / "run", save_interval=2, progress=False, **kwargs)
    return OnPolicyRunner(env, policy, ppo, RewardGroupWeights(), cfg, amp)


def test_the_test_env_and_the_prior_satisfy_the_protocols() -> None:
    assert isinstance(LinearTrackingEnv(), VecEnv)
    assert isinstance(_prior(), MotionPrior)
    windows = _prior().generate(torch.zeros(5, 63))
    assert windows.shape == (5, 6, 64)


def test_amp_runner_trains_the_discriminator_and_logs_every_group(tmp_path: Path) -> None:
    runner = _runner(tmp_path)
    history = runner.learn(6)
    runner.close()
    last = history[-1]
    for key in (
        "reward/lin_vel_tracking",
        "reward/foothold_toe",
        "reward/amp",
        "reward/total",
        "disc/expert_score",
        "disc/policy_score",
        "disc/grad_penalty",
        "loss/surrogate",
        "loss/value",
        "policy/kl",
        "policy/learning_rate",
        "perf/steps_per_second",
    ):
        assert key in last, key
    # The policy's transitions are nothing like the decoder's: the discriminator learns to score
    # them below the expert ones, and the style reward follows.
    assert last["disc/expert_score"] > last["disc/policy_score"] + 0.5
    assert history[-1]["reward/amp"] < history[0]["reward/amp"]
    # TensorBoard holds the same scalars.
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(tmp_path / "run"))
    events.Reload()
    tags = set(events.Tags()["scalars"])
    assert {"reward/amp", "disc/expert_score", "policy/kl", "perf/steps_per_second"} <= tags
    assert len(events.Scalars("reward/total")) == 6


def test_checkpoint_resume_restores_networks_and_iteration(tmp_path: Path) -> None:
    runner = _runner(tmp_path)
    runner.learn(2)
    checkpoint = tmp_path / "run" / "model_2.pt"
    assert checkpoint.exists()
    resumed = _runner(tmp_path / "b", resume=checkpoint)
    assert resumed.iteration == 2
    for a, b in zip(runner.actor_critic.parameters(), resumed.actor_critic.parameters(), strict=True):
        assert torch.equal(a, b)
    for a, b in zip(
        runner.amp.disc.state_dict().values(), resumed.amp.disc.state_dict().values(), strict=True
    ):
        assert torch.equal(a, b)
    assert resumed.ppo.learning_rate == runner.ppo.learning_rate
    resumed.learn(1)
    assert resumed.iteration == 3 and (tmp_path / "b" / "run" / "model_3.pt").exists()


def test_a_fixed_schedule_resumes_at_its_own_learning_rate(tmp_path: Path) -> None:
    """The adaptive schedule's rate is carried by the checkpoint; a run resumed on a fixed
    schedule trains at the rate its config names, whatever the checkpoint's was."""
    runner = _runner(tmp_path)
    runner.ppo.learning_rate = 4.5e-4  # where an adaptive schedule might have left it
    runner.learn(2)
    saved = runner.ppo.learning_rate
    checkpoint = tmp_path / "run" / "model_2.pt"
    adaptive = _runner(tmp_path / "a", resume=checkpoint)
    assert adaptive.ppo.learning_rate == saved
    fixed_ppo = dataclasses.replace(SMALL_PPO, schedule="fixed", learning_rate=3e-5)
    fixed = _runner(tmp_path / "f", ppo=fixed_ppo, resume=checkpoint)
    assert saved != 3e-5 and fixed.ppo.learning_rate == 3e-5
    stats = fixed.learn(1)[-1]
    assert stats["policy/learning_rate"] == 3e-5
    assert all(group["lr"] == 3e-5 for group in fixed.ppo.optimizer.param_groups)


def test_a_noise_cap_lowers_a_resumed_runs_noise_and_holds_it(tmp_path: Path) -> None:
    runner = _runner(tmp_path)
    runner.learn(2)
    assert float(runner.actor_critic.std.detach().min()) > 0.5
    capped = dataclasses.replace(SMALL_POLICY, max_noise_std=0.3)
    resumed = _runner(tmp_path / "b", policy=capped, resume=tmp_path / "run" / "model_2.pt")
    np.testing.assert_allclose(resumed.actor_critic.std.detach(), 0.3, rtol=1e-6)
    resumed.learn(1)
    assert float(resumed.actor_critic.std.detach().max()) <= 0.3 * (1 + 1e-6)


def test_the_recorded_commit_says_when_tracked_files_differ_from_it(tmp_path: Path) -> None:
    repo = tmp_path / "repo"
    repo.mkdir()
    assert on_policy.git_commit(repo) == "unknown"

    def git(*args: str) -> str:
        out = subprocess.run(["git", *args], cwd=repo, capture_output=True, text=True, check=True)
        return out.stdout.strip()

    git("init", "-q")
    (repo / "train.py").write_text("a = 1\n")
    git("add", "train.py")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "one")
    head = git("rev-parse", "HEAD")
    (repo / "notes.txt").write_text("untracked files do not train\n")
    assert on_policy.git_commit(repo) == head
    (repo / "train.py").write_text("a = 2\n")
    assert on_policy.git_commit(repo) == head + "-dirty"


def test_a_run_directory_resumes_from_its_newest_checkpoint_with_its_counters(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(on_policy, "git_commit", lambda: "commit-at-start")
    runner = _runner(tmp_path, keep_checkpoints=2)
    # The checkout moves on under the run: the manifest still names the code that trains.
    monkeypatch.setattr(on_policy, "git_commit", lambda: "commit-of-the-checkout-later")
    runner.learn(6)
    run_dir = tmp_path / "run"
    assert sorted(p.name for p in run_dir.glob("model_*.pt")) == ["model_4.pt", "model_6.pt"]
    manifest = json.loads((run_dir / "manifest.json").read_text())
    assert manifest["checkpoint"] == "model_6.pt" and manifest["iteration"] == 6
    assert manifest["env_steps"] == 6 * SMALL_PPO.num_steps_per_env * 8 == runner.env_steps
    assert manifest["wall_time_s"] > 0.0 and "perf/steps_per_second" in manifest["metrics"]
    assert manifest["git_commit"] == "commit-at-start"
    resumed = _runner(tmp_path / "b", resume=run_dir, max_iterations=7)
    assert (resumed.iteration, resumed.env_steps) == (6, runner.env_steps)
    assert resumed.wall_time == pytest.approx(runner.wall_time)
    resumed.learn()
    assert resumed.iteration == 7, "a resumed run stops at the same total of iterations"


def test_a_compressed_milestone_resumes_like_the_checkpoint(tmp_path: Path) -> None:
    runner = _runner(tmp_path)
    runner.learn(2)
    milestone = tmp_path / "models" / "walk"
    milestone.mkdir(parents=True)
    with lzma.open(milestone / "model_2.pt.xz", "wb") as f:
        f.write((tmp_path / "run" / "model_2.pt").read_bytes())
    resumed = _runner(tmp_path / "b", resume=milestone)
    assert resumed.iteration == 2 and resumed.env_steps == runner.env_steps
    for a, b in zip(runner.actor_critic.parameters(), resumed.actor_critic.parameters(), strict=True):
        assert torch.equal(a, b)


def test_a_directory_without_checkpoints_is_refused(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="holds no model_"):
        _runner(tmp_path, resume=tmp_path)


class _Payload:
    def __reduce__(self):
        return (print, ("this checkpoint ran code",))


def test_a_checkpoint_that_would_run_code_is_refused(tmp_path: Path) -> None:
    runner = _runner(tmp_path)
    runner.learn(2)
    checkpoint = tmp_path / "run" / "model_2.pt"
    state = torch.load(checkpoint, weights_only=True)
    state["payload"] = _Payload()
    torch.save(state, checkpoint)
    with pytest.raises(pickle.UnpicklingError, match="Weights only load failed"):
        _runner(tmp_path / "b", resume=checkpoint)


class _NaNEnv(LinearTrackingEnv):
    """Injects a NaN into one tensor of one step."""

    def __init__(self, where: str, at_step: int = 3) -> None:
        super().__init__(num_envs=4, max_episode_length=50)
        self.where, self.at_step, self.count = where, at_step, 0

    def step(self, actions: torch.Tensor) -> StepResult:
        result = super().step(actions)
        self.count += 1
        if self.count == self.at_step:
            if self.where == "reward":
                result.reward[1] = float("nan")
                result.log = {**result.log, "reward/joint_acc": float("nan")}
            else:
                getattr(result.obs, self.where)[2, 1] = float("nan")
        return result


@pytest.mark.parametrize(
    ("where", "message"),
    [
        ("privileged", r"observation 'privileged' from env.step .* index \(2, 1\)"),
        ("expert_state", r"observation 'expert_state' from env.step"),
        ("reward", r"reward from env.step \(non-finite logged terms: \['reward/joint_acc'\]\)"),
    ],
)
def test_nan_stops_training_with_a_diagnosis(tmp_path: Path, where: str, message: str) -> None:
    runner = _runner(tmp_path, env=_NaNEnv(where), tensorboard=False)
    with pytest.raises(NonFiniteError, match=message):
        runner.learn(1)


def test_constraint_terms_reward_the_intended_postures() -> None:
    state = torch.zeros(3, 64)
    state[:, 52 + 2] = state[:, 55 + 2] = -torch.tensor([0.85, 0.78, 0.70])  # sole z below the base
    state[:, 58 + 1], state[:, 61 + 1] = torch.tensor([0.3, 0.5, 0.6]), -torch.tensor([0.3, 0.5, 0.6])
    assert torch.allclose(base_height_above_soles(state), torch.tensor([0.85, 0.78, 0.70]))
    assert torch.allclose(hand_span(state), torch.tensor([0.6, 1.0, 1.2]))
    com = CoMConstraint(target_height=0.78).reward(state)
    assert com.argmax() == 1 and com[1] == pytest.approx(1.0)
    arms = ArmBalanceConstraint(target_span=1.0).reward(state)
    assert arms[0] < 0.1 and arms[1] == pytest.approx(1.0) and arms[2] == pytest.approx(1.0)


def test_runner_adds_constraint_terms(tmp_path: Path) -> None:
    env = LinearTrackingEnv(num_envs=4, max_episode_length=20)
    cfg = RunnerConfig(log_dir=tmp_path, progress=False, tensorboard=False)
    height = base_height_above_soles(env.reset().expert_state).mean().item()
    com = CoMConstraint(target_height=height, sigma=10.0)
    runner = OnPolicyRunner(
        env, SMALL_POLICY, SMALL_PPO, RewardGroupWeights(constraint=2.0), cfg, None, {"com": com.reward}
    )
    stats = runner.learn(1)[-1]
    assert 1.0 * env.reward_scale < stats["reward/com"] <= 2.0 * env.reward_scale
    assert "reward/amp" not in stats


def test_episode_statistics_count_whole_episodes(tmp_path: Path) -> None:
    # No joint bound can be reached: every episode times out after exactly 5 steps.
    env = LinearTrackingEnv(num_envs=3, max_episode_length=5, joint_bound=1e9)
    cfg = RunnerConfig(log_dir=tmp_path, progress=False, tensorboard=False)
    stats = OnPolicyRunner(env, SMALL_POLICY, SMALL_PPO, RewardGroupWeights(), cfg).learn(2)[-1]
    assert stats["episode/length"] == 5.0
    assert stats["episode/count"] == 3 * (2 * SMALL_PPO.num_steps_per_env // 5)
    # Per-term episode sums over the 5 s maximum: no termination, tracking within its weight.
    assert stats["episode/reward_termination"] == 0.0
    assert 0.0 < stats["episode/reward_lin_vel_tracking"] <= 5.0
    assert stats["episode/reward_action_rate"] < 0.0


def test_episode_term_rewards_are_sums_over_the_maximum_duration(tmp_path: Path) -> None:
    # Both robots' episodes end at their second step: a term's value is the mean of their episode
    # sums divided by the maximum duration (10 steps of 0.02 s).
    tracker = _EpisodeTracker(2, torch.device("cpu"), max_episode_seconds=10 * 0.02)
    tracker.add(torch.zeros(2), torch.tensor([False, False]), {})
    tracker.add(torch.ones(2), torch.tensor([True, True]), {"lin_vel_tracking": np.array([0.04, 0.08])})
    stats = tracker.stats()
    assert stats["episode/length"] == 2.0
    assert stats["episode/reward_lin_vel_tracking"] == pytest.approx(0.06 / 0.2)


def test_symmetry_without_the_robots_mirrors_is_refused(tmp_path: Path) -> None:
    env = LinearTrackingEnv(num_envs=8, max_episode_length=20)
    cfg = RunnerConfig(log_dir=tmp_path / "run", progress=False)
    with pytest.raises(ValueError, match="needs the robot's mirrors"):
        OnPolicyRunner(env, SMALL_POLICY, PPOConfig(symmetry=True), RewardGroupWeights(), cfg)
