"""A robot configuration that stands on PD alone, for tests of physics without a policy."""

from __future__ import annotations

#: Leg gains stiff enough for PD alone to hold q0 (the ankle pitch must exceed about m g h / 2 ~
#: 220 Nm/rad); the deployed gains of `RobotConfig` are lower and leave balancing to the policy.
STIFF_LEG_KP = (300.0, 200.0, 400.0, 500.0, 400.0, 150.0)
STIFF_LEG_KD = (10.0, 8.0, 10.0, 12.0, 8.0, 6.0)


def stiffen_legs(robot) -> None:
    """Sets both legs of a `RobotConfig` to the stiff gains (tests of physics without a policy)."""
    robot.kp[:12] = STIFF_LEG_KP * 2
    robot.kd[:12] = STIFF_LEG_KD * 2
