"""Fixtures shared by the tests that start the runtime's real processes."""

from __future__ import annotations

import os
import pathlib
import subprocess
import sys

import pytest
from tgmp_train.sim2sim import services_toml

ROOT = pathlib.Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "crates" / "tgmp-runtime" / "tests" / "make_test_policy.py"
URDF = ROOT / "assets" / "robots" / "kuavo_s45" / "kuavo_s45.urdf"


def runtime_bin_dir() -> pathlib.Path:
    """The directory of the ``tgmp-runtime`` binaries: ``$TGMP_RUNTIME_BIN_DIR`` or the workspace's
    ``target/{debug,release}`` (``cargo build -p tgmp-runtime``); skips when absent, fails under CI.
    """
    candidates = []
    if "TGMP_RUNTIME_BIN_DIR" in os.environ:
        candidates.append(pathlib.Path(os.environ["TGMP_RUNTIME_BIN_DIR"]))
    candidates += [ROOT / "target" / "debug", ROOT / "target" / "release"]
    for d in candidates:
        if (d / "tgmp-runtime").exists() and (d / "tgmp-state-publisher").exists():
            return d
    reason = "tgmp-runtime binaries not built (cargo build -p tgmp-runtime, or set TGMP_RUNTIME_BIN_DIR)"
    if os.environ.get("CI"):
        pytest.fail(f"under CI the runtime binaries must exist: {reason}")
    pytest.skip(reason)


@pytest.fixture()
def runtime_setup(tmp_path: pathlib.Path) -> tuple[pathlib.Path, pathlib.Path]:
    """Builds a test policy and a config with per-test service names.

    Returns:
        The binaries' directory and the config file.
    """
    bins = runtime_bin_dir()
    template = subprocess.run(
        [bins / "tgmp-runtime", "contract-template", "--kp", "80", "--kd", "2"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    (tmp_path / "contract.json").write_text(template)
    policy = tmp_path / "policy.onnx"
    subprocess.run(
        [sys.executable, SCRIPT, "--contract", tmp_path / "contract.json", "--out", policy], check=True
    )
    prefix = f"tgmp-pytest/{os.getpid()}/{tmp_path.name}"
    config = tmp_path / "runtime.toml"
    config.write_text(
        f'robot-urdf = "{URDF}"\npolicy = "{policy}"\n'
        f"[gains]\nauto-walk = true\nstand-duration-s = 0.3\n{services_toml(prefix)}"
    )
    return bins, config
