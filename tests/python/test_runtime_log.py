"""Runtime MCAP logs decode with the reference Python `mcap` reader (CONTRACTS section 7).

Runs the real processes (``tgmp-runtime`` and ``tgmp-state-publisher``) over iceoryx2. The
binaries are looked up in ``$TGMP_RUNTIME_BIN_DIR`` or the workspace's ``target/{debug,release}``
(build them with ``cargo build -p tgmp-runtime``); the tests skip when they are absent.
"""

from __future__ import annotations

import base64
import json
import os
import pathlib
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from mcap.reader import make_reader

ROOT = pathlib.Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "crates" / "tgmp-runtime" / "tests" / "make_test_policy.py"
URDF = ROOT / "assets" / "robots" / "kuavo_s45" / "kuavo_s45.urdf"


def _bin_dir() -> pathlib.Path:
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
def setup(tmp_path: pathlib.Path) -> tuple[pathlib.Path, pathlib.Path]:
    """Builds a test policy and a config with per-test service names.

    Returns:
        The binaries' directory and the config file.
    """
    bins = _bin_dir()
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
    services = "\n".join(
        f'{key} = "{prefix}/{name}"'
        for key, name in [
            ("robot-state", "robot/state"),
            ("robot-command", "robot/command"),
            ("points", "perception/points"),
            ("elevation", "perception/elevation"),
            ("operator", "operator/command"),
            ("status", "runtime/status"),
        ]
    )
    config = tmp_path / "runtime.toml"
    config.write_text(
        f'robot-urdf = "{URDF}"\npolicy = "{policy}"\n'
        f"[gains]\nauto-walk = true\nstand-duration-s = 0.3\n[services]\n{services}\n"
    )
    return bins, config


def _decode_all(path: pathlib.Path) -> dict[str, list[dict]]:
    """Decodes every message of a log with the reference reader, by topic."""
    by_topic: dict[str, list[dict]] = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None, "the log has no summary section: it was not finished"
        for schema, channel, message in reader.iter_messages():
            assert channel.message_encoding == "json"
            assert schema is not None and schema.encoding == "jsonschema"
            json.loads(schema.data)
            by_topic.setdefault(channel.topic, []).append(json.loads(message.data))
    return by_topic


def _check_contents(by_topic: dict[str, list[dict]]) -> None:
    ticks = next(v for k, v in by_topic.items() if k == "tgmp/runtime/tick")
    ran = [t for t in ticks if t["policy_ran"]]
    assert ran, "the policy never ran"
    assert all(
        len(t["proprio"]) == 423 and len(t["height_scan"]) == 63 and len(t["action"]) == 26 for t in ran
    )
    grids = next(v for k, v in by_topic.items() if k.endswith("perception/elevation"))
    for g in grids:
        cells = np.frombuffer(base64.b64decode(g["data"]), dtype="<f4")
        assert cells.size % g["column_count"] == 0
        assert g["row_stride"] == 4 * g["column_count"] and g["fields"][0]["type"] == 7
        np.testing.assert_array_equal(cells, 0.0)  # the publisher's flat ground at z = 0
    commands = next(v for k, v in by_topic.items() if k.endswith("robot/command"))
    assert all(len(c["q_target"]) == 28 for c in commands)


def test_a_run_log_decodes(setup: tuple[pathlib.Path, pathlib.Path], tmp_path: pathlib.Path) -> None:
    bins, config = setup
    log = tmp_path / "run.mcap"
    pub = subprocess.Popen([bins / "tgmp-state-publisher", "--config", config, "--duration", "4"])
    try:
        subprocess.run(
            [bins / "tgmp-runtime", "run", "--config", config, "--ticks", "80", "--log", log],
            check=True,
            timeout=60,
        )
    finally:
        pub.wait(timeout=60)
    by_topic = _decode_all(log)
    assert len(by_topic["tgmp/runtime/tick"]) == 80
    _check_contents(by_topic)
    events = by_topic["tgmp/runtime/events"]
    assert [e["to"] for e in events] == ["standing", "walking"]


def test_sigint_mid_run_finishes_the_log(
    setup: tuple[pathlib.Path, pathlib.Path], tmp_path: pathlib.Path
) -> None:
    bins, config = setup
    log = tmp_path / "run.mcap"
    pub = subprocess.Popen([bins / "tgmp-state-publisher", "--config", config, "--duration", "5"])
    rt = subprocess.Popen([bins / "tgmp-runtime", "run", "--config", config, "--log", log])
    try:
        time.sleep(2.0)
        rt.send_signal(signal.SIGINT)
        assert rt.wait(timeout=20) == 0
    finally:
        pub.wait(timeout=60)
    by_topic = _decode_all(log)
    assert len(by_topic["tgmp/runtime/tick"]) > 20
    _check_contents(by_topic)
