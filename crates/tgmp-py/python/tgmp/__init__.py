"""tgmp: terrain-conditioned generative motion priors for humanoid locomotion.

The geometry core (robot kinematics, terrain ray casts, height scans, foothold distances,
elevation maps) is implemented once in Rust and shared by training and deployment; this package
exposes it to Python. Batch arrays are numpy, float32 or float64, C-contiguous.
"""

from tgmp import _tgmp
from tgmp._tgmp import *  # noqa: F403

__all__ = [name for name in dir(_tgmp) if not name.startswith("_")]
