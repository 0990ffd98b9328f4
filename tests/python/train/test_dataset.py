"""The state-terrain dataset: MCAP layout (reference reader), windows, splits, kinematic playback."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import tgmp
import torch
from mcap.reader import make_reader
from mcap.writer import Writer
from tgmp_train.data.collect import (
    CollectConfig,
    collect,
    expert_states,
    place_motion,
    play_motion_on_terrain,
)
from tgmp_train.data.dataset import (
    SCHEMA_NAME,
    STEP_SCHEMA,
    TOPIC,
    DatasetWriter,
    StateTerrainDataset,
    TerrainInfo,
    WindowSampler,
)
from tgmp_train.data.errors import DatasetError
from tgmp_train.data.kuavo_mujoco import KuavoMujoco
from tgmp_train.data.leju import load_leju_csv

HORIZON = 16


def tagged_steps(episode: int, length: int) -> tuple[np.ndarray, np.ndarray]:
    """States whose first two numbers are (episode, step); height maps filled with the episode."""
    states = np.zeros((length, 64))
    states[:, 0] = episode
    states[:, 1] = np.arange(length)
    states[:, 2:] = np.random.default_rng(episode).normal(size=(length, 62))
    return states, np.full((length, 9, 7), -0.8 + 0.01 * episode)


def write_interleaved(path: Path, lengths: list[int]) -> None:
    """Two streams interleaved step by step, as a vectorised rollout would feed the writer."""
    with DatasetWriter(path, dt=0.02, description="test") as writer:
        episodes = iter(enumerate(lengths))
        cursor: dict[int, tuple[int, int, int]] = {}
        for stream in (0, 1):
            e, n = next(episodes)
            writer.begin_episode(TerrainInfo("stairs_up", {"step_height": 0.05 * (e + 1)}, seed=e), stream)
            cursor[stream] = (e, n, 0)
        while cursor:
            rows = []
            for stream, (e, n, k) in cursor.items():
                states, maps = tagged_steps(e, n)
                rows.append((stream, states[k], maps[k]))
            writer.add_steps(
                np.stack([r[1] for r in rows]), np.stack([r[2] for r in rows]), np.array([r[0] for r in rows])
            )
            for stream, (e, n, k) in list(cursor.items()):
                if k + 1 < n:
                    cursor[stream] = (e, n, k + 1)
                    continue
                writer.end_episode(stream)
                del cursor[stream]
                nxt = next(episodes, None)
                if nxt is not None:
                    writer.begin_episode(
                        TerrainInfo("stairs_up", {"step_height": 0.05 * (nxt[0] + 1)}, nxt[0]), stream
                    )
                    cursor[stream] = (nxt[0], nxt[1], 0)


def test_every_message_decodes_with_the_reference_reader(tmp_path: Path) -> None:
    lengths = [30, 17, 45, 16]
    path = tmp_path / "data.mcap"
    write_interleaved(path, lengths)
    with path.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert [s.name for s in summary.schemas.values()] == [SCHEMA_NAME]
        schema = next(iter(summary.schemas.values()))
        assert schema.encoding == "jsonschema"
        assert json.loads(schema.data) == STEP_SCHEMA
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        assert float(metadata["tgmp.dataset"]["dt"]) == 0.02
        f.seek(0)
        messages = [json.loads(m.data) for _, _, m in make_reader(f).iter_messages(topics=[TOPIC])]
    assert len(messages) == sum(lengths)
    required = STEP_SCHEMA["required"]
    for message in messages:
        assert all(key in message for key in required)
        assert len(message["state"]) == 64 and len(message["height_map"]) == 63
    by_episode: dict[int, list[dict]] = {}
    for message in messages:
        by_episode.setdefault(message["episode"], []).append(message)
    assert sorted(len(v) for v in by_episode.values()) == sorted(lengths)
    for steps in by_episode.values():
        e = int(steps[0]["state"][0])
        states, maps = tagged_steps(e, lengths[e])
        np.testing.assert_allclose([s["state"] for s in steps], states)
        np.testing.assert_allclose([s["height_map"] for s in steps], maps.reshape(-1, 63))
        assert steps[0]["terrain"] == {
            "kind": "stairs_up",
            "seed": e,
            "params": {"step_height": 0.05 * (e + 1)},
        }


def test_loader_and_windows_never_cross_episodes(tmp_path: Path) -> None:
    lengths = [30, 17, 45, 16, 8]
    path = tmp_path / "data.mcap"
    write_interleaved(path, lengths)
    data = StateTerrainDataset.load(path)
    assert data.num_steps == sum(lengths) and data.dt == 0.02
    assert sorted(data.episode_lengths.tolist()) == sorted(lengths)
    for start, n, terrain in zip(data.episode_starts, data.episode_lengths, data.terrains, strict=True):
        episode = int(data.states[start, 0])
        assert terrain.seed == episode and n == lengths[episode]
        np.testing.assert_array_equal(data.states[start : start + n, 1], np.arange(n))
    sampler = WindowSampler(data, HORIZON)
    assert sampler.num_windows == sum(max(0, n - HORIZON + 1) for n in lengths)
    states, maps = sampler.sample(2000, torch.Generator().manual_seed(0))
    assert states.shape == (2000, HORIZON, 64) and maps.shape == (2000, HORIZON, 9, 7)
    assert (states[:, :, 0] == states[:, :1, 0]).all(), "a window crosses an episode boundary"
    assert (states[:, 1:, 1] - states[:, :-1, 1] == 1).all(), "a window skips steps"
    assert (states[:, :, 0] != 4).all(), "the 8-step episode holds no window"
    assert torch.allclose(maps[:, :, 0, 0], -0.8 + 0.01 * states[:, :, 0])
    firsts = {tuple(x) for x in states[:, 0, :2].tolist()}
    assert len(firsts) > 0.9 * sampler.num_windows, "sampling does not cover the windows"


def test_split_holds_out_the_end_of_every_episode(tmp_path: Path) -> None:
    path = tmp_path / "data.mcap"
    write_interleaved(path, [200, 100, 20])
    train, held = StateTerrainDataset.load(path).split(0.2, HORIZON)
    assert held.num_episodes == 2 and train.num_episodes == 3
    train_steps = {(int(a), int(b)) for a, b in train.states[:, :2]}
    held_steps = {(int(a), int(b)) for a, b in held.states[:, :2]}
    assert not train_steps & held_steps
    assert len(train_steps) + len(held_steps) == 320
    assert {(0, 199), (1, 99)} <= held_steps and (2, 19) in train_steps


def test_block_split_spreads_the_held_out_stretches(tmp_path: Path) -> None:
    path = tmp_path / "data.mcap"
    write_interleaved(path, [400, 30])
    train, held = StateTerrainDataset.load(path).split(0.25, HORIZON, blocks=4)
    assert held.num_episodes == 4 and held.num_steps == 100
    held_steps = sorted(int(b) for a, b in held.states[:, :2] if a == 0)
    assert held_steps == [s for block in range(4) for s in range(100 * block + 75, 100 * block + 100)]
    assert train.num_steps + held.num_steps == 430
    # More blocks than the episode can hold: as many as it can (a block needs 65 steps here).
    _, held = StateTerrainDataset.load(path).split(0.25, HORIZON, blocks=40)
    assert held.num_episodes == 400 // 65


def test_short_clips_hold_out_as_many_blocks_as_they_can(tmp_path: Path) -> None:
    # Two clips of 9 s and 10 s at 50 Hz (the CMU walks' length), the prior's defaults: 10 % in
    # 10 blocks of 16-step windows need 161-step blocks, so the clips hold 2 and 3 blocks.
    path = tmp_path / "data.mcap"
    write_interleaved(path, [450, 500])
    train, held = StateTerrainDataset.load(path).split(0.1, 16, blocks=10)
    assert held.num_episodes == 5
    assert all(n >= 16 for n in held.episode_lengths) and all(n >= 16 for n in train.episode_lengths)
    assert train.num_steps + held.num_steps == 950
    assert 0.09 <= held.num_steps / 950 <= 0.11
    short = tmp_path / "short.mcap"
    write_interleaved(short, [12, 30])
    with pytest.raises(DatasetError, match="long enough"):
        StateTerrainDataset.load(short).split(0.1, 16, blocks=10)


def test_bad_files_and_bad_steps_are_refused(tmp_path: Path) -> None:
    other = tmp_path / "other.mcap"
    with other.open("wb") as f:
        writer = Writer(f)
        writer.start()
        schema = writer.register_schema("Other", "jsonschema", b"{}")
        channel = writer.register_channel(TOPIC, "json", schema)
        writer.add_message(channel, 0, b"{}", 0)
        writer.finish()
    with pytest.raises(DatasetError, match="Other|schema|JSON"):
        StateTerrainDataset.load(other)
    good = tmp_path / "good.mcap"
    write_interleaved(good, [20, 20])
    truncated = tmp_path / "truncated.mcap"
    truncated.write_bytes(good.read_bytes()[:200])
    with pytest.raises(DatasetError):
        StateTerrainDataset.load(truncated)
    empty = tmp_path / "empty.mcap"
    DatasetWriter(empty, 0.02).close()
    with pytest.raises(DatasetError, match="no steps"):
        StateTerrainDataset.load(empty)
    with DatasetWriter(tmp_path / "x.mcap", 0.02) as writer:
        with pytest.raises(ValueError, match="no open episode"):
            writer.add_steps(np.zeros((1, 64)), np.zeros((1, 9, 7)))
        writer.begin_episode(TerrainInfo("flat"))
        with pytest.raises(ValueError, match=r"\(N, 64\)"):
            writer.add_steps(np.zeros((1, 60)), np.zeros((1, 9, 7)))
        with pytest.raises(ValueError, match="finite"):
            writer.add_steps(np.full((1, 64), np.nan), np.zeros((1, 9, 7)))


def test_playing_the_leju_motion_on_flat_ground(leju_csv: Path, kuavo, tmp_path: Path) -> None:
    motion = load_leju_csv(leju_csv).subsample(4)
    terrain = tgmp.Terrain.generate("flat")
    scanner = tgmp.HeightScanner()
    x0, y0, ground = terrain.tile_info.start
    placed = place_motion(motion, x0 + 1.0, y0 - 0.5, 0.7, z_offset=ground)
    np.testing.assert_allclose(placed.root_yaw()[0], 0.7, atol=1e-9)
    np.testing.assert_allclose(
        placed.root_pos[0], [x0 + 1.0, y0 - 0.5, motion.root_pos[0, 2] + ground], atol=1e-12
    )
    path = tmp_path / "flat.mcap"
    with DatasetWriter(path, dt=0.04) as writer:
        steps = play_motion_on_terrain(placed, kuavo, terrain, TerrainInfo("flat"), writer, scanner)
    data = StateTerrainDataset.load(path)
    assert steps == data.num_steps == placed.num_frames
    expected = np.clip(ground - placed.root_pos[:, 2], *scanner.clip)
    np.testing.assert_allclose(
        data.height_maps, np.broadcast_to(expected[:, None, None], (steps, 9, 7)), atol=1e-5
    )
    q, qdot, ee = data.states[:, :26], data.states[:, 26:52], data.states[:, 52:].reshape(-1, 4, 3)
    np.testing.assert_allclose(q, placed.dof_pos, atol=1e-6)
    np.testing.assert_allclose(qdot, np.gradient(placed.dof_pos, 0.04, axis=0), atol=1e-4)
    # End effectors: MuJoCo's kinematics of the URDF, base at the origin (root frame).
    mj = KuavoMujoco.build(kuavo)
    frames = [0, steps // 2, steps - 1]
    sites = mj.site_positions(np.zeros((3, 3)), np.tile([1.0, 0, 0, 0], (3, 1)), placed.dof_pos[frames])
    np.testing.assert_allclose(ee[frames], sites, atol=1e-5)
    np.testing.assert_allclose(expert_states(placed, kuavo), data.states, atol=1e-5)


def test_collect_command_writes_one_episode_per_motion(leju_csv: Path, tmp_path: Path) -> None:
    out = tmp_path / "collected.mcap"
    steps = collect(CollectConfig(motions=[leju_csv, leju_csv], out=out, terrain_kind="flat", dt=0.05))
    data = StateTerrainDataset.load(out)
    assert data.num_episodes == 2 and data.num_steps == steps
    assert data.terrains[0].kind == "flat" and data.dt == 0.05
    # Placed on the tile's start: every scan point hits the flat ground a base height below.
    flat = data.height_maps.reshape(-1, 63)
    np.testing.assert_allclose(flat, np.broadcast_to(flat[:, :1], flat.shape), atol=1e-6)
    assert ((flat > -1.0) & (flat < -0.6)).all()


def test_kinematic_playback_scans_with_the_observation_clip() -> None:
    """Datasets from motion playback and the policy's observation clip height maps the same way:
    over a bottomless gap the scan reads the observation's lower clip, not a deeper one."""
    assert tgmp.HeightScanner().clip == tuple(tgmp.HEIGHT_SCAN_CLIP)
    # Two slabs with top at z = 0 and a bottomless gap between x = 0.15 and 0.45.
    slabs = tgmp.Terrain.from_boxes(
        np.array([[-2.425, 0.0, -0.5], [2.725, 0.0, -0.5]]), np.array([[2.575, 5.0, 0.5], [2.275, 5.0, 0.5]])
    )
    values = tgmp.HeightScanner().scan(slabs, np.array([[0.0, 0.0, 0.85]]), np.zeros(1))
    assert values.min() == tgmp.HEIGHT_SCAN_CLIP[0]
    assert values.max() == pytest.approx(-0.85)
