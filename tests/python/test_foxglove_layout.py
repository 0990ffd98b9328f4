"""The Foxglove layout shipped with the sim2sim recording: every panel it places is configured, and
every message path it plots resolves in the bundled recording (read with the reference mcap
reader), so opening the recording with the layout shows data in every panel."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

mcap_reader = pytest.importorskip("mcap.reader", reason="the reference mcap reader is not installed")

ASSETS = Path(__file__).resolve().parents[2] / "assets" / "sim2sim"
LAYOUT = ASSETS / "foxglove_layout.json"
RECORDING = ASSETS / "recording.mcap"

# A Foxglove message path as the layout writes it: a quoted topic, then .field and [index] steps.
PATH = re.compile(r'^"(?P<topic>[^"]+)"(?P<rest>(\.[A-Za-z_][A-Za-z0-9_]*|\[\d+\])*)$')
STEP = re.compile(r"\.([A-Za-z_][A-Za-z0-9_]*)|\[(\d+)\]")


def _panels(node: object) -> list[str]:
    if isinstance(node, str):
        return [node]
    assert isinstance(node, dict) and {"first", "second"} <= set(node), node
    return _panels(node["first"]) + _panels(node["second"])


def _first_messages() -> dict[str, dict]:
    first: dict[str, dict] = {}
    schemas: dict[str, str] = {}
    with RECORDING.open("rb") as f:
        reader = mcap_reader.make_reader(f)
        for schema, channel, message in reader.iter_messages():
            schemas.setdefault(channel.topic, schema.name)
            first.setdefault(channel.topic, json.loads(message.data))
    first["__schemas__"] = schemas
    return first


def _resolve(path: str, first: dict[str, dict]) -> object:
    match = PATH.match(path)
    assert match, f"not a quoted-topic message path: {path}"
    topic = match["topic"]
    assert topic in first, f"{path}: topic {topic!r} has no message in the recording"
    value: object = first[topic]
    for field, index in STEP.findall(match["rest"]):
        if field:
            assert isinstance(value, dict) and field in value, f"{path}: no field {field!r}"
            value = value[field]
        else:
            assert isinstance(value, list) and int(index) < len(value), f"{path}: index {index} out of range"
            value = value[int(index)]
    return value


def test_every_placed_panel_is_configured_and_every_configured_panel_placed() -> None:
    layout = json.loads(LAYOUT.read_text())
    placed = _panels(layout["layout"])
    assert sorted(placed) == sorted(layout["configById"]), "panels placed vs configured"
    assert len(set(placed)) == len(placed)


def test_every_plotted_path_resolves_to_a_number_or_a_name_in_the_recording() -> None:
    layout = json.loads(LAYOUT.read_text())
    first = _first_messages()
    plotted = 0
    for panel, config in layout["configById"].items():
        kind = panel.split("!")[0]
        if kind in ("Plot", "StateTransitions"):
            for series in config["paths"]:
                value = _resolve(series["value"], first)
                expected = (int, float) if kind == "Plot" else (str,)
                assert isinstance(value, expected) and not isinstance(value, bool), (panel, series)
                plotted += 1
        elif kind == "RawMessages":
            assert isinstance(_resolve(config["topicPath"], first), dict)
        elif kind == "3D":
            for topic in config["topics"]:
                assert first["__schemas__"].get(topic) == "foxglove.Grid", topic
                assert first[topic]["frame_id"] == config["followTf"]
        else:
            pytest.fail(f"panel kind {kind!r} is not checked by this test")
    assert plotted >= 10
