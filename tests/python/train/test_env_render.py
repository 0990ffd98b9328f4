"""The off-screen renderer writes PNG frames of a rollout (skipped without an EGL library)."""

from __future__ import annotations

import ctypes.util
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image


@pytest.mark.skipif(ctypes.util.find_library("EGL") is None, reason="no EGL library for off-screen rendering")
def test_render_writes_png_frames(tmp_path: Path) -> None:
    out = tmp_path / "frames"
    command = [
        sys.executable,
        "-m",
        "tgmp_train.envs.render",
        "--out",
        str(out),
        "--seconds",
        "0.1",
        "--width",
        "160",
        "--height",
        "120",
        "--env.terrain.kinds",
        "flat",
        "--env.terrain.num-rows",
        "1",
    ]
    result = subprocess.run(command, capture_output=True, text=True, env={**os.environ, "MUJOCO_GL": "egl"})
    assert result.returncode == 0, result.stderr
    frames = sorted(out.glob("frame_*.png"))
    assert len(frames) == 5
    image = np.asarray(Image.open(frames[-1]))
    assert image.shape == (120, 160, 3)
    assert image.std() > 5.0, "the frame should show a scene, not a flat colour"


@pytest.mark.skipif(ctypes.util.find_library("EGL") is None, reason="no EGL library for off-screen rendering")
def test_render_runs_a_committed_checkpoint_on_its_runs_environment_with_a_held_command(
    tmp_path: Path,
) -> None:
    """The walking campaign's milestone, on the gains and gait clock of its run, commanded forward:
    its frames differ from those of the robot holding q0 (zero actions) from the same start."""
    repo = Path(__file__).resolve().parents[3]
    frames = {}
    for name, extra in (
        ("policy", ["--policy", str(repo / "models/walk_flat_s2/model_325.pt.xz")]),
        ("zero", []),
    ):
        out = tmp_path / name
        command = [
            sys.executable, "-m", "tgmp_train.envs.render", "--out", str(out), "--seconds", "0.4",
            "--width", "160", "--height", "120", "--env.terrain.kinds", "flat", "--env.terrain.num-rows", "1",
            "--command", "0.5", "0.0", "0.0", *extra,
        ]  # fmt: skip
        result = subprocess.run(
            command, capture_output=True, text=True, env={**os.environ, "MUJOCO_GL": "egl"}
        )
        assert result.returncode == 0, result.stderr
        frames[name] = sorted(out.glob("frame_*.png"))
        assert len(frames[name]) == 20
    last = [np.asarray(Image.open(frames[name][-1])).astype(float) for name in ("policy", "zero")]
    assert np.abs(last[0] - last[1]).mean() > 1.0, "the policy's robot should move unlike the zero-action one"


def test_render_names_a_policy_file_that_is_missing(tmp_path: Path) -> None:
    command = [
        sys.executable,
        "-m",
        "tgmp_train.envs.render",
        "--out",
        str(tmp_path / "f"),
        "--policy",
        "nope.pt",
    ]
    result = subprocess.run(command, capture_output=True, text=True, env={**os.environ, "MUJOCO_GL": "egl"})
    assert result.returncode != 0 and "nope.pt: no such file" in result.stderr
