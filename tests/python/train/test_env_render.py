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
