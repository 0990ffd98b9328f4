"""tgmp_train.data: motion loaders, retargeting, and the state-terrain dataset of the T-GMP prior.

- :mod:`~tgmp_train.data.motion`: the :class:`Motion` every loader returns, joint-limit clamping
  with a :class:`ClampReport`;
- :mod:`~tgmp_train.data.gmr`, :mod:`~tgmp_train.data.leju`, :mod:`~tgmp_train.data.bvh`: GMR
  pickles (restricted unpickler), Leju CSVs, BVH human motion; :func:`load_motion` picks by suffix;
- :mod:`~tgmp_train.data.retarget`: human BVH to the Kuavo by IK over MuJoCo (mink);
- :mod:`~tgmp_train.data.dataset`: the MCAP state-terrain dataset, its writer and T-step windows;
- :mod:`~tgmp_train.data.collect`: expert states and kinematic playback of a motion on a terrain.

Every bad input raises a subclass of :class:`MotionError`.
"""

from tgmp_train.data.bvh import BvhMotion, load_bvh
from tgmp_train.data.dataset import DatasetWriter, StateTerrainDataset, TerrainInfo, WindowSampler
from tgmp_train.data.errors import (
    DatasetError,
    EmptyMotionError,
    FrameRateError,
    MotionError,
    MotionFormatError,
    NonFiniteFrameError,
    UnsafePickleError,
    WrongRobotError,
)
from tgmp_train.data.gmr import load_gmr_pickle, save_gmr_pickle
from tgmp_train.data.leju import load_leju_csv
from tgmp_train.data.loaders import load_motion
from tgmp_train.data.motion import ClampReport, Motion, clamp_to_limits
from tgmp_train.data.robot import POLICY_JOINT_NAMES, STATE_DIM, RobotSpec

__all__ = [
    "POLICY_JOINT_NAMES",
    "STATE_DIM",
    "BvhMotion",
    "ClampReport",
    "DatasetError",
    "DatasetWriter",
    "EmptyMotionError",
    "FrameRateError",
    "Motion",
    "MotionError",
    "MotionFormatError",
    "NonFiniteFrameError",
    "RobotSpec",
    "StateTerrainDataset",
    "TerrainInfo",
    "UnsafePickleError",
    "WindowSampler",
    "WrongRobotError",
    "clamp_to_limits",
    "load_bvh",
    "load_gmr_pickle",
    "load_leju_csv",
    "load_motion",
    "save_gmr_pickle",
]
