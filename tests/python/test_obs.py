"""`tgmp.ObservationBuilder` against the layout of docs/specification.md section 2, and
`tgmp.ExpertStateBuilder` against MuJoCo's kinematics."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest
import tgmp

REPO_ROOT = Path(__file__).resolve().parents[2]
PROJECT_URDF = REPO_ROOT / "assets" / "robots" / "kuavo_s45" / "kuavo_s45.urdf"
N = 4


def random_frame(rng: np.random.Generator, n: int) -> dict[str, np.ndarray]:
    return {
        "base_ang_vel": rng.normal(size=(n, 3)),
        "projected_gravity": rng.normal(size=(n, 3)),
        "q": rng.normal(size=(n, 26)),
        "qdot": rng.normal(scale=20.0, size=(n, 26)),
        "last_action": rng.normal(size=(n, 26)),
    }


def expected_frame(frame: dict[str, np.ndarray], config: dict) -> np.ndarray:
    """o_t (n, 84) written from the contract: [w, g, q - q0, qdot, a_prev], scaled then clipped."""
    parts = [
        frame["base_ang_vel"] * config["ang_vel_scale"],
        frame["projected_gravity"] * config["gravity_scale"],
        (frame["q"] - np.asarray(config["q0"])) * config["joint_pos_scale"],
        frame["qdot"] * config["joint_vel_scale"],
        frame["last_action"] * config["last_action_scale"],
    ]
    return np.clip(np.concatenate(parts, axis=1), -config["clip"], config["clip"])


def test_proprio_is_the_history_oldest_first_then_the_command() -> None:
    rng = np.random.default_rng(0)
    builder = tgmp.ObservationBuilder(N, clip=30.0)
    config = builder.config
    frames = [random_frame(rng, N) for _ in range(8)]
    builder.reset(list(range(N)), **frames[0])
    for frame in frames[1:]:
        builder.push(**frame)
    command = rng.normal(size=(N, 3))
    out = builder.proprio(command)
    assert out.shape == (N, 425) and out.dtype == np.float64
    history = np.concatenate([expected_frame(f, config) for f in frames[3:]], axis=1)
    np.testing.assert_allclose(out[:, :420], history, rtol=0, atol=1e-15)
    np.testing.assert_allclose(out[:, 420:423], np.clip(command * np.array(config["command_scale"]), -30, 30))
    # No gait period: the clock's two entries are zero and there is no phase.
    np.testing.assert_array_equal(out[:, 423:], 0.0)
    assert builder.gait_phase() is None


def test_gait_clock_counts_ticks_from_each_reset() -> None:
    rng = np.random.default_rng(3)
    period = 40
    builder = tgmp.ObservationBuilder(N, gait_period_steps=period)
    assert builder.config["gait_period_steps"] == period
    builder.reset(range(N), **random_frame(rng, N))
    for _ in range(57):
        builder.push(**random_frame(rng, N))
    builder.reset([1], **random_frame(rng, 1))
    builder.push(**random_frame(rng, N))
    phase = np.array([58 % period, 1, 58 % period, 58 % period]) / period
    np.testing.assert_allclose(builder.gait_phase(), phase, rtol=0, atol=1e-15)
    out = builder.proprio(np.zeros((N, 3)))
    clock = np.stack([np.sin(2 * np.pi * phase), np.cos(2 * np.pi * phase)], axis=1)
    np.testing.assert_allclose(out[:, 423:], clock, rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="gait_period_steps"):
        tgmp.ObservationBuilder(1, gait_period_steps=1)


def test_reset_fills_the_history_of_one_robot() -> None:
    rng = np.random.default_rng(1)
    builder = tgmp.ObservationBuilder(N)
    builder.reset(np.arange(N), **random_frame(rng, N))
    builder.push(**random_frame(rng, N))
    before = builder.proprio(np.zeros((N, 3)))
    fresh = random_frame(rng, 1)
    builder.reset([2], **fresh)
    after = builder.proprio(np.zeros((N, 3)))
    np.testing.assert_array_equal(after[[0, 1, 3]], before[[0, 1, 3]])
    np.testing.assert_allclose(
        after[2, :420], np.tile(expected_frame(fresh, builder.config)[0], 5), atol=1e-15
    )


def test_writes_into_caller_buffers() -> None:
    rng = np.random.default_rng(2)
    builder = tgmp.ObservationBuilder(N)
    builder.reset(range(N), **random_frame(rng, N))
    buffer = np.full((N, 425), np.nan)
    returned = builder.proprio(np.zeros((N, 3)), out=buffer)
    assert returned is buffer and np.isfinite(buffer).all()
    raw = rng.uniform(-3.0, 1.0, size=(N, 9, 7))
    scan_buffer = np.empty((N, 63))
    builder.height_scan(raw, out=scan_buffer)
    low, high = builder.config["height_scan_clip"]
    np.testing.assert_array_equal(scan_buffer, np.clip(raw.reshape(N, 63), low, high))
    with pytest.raises(ValueError, match="shape"):
        builder.proprio(np.zeros((N, 3)), out=np.empty((N, 422)))


def test_custom_q0_and_bad_inputs() -> None:
    q0 = np.linspace(-0.5, 0.5, 26)
    builder = tgmp.ObservationBuilder(1, q0=q0, joint_pos_scale=2.0)
    assert builder.config["q0"] == pytest.approx(q0.tolist())
    frame = {k: np.zeros_like(v) for k, v in random_frame(np.random.default_rng(3), 1).items()}
    frame["q"] = q0[None, :] + 0.1
    builder.reset([0], **frame)
    np.testing.assert_allclose(builder.proprio(np.zeros((1, 3)))[0, 6:32], 0.2)
    bad = dict(frame, qdot=np.zeros((1, 25)))
    with pytest.raises(ValueError, match=r"qdot must have shape \(1, 26\)"):
        builder.push(**bad)
    with pytest.raises(ValueError, match="non-finite"):
        builder.push(**dict(frame, q=np.full((1, 26), np.nan)))
    with pytest.raises(ValueError, match="out of range"):
        builder.reset([1], **frame)
    with pytest.raises(ValueError, match="height_scan_clip"):
        tgmp.ObservationBuilder(1, height_scan_clip=(0.5, -1.0))


def test_expert_state_matches_mujoco() -> None:
    robot = tgmp.RobotModel.from_urdf(PROJECT_URDF)
    expert = tgmp.ExpertStateBuilder(robot)
    assert expert.state_dim == 64
    rng = np.random.default_rng(4)
    limits = robot.joint_limits[:26]
    q = rng.uniform(limits[:, 0], limits[:, 1], size=(20, 26))
    qdot = rng.normal(size=(20, 26))
    states = expert.build(q, qdot)
    assert states.shape == (20, 64)
    np.testing.assert_array_equal(states[:, :26], q)
    np.testing.assert_array_equal(states[:, 26:52], qdot)
    model = mujoco.MjModel.from_xml_path(str(PROJECT_URDF))
    data = mujoco.MjData(model)
    sole = np.array([0.5 * (0.17084 - 0.073164), 0.0, -0.0595])
    points = [
        ("leg_l6_link", sole),
        ("leg_r6_link", sole),
        ("zarm_l7_link", [0, -0.03, -0.17]),
        ("zarm_r7_link", [0, 0.03, -0.17]),
    ]
    for i in range(20):
        data.qpos[:26] = q[i]
        data.qpos[26:] = 0.0
        mujoco.mj_kinematics(model, data)
        for k, (link, point) in enumerate(points):
            b = model.body(link).id
            expected = data.xpos[b] + data.xmat[b].reshape(3, 3) @ np.asarray(point)
            np.testing.assert_allclose(states[i, 52 + 3 * k : 55 + 3 * k], expected, atol=1e-9)


def test_base_frame_matches_scipy_rotations() -> None:
    """tgmp.base_frame (the runtime's base-frame math) against scipy, unnormalised quaternions too."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(3)
    quat = rng.normal(size=(64, 4))
    vel = rng.normal(size=(64, 3))
    gravity, yaw, lin = tgmp.base_frame(quat, vel)
    rotation = Rotation.from_quat(quat[:, [1, 2, 3, 0]])  # scipy is (x, y, z, w); it normalises
    np.testing.assert_allclose(gravity, rotation.inv().apply([0.0, 0.0, -1.0]), atol=1e-12)
    np.testing.assert_allclose(lin, rotation.inv().apply(vel), atol=1e-12)
    heading = rotation.apply([1.0, 0.0, 0.0])
    np.testing.assert_allclose(yaw, np.arctan2(heading[:, 1], heading[:, 0]), atol=1e-12)
    with pytest.raises(ValueError, match="zero norm"):
        tgmp.base_frame(np.zeros((1, 4)), np.zeros((1, 3)))
    with pytest.raises(ValueError, match=r"\(N, 4\)"):
        tgmp.base_frame(np.zeros((2, 3)), np.zeros((2, 3)))
