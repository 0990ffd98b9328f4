"""Environment configs: unknown keys are errors, files' lists become tuples, tyro parses them."""

from __future__ import annotations

import pytest
import tyro
from tgmp_train.envs.config import NUM_ACTIONS, POLICY_JOINTS, EnvConfig, RobotConfig


def test_from_dict_builds_nested_configs() -> None:
    cfg = EnvConfig.from_dict(
        {
            "num_envs": 8,
            "sim": {"decimation": 2},
            "commands": {"lin_vel_x": [-0.2, 0.4]},
            "robot": {"urdf": "x.urdf"},
        }
    )
    assert cfg.num_envs == 8 and cfg.sim.decimation == 2
    assert cfg.commands.lin_vel_x == (-0.2, 0.4)
    assert cfg.robot.urdf.name == "x.urdf"
    assert cfg.rewards.weights.termination == -200.0  # untouched default


@pytest.mark.parametrize(
    ("data", "names"),
    [
        ({"num_env": 8}, ["EnvConfig", "num_env"]),
        ({"sim": {"timestepp": 0.01}}, ["SimConfig", "timestepp"]),
        ({"rewards": {"weights": {"feet_slid": -1.0}}}, ["RewardTermWeights", "feet_slid"]),
    ],
)
def test_unknown_keys_are_rejected(data: dict, names: list[str]) -> None:
    with pytest.raises(ValueError) as err:
        EnvConfig.from_dict(data)
    assert all(name in str(err.value) for name in names)


def test_tyro_parses_the_config() -> None:
    cfg = tyro.cli(
        EnvConfig, args=["--num-envs", "3", "--sim.decimation", "5", "--rewards.weights.joint-vel", "-1e-3"]
    )
    assert cfg.num_envs == 3 and cfg.sim.decimation == 5 and cfg.rewards.weights.joint_vel == -1e-3


def test_joint_tables_have_one_value_per_policy_joint() -> None:
    robot = RobotConfig()
    assert len(POLICY_JOINTS) == NUM_ACTIONS == 26
    for name in ("q0", "kp", "kd", "armature", "damping", "frictionloss"):
        assert len(getattr(robot, name)) == 26, name


def test_foothold_thresholds_default_to_the_rust_ones() -> None:
    import tgmp
    from tgmp_train.envs.config import RewardConfig

    assert RewardConfig().toe_threshold == tgmp.DEFAULT_TOE_THRESHOLD
    assert RewardConfig().sole_threshold == tgmp.DEFAULT_SOLE_THRESHOLD
