"""Train/deploy parity end to end: a recorded sim2sim episode through both observation paths.

The bundled recording (`assets/sim2sim/recording.mcap`) was written by the runtime driving the
MuJoCo bridge over iceoryx2: every robot state, elevation map and operator command it handled, in
the order it handled them, and at every policy tick the `proprio` and `height_scan` it fed the
network and the action it got back. Here the same states, maps and commands go through the
training environment's observation path (`tgmp_train.envs.observations.ObservationPath`, the code
`KuavoEnv` builds its observations with, with the environment's own q0 and the base-frame math
`KuavoEnv` uses) and must give bit-identical policy inputs at every tick; onnxruntime (an
independent executor) on those inputs must give the logged actions. The log is read with the
reference `mcap` reader.
"""

from __future__ import annotations

import base64
import json

import numpy as np
import onnxruntime as ort
import pytest
import tgmp
import tomllib
from conftest import ROOT
from mcap.reader import make_reader
from tgmp_train.envs import EnvConfig
from tgmp_train.envs.observations import ActorFrame, ObservationPath

BUNDLE = ROOT / "assets" / "sim2sim"
N = tgmp.NUM_ACTIONS


def _read(path):
    """(run metadata, [(topic, decoded JSON)] in file order) of a runtime log."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        meta = next(m.metadata for m in reader.iter_metadata() if m.name == "tgmp.run")
    with open(path, "rb") as f:
        messages = [(c.topic, json.loads(m.data)) for _, c, m in make_reader(f).iter_messages()]
    return meta, messages


def _floats(values) -> np.ndarray:
    return np.array([float(v) for v in values], dtype=np.float64)


def _heights(grid: dict) -> tuple[np.ndarray, tuple[float, float], float]:
    """The map (rows along x, cols along y) of a logged `foxglove.Grid`, its origin and cell size."""
    assert grid["cell_stride"] == 4 and grid["fields"][0]["type"] == 7
    rows = grid["column_count"]
    cells = np.frombuffer(base64.b64decode(grid["data"]), dtype="<f4")
    heights = np.ascontiguousarray(cells.reshape(-1, rows).T, dtype=np.float64)
    origin = (grid["pose"]["position"]["x"], grid["pose"]["position"]["y"])
    return heights, origin, grid["cell_size"]["x"]


@pytest.fixture(scope="module")
def recording():
    return _read(BUNDLE / "recording.mcap")


def test_the_runtime_and_the_environment_compute_the_same_policy_inputs(recording) -> None:
    meta, messages = recording
    contract = json.loads(meta["contract"])
    config = tomllib.loads(meta["config"])
    # The environment's q0, observation scales and scan pattern are the deployed contract's.
    q0 = np.asarray(EnvConfig().robot.q0, dtype=np.float64)
    assert q0.tolist() == contract["q0"]
    obs = contract["observation"]
    # The environment's gait clock (if the policy has one) runs with the contract's period.
    path = ObservationPath(1, q0, gait_period_steps=obs.get("gait_period_steps", 0))
    built = path.builder.config
    assert obs["history_len"] == tgmp.HISTORY_LEN
    scales = ["ang_vel_scale", "gravity_scale", "joint_pos_scale", "joint_vel_scale", "last_action_scale"]
    assert [t["scale"] for t in obs["frame"]] == [built[k] for k in scales]
    assert obs["command_scale"] == built["command_scale"] and obs["clip"] == built["clip"]
    scan_cfg = contract["height_scan"]
    assert scan_cfg["clip"] == built["height_scan_clip"] and scan_cfg["scale"] == built["height_scan_scale"]
    scanner = tgmp.HeightScanner()
    assert float(scanner.resolution) == scan_cfg["resolution"]
    assert tuple(float(v) for v in scanner.offset) == (scan_cfg["x_min"], scan_cfg["y_min"])
    max_velocity = np.asarray(config["safety"]["max-velocity-command"])
    clip = contract["action_clip"]

    state = grid = None
    command = np.zeros(3)
    last_action = np.zeros(N)
    walking = False
    checked = 0
    for topic, m in messages:
        if topic == "tgmp/robot/state":
            state = m
        elif topic == "tgmp/perception/elevation":
            heights, origin, resolution = _heights(m)
            grid = (tgmp.fill_nan_min(heights, 5, 1), origin, resolution)
        elif topic == "tgmp/operator/command":
            # The runtime's safety clamp on operator input, then the command as training sees it.
            command = np.clip(_floats(m["velocity"]), -max_velocity, max_velocity)
        elif topic == "tgmp/runtime/tick":
            if not m["policy_ran"]:
                walking = False
                continue
            if not walking:
                # Entering walking starts a new episode: fresh history, no previous action.
                path.restart(np.array([0]))
                last_action = np.zeros(N)
                walking = True
            quat = _floats(state["base_quat"])[None]
            gravity, yaw, _ = tgmp.base_frame(quat, np.zeros((1, 3)))
            frame = ActorFrame(
                base_ang_vel=_floats(state["gyro"])[None],
                projected_gravity=gravity,
                q=_floats(state["q"])[None, :N],
                qdot=_floats(state["qdot"])[None, :N],
                last_action=last_action[None],
            )
            heights, origin, resolution = grid
            base = _floats(state["base_pos"])[None]
            raw = tgmp.sample_patch(heights, origin, resolution, base, yaw, scanner=scanner)
            proprio, scan = path.observe(frame, command[None], raw)
            logged_proprio = np.asarray(m["proprio"], dtype=np.float32)
            logged_scan = np.asarray(m["height_scan"], dtype=np.float32)
            tick = m["tick"]
            np.testing.assert_array_equal(
                proprio[0].astype(np.float32), logged_proprio, err_msg=f"tick {tick}"
            )
            np.testing.assert_array_equal(scan[0].astype(np.float32), logged_scan, err_msg=f"tick {tick}")
            action = np.asarray(m["action"], dtype=np.float32)
            last_action = np.clip(action, -clip, clip).astype(np.float64)
            checked += 1
    assert checked >= 100, f"only {checked} policy ticks in the recording"


def test_onnxruntime_on_the_logged_inputs_gives_the_logged_actions(recording) -> None:
    _, messages = recording
    session = ort.InferenceSession(str(BUNDLE / "policy.onnx"), providers=["CPUExecutionProvider"])
    ticks = [m for topic, m in messages if topic == "tgmp/runtime/tick" and m["policy_ran"]]
    proprio = np.asarray([m["proprio"] for m in ticks], dtype=np.float32)
    scan = np.asarray([m["height_scan"] for m in ticks], dtype=np.float32)
    (action,) = session.run(["action"], {"proprio": proprio, "height_scan": scan})
    logged = np.asarray([m["action"] for m in ticks], dtype=np.float32)
    assert len(ticks) >= 100
    # Two executors (the runtime's and onnxruntime) agree to float32 rounding, not bit for bit.
    np.testing.assert_allclose(action, logged, rtol=0, atol=1e-5)
