"""The walking-milestone evaluation scores real MuJoCo rollouts: a robot that stands (stiff legs,
zero action) passes the stand command and fails every moving one."""

from __future__ import annotations

from pathlib import Path

import torch
from stiff_legs import stiffen_legs
from tgmp_train.envs import EnvConfig
from tgmp_train.eval.walking import COMMANDS, WalkingEvalConfig, evaluate


def zero_policy(proprio: torch.Tensor, height_scan: torch.Tensor) -> torch.Tensor:
    return torch.zeros(proprio.shape[0], 26)


def test_a_standing_robot_passes_stand_and_fails_the_moving_commands() -> None:
    env = EnvConfig()
    stiffen_legs(env.robot)
    env.domain_rand.enabled = False
    cfg = WalkingEvalConfig(
        policy=Path("unused.pt"), trials=2, duration=3.0, settle=1.0, stand_window=3.0, env=env
    )
    results = evaluate(cfg, zero_policy)
    assert set(results) == set(COMMANDS)
    for name, r in results.items():
        assert r.survival == 1.0 and r.mean_time_up == 3.0, name
    assert results["stand"].passed and results["stand"].drift < 0.1
    assert not results["forward"].passed and abs(results["forward"].lin_vel_x_error - 0.5) < 0.1
    assert not results["backward"].passed and abs(results["backward"].lin_vel_x_error - 0.3) < 0.1
    assert not results["turn_left"].passed and abs(results["turn_left"].yaw_rate_error - 0.5) < 0.1
