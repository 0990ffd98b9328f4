"""Hostile motion files: byte mutations of real BVH, Leju CSV and GMR pickle files either load as a
valid motion or are refused with a `MotionError` that names the problem; never another exception,
a hang, NaN frames or a huge allocation (issue 17, item 6).

Examples per property: ``TGMP_FUZZ_EXAMPLES`` (default 150, the CI corpus run; set it to thousands
for a long run)."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from tgmp_train.data.bvh import load_bvh
from tgmp_train.data.errors import MotionError
from tgmp_train.data.gmr import load_gmr_pickle, save_gmr_pickle
from tgmp_train.data.leju import load_leju_csv
from tgmp_train.data.motion import Motion

T = TypeVar("T")

EXAMPLES = int(os.environ.get("TGMP_FUZZ_EXAMPLES", "150"))
FUZZ = settings(
    max_examples=EXAMPLES,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)

#: Tokens that stress a number parser.
HOSTILE_TOKENS = [
    b"nan",
    b"inf",
    b"-inf",
    b"1e999",
    b"-",
    b"",
    b"0x10",
    b"\xff\xfe",
    b"1,2",
    b"  ",
    b"\n",
    b"{",
    b"}",
]


@st.composite
def mutations(draw: st.DrawFn, data: bytes) -> bytes:
    """``data`` with a few of: a byte overwritten, a range deleted, random bytes or a hostile token
    inserted, or the tail cut off."""
    out = bytearray(data)
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(["flip", "delete", "insert", "token", "truncate"]))
        at = draw(st.integers(0, max(len(out) - 1, 0)))
        if op == "flip" and out:
            out[at] = draw(st.integers(0, 255))
        elif op == "delete":
            del out[at : at + draw(st.integers(1, 64))]
        elif op == "insert":
            out[at:at] = draw(st.binary(min_size=1, max_size=16))
        elif op == "token":
            out[at:at] = draw(st.sampled_from(HOSTILE_TOKENS))
        else:
            del out[at:]
    return bytes(out)


def _short_bvh(source: Path, frames: int) -> bytes:
    """The BVH's hierarchy and its first ``frames`` frames (a small, valid file)."""
    text = source.read_text()
    head, motion = text.split("MOTION", 1)
    lines = motion.strip().splitlines()
    body = [f"Frames: {frames}", lines[1], *lines[2 : 2 + frames]]
    return (head + "MOTION\n" + "\n".join(body) + "\n").encode()


def _short_csv(source: Path, rows: int) -> bytes:
    return ("\n".join(source.read_text().splitlines()[:rows]) + "\n").encode()


def _check_motion(motion: Motion) -> None:
    assert motion.num_frames > 0 and np.isfinite(motion.fps) and motion.fps > 0
    for array in (motion.root_pos, motion.root_quat, motion.dof_pos):
        assert np.all(np.isfinite(array))


@pytest.fixture(scope="module")
def bvh_bytes(cmu_bvh: Path) -> bytes:
    return _short_bvh(cmu_bvh, 8)


@pytest.fixture(scope="module")
def csv_bytes(shared_motions: Path) -> bytes:
    return _short_csv(shared_motions / "kuavo45_dance_rbd_states_0314_5deg_ik_8.csv", 12)


@pytest.fixture(scope="module")
def gmr_bytes(csv_bytes: bytes, tmp_path_factory: pytest.TempPathFactory) -> bytes:
    tmp = tmp_path_factory.mktemp("gmr")
    (tmp / "m.csv").write_bytes(csv_bytes)
    save_gmr_pickle(load_leju_csv(tmp / "m.csv"), tmp / "m.pkl")
    return (tmp / "m.pkl").read_bytes()


def test_the_unmutated_files_load(
    bvh_bytes: bytes, csv_bytes: bytes, gmr_bytes: bytes, tmp_path: Path
) -> None:
    for name, data in (("a.bvh", bvh_bytes), ("a.csv", csv_bytes), ("a.pkl", gmr_bytes)):
        (tmp_path / name).write_bytes(data)
    assert load_bvh(tmp_path / "a.bvh").num_frames == 8
    _check_motion(load_leju_csv(tmp_path / "a.csv"))
    _check_motion(load_gmr_pickle(tmp_path / "a.pkl"))


def _load_or_refuse(load: Callable[[Path], T], path: Path, data: bytes) -> T | None:
    """``load(path)`` with ``data`` written to ``path``; None when it is refused with a MotionError
    that says something."""
    path.write_bytes(data)
    try:
        return load(path)
    except MotionError as err:
        assert str(err)
        return None


@FUZZ
@given(data=st.data())
def test_a_mutated_bvh_loads_finite_or_is_refused(
    bvh_bytes: bytes, tmp_path: Path, data: st.DataObject
) -> None:
    bvh = _load_or_refuse(load_bvh, tmp_path / "m.bvh", data.draw(mutations(bvh_bytes)))
    if bvh is not None:
        assert bvh.num_frames > 0 and np.isfinite(bvh.frame_time) and bvh.frame_time > 0
        assert np.all(np.isfinite(bvh.frames)) and np.all(np.isfinite(bvh.offsets))
        assert bvh.frames.shape[1] == sum(len(c) for c in bvh.channels)


@FUZZ
@given(data=st.data())
def test_a_mutated_leju_csv_loads_finite_or_is_refused(
    csv_bytes: bytes, tmp_path: Path, data: st.DataObject
) -> None:
    motion = _load_or_refuse(load_leju_csv, tmp_path / "m.csv", data.draw(mutations(csv_bytes)))
    if motion is not None:
        _check_motion(motion)


@FUZZ
@given(data=st.data())
def test_a_mutated_gmr_pickle_loads_finite_or_is_refused(
    gmr_bytes: bytes, tmp_path: Path, data: st.DataObject
) -> None:
    motion = _load_or_refuse(load_gmr_pickle, tmp_path / "m.pkl", data.draw(mutations(gmr_bytes)))
    if motion is not None:
        _check_motion(motion)
