"""Velocity commands: each flat-tile mode's ranges, the stand-still share and the modes' shares
against scipy's uniform and binomial tests on large draws; traversal tiles' forward speed; the
config's checks."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy import stats
from tgmp_train.envs.commands import CommandGenerator
from tgmp_train.envs.config import CommandConfig, EnvConfig

N = 20_000


def _draw(cfg: CommandConfig, traversal: bool = False, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    gen = CommandGenerator(cfg, N, 0.02, np.random.default_rng(seed))
    gen.resample(torch.arange(N), torch.full((N,), traversal))
    names = np.array(cfg.flat_modes)[gen.flat_mode.numpy()]
    return gen.commands.numpy(), names


def _uniform(x: np.ndarray, lo: float, hi: float) -> None:
    """`x` is a sample of U(lo, hi) (Kolmogorov-Smirnov) and stays inside it."""
    assert x.size > 1000
    assert lo <= x.min() and x.max() <= hi
    assert stats.kstest(x, stats.uniform(loc=lo, scale=hi - lo).cdf).pvalue > 1e-3


def test_each_flat_mode_draws_from_its_ranges() -> None:
    cfg = CommandConfig(standing_fraction=0.2, turn_lin_vel_x=(0.0, 0.2))
    c, names = _draw(cfg)
    stand = np.all(c == 0.0, axis=1)
    assert stats.binomtest(int(stand.sum()), N, 0.2).pvalue > 1e-3
    for name in cfg.flat_modes:
        assert stats.binomtest(int((names == name).sum()), N, 0.25).pvalue > 1e-3
    forward, backward = ~stand & (names == "forward"), ~stand & (names == "backward")
    left, right = ~stand & (names == "turn_left"), ~stand & (names == "turn_right")
    _uniform(c[forward, 0], 0.0, 1.0)
    _uniform(c[backward, 0], -0.5, 0.0)
    for walk in (forward, backward):
        _uniform(c[walk, 1], -0.3, 0.3)
        np.testing.assert_array_equal(c[walk, 2], 0.0)
    _uniform(c[left, 2], 0.0, 0.8)
    _uniform(c[right, 2], -0.8, 0.0)
    for turn in (left, right):
        _uniform(c[turn, 0], 0.0, 0.2)
        np.testing.assert_array_equal(c[turn, 1], 0.0)


def test_turns_on_the_spot_and_a_mode_named_twice_is_drawn_twice_as_often() -> None:
    modes = ["forward", "backward", "backward", "turn_left"]
    cfg = EnvConfig.from_dict({"commands": {"flat_modes": modes, "turn_lin_vel_x": [0, 0]}}).commands
    assert cfg.flat_modes == ("forward", "backward", "backward", "turn_left")
    c, names = _draw(cfg, seed=1)
    assert stats.binomtest(int((names == "backward").sum()), N, 0.5).pvalue > 1e-3
    np.testing.assert_array_equal(c[names == "turn_left", 0], 0.0)
    _uniform(c[names == "turn_left", 2], 0.0, 0.8)


def test_traversal_tiles_walk_forward_at_a_drawn_speed() -> None:
    c, _ = _draw(CommandConfig(standing_fraction=0.5), traversal=True, seed=2)
    _uniform(c[:, 0], 0.4, 0.8)
    np.testing.assert_array_equal(c[:, 1:], 0.0)


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"flat_modes": ("forward", "Backward")}, "flat_modes must name modes of"),
        ({"flat_modes": ()}, "flat_modes must name modes of"),
        ({"turn_lin_vel_x": (0.3, 0.1)}, "turn_lin_vel_x must be a range"),
        ({"lin_vel_x": (0.1, 1.0)}, "lin_vel_x must contain 0"),
        ({"ang_vel_z": (float("nan"), 0.8)}, "ang_vel_z must be a range"),
        ({"standing_fraction": 1.5}, "standing_fraction must lie in"),
        ({"resample_time": 0.0}, "resample_time must be > 0"),
    ],
)
def test_bad_command_settings_are_refused_naming_the_field(fields: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        CommandConfig(**fields)


def test_a_commands_mode_read_off_it_is_the_mode_it_was_drawn_in() -> None:
    """`in_modes` reads a mode off the command; on 20,000 draws with stands it agrees with the
    generator's record of each draw (`flat_mode`, a stand being of no mode), and it reads
    hand-written commands (the walking evaluation's) and traversal tiles as documented."""
    cfg = CommandConfig(standing_fraction=0.2, turn_lin_vel_x=(0.0, 0.1), lin_vel_y=(0.0, 0.0))
    gen = CommandGenerator(cfg, N, 0.02, np.random.default_rng(3))
    flat = torch.zeros(N, dtype=torch.bool)
    gen.resample(torch.arange(N), flat)
    names = np.array(cfg.flat_modes)[gen.flat_mode.numpy()]
    stand = np.all(gen.commands.numpy() == 0.0, axis=1)
    for name in cfg.flat_modes:
        np.testing.assert_array_equal(gen.in_modes((name,), flat).numpy(), (names == name) & ~stand)
    both = gen.in_modes(("forward", "backward"), flat).numpy()
    np.testing.assert_array_equal(both, np.isin(names, ["forward", "backward"]) & ~stand)
    hand = CommandGenerator(cfg, 5, 0.02, np.random.default_rng(0))
    hand.commands[:] = torch.tensor(
        [[0.5, 0.0, 0.0], [-0.3, 0.0, 0.0], [0.0, 0.0, 0.5], [0.0, 0.0, -0.5], [0.0, 0.0, 0.0]]
    )
    on_flat = torch.zeros(5, dtype=torch.bool)
    assert hand.in_modes(("backward",), on_flat).tolist() == [0, 1, 0, 0, 0]
    assert hand.in_modes(("turn_left", "forward"), on_flat).tolist() == [1, 0, 1, 0, 0]
    traversal = torch.tensor([True, True, False, False, False])
    assert hand.in_modes(("forward", "backward"), traversal).tolist() == [0, 0, 0, 0, 0]
