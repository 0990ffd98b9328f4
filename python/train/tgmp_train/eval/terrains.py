"""The seven evaluation terrains as the paper's success-rate table lays them out.

The terrains themselves (kinds and generator parameters: gap 0.4 m, beam 0.35 m, stage 0.3 m, stairs
0.13 m x 0.28 m up and down, slopes of 15 degrees up and down, each on an 8 m x 8 m tile) are configured
once, in the environment's evaluation config (``tgmp_train.envs.config.EvalConfig``); this module only fixes
the table's column order and headers.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

#: Terrain kind -> column header, in the column order of the paper's success-rate table.
TABLE_COLUMNS: Mapping[str, str] = MappingProxyType(
    {
        "gap": "Gap",
        "beam": "Beam",
        "stage": "Stage",
        "stairs_up": "Stair Ascent",
        "stairs_down": "Stair Descent",
        "slope_up": "Slope Ascent",
        "slope_down": "Slope Descent",
    }
)
#: The evaluation terrain kinds in table order.
EVAL_TERRAINS: tuple[str, ...] = tuple(TABLE_COLUMNS)


def column_title(kind: str) -> str:
    """The table header of a terrain kind (the kind itself for a terrain outside the paper's table).

    Args:
        kind: Terrain kind (docs/specification.md section 4).

    Returns:
        The header.
    """
    return TABLE_COLUMNS.get(kind, kind)


def in_table_order(kinds: list[str] | tuple[str, ...]) -> list[str]:
    """Sorts terrain kinds into the paper's column order; kinds outside the table follow, in input order.

    Args:
        kinds: Terrain kinds.

    Returns:
        The sorted kinds.
    """
    known = [k for k in EVAL_TERRAINS if k in kinds]
    return known + [k for k in kinds if k not in TABLE_COLUMNS]
