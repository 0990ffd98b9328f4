"""Retargeting the CMU walk to the Kuavo: contact with the ground, joint limits, GMR output."""

from __future__ import annotations

import pickle
from pathlib import Path

import mujoco
import numpy as np
import pytest
from tgmp_train.data.bvh import load_bvh
from tgmp_train.data.gmr import load_gmr_pickle, save_gmr_pickle
from tgmp_train.data.kuavo_mujoco import KuavoMujoco
from tgmp_train.data.retarget import RetargetConfig, canonical_basis, retarget_bvh

#: Largest sole-centre height above or below the ground during stance, metres.
STANCE_TOLERANCE = 0.05
#: Bound on the 95th percentile of the stance sole heights, metres.
STANCE_TYPICAL = 0.02
#: Output frame rate of the test (the BVH is 120 Hz).
FPS = 20.0


@pytest.fixture(scope="module")
def retargeted(cmu_bvh: Path, kuavo):
    bvh = load_bvh(cmu_bvh)
    motion, report = retarget_bvh(bvh, kuavo, RetargetConfig(fps=FPS))
    return bvh, motion, report


def test_feet_stay_on_the_ground_during_stance(retargeted, kuavo) -> None:
    bvh, motion, _ = retargeted
    assert motion.fps == pytest.approx(FPS, rel=1e-3)
    assert motion.num_frames == len(range(0, bvh.num_frames, 6))
    # Stance is decided from the human: an ankle that is low and (nearly) still.
    step = round(bvh.fps / FPS)
    positions = bvh.forward_kinematics()[0][::step]
    human_ankles = positions[:, [bvh.index("LeftAnkle"), bvh.index("RightAnkle")]]
    speed = np.linalg.norm(np.gradient(human_ankles, 1.0 / FPS, axis=0), axis=2)
    low = human_ankles[..., 2] < np.percentile(human_ankles[..., 2], 10) + 0.03
    stance = (speed < 0.2) & low
    assert stance.sum() > 0.3 * stance.size
    # Sole centres from MuJoCo's own kinematics of the output (sites at the Rust points).
    soles = KuavoMujoco.build(kuavo).site_positions(motion.root_pos, motion.root_quat, motion.dof_pos)[:, :2]
    heights = soles[..., 2][stance]
    assert np.abs(heights).max() < STANCE_TOLERANCE, (
        f"stance sole heights in [{heights.min()}, {heights.max()}]"
    )
    assert soles[..., 2].min() > -STANCE_TOLERANCE, "a foot sinks into the ground"


def test_joint_limits_hold_against_mujoco_ranges(retargeted, kuavo) -> None:
    _, motion, report = retargeted
    model = KuavoMujoco.build(kuavo).model
    ranges = np.array([model.jnt_range[model.joint(n).id] for n in kuavo.joint_names])
    assert (motion.dof_pos >= ranges[:, 0] - 1e-9).all() and (motion.dof_pos <= ranges[:, 1] + 1e-9).all()
    assert report.clamp.max_excess < 1e-3


def test_the_robot_follows_the_human_scaled(retargeted) -> None:
    bvh, motion, report = retargeted
    assert 0.6 < report.leg_scale < 1.0
    assert report.foot_error_mean < 0.02
    assert report.wrist_error_mean < 0.1
    step = round(bvh.fps / FPS)
    positions = bvh.forward_kinematics()[0][::step] @ canonical_basis(bvh, RetargetConfig().human)
    hips = positions[:, bvh.index("Hips"), :2]
    human_path = (hips - hips[0]) * report.leg_scale
    robot_path = motion.root_pos[:, :2] - motion.root_pos[0, :2]
    assert np.abs(robot_path - human_path).max() < 0.15
    assert np.linalg.norm(robot_path[-1]) > 1.0, "the clip walks more than a metre"
    standing = motion.root_pos[:, 2]
    assert 0.45 < standing.min() and standing.max() < 0.95


def test_output_is_a_gmr_pickle_with_consistent_body_positions(retargeted, kuavo, tmp_path: Path) -> None:
    _, motion, _ = retargeted
    path = tmp_path / "cmu_walk_kuavo.pkl"
    save_gmr_pickle(motion, path)
    with path.open("rb") as f:
        plain = pickle.load(f)
    assert plain["root_rot"].shape == (motion.num_frames, 4)
    back = load_gmr_pickle(path)
    np.testing.assert_allclose(back.root_quat, motion.root_quat, atol=1e-12)
    np.testing.assert_allclose(back.dof_pos, motion.dof_pos)
    assert back.link_body_list is not None and "leg_l6_link" in back.link_body_list
    # local_body_pos agrees with MuJoCo forward kinematics of the read-back motion.
    kuavo_mj = KuavoMujoco.build(kuavo)
    data = mujoco.MjData(kuavo_mj.model)
    t = motion.num_frames // 2
    data.qpos[:] = kuavo_mj.qpos(back.root_pos[t], back.root_quat[t], back.dof_pos[t])
    mujoco.mj_kinematics(kuavo_mj.model, data)
    foot = kuavo_mj.model.body("leg_l6_link").id
    local = data.xmat[1].reshape(3, 3).T @ (data.xpos[foot] - data.xpos[1])
    np.testing.assert_allclose(
        back.local_body_pos[t, back.link_body_list.index("leg_l6_link")], local, atol=1e-9
    )


def test_an_output_rate_above_the_clip_rate_is_refused(cmu_bvh: Path, kuavo) -> None:
    from tgmp_train.data.errors import FrameRateError

    with pytest.raises(FrameRateError):
        retarget_bvh(load_bvh(cmu_bvh), kuavo, RetargetConfig(fps=500.0))
