"""Sim2sim: the MuJoCo Kuavo bridge against the real runtime and perception processes.

``tgmp.RobotLink`` carries the runtime's own payload types over iceoryx2; the bridge runs the
MuJoCo robot at 1 kHz and the runtime drives it. The log is decoded with the reference ``mcap``
reader (an independent implementation of the format).
"""

from __future__ import annotations

import base64
import json
import pathlib
import subprocess
import threading

import numpy as np
import pytest
import tgmp
import tomllib
from conftest import ROOT, URDF
from mcap.reader import make_reader
from tgmp_train.sim2sim import Sim2SimConfig, SimRobot, make_terrain, run, simulate

Q = np.zeros(28)
QUAT = np.array([1.0, 0.0, 0.0, 0.0])
V3 = np.zeros(3)


BUNDLE = ROOT / "assets" / "sim2sim"


def _link(config: pathlib.Path) -> tgmp.RobotLink:
    return tgmp.RobotLink(config, name="tgmp-pytest-sim")


def _bundled_config(runtime_config: pathlib.Path, tmp_path: pathlib.Path) -> pathlib.Path:
    """The bundled sim2sim config (its policy and map) with the fixture's per-test services."""
    services = runtime_config.read_text().split("[services]")[1]
    config = tmp_path / "sim2sim.toml"
    config.write_text(
        f'robot-urdf = "{URDF}"\npolicy = "{BUNDLE / "policy.onnx"}"\n'
        "[gains]\nstand-duration-s = 1.0\n[perception]\npublish-hz = 10.0\n"
        f"[perception.map]\nlength-x = 4.0\nlength-y = 4.0\n[services]{services}"
    )
    return config


def _messages(log: pathlib.Path) -> list[tuple[str, str, dict]]:
    """(schema name, topic, decoded JSON) of every message of an MCAP log (reference reader)."""
    with open(log, "rb") as f:
        return [
            (schema.name if schema is not None else "", channel.topic, json.loads(message.data))
            for schema, channel, message in make_reader(f).iter_messages()
        ]


def _foxglove_points(message: dict) -> np.ndarray:
    """The (N, 3) float32 points of a foxglove.PointCloud JSON message."""
    assert message["point_stride"] == 12
    assert [(f["name"], f["offset"], f["type"]) for f in message["fields"]] == [
        ("x", 0, 7),
        ("y", 4, 7),
        ("z", 8, 7),
    ]
    return np.frombuffer(base64.b64decode(message["data"]), dtype="<f4").reshape(-1, 3)


def test_the_runtime_stands_the_simulated_robot_and_logs_it(
    runtime_setup: tuple[pathlib.Path, pathlib.Path], tmp_path: pathlib.Path
) -> None:
    bins, fixture_config = runtime_setup
    config = _bundled_config(fixture_config, tmp_path)
    log = tmp_path / "sim2sim.mcap"
    perception_log = tmp_path / "perception.mcap"
    # No start request: the runtime interpolates to q0 and holds it with the policy's PD gains.
    cfg = Sim2SimConfig(
        runtime_config=config,
        runtime=bins / "tgmp-runtime",
        duration=3.0,
        start_after=1e9,
        log=log,
        perception_log=perception_log,
    )
    result = run(cfg)
    assert result.runtime_exit == 0
    # 50 Hz commands for most of 3 s, 500 Hz states, 10 Hz LiDAR frames.
    assert result.commands > 100
    assert result.states == 1500
    assert result.clouds == 30
    assert result.last_mode == "standing"
    # The gantry holds the base while the runtime stands the robot up to q0 in the air.
    assert not result.fell and result.distance == 0.0
    assert result.watchdog_trips == 0, "the runtime's commands kept coming"

    services = tomllib.loads(config.read_text())["services"]
    topics: dict[str, int] = {}
    maps = []
    for _, topic, message in _messages(log):
        topics[topic] = topics.get(topic, 0) + 1
        if topic.endswith("perception/elevation"):
            maps.append(message)
    assert topics[services["robot-state"]] > 1000
    assert topics[services["robot-command"]] > 100
    assert len(maps) > 10, "the perception process published maps from the simulated LiDAR"
    # The stand phase (1 s) brought the joints to the policy's q0 under the contract's gains.
    states = [m for _, topic, m in _messages(log) if topic == services["robot-state"]]
    q0 = np.asarray(tgmp.Policy.load(str(BUNDLE / "policy.onnx")).contract["q0"])
    assert np.max(np.abs(np.asarray(states[-1]["q"][:26]) - q0)) < 0.05
    assert maps[-1]["column_count"] == 80

    # The perception process's log holds every cloud it received as a foxglove.PointCloud.
    clouds = []
    for schema, topic, message in _messages(perception_log):
        if topic == services["points"]:
            assert schema == "foxglove.PointCloud"
            clouds.append(message)
    # Frames sent before the perception process subscribed are not received (no history).
    assert result.clouds - 3 <= len(clouds) <= result.clouds
    for cloud in clouds:
        points = _foxglove_points(cloud)
        # A 0.1 s Mid-360 frame: about 20k beams, less the sky and the dropouts.
        assert 5_000 < len(points) <= tgmp.POINT_CAPACITY
        assert np.isfinite(points).all()
        # In the inverted sensor frame the floor is below the sensor: positive z.
        assert np.median(points[:, 2]) > 0.5
        q = cloud["pose"]["orientation"]
        assert abs(np.linalg.norm([q["w"], q["x"], q["y"], q["z"]]) - 1.0) < 1e-6


def test_the_gantry_holds_the_base_and_lets_go() -> None:
    """MuJoCo alone: a held robot keeps its spawn pose with its motors passive; released, the
    passive robot falls."""
    env = Sim2SimConfig(runtime_config=pathlib.Path("unused.toml")).env
    terrain = make_terrain("flat", 0, env)
    robot = SimRobot(env.robot, env.termination, terrain, 1000.0)
    spawn = robot.base_pos
    robot.held = True
    for _ in range(500):
        robot.step()
    np.testing.assert_array_equal(robot.base_pos, spawn)
    robot.held = False
    for _ in range(1500):
        robot.step()
    assert robot.fallen() and robot.base_pos[2] < spawn[2] - 0.2


def test_the_bridge_damps_when_the_runtime_is_killed(
    runtime_setup: tuple[pathlib.Path, pathlib.Path], tmp_path: pathlib.Path
) -> None:
    """A SIGKILLed runtime sends no damping command: the bridge's watchdog must damp by itself."""
    bins, fixture_config = runtime_setup
    config = _bundled_config(fixture_config, tmp_path)
    link = _link(config)
    assert link.command_timeout_s == 0.1
    assert link.damping_kd == 3.0
    assert not link.command_expired(), "no command has arrived: the motors stay passive"
    runtime = subprocess.Popen(
        [bins / "tgmp-runtime", "run", "-c", config], stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    kill = threading.Timer(3.0, runtime.kill)
    kill.start()
    try:
        cfg = Sim2SimConfig(runtime_config=config, duration=5.0, start_after=1e9)
        result = simulate(cfg, link)
    finally:
        kill.cancel()
        runtime.kill()
        runtime.communicate(timeout=30)
    assert runtime.returncode == -9
    assert result.commands > 50, "the runtime commanded the robot before it was killed"
    assert result.watchdog_trips == 1
    assert result.watchdog_t is not None and 1.0 < result.watchdog_t < 5.0
    assert link.command_expired()


def test_the_link_rejects_bad_messages(runtime_setup: tuple[pathlib.Path, pathlib.Path]) -> None:
    _, config = runtime_setup
    link = _link(config)
    with pytest.raises(ValueError, match=r"q must have shape \(28,\)"):
        link.publish_state(0, np.zeros(26), Q, Q, QUAT, V3, V3)
    bad = Q.copy()
    bad[3] = np.nan
    with pytest.raises(ValueError, match="qdot holds a non-finite value"):
        link.publish_state(0, Q, bad, Q, QUAT, V3, V3)
    with pytest.raises(ValueError, match="both base_pos and base_lin_vel"):
        link.publish_state(0, Q, Q, Q, QUAT, V3, V3, base_pos=V3)
    with pytest.raises(ValueError, match="more than the message capacity"):
        link.publish_points(0, V3, QUAT, np.zeros((tgmp.POINT_CAPACITY + 1, 3)))
    with pytest.raises(ValueError, match="request must be one of"):
        link.send_operator(0, V3, "jump")
    assert link.receive_command() is None
