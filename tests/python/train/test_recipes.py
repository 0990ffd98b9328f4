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
