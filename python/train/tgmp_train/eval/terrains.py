"""The evaluation terrains: the seven of the paper's success-rate table, in its layout, and flat ground.

The terrains themselves (kinds and generator parameters: gap 0.4 m, beam 0.35 m, stage 0.3 m, stairs
0.13 m x 0.28 m up and down, slopes of 15 degrees up and down, flat ground walked forward, each on an
8 m x 8 m tile) are configured once, in the environment's evaluation config
(``tgmp_train.envs.config.EvalConfig``); this module only fixes the table's column order and headers and
which terrains the trials run on. The paper's naturalness, diversity and smoothness figures span "all
terrains", flat-ground walking included, while its success-rate table has the seven columns only: flat
trials feed the motion metrics, and their success rate is reported apart from the table.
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
#: The evaluation terrain kinds of the success-rate table, in table order.
EVAL_TERRAINS: tuple[str, ...] = tuple(TABLE_COLUMNS)
#: Flat ground: a terrain of the motion metrics, not a column of the paper's success-rate table.
FLAT: str = "flat"
#: Every terrain the evaluation trials run on: the table's seven, then flat ground.
ALL_TERRAINS: tuple[str, ...] = (*EVAL_TERRAINS, FLAT)
_TITLES: Mapping[str, str] = MappingProxyType({**TABLE_COLUMNS, FLAT: "Flat"})


def column_title(kind: str) -> str:
    """The header of a terrain kind (the kind itself for a terrain the evaluation does not know).

    Args:
        kind: Terrain kind (docs/specification.md section 4).

    Returns:
        The header.
    """
    return _TITLES.get(kind, kind)


def in_table_order(kinds: list[str] | tuple[str, ...]) -> list[str]:
    """Sorts terrain kinds into the paper's column order, then flat; other kinds follow, in input order.

    Args:
        kinds: Terrain kinds.

    Returns:
        The sorted kinds.
    """
    known = [k for k in ALL_TERRAINS if k in kinds]
    return known + [k for k in kinds if k not in ALL_TERRAINS]


def in_success_table(kinds: list[str] | tuple[str, ...]) -> tuple[list[str], list[str]]:
    """Splits terrain kinds into the columns of the paper's success-rate table and the rest.

    Args:
        kinds: Terrain kinds.

    Returns:
        ``(table, other)``: the table's kinds in column order, the others (flat first) in
        :func:`in_table_order`.
    """
    ordered = in_table_order(kinds)
    return [k for k in ordered if k in TABLE_COLUMNS], [k for k in ordered if k not in TABLE_COLUMNS]
