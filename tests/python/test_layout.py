"""The shared layout is defined once, in Rust: the `tgmp` constants match the contract's sizes, and
no Python module of the project defines one of them itself.

`duplicates` cannot see a copy across languages, so this test reads the Python sources: a
module-level name that holds a shared constant must be computed from `tgmp`, and the literal
values that used to be retyped (the base height, the standing pose) must not appear at all.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

tgmp = pytest.importorskip("tgmp", reason="the tgmp bindings are not built (maturin develop)")

REPO = Path(__file__).resolve().parents[2]
#: The Python sources of the checkout (not the copies `pip install` leaves in `build/`).
SOURCES = [
    p
    for root in (REPO / "python", REPO / "crates" / "tgmp-py" / "python")
    for p in sorted(root.rglob("*.py"))
    if "build" not in p.relative_to(root).parts
]

#: Module-level names that hold a shared constant wherever they appear in the Python code.
SHARED_NAMES = {
    "NUM_ACTIONS", "NUM_MOTORS", "ACTOR_FRAME_DIM", "HISTORY_LEN", "HISTORY_DIM", "COMMAND_DIM",
    "GAIT_CLOCK_DIM", "PROPRIO_DIM", "SCAN_SHAPE", "SCAN_LEN", "SCAN_DIM", "EXPERT_STATE_DIM",
    "STATE_DIM", "NUM_JOINTS",
    "POLICY_JOINTS", "POLICY_JOINT_NAMES", "HEAD_JOINTS", "DEFAULT_Q0", "DEFAULT_STANCE",
    "DEFAULT_BASE_HEIGHT", "DEFAULT_HEAD_PITCH", "PRIVILEGED_DIM", "PRIVILEGED_TERMS", "FRAME_TERMS",
    "HEIGHT_MAP_SHAPE", "HEIGHT_MAP_LEN", "HEIGHT_SCAN_CLIP", "CONTRACT_VERSION", "ACTION_CLIP",
}  # fmt: skip

#: Literals of shared values that no Python source may retype.
FORBIDDEN_LITERALS = ("0.853332", "0.852", "-0.28, 0.62, -0.34")


def _module_assignments(tree: ast.Module) -> list[tuple[str, ast.AST, int]]:
    found = []
    for node in tree.body:
        if isinstance(node, ast.Assign):
            for target in node.targets:
                if isinstance(target, ast.Name):
                    found.append((target.id, node.value, node.lineno))
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and node.value is not None:
            found.append((node.target.id, node.value, node.lineno))
    return found


def _reads_tgmp(value: ast.AST) -> bool:
    return any(isinstance(n, ast.Name) and n.id == "tgmp" for n in ast.walk(value))


def test_the_tgmp_layout_matches_the_contract_sizes() -> None:
    assert tgmp.NUM_ACTIONS == len(tgmp.POLICY_JOINTS) == len(tgmp.DEFAULT_Q0) == 26
    assert sum(size for _, size in tgmp.FRAME_TERMS) == tgmp.ACTOR_FRAME_DIM == 84
    history = tgmp.HISTORY_LEN * tgmp.ACTOR_FRAME_DIM
    assert tgmp.PROPRIO_DIM == history + tgmp.COMMAND_DIM + tgmp.GAIT_CLOCK_DIM == 425
    assert tgmp.SCAN_LEN == tgmp.SCAN_SHAPE[0] * tgmp.SCAN_SHAPE[1] == 63
    assert sum(size for _, size, _, _ in tgmp.PRIVILEGED_TERMS) == tgmp.PRIVILEGED_DIM
    assert all(scale > 0 for _, _, scale, _ in tgmp.PRIVILEGED_TERMS)
    lo, hi = tgmp.HEIGHT_SCAN_CLIP
    assert lo < 0 < hi


def test_the_standing_pose_is_inside_the_urdf_limits() -> None:
    robot = tgmp.RobotModel.from_urdf(str(REPO / "assets" / "robots" / "kuavo_s45" / "kuavo_s45.urdf"))
    limits = robot.joint_limits[[robot.joint_names.index(j) for j in tgmp.POLICY_JOINTS]]
    q0 = list(tgmp.DEFAULT_Q0)
    assert all(lo <= q <= hi for q, (lo, hi) in zip(q0, limits, strict=True))


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(REPO)))
def test_no_python_module_defines_a_shared_constant_itself(path: Path) -> None:
    text = path.read_text()
    tree = ast.parse(text)
    copies = [
        f"{name} (line {line})"
        for name, value, line in _module_assignments(tree)
        if name in SHARED_NAMES and not _reads_tgmp(value)
    ]
    assert not copies, f"{path.name} defines shared constants itself; read them from tgmp: {copies}"
    retyped = [literal for literal in FORBIDDEN_LITERALS if literal in text]
    assert not retyped, f"{path.name} retypes shared values {retyped}; read them from tgmp"
