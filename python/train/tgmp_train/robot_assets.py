"""Where the robot model the package ships lives.

The project's Kuavo 4Pro URDF (``assets/robots/kuavo_s45/kuavo_s45.urdf`` in the repository) is
installed with the package as ``tgmp_train/assets/kuavo_s45.urdf`` (a link to the repository file
in a checkout, a copy in an installed wheel), so the default robot is found however the package was
installed.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

#: The project's robot description (docs/specification.md section 1).
KUAVO_URDF: Path = Path(str(files("tgmp_train") / "assets" / "kuavo_s45.urdf"))
