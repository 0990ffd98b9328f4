"""Training recipes: the shipped TOML files parse into configurations, and bad ones are refused."""

from __future__ import annotations

from pathlib import Path

import pytest
from tgmp_train.cli import RECIPES_DIR, load_recipe, parse
from tgmp_train.configs import TrainPolicyConfig


@pytest.mark.parametrize("name", sorted(p.stem for p in RECIPES_DIR.glob("*.toml")))
def test_every_shipped_recipe_parses(name: str) -> None:
    cfg = load_recipe(name, TrainPolicyConfig)
    assert isinstance(cfg, TrainPolicyConfig)


def test_the_walking_recipe_sets_what_it_says_and_keeps_the_rest() -> None:
    cfg = load_recipe("walk_flat", TrainPolicyConfig)
    assert cfg.method == "baseline-rl" and cfg.env.num_envs == 512
    assert cfg.env.terrain.kinds == ("flat",) and cfg.ppo.symmetry
    assert cfg.env.rewards.weights.feet_air_time == 1.0
    assert cfg.policy.actor_hidden_dims == (512, 256, 128), "the actor keeps the paper's sizes"
    assert cfg.ppo.clip_param == 0.2, "unset fields keep their defaults"


def test_flags_after_a_recipe_override_it(tmp_path: Path) -> None:
    cfg = parse(
        ["train-policy", "--recipe", "walk_flat", "--env.num-envs", "16", "--runner.log-dir", str(tmp_path)]
    )
    assert cfg.env.num_envs == 16 and cfg.runner.log_dir == tmp_path and cfg.ppo.symmetry


def test_a_recipe_with_an_unknown_key_names_it(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text('method = "amp"\n[ppo]\nnum_epochs = 3\n')
    with pytest.raises(ValueError, match="num_epochs"):
        load_recipe(str(path), TrainPolicyConfig)


def test_a_missing_recipe_lists_the_shipped_ones() -> None:
    with pytest.raises(FileNotFoundError, match="walk_flat"):
        load_recipe("no_such_recipe", TrainPolicyConfig)


def test_the_assisted_recipe_is_its_base_plus_the_campaign_flags(tmp_path: Path) -> None:
    """`walk_flat_assist` equals `walk_flat` with the flags docs/walking_campaign.md gives the
    assisted arm."""
    stiff_kp = "300 200 400 500 400 150 300 200 400 500 400 150 30 30 30 20 10 10 10 30 30 30 20 10 10 10"
    stiff_kd = "10 8 10 12 8 6 10 8 10 12 8 6 3 3 3 3 3 3 3 3 3 3 3 3 3 3"
    flags = (
        "--env.termination.joint-limit-margin 0.1 --ppo.desired-kl 0.02 --env.gait-period-steps 40 "
        "--env.rewards.weights.gait-contact 2.0 --env.rewards.weights.swing-height -50.0 "
        "--env.rewards.weights.feet-air-time 0.0 --env.rewards.weights.gait-joint-ref 5.0 "
        f"--env.assist.level 1.0 --env.assist.kp {stiff_kp} --env.assist.kd {stiff_kd} "
        "--env.assist.lower-error 0.45"
    ).split()
    log = ["--runner.log-dir", str(tmp_path)]
    assisted = parse(["train-policy", "--recipe", "walk_flat_assist", *log])
    assert assisted == parse(["train-policy", "--recipe", "walk_flat", *flags, *log])
    assert assisted != parse(["train-policy", "--recipe", "walk_flat", *log])


def test_the_tracking_recipe_is_the_assisted_one_plus_s6_and_s7s_flags(tmp_path: Path) -> None:
    """`walk_flat_track` equals `walk_flat_assist` with the flags docs/walking_campaign.md gives S6 and S7."""
    flags = (
        "--env.assist.level-step 0.02 --env.assist.lower-error 1.0 --env.rewards.weights.ang-vel-tracking 6.0"
    ).split()
    log = ["--runner.log-dir", str(tmp_path)]
    track = parse(["train-policy", "--recipe", "walk_flat_track", *log])
    assert track == parse(["train-policy", "--recipe", "walk_flat_assist", *flags, *log])
    assert track.env.rewards.weights.ang_vel_tracking == 6.0 and track.env.assist.lower_error == 1.0


def test_a_recipe_whose_bases_loop_is_refused(tmp_path: Path) -> None:
    (tmp_path / "a.toml").write_text(f'base = "{tmp_path / "b.toml"}"\n')
    (tmp_path / "b.toml").write_text(f'base = "{tmp_path / "a.toml"}"\n[ppo]\nnum_mini_batches = 2\n')
    with pytest.raises(ValueError, match="bases return"):
        load_recipe(str(tmp_path / "a.toml"), TrainPolicyConfig)


def test_the_t_line_recipe_is_the_tracking_one_plus_the_campaign_flags(tmp_path: Path) -> None:
    """`walk_flat_t11` equals `walk_flat_track` with the flags docs/walking_campaign.md gives
    T11-T20 (`$t8 $m $pin`, less the machine's threads and checkpoint count)."""
    flags = (
        "--env.rewards.tracking-sigma 0.1 --ppo.entropy-coef 0.001 --env.rewards.gait-still-stance "
        "--policy.max-noise-std 0.4 --ppo.min-learning-rate 2e-5 --env.rewards.gait-stride "
        "--env.commands.turn-lin-vel-x 0.0 0.1 "
        "--env.commands.flat-modes forward forward backward backward turn_left turn_right "
        "--env.commands.lin-vel-y 0.0 0.0 --ppo.min-learning-rate 3e-5 --ppo.max-learning-rate 3e-5 "
        "--ppo.learning-rate 3e-5 --env.assist.level 0.0"
    ).split()
    log = ["--runner.log-dir", str(tmp_path)]
    line = parse(["train-policy", "--recipe", "walk_flat_t11", *log])
    assert line == parse(["train-policy", "--recipe", "walk_flat_track", *flags, *log])
    assert line != parse(["train-policy", "--recipe", "walk_flat_track", *log])
