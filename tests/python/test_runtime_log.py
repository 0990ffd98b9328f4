"""Runtime MCAP logs decode with the reference Python `mcap` reader (docs/specification.md section 7).

Runs the real processes (``tgmp-runtime`` and ``tgmp-state-publisher``) over iceoryx2 (binaries
and config from the ``runtime_setup`` fixture of ``conftest.py``).
"""

from __future__ import annotations

import base64
import json
import pathlib
import signal
import subprocess
import time

import numpy as np
from mcap.reader import make_reader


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
        len(t["proprio"]) == 425 and len(t["height_scan"]) == 63 and len(t["action"]) == 26 for t in ran
    )
    grids = next(v for k, v in by_topic.items() if k.endswith("perception/elevation"))
    for g in grids:
        cells = np.frombuffer(base64.b64decode(g["data"]), dtype="<f4")
        assert cells.size % g["column_count"] == 0
        assert g["row_stride"] == 4 * g["column_count"] and g["fields"][0]["type"] == 7
        np.testing.assert_array_equal(cells, 0.0)  # the publisher's flat ground at z = 0
    commands = next(v for k, v in by_topic.items() if k.endswith("robot/command"))
    assert all(len(c["q_target"]) == 28 for c in commands)


def test_a_run_log_decodes(runtime_setup: tuple[pathlib.Path, pathlib.Path], tmp_path: pathlib.Path) -> None:
    bins, config = runtime_setup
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
    runtime_setup: tuple[pathlib.Path, pathlib.Path], tmp_path: pathlib.Path
) -> None:
    bins, config = runtime_setup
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
