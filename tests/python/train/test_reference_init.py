"""Reference state initialisation: frame velocities against closed-form motions, glitch filtering,
and training resets placed on the ground as MuJoCo's collision detection sees it."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation
from tgmp_train.data.gmr import save_gmr_pickle
from tgmp_train.data.motion import Motion
from tgmp_train.envs import EnvConfig, KuavoEnv
from tgmp_train.envs.config import DomainRandConfig, ReferenceInitConfig, TerrainConfig
from tgmp_train.envs.reference_init import ReferenceFrames, ReferenceInitError

FPS = 50.0
SPEED = 0.6  # m/s along the heading
YAW_RATE = 0.4  # rad/s
PITCH = 0.1  # rad, constant forward lean


def turning_walk(frames: int = 80, q_rate: float = 0.5, pitch_rate: float = 0.0) -> Motion:
    """A base advancing at SPEED along its heading while turning at YAW_RATE, leaning by PITCH (plus
    ``pitch_rate`` t), every joint moving at ``q_rate`` / 10 from the default pose: every velocity is
    known in closed form."""
    t = np.arange(frames) / FPS
    yaw = 0.3 + YAW_RATE * t
    radius = SPEED / YAW_RATE
    pos = np.stack([radius * np.sin(yaw), -radius * np.cos(yaw), np.full_like(t, 0.85)], axis=1)
    pitch = PITCH + pitch_rate * t
    quat = Rotation.from_euler("ZY", np.stack([yaw, pitch], axis=1)).as_quat(scalar_first=True)
    q = np.tile(np.asarray(EnvConfig().robot.q0), (frames, 1)) + q_rate * t[:, None] * 0.1
    return Motion(fps=FPS, root_pos=pos, root_quat=quat, dof_pos=q)


def test_frame_velocities_match_the_closed_form_motion() -> None:
    frames = ReferenceFrames.from_motions([turning_walk()], 0.0, max_joint_vel=10.0, max_ang_vel=3.0)
    inner = slice(1, -1)  # central differences; the ends are one-sided
    # On a circle of radius v / w the velocity is tangent: v along the heading, nothing sideways. The
    # chord of a central difference shortens it by sin(w dt) / (w dt).
    chord = np.sin(YAW_RATE / FPS) / (YAW_RATE / FPS)
    np.testing.assert_allclose(frames.lin_vel[inner], [[SPEED * chord, 0.0, 0.0]] * 78, atol=1e-9)
    # Yaw about world z seen in a base pitched by PITCH: w (-sin p, 0, cos p).
    expected = YAW_RATE * np.array([-np.sin(PITCH), 0.0, np.cos(PITCH)])
    np.testing.assert_allclose(frames.ang_vel[inner], [expected] * 78, atol=1e-9)
    np.testing.assert_allclose(frames.qd[inner], 0.05, atol=1e-9)
    tilt = Rotation.from_quat(frames.tilt_quat, scalar_first=True)
    np.testing.assert_allclose(tilt.magnitude(), PITCH, atol=1e-9)
    np.testing.assert_allclose(tilt.apply([1.0, 0.0, 0.0])[:, 1], 0.0, atol=1e-9)  # heading removed


def test_angular_velocity_of_a_base_that_turns_and_pitches() -> None:
    rate = 0.5
    frames = ReferenceFrames.from_motions([turning_walk(pitch_rate=rate)], 0.0, 10.0, 3.0)
    pitch = PITCH + rate * np.arange(80) / FPS
    # R = Rz(yaw) Ry(pitch): w_body = yaw_rate (-sin p, 0, cos p) + (0, pitch_rate, 0).
    expected = np.stack([-YAW_RATE * np.sin(pitch), np.full(80, rate), YAW_RATE * np.cos(pitch)], axis=1)
    np.testing.assert_allclose(frames.ang_vel[1:-1], expected[1:-1], atol=1e-4)


def test_placing_turns_frames_to_the_given_heading() -> None:
    frames = ReferenceFrames.from_motions([turning_walk()], 0.0, 10.0, 3.0)
    heading = np.array([0.0, np.pi / 2, -2.0])
    quat, lin_vel, ang_vel = frames.place(np.array([5, 5, 5]), heading)
    forward = Rotation.from_quat(quat, scalar_first=True).apply([1.0, 0.0, 0.0])
    np.testing.assert_allclose(np.arctan2(forward[:, 1], forward[:, 0]), heading, atol=1e-9)
    np.testing.assert_allclose(np.arctan2(lin_vel[:, 1], lin_vel[:, 0]), heading, atol=1e-9)
    np.testing.assert_allclose(ang_vel, np.tile(frames.ang_vel[5], (3, 1)))


def test_standing_frames_and_retargeting_glitches_are_dropped() -> None:
    walk = turning_walk()
    stand = Motion(
        fps=FPS,
        root_pos=np.tile(walk.root_pos[:1], (20, 1)),
        root_quat=np.tile(walk.root_quat[:1], (20, 1)),
        dof_pos=np.tile(walk.dof_pos[:1], (20, 1)),
    )
    quat = walk.root_quat.copy()
    quat[40] = (Rotation.from_euler("z", 1.0) * Rotation.from_quat(quat[40], scalar_first=True)).as_quat(
        scalar_first=True
    )
    q = walk.dof_pos.copy()
    q[60, 3] += 0.5  # a 0.5 rad jump of one knee for one frame: 25 rad/s each way
    glitchy = Motion(fps=FPS, root_pos=walk.root_pos, root_quat=quat, dof_pos=q)
    kept = ReferenceFrames.from_motions([stand, glitchy], min_speed=0.25, max_joint_vel=10.0, max_ang_vel=3.0)
    # The standing clip goes; the yaw glitch at 40 and the knee glitch at 60 take their neighbours
    # with them (their steps towards the glitch are glitch-sized).
    assert kept.num_frames == 80 - 3 - 3
    assert np.all(np.abs(kept.qd) < 10.0)


def test_time_reversed_frames_are_the_frames_of_the_motion_played_backwards() -> None:
    walk = turning_walk(pitch_rate=0.5)
    backwards = Motion(
        fps=FPS, root_pos=walk.root_pos[::-1], root_quat=walk.root_quat[::-1], dof_pos=walk.dof_pos[::-1]
    )
    both = ReferenceFrames.from_motions([walk], 0.0, 10.0, 3.0, time_reversed=True)
    oracle = ReferenceFrames.from_motions([backwards], 0.0, 10.0, 3.0)
    forward = ReferenceFrames.from_motions([walk], 0.0, 10.0, 3.0)
    assert both.num_frames == 2 * oracle.num_frames == 160
    for name in ("tilt_quat", "lin_vel", "ang_vel", "q", "qd"):
        np.testing.assert_allclose(getattr(both, name)[:80], getattr(forward, name), err_msg=name)
        np.testing.assert_allclose(
            getattr(both, name)[80:], getattr(oracle, name)[::-1], atol=1e-9, err_msg=name
        )
    # Played backwards, the walk retreats along its heading at its speed.
    assert np.all(both.lin_vel[81:-1, 0] < -0.59)


def test_a_speed_cap_keeps_the_slower_frames() -> None:
    slow, fast = turning_walk(), turning_walk()
    fast.root_pos[:, :2] *= 2.0  # the same circle at twice the radius: twice the speed
    kept = ReferenceFrames.from_motions([slow, fast], 0.25, 10.0, 3.0, max_speed=0.9)
    assert kept.num_frames == 80
    np.testing.assert_allclose(np.linalg.norm(kept.lin_vel[1:-1, :2], axis=1), SPEED, atol=1e-3)
    with pytest.raises(ReferenceInitError, match="moves at 0.7-0.9 m/s"):
        ReferenceFrames.from_motions([slow], 0.7, 10.0, 3.0, max_speed=0.9)


def test_bad_reference_settings_are_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="fraction must lie in"):
        ReferenceInitConfig(motions=(tmp_path / "a.pkl",), fraction=1.5)
    with pytest.raises(ValueError, match="needs ReferenceInitConfig.motions"):
        ReferenceInitConfig(fraction=0.5)
    with pytest.raises(ValueError, match="max_ang_vel must be >= 0"):
        ReferenceInitConfig(max_ang_vel=float("nan"))
    with pytest.raises(ValueError, match=r"max_speed \(0.2\) must be >= min_speed \(0.25\)"):
        ReferenceInitConfig(max_speed=0.2)
    with pytest.raises(ReferenceInitError, match="at least one motion"):
        ReferenceFrames.from_motions([], 0.0, 10.0, 3.0)
    with pytest.raises(ReferenceInitError, match="no frame of the 1 motion"):
        ReferenceFrames.from_motions([turning_walk()], min_speed=5.0, max_joint_vel=10.0, max_ang_vel=3.0)


@pytest.fixture(scope="module")
def walk_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("rsi") / "walk.pkl"
    save_gmr_pickle(turning_walk(), path)
    return path


def reference_env(
    walk_file: Path,
    fraction: float,
    num_envs: int = 8,
    evaluation: bool = False,
    match_command: bool = False,
    time_reversed: bool = False,
) -> KuavoEnv:
    cfg = EnvConfig(
        num_envs=num_envs,
        terrain=TerrainConfig(kinds=("flat", "stairs_up")),
        domain_rand=DomainRandConfig(enabled=False),
        reference_init=ReferenceInitConfig(
            motions=(walk_file,), fraction=fraction, match_command=match_command, time_reversed=time_reversed
        ),
    )
    cfg.sim.nthread = 1
    return KuavoEnv(cfg, evaluation=evaluation)


def test_reference_resets_start_in_a_motion_frame_on_the_ground(walk_file: Path) -> None:
    env = reference_env(walk_file, fraction=1.0)
    frames = env.reference
    assert frames is not None
    # Joint positions and velocities are those of some frame, the base moves as that frame's does.
    match = np.argmin(np.abs(env.q.numpy()[:, None, :] - frames.q[None]).max(axis=2), axis=1)
    np.testing.assert_allclose(env.q, frames.q[match], atol=1e-12)
    np.testing.assert_allclose(env.qd, frames.qd[match], atol=1e-12)
    tilt = Rotation.from_quat(frames.tilt_quat[match], scalar_first=True)
    np.testing.assert_allclose(env.base_lin_vel, tilt.inv().apply(frames.lin_vel[match]), atol=1e-9)
    np.testing.assert_allclose(env.base_ang_vel, frames.ang_vel[match], atol=1e-9)
    np.testing.assert_allclose(env.projected_gravity, tilt.inv().apply([0.0, 0.0, -1.0]), atol=1e-9)
    # MuJoCo's collision detection: no foot touches at the spawn clearance (0.01 m); lowered by
    # 0.0105 m, every robot's lowest foot corner is 0.5 mm into the ground.
    clearance = env.cfg.robot.spawn_clearance
    for i in range(env.num_envs):
        model = env.backend.robot_models[i]
        data = mujoco.MjData(model)
        for drop, touching in ((clearance - 5e-4, False), (clearance + 5e-4, True)):
            data.qpos[:] = env.backend.qpos[i]
            data.qpos[env.layout.qpos_root + 2] -= drop
            mujoco.mj_forward(model, data)
            depth = min((c.dist for c in data.contact[: data.ncon]), default=np.inf)
            assert (data.ncon > 0) == touching, (i, drop)
            if touching:
                assert depth == pytest.approx(-5e-4, abs=1e-6)
    env.close()


def test_the_fraction_of_reference_resets_and_evaluation_starts(walk_file: Path) -> None:
    env = reference_env(walk_file, fraction=0.5, num_envs=200)
    at_rest = np.all(env.qd.numpy() == 0.0, axis=1)
    assert 70 <= int(at_rest.sum()) <= 130  # Binomial(200, 0.5): 5.6 standard deviations either side
    np.testing.assert_allclose(env.q[at_rest], np.tile(env.q0.numpy(), (int(at_rest.sum()), 1)))
    env.close()
    evaluation = reference_env(walk_file, fraction=1.0, num_envs=8, evaluation=True)
    assert evaluation.reference is None
    assert bool((evaluation.qd == 0.0).all())
    evaluation.close()


def test_robots_started_mid_stride_on_flat_tiles_are_commanded_to_walk_on(walk_file: Path) -> None:
    drawn = reference_env(walk_file, fraction=1.0, num_envs=16)
    matched = reference_env(walk_file, fraction=1.0, num_envs=16, match_command=True)
    np.testing.assert_allclose(matched.q, drawn.q)  # the same draws, the same frames
    traversal = matched.grid.tiles.traversal[matched.tile.numpy()]
    assert traversal.any() and not traversal.all()
    # The frame's forward speed (0.6 m/s less the central difference's chord), nothing else.
    flat = ~traversal
    np.testing.assert_allclose(matched.commands[flat, 0], matched.base_lin_vel[flat, 0], atol=0.01)
    np.testing.assert_allclose(matched.commands[~traversal, 0], SPEED, atol=0.01)
    np.testing.assert_allclose(matched.commands[~traversal, 1:], 0.0)
    # Traversal tiles keep their forward-speed command with heading hold.
    np.testing.assert_allclose(matched.commands[traversal], drawn.commands[traversal])
    assert not np.allclose(drawn.commands[~traversal].numpy(), matched.commands[~traversal].numpy())
    drawn.close()
    matched.close()


def test_robots_started_in_a_reversed_frame_are_commanded_to_walk_backward(walk_file: Path) -> None:
    env = reference_env(walk_file, fraction=1.0, num_envs=48, match_command=True, time_reversed=True)
    flat = ~env.grid.tiles.traversal[env.tile.numpy()]
    forward = env.base_lin_vel[flat, 0].numpy()
    backward = forward < 0.0
    # The turning walk at 0.6 m/s, played either way; commands follow the frame, clipped to the
    # backward range's end (-0.5 m/s).
    assert 4 <= int(backward.sum()) <= int(flat.sum()) - 4
    np.testing.assert_allclose(np.abs(forward), SPEED, atol=0.01)
    low = env.cfg.commands.lin_vel_x[0]
    np.testing.assert_allclose(env.commands[flat, 0], np.clip(forward, low, None), atol=0.01)
    assert low > -SPEED and np.all(env.commands[flat, 0].numpy()[backward] == low)
    # A fifth of a second on, the reversed starts still move backward (their momentum), the others forward.
    zero = torch.zeros((env.num_envs, 26))
    for _ in range(int(round(0.2 / env.dt))):
        env.step(zero)
    moved = env.base_lin_vel[flat, 0].numpy()
    assert np.median(moved[backward]) < 0.0 < np.median(moved[~backward])
    env.close()
