"""Check the hand-written stubs of ``tgmp._tgmp`` against the built module.

Every public name of the compiled module must appear in the stub and every name in the stub must
exist in the module; for classes the same holds for their public methods and properties, and where
the compiled function carries a text signature its parameter names must equal the stub's.

Usage: ``python tools/check_stubs.py crates/tgmp-py/python/tgmp/_tgmp.pyi`` (exit 1 on a mismatch).
"""

from __future__ import annotations

import ast
import inspect
import sys
from pathlib import Path

# Names that only exist in the stub as typing helpers.
STUB_ONLY = {"ArrayF"}


def stub_names(tree: ast.Module) -> dict[str, ast.AST]:
    """Top-level names the stub declares (classes, functions, annotated or assigned names)."""
    names: dict[str, ast.AST] = {}
    for node in tree.body:
        if isinstance(node, ast.ClassDef | ast.FunctionDef):
            names[node.name] = node
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names[node.target.id] = node
        elif isinstance(node, ast.Assign):
            for target in node.targets:
                if isinstance(target, ast.Name):
                    names[target.id] = node
    return names


def stub_members(node: ast.ClassDef) -> dict[str, ast.AST]:
    """Public members a class stub declares."""
    members: dict[str, ast.AST] = {}
    for item in node.body:
        if isinstance(item, ast.FunctionDef) and not (item.name.startswith("_") and item.name != "__init__"):
            members[item.name] = item
        elif isinstance(item, ast.AnnAssign) and isinstance(item.target, ast.Name):
            members[item.target.id] = item
    return members


def stub_params(node: ast.FunctionDef) -> list[str]:
    """Parameter names of a stub function, without ``self``/``cls``."""
    args = node.args
    names = [a.arg for a in args.posonlyargs + args.args + args.kwonlyargs]
    if args.vararg:
        names.append("*" + args.vararg.arg)
    if args.kwarg:
        names.append("**" + args.kwarg.arg)
    if names and names[0] in ("self", "cls"):
        names = names[1:]
    return names


def runtime_params(obj: object) -> list[str] | None:
    """Parameter names from a compiled callable's text signature, or None when it has none."""
    if getattr(obj, "__text_signature__", None) is None:
        return None
    try:
        signature = inspect.signature(obj)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return None
    names = []
    for p in signature.parameters.values():
        if p.kind is p.VAR_POSITIONAL:
            names.append("*" + p.name)
        elif p.kind is p.VAR_KEYWORD:
            names.append("**" + p.name)
        else:
            names.append(p.name)
    if names and names[0] in ("self", "cls", "$self", "$cls"):
        names = names[1:]
    return names


def check(stub_path: Path) -> list[str]:
    """All mismatches between the stub file and the built module."""
    from tgmp import _tgmp

    tree = ast.parse(stub_path.read_text(), filename=str(stub_path))
    declared = stub_names(tree)
    problems: list[str] = []
    public = {n for n in dir(_tgmp) if not n.startswith("_")}
    for name in sorted(public - declared.keys()):
        problems.append(f"{name}: in the module but not in the stub")
    for name in sorted(declared.keys() - public - STUB_ONLY):
        problems.append(f"{name}: in the stub but not in the module")
    for name in sorted(public & declared.keys()):
        node, obj = declared[name], getattr(_tgmp, name)
        if isinstance(node, ast.ClassDef):
            if not isinstance(obj, type):
                problems.append(f"{name}: a class in the stub, a {type(obj).__name__} in the module")
                continue
            if issubclass(obj, BaseException):
                continue
            members = stub_members(node)
            actual = {m for m in dir(obj) if not m.startswith("_")}
            for m in sorted(actual - members.keys()):
                problems.append(f"{name}.{m}: in the module but not in the stub")
            for m in sorted(members.keys() - actual - {"__init__"}):
                problems.append(f"{name}.{m}: in the stub but not in the module")
            for m, item in members.items():
                if not isinstance(item, ast.FunctionDef):
                    continue
                target = obj if m == "__init__" else getattr(obj, m, None)
                got = runtime_params(target) if target is not None else None
                if got is not None and got != stub_params(item):
                    problems.append(f"{name}.{m}: stub parameters {stub_params(item)}, module {got}")
        elif isinstance(node, ast.FunctionDef):
            got = runtime_params(obj)
            if got is not None and got != stub_params(node):
                problems.append(f"{name}: stub parameters {stub_params(node)}, module {got}")
    return problems


def main() -> int:
    """Entry point: prints every mismatch, exit status 1 if there is any."""
    if len(sys.argv) != 2:
        print(__doc__, file=sys.stderr)
        return 2
    problems = check(Path(sys.argv[1]))
    for p in problems:
        print(f"stub mismatch: {p}", file=sys.stderr)
    if problems:
        return 1
    print(f"stubs match the built module ({Path(sys.argv[1])})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
