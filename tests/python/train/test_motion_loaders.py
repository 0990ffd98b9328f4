"""Motion loaders: Leju CSV, GMR pickles (restricted unpickler), BVH; validation and clamping."""

from __future__ import annotations

import os
import pickle
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from tgmp_train.data.bvh import load_bvh
from tgmp_train.data.errors import (
    EmptyMotionError,
    FrameRateError,
    MotionFormatError,
    NonFiniteFrameError,
    UnsafePickleError,
    WrongRobotError,
)
from tgmp_train.data.gmr import load_gmr_pickle, save_gmr_pickle
from tgmp_train.data.leju import load_leju_csv
from tgmp_train.data.loaders import load_motion
from tgmp_train.data.motion import Motion, clamp_to_limits
from tgmp_train.data.robot import POLICY_JOINT_NAMES, default_urdf_path


def urdf_limits() -> np.ndarray:
    """Policy-joint limits read straight from the URDF XML (independent of tgmp)."""
    root = ET.parse(default_urdf_path()).getroot()
    limits = {
        j.get("name"): (float(j.find("limit").get("lower")), float(j.find("limit").get("upper")))
        for j in root.findall("joint")
        if j.find("limit") is not None
    }
    return np.array([limits[n] for n in POLICY_JOINT_NAMES])


def small_motion(frames: int = 20, fps: float = 50.0) -> Motion:
    t = np.arange(frames) / fps
    dof = np.tile(np.array([0.0, 0.0, -0.28, 0.62, -0.34, 0.0] * 2 + [0.0] * 14), (frames, 1))
    dof[:, 12] = 0.3 * np.sin(2 * np.pi * t)
    quat = Rotation.from_euler("z", (0.5 * t)[:, None]).as_quat(scalar_first=True)
    return Motion(fps=fps, root_pos=np.c_[t, 0 * t, 0.85 + 0 * t], root_quat=quat, dof_pos=dof)


def gmr_dict(motion: Motion) -> dict:
    return {
        "fps": motion.fps,
        "root_pos": motion.root_pos,
        "root_rot": motion.root_quat[:, [1, 2, 3, 0]],
        "dof_pos": motion.dof_pos,
        "local_body_pos": None,
        "link_body_list": None,
    }


def test_leju_csv_matches_an_independent_parse(leju_csv: Path) -> None:
    raw = np.loadtxt(leju_csv, delimiter=",")
    motion = load_leju_csv(leju_csv)
    assert motion.num_frames == raw.shape[0] == 4372
    assert motion.fps == 100.0
    np.testing.assert_allclose(motion.root_pos, raw[:, 1:4])
    np.testing.assert_allclose(motion.dof_pos, raw[:, 8:34])
    quat = raw[:, 4:8] / np.linalg.norm(raw[:, 4:8], axis=1, keepdims=True)
    np.testing.assert_allclose(motion.root_quat, quat, atol=1e-12)
    # The file's own joint velocities agree with the finite differences of its positions.
    rms = np.sqrt(np.mean((motion.dof_vel() - raw[:, 40:66]) ** 2))
    assert rms < 0.1 * np.sqrt(np.mean(raw[:, 40:66] ** 2))


def test_clamping_reports_what_the_urdf_limits_say(leju_csv: Path, kuavo) -> None:
    raw = np.loadtxt(leju_csv, delimiter=",")[:, 8:34]
    limits = urdf_limits()
    np.testing.assert_allclose(kuavo.lower, limits[:, 0])
    np.testing.assert_allclose(kuavo.upper, limits[:, 1])
    excess = np.maximum(limits[:, 0] - raw, raw - limits[:, 1])
    outside = excess > 1e-9
    motion, report = load_motion(leju_csv, kuavo)
    assert report.clamped
    assert report.values_clamped == outside.sum()
    assert report.frames_clamped == outside.any(axis=1).sum()
    assert report.max_excess == pytest.approx(excess.max())
    assert "leg_l6_joint" in report.per_joint
    assert "clamped" in str(report)
    assert (motion.dof_pos >= limits[:, 0]).all() and (motion.dof_pos <= limits[:, 1]).all()
    inside = ~outside
    np.testing.assert_array_equal(motion.dof_pos[inside], raw[inside])
    unchanged, clean = clamp_to_limits(motion, kuavo)
    assert not clean.clamped and unchanged is motion


def test_gmr_pickle_written_by_hand_reads_with_wxyz(tmp_path: Path) -> None:
    motion = small_motion()
    content = gmr_dict(motion)
    content["local_body_pos"] = np.random.default_rng(0).normal(size=(motion.num_frames, 3, 3))
    content["link_body_list"] = ["base_link", "leg_l6_link", "leg_r6_link"]
    content["fps"] = np.float64(50.0)
    path = tmp_path / "gmr.pkl"
    path.write_bytes(pickle.dumps(content, protocol=5))
    loaded = load_gmr_pickle(path)
    np.testing.assert_allclose(loaded.root_quat, motion.root_quat)
    np.testing.assert_allclose(loaded.dof_pos, motion.dof_pos)
    np.testing.assert_allclose(loaded.local_body_pos, content["local_body_pos"])
    assert loaded.link_body_list == tuple(content["link_body_list"])
    assert loaded.fps == 50.0


def test_gmr_kuavo_layout_with_head_columns_drops_the_head(tmp_path: Path) -> None:
    motion = small_motion()
    content = gmr_dict(motion)
    content["dof_pos"] = np.c_[motion.dof_pos, np.full((motion.num_frames, 2), 0.1)]
    path = tmp_path / "gmr28.pkl"
    path.write_bytes(pickle.dumps(content))
    np.testing.assert_allclose(load_gmr_pickle(path).dof_pos, motion.dof_pos)


def test_gmr_writer_round_trips_and_stays_plain_gmr(tmp_path: Path) -> None:
    motion = small_motion()
    path = tmp_path / "ours.pkl"
    save_gmr_pickle(motion, path)
    with path.open("rb") as f:
        plain = pickle.load(f)
    assert {"fps", "root_pos", "root_rot", "dof_pos", "local_body_pos", "link_body_list"} <= plain.keys()
    np.testing.assert_allclose(plain["root_rot"], motion.root_quat[:, [1, 2, 3, 0]])
    back = load_gmr_pickle(path)
    np.testing.assert_allclose(back.root_quat, motion.root_quat)
    np.testing.assert_allclose(back.root_pos, motion.root_pos)
    assert back.joint_names == POLICY_JOINT_NAMES


class _Exploit:
    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


@pytest.mark.parametrize("protocol", [2, 4, 5])
def test_malicious_pickle_is_refused_without_running(tmp_path: Path, protocol: int) -> None:
    marker = tmp_path / "pwned"
    content = gmr_dict(small_motion())
    content["dof_pos"] = _Exploit(marker)
    path = tmp_path / "evil.pkl"
    path.write_bytes(pickle.dumps(content, protocol=protocol))
    with pytest.raises(UnsafePickleError, match="system"):
        load_gmr_pickle(path)
    assert not marker.exists()


def test_pickle_calling_builtins_eval_is_refused(tmp_path: Path) -> None:
    class Eval:
        def __reduce__(self):
            return (eval, ("1 + 1",))

    path = tmp_path / "eval.pkl"
    path.write_bytes(pickle.dumps({"fps": Eval()}))
    with pytest.raises(UnsafePickleError, match="builtins.eval"):
        load_gmr_pickle(path)


def test_wrong_robot_is_refused(tmp_path: Path) -> None:
    motion = small_motion()
    content = gmr_dict(motion)
    content["dof_pos"] = motion.dof_pos[:, :20]
    path = tmp_path / "g1.pkl"
    path.write_bytes(pickle.dumps(content))
    with pytest.raises(WrongRobotError, match="20 joints"):
        load_gmr_pickle(path)
    content = gmr_dict(motion)
    content["joint_names"] = list(POLICY_JOINT_NAMES[:5]) + ["left_knee_joint"] + list(POLICY_JOINT_NAMES[6:])
    path.write_bytes(pickle.dumps(content))
    with pytest.raises(WrongRobotError, match="left_knee_joint"):
        load_gmr_pickle(path)
    csv = tmp_path / "other.csv"
    csv.write_text("\n".join(",".join(["0.0"] * 60) for _ in range(3)))
    with pytest.raises(WrongRobotError, match="60"):
        load_leju_csv(csv)


def test_non_finite_frames_are_refused(tmp_path: Path) -> None:
    content = gmr_dict(small_motion())
    content["dof_pos"] = content["dof_pos"].copy()
    content["dof_pos"][7, 3] = np.nan
    path = tmp_path / "nan.pkl"
    path.write_bytes(pickle.dumps(content))
    with pytest.raises(NonFiniteFrameError, match="frame 7"):
        load_gmr_pickle(path)
    row = ["0.0"] * 66
    row[10] = "inf"
    csv = tmp_path / "inf.csv"
    csv.write_text(
        ",".join(["0.0"] * 4 + ["1.0"] + ["0.0"] * 61) + "\n" + ",".join(row[:4] + ["1.0"] + row[5:])
    )
    with pytest.raises(NonFiniteFrameError):
        load_leju_csv(csv)


@pytest.mark.parametrize("fps", [0.0, -30.0, float("nan"), None, "fast"])
def test_bad_or_missing_fps_is_refused(tmp_path: Path, fps) -> None:
    content = gmr_dict(small_motion())
    if fps is None:
        del content["fps"]
    else:
        content["fps"] = fps
    path = tmp_path / "fps.pkl"
    path.write_bytes(pickle.dumps(content))
    with pytest.raises(FrameRateError):
        load_gmr_pickle(path)


@pytest.mark.parametrize("suffix", [".pkl", ".csv", ".bvh"])
def test_empty_files_are_refused(tmp_path: Path, suffix: str) -> None:
    path = tmp_path / f"empty{suffix}"
    path.write_bytes(b"")
    with pytest.raises(EmptyMotionError):
        load_bvh(path) if suffix == ".bvh" else (
            load_gmr_pickle(path) if suffix == ".pkl" else load_leju_csv(path)
        )


def test_a_pickle_with_no_frames_and_an_unknown_suffix_are_refused(tmp_path: Path, kuavo) -> None:
    content = gmr_dict(small_motion())
    content.update(root_pos=np.zeros((0, 3)), root_rot=np.zeros((0, 4)), dof_pos=np.zeros((0, 26)))
    path = tmp_path / "none.pkl"
    path.write_bytes(pickle.dumps(content))
    with pytest.raises(EmptyMotionError):
        load_gmr_pickle(path)
    with pytest.raises(MotionFormatError, match="unknown motion format"):
        load_motion(tmp_path / "motion.npz", kuavo)


def test_resample_is_linear_in_joints_and_slerps_the_base() -> None:
    motion = small_motion(frames=101, fps=100.0)
    half = motion.resample(50.0)
    assert half.num_frames == 51
    np.testing.assert_allclose(half.dof_pos, motion.dof_pos[::2], atol=1e-12)
    up = motion.resample(300.0)
    t = np.arange(up.num_frames) / 300.0
    np.testing.assert_allclose(up.root_yaw(), 0.5 * t, atol=1e-9)
    np.testing.assert_allclose(up.dof_pos[:, 12], 0.3 * np.sin(2 * np.pi * t), atol=2e-3)


def test_cmu_bvh_hierarchy_frames_and_bone_lengths(cmu_bvh: Path) -> None:
    bvh = load_bvh(cmu_bvh)
    assert bvh.num_frames == 995
    assert bvh.fps == pytest.approx(120.0, rel=1e-3)
    assert sum(1 for c in bvh.channels if c) == 31
    assert bvh.channels[bvh.index("Hips")] == (
        "Xposition",
        "Yposition",
        "Zposition",
        "Zrotation",
        "Yrotation",
        "Xrotation",
    )
    assert bvh.channels[bvh.index("LeftShoulder")] == ("Zrotation", "Xrotation", "Yrotation")
    positions, rotations = bvh.forward_kinematics()
    for j, parent in enumerate(bvh.parents):
        if parent >= 0:
            bone = np.linalg.norm(positions[:, j] - positions[:, parent], axis=1)
            np.testing.assert_allclose(bone, np.linalg.norm(bvh.offsets[j]), atol=1e-9)
    np.testing.assert_allclose(np.linalg.det(rotations), 1.0, atol=1e-9)
    head, toe = positions[:, bvh.index("Head")], positions[:, bvh.index("LeftToe")]
    assert (head[:, 2] > toe[:, 2] + 0.5).all(), "z must be up"
    assert 1.1 < np.median(head[:, 2] - toe[:, 2]) < 1.6, "lengths must be in metres"


def test_bvh_rotation_order_units_and_up_axis(tmp_path: Path) -> None:
    text = """HIERARCHY
ROOT root
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT child
  {
    OFFSET 100 0 0
    CHANNELS 3 Zrotation Yrotation Xrotation
    End Site
    {
      OFFSET 0 50 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.01
10 20 30 90 30 0 0 0 0
0 0 0 0 0 0 0 90 0
"""
    path = tmp_path / "tiny.bvh"
    path.write_text(text)
    bvh = load_bvh(path, scale=0.01, up_axis="y")
    positions, _ = bvh.forward_kinematics()
    root_rot = Rotation.from_euler("ZXY", [90, 30, 0], degrees=True).as_matrix()
    child_file = np.array([0.1, 0.2, 0.3]) + root_rot @ np.array([1.0, 0.0, 0.0])
    to_z_up = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]])
    np.testing.assert_allclose(positions[0, 1], to_z_up @ child_file, atol=1e-12)
    child_rot = Rotation.from_euler("ZYX", [0, 90, 0], degrees=True).as_matrix()
    end_file = np.array([1.0, 0.0, 0.0]) + child_rot @ np.array([0.0, 0.5, 0.0])
    np.testing.assert_allclose(positions[1, 2], to_z_up @ end_file, atol=1e-12)
    same = load_bvh(path, scale=0.01, up_axis="z").forward_kinematics()[0]
    np.testing.assert_allclose(same[0, 1], child_file, atol=1e-12)


def one_joint_bvh(
    channels: str = "Xrotation", frames: str = "1", frame_time: str = "0.1", rows: str = "0"
) -> str:
    return (
        f"HIERARCHY\nROOT a\n{{\nOFFSET 0 0 0\nCHANNELS 1 {channels}\n}}\n"
        f"MOTION\nFrames: {frames}\nFrame Time: {frame_time}\n{rows}\n"
    )


@pytest.mark.parametrize(
    ("body", "error"),
    [
        (one_joint_bvh(channels="Wrotation"), MotionFormatError),
        (one_joint_bvh(frames="2"), MotionFormatError),
        (one_joint_bvh(frame_time="0"), FrameRateError),
        (one_joint_bvh(frames="0", rows=""), EmptyMotionError),
        (one_joint_bvh(rows="nan"), NonFiniteFrameError),
        (one_joint_bvh().replace("}\n", ""), MotionFormatError),
        (one_joint_bvh().replace("MOTION", "MOTON"), MotionFormatError),
    ],
)
def test_bad_bvh_is_refused(tmp_path: Path, body: str, error: type[Exception]) -> None:
    path = tmp_path / "bad.bvh"
    path.write_text(body)
    with pytest.raises(error):
        load_bvh(path)
