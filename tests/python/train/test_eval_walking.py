"""The walking-milestone evaluation scores real MuJoCo rollouts: a robot that stands (stiff legs,
zero action) passes the stand command and fails every moving one."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import torch
from stiff_legs import stiffen_legs
from tgmp_train.envs import EnvConfig, KuavoEnv
from tgmp_train.envs.rewards import LEG_FLEX
from tgmp_train.eval import walking
from tgmp_train.eval.walking import (
    COMMANDS,
    CommandResult,
    RunManifestError,
    WalkingEvalConfig,
    env_config,
    evaluate,
    run_env_config,
)


def zero_policy(proprio: torch.Tensor, height_scan: torch.Tensor) -> torch.Tensor:
    return torch.zeros(proprio.shape[0], 26)


def own_trials(env: EnvConfig, trials: int, duration: float, **settings) -> WalkingEvalConfig:
    """Trials of a policy the test passes to `evaluate` in the test's own environment `env` (no
    run, so no manifest to take one from); `settings` are further `WalkingEvalConfig` fields."""
    return WalkingEvalConfig(
        policy=Path("unused.pt"), trials=trials, duration=duration, env=env, env_from_run=False, **settings
    )


def test_a_standing_robot_passes_stand_and_fails_the_moving_commands() -> None:
    env = EnvConfig()
    stiffen_legs(env.robot)
    env.domain_rand.enabled = False
    cfg = own_trials(env, 2, 3.0, settle=1.0, stand_window=3.0)
    results = evaluate(cfg, zero_policy)
    assert set(results) == set(COMMANDS)
    for name, r in results.items():
        assert r.survival == 1.0 and r.mean_time_up == 3.0, name
    assert results["stand"].passed and results["stand"].drift < 0.1
    assert not results["forward"].passed and abs(results["forward"].lin_vel_x_error - 0.5) < 0.1
    assert not results["backward"].passed and abs(results["backward"].lin_vel_x_error - 0.3) < 0.1
    # The signed mean: a standing robot does not move either way.
    assert all(abs(r.lin_vel_x) < 0.1 for r in results.values())
    assert results["forward"].lin_vel_x_error == pytest.approx(0.5 - results["forward"].lin_vel_x, abs=1e-12)
    assert not results["turn_left"].passed and abs(results["turn_left"].yaw_rate_error - 0.5) < 0.1
    assert all(r.single_support == 0.0 for r in results.values())


@pytest.mark.parametrize("duration", [20.0, 60.0])
def test_trials_start_mid_grid_with_room_for_the_whole_trial_either_way(duration: float) -> None:
    """The trials' flat grid (the Rust terrain's bounds) leaves every command's whole trial,
    backward included, inside the terrain margin from the start in its middle; a grid with a
    tile that is not flat is refused."""
    cfg = own_trials(EnvConfig(), 1, duration)
    env_cfg = env_config(cfg)
    env_cfg.num_envs = 1
    env = KuavoEnv(env_cfg)
    base, _, _ = walking.start_poses(env)
    (x0, y0, _), (x1, y1, _) = env.grid.terrain.bounds
    speed = max(abs(v) for v, _, _ in COMMANDS.values())
    room = min(base[0, 0] - x0, x1 - base[0, 0]) - env_cfg.termination.terrain_margin
    assert room > speed * duration, (room, speed * duration)
    assert base[0, 1] == pytest.approx(0.5 * (y0 + y1))
    env.close()
    rough = EnvConfig(num_envs=1)
    rough.terrain.kinds = ("flat", "stairs_up")
    env = KuavoEnv(rough)
    with pytest.raises(ValueError, match=r"flat grid; this one also holds \['stairs_up'\]"):
        walking.start_poses(env)
    env.close()


def test_single_support_counts_a_lifted_foot() -> None:
    """A robot that holds its left leg flexed (the gait reference's mid-swing, twice over) stands
    on its right foot: single support is counted while it is up."""
    env = EnvConfig()
    stiffen_legs(env.robot)
    env.domain_rand.enabled = False
    lift = np.zeros(26)
    lift[:6] = 0.5 * LEG_FLEX[:6] / env.robot.action_scale

    def one_leg(proprio: torch.Tensor, scan: torch.Tensor) -> torch.Tensor:
        return torch.from_numpy(np.tile(lift, (proprio.shape[0], 1))).float()

    cfg = own_trials(env, 1, 1.5, settle=0.5, stand_window=1.5)
    results = evaluate(cfg, one_leg)
    assert all(r.single_support > 0.5 for r in results.values()), {
        k: r.single_support for k, r in results.items()
    }


def _run_dir(tmp_path: Path, env: dict) -> Path:
    (tmp_path / "manifest.json").write_text(json.dumps({"config": {"env": env}}, default=str))
    checkpoint = tmp_path / "model_10.pt"
    checkpoint.write_bytes(b"")
    return checkpoint


def test_the_trained_environment_comes_from_the_run_manifest(tmp_path: Path) -> None:
    trained = EnvConfig(num_envs=512)
    trained.robot.action_scale = 0.5
    trained.termination.joint_limit_margin = 0.1
    trained.assist.level = 0.7
    checkpoint = _run_dir(tmp_path, dataclasses.asdict(trained))
    env = env_config(WalkingEvalConfig(policy=checkpoint, trials=4))
    assert env.robot.action_scale == 0.5 and env.termination.joint_limit_margin == 0.1
    assert env.num_envs == 4 * len(COMMANDS) and env.domain_rand.push_interval == 0.0
    assert env.assist.level == 0.0, "the policy walks on its own in the evaluation"
    held = env_config(WalkingEvalConfig(policy=checkpoint, trials=4, assist_level=0.3))
    assert held.assist.level == 0.3 and held.assist.level_step == 0.0, "held, no curriculum"
    with pytest.raises(ValueError, match="AssistConfig.level"):
        env_config(WalkingEvalConfig(policy=checkpoint, trials=4, assist_level=2.0))
    default = env_config(WalkingEvalConfig(policy=checkpoint, trials=4, env_from_run=False))
    assert default.robot.action_scale == 0.25 and default.termination.joint_limit_margin == 0.0
    assert run_env_config(tmp_path / "policy.onnx") is None


def test_an_exported_policy_brings_its_gait_clock(tmp_path: Path) -> None:
    tgmp = pytest.importorskip("tgmp", reason="the tgmp bindings are not built")
    from tgmp_train.export import export_onnx
    from tgmp_train.modules.actor_critic import ActorCritic
    from tgmp_train.runners.protocol import NUM_ACTIONS, PROPRIO_DIM, SCAN_SHAPE

    contract = tgmp.Policy.contract_template(100.0, 2.0, 0.25)
    contract["observation"]["gait_period_steps"] = 40
    model = ActorCritic(
        PROPRIO_DIM, SCAN_SHAPE, 4, NUM_ACTIONS, actor_hidden_dims=(8,), critic_hidden_dims=(8,)
    )
    policy = export_onnx(model, contract, tmp_path / "clocked.onnx")
    assert env_config(WalkingEvalConfig(policy=policy, trials=2)).gait_period_steps == 40


def test_a_missing_or_foreign_manifest_is_refused_with_the_way_out(tmp_path: Path) -> None:
    checkpoint = _run_dir(tmp_path, {"num_envs": 8, "retired_field": 1})
    with pytest.raises(RunManifestError, match="retired_field.*--no-env-from-run"):
        env_config(WalkingEvalConfig(policy=checkpoint))
    (tmp_path / "manifest.json").write_text("{not json")
    with pytest.raises(RunManifestError, match="no readable environment config"):
        run_env_config(checkpoint)
    (tmp_path / "manifest.json").unlink()
    with pytest.raises(RunManifestError, match="no manifest.json beside it.*--no-env-from-run"):
        env_config(WalkingEvalConfig(policy=checkpoint))
    alone = env_config(WalkingEvalConfig(policy=checkpoint, trials=2, env_from_run=False))
    assert alone.num_envs == 2 * len(COMMANDS), "the explicit environment still applies"


def test_an_assisted_evaluation_records_its_level_and_gives_no_milestone_verdict(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    passing = CommandResult(1.0, 20.0, 0.0, 0.0, 0.0, 0.0, True, 0.6, 0.5)
    monkeypatch.setattr(walking, "evaluate", lambda cfg: dict.fromkeys(COMMANDS, passing))
    for level, verdict, line in ((0.0, True, "milestone: passed"), (0.5, False, "not judged")):
        output = tmp_path / f"eval_{level}.json"
        walking.execute(
            WalkingEvalConfig(
                policy=tmp_path / "p.onnx", assist_level=level, output=output, trials=32, seed=7
            )
        )
        assert line in capsys.readouterr().out
        payload = json.loads(output.read_text())
        assert payload["passed"] is verdict and payload["assist_level"] == level
        assert (payload["trials"], payload["duration"], payload["seed"]) == (32, 20.0, 7)


def _privileged_checkpoint(path: Path) -> torch.nn.Module:
    """A privileged expert's checkpoint (tiny actor) whose privileged normaliser has seen data."""
    from tgmp_train.envs.observations import PRIVILEGED_DIM
    from tgmp_train.modules.actor_critic import ActorCritic
    from tgmp_train.runners.on_policy import CHECKPOINT_LAYOUT
    from tgmp_train.runners.protocol import NUM_ACTIONS, PROPRIO_DIM, SCAN_SHAPE

    torch.manual_seed(3)
    model = ActorCritic(
        PROPRIO_DIM,
        SCAN_SHAPE,
        PRIVILEGED_DIM,
        NUM_ACTIONS,
        actor_privileged=True,
        actor_hidden_dims=(16,),
        critic_hidden_dims=(8,),
    )
    model.update_normalization(5.0 + 3.0 * torch.randn(256, PRIVILEGED_DIM))
    state = {
        "actor_critic": model.state_dict(),
        "num_privileged_obs": PRIVILEGED_DIM,
        "actor_privileged": True,
    }
    torch.save(state | {"layout": CHECKPOINT_LAYOUT}, path)
    return model


def test_a_privileged_expert_loads_only_when_asked_and_acts_on_the_privileged_observations(
    tmp_path: Path,
) -> None:
    from tgmp_train.eval.errors import PolicySourceError
    from tgmp_train.eval.policies import PrivilegedPolicy, load_policy

    checkpoint = tmp_path / "model_5.pt"
    model = _privileged_checkpoint(checkpoint)
    with pytest.raises(PolicySourceError, match="privileged=True"):
        load_policy(checkpoint)
    policy = load_policy(checkpoint, privileged=True)
    assert isinstance(policy, PrivilegedPolicy)
    proprio, scan = torch.randn(6, 425), torch.randn(6, 63)
    privileged = 5.0 + 3.0 * torch.randn(6, model.privileged_normalizer.mean.shape[0])
    with torch.no_grad():
        expected = model.act_inference(proprio, scan, privileged)
    torch.testing.assert_close(policy(proprio, scan, privileged), expected)
    # The privileged inputs are read (through the checkpoint's normaliser, not a fresh one).
    assert not torch.allclose(policy(proprio, scan, privileged + 1.0), expected)


def test_a_privileged_evaluation_feeds_the_environment_s_privileged_observations_and_gives_no_verdict(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from tgmp_train.envs.observations import PRIVILEGED_DIM
    from tgmp_train.eval.policies import PrivilegedPolicy

    seen: list[torch.Tensor] = []

    class Recording(PrivilegedPolicy):
        def __call__(
            self, proprio: torch.Tensor, scan: torch.Tensor, privileged: torch.Tensor
        ) -> torch.Tensor:
            seen.append(privileged.clone())
            return torch.zeros(proprio.shape[0], 26)

    env = EnvConfig()
    stiffen_legs(env.robot)
    env.domain_rand.enabled = False
    cfg = own_trials(env, 1, 0.5, settle=0.1, stand_window=0.5, privileged=True)
    evaluate(cfg, Recording(torch.nn.Identity()))
    assert len(seen) == 25 and all(p.shape == (len(COMMANDS), PRIVILEGED_DIM) for p in seen)
    # Standing robots: the base velocity (the first privileged term, m/s) is small but measured.
    speeds = [float(p[:, :3].abs().max()) for p in seen]
    assert max(speeds) < 0.5 and max(speeds) > 0.0

    passing = CommandResult(1.0, 20.0, 0.0, 0.0, 0.0, 0.0, True, 0.6, 0.5)
    monkeypatch.setattr(walking, "evaluate", lambda cfg: dict.fromkeys(COMMANDS, passing))
    output = tmp_path / "expert.json"
    walking.execute(WalkingEvalConfig(policy=tmp_path / "model_5.pt", privileged=True, output=output))
    assert "not judged (--privileged" in capsys.readouterr().out
    payload = json.loads(output.read_text())
    assert payload["passed"] is False and payload["privileged"] is True
