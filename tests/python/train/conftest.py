"""Shared fixtures of the training-package tests: the reference motions and the project robot."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

REPO = Path(__file__).resolve().parents[3]
SHARED_MOTIONS = REPO.parent / "shared" / "motions"
LEJU_CSV = "kuavo45_dance_rbd_states_0314_5deg_ik_8.csv"
CMU_BVH = "cmu_131_01_start_walk_stop_scaled_m.bvh"


@pytest.fixture(scope="session")
def shared_motions() -> Path:
    """../shared/motions, or a skip when it is absent."""
    if not (SHARED_MOTIONS / LEJU_CSV).is_file():
        pytest.skip(f"../shared is absent: {SHARED_MOTIONS} holds no reference motions")
    return SHARED_MOTIONS


@pytest.fixture(scope="session")
def leju_csv(shared_motions: Path) -> Path:
    """The Leju Kuavo 4Pro whole-body motion (100 Hz CSV)."""
    return shared_motions / LEJU_CSV


@pytest.fixture(scope="session")
def cmu_bvh(shared_motions: Path) -> Path:
    """The CMU 131_01 start-walk-stop human clip (BVH, metres, y up)."""
    return shared_motions / CMU_BVH


@pytest.fixture(scope="session")
def kuavo():
    """The project's Kuavo 4Pro robot spec (project URDF through tgmp.RobotModel)."""
    from tgmp_train.data.robot import RobotSpec

    return RobotSpec.from_urdf()


@pytest.fixture
def single_thread():
    """Tiny tensors: one intra-op torch thread avoids oversubscribing a shared CPU (modules use it
    with ``pytestmark = pytest.mark.usefixtures("single_thread")``)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)
