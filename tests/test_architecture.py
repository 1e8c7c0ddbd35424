"""The package's import graph keeps the layout of docs/architecture.md: no circle, every arrow
along the data flow, and the third-party libraries each layer must not use.

Every import counts, the ones inside functions too: a circle or an arrow hidden in a function
is still there."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import cathlog

ROOT = Path(cathlog.__file__).parent
BASE = {
    "errors",
    "constants",
    "progress",
    "fileio",
    "untrusted",
    "testpoint",
}  # anyone may import these

# package -> the cathlog packages it may import (besides BASE and itself), lowest layer first
MAY_IMPORT: dict[str, set[str]] = {
    "errors": set(),
    "constants": set(),
    "progress": set(),
    "fileio": set(),
    "untrusted": set(),
    "testpoint": set(),
    "vision": set(),
    "sim": {"vision"},  # the env's observation is perceived from the rendered frame
    "control": {"sim", "vision"},
    "record": {"control", "sim", "vision"},
    "datasets": {"record", "control", "sim", "vision"},
    "train": {"datasets", "record", "control", "sim", "vision"},
    "analysis": {"record", "sim"},
    "replay": {"record", "control", "sim", "vision"},
    "experiment": {"analysis", "train", "datasets", "record", "control", "sim", "vision"},
    "commands": {
        "experiment",
        "replay",
        "analysis",
        "train",
        "datasets",
        "record",
        "control",
        "sim",
        "vision",
    },
    "cli": {"commands"},
}
# package -> third-party top-level modules it must not import
MUST_NOT_USE: dict[str, set[str]] = {
    "sim": {"stable_baselines3", "mcap", "mcap_protobuf", "rerun", "lerobot"},
    "vision": {"stable_baselines3", "gymnasium", "mcap", "rerun", "lerobot"},
    "control": {"stable_baselines3", "mcap", "mcap_protobuf", "rerun", "lerobot"},
    "record": {"stable_baselines3", "lerobot"},
    "datasets": {"stable_baselines3", "rerun"},
    "analysis": {"stable_baselines3", "lerobot"},
}


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted(ROOT.rglob("*.py")):
        parts = ["cathlog", *path.relative_to(ROOT).with_suffix("").parts]
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


MODULES = _modules()


def _imports(path: Path) -> list[tuple[str, int]]:
    """(imported module, line) of every import in the file, wherever it sits."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found += [(a.name, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            for a in node.names:
                sub = f"{node.module}.{a.name}"
                found.append((sub if sub in MODULES else node.module, node.lineno))
    return found


def _package(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


GRAPH = {m: _imports(p) for m, p in MODULES.items()}


def test_every_package_is_in_the_layer_table():
    packages = {_package(m) for m in MODULES} - {""}
    assert packages <= set(MAY_IMPORT), f"add {packages - set(MAY_IMPORT)} to MAY_IMPORT"


@pytest.mark.parametrize("package", sorted(MAY_IMPORT))
def test_imports_follow_the_data_flow(package):
    allowed = MAY_IMPORT[package] | BASE | {package, ""}
    wrong = [
        f"{module}:{line} imports {target}"
        for module, imports in GRAPH.items()
        if _package(module) == package
        for target, line in imports
        if target.startswith("cathlog") and _package(target) not in allowed
    ]
    assert not wrong, "arrows against the data flow:\n" + "\n".join(wrong)


@pytest.mark.parametrize("package", sorted(MUST_NOT_USE))
def test_layers_do_not_use_the_libraries_of_other_layers(package):
    wrong = [
        f"{module}:{line} imports {target}"
        for module, imports in GRAPH.items()
        if _package(module) == package
        for target, line in imports
        if target.split(".")[0] in MUST_NOT_USE[package]
    ]
    assert not wrong, "\n".join(wrong)


def test_no_import_circle():
    edges = {m: {t for t, _ in imports if t in MODULES and t != m} for m, imports in GRAPH.items()}
    circles = _strongly_connected(edges)
    assert not circles, f"import circles: {circles}"


def test_the_commands_are_imported_by_the_cli_only():
    wrong = [
        f"{module}:{line}"
        for module, imports in GRAPH.items()
        if _package(module) not in ("commands", "cli")
        for target, line in imports
        if _package(target) == "commands"
    ]
    assert not wrong


def _unexplained_local_imports(path: Path) -> list[int]:
    """Lines of imports of cathlog inside functions with no comment saying why: on the line,
    or on the line above its group of imports."""
    lines = path.read_text().splitlines()
    tree = ast.parse("\n".join(lines))
    top = {id(node) for node in tree.body}
    found = []
    for node in ast.walk(tree):
        if id(node) in top or not isinstance(node, ast.Import | ast.ImportFrom):
            continue
        names = (
            [node.module or ""]
            if isinstance(node, ast.ImportFrom)
            else [a.name for a in node.names]
        )
        if not any(n.startswith("cathlog") for n in names):
            continue
        i = node.lineno - 1
        if "#" in lines[i]:
            continue
        # up through the group: other imports, their continuation lines, blank lines
        while i > 0 and _in_import_group(lines[i - 1].strip()):
            i -= 1
        if not lines[i - 1].strip().startswith("#"):
            found.append(node.lineno)
    return found


def _in_import_group(line: str) -> bool:
    return line in ("", ")") or line.startswith(("import ", "from ")) or line.endswith(",")


def test_imports_inside_functions_say_why():
    wrong = [
        f"{module}:{line}"
        for module, path in MODULES.items()
        for line in _unexplained_local_imports(path)
    ]
    assert not wrong, "imports at the top, or a comment saying why not: " + ", ".join(wrong)


def test_the_graph_sees_a_circle_and_a_wrong_arrow(tmp_path):
    # the checks above can fail: a two-module circle is found, and so is a function-level import
    assert _strongly_connected({"a": {"b"}, "b": {"a"}, "c": {"a"}}) == [["a", "b"]]
    bad = tmp_path / "m.py"
    bad.write_text("def f():\n    from cathlog.train import checkpoint\n")
    assert ("cathlog.train.checkpoint", 2) in _imports(bad)
    assert _unexplained_local_imports(bad) == [2]
    bad.write_text("def f():\n    # why\n    import json\n    from cathlog import errors\n")
    assert _unexplained_local_imports(bad) == []


def _strongly_connected(edges: dict[str, set[str]]) -> list[list[str]]:
    """Tarjan's algorithm, iteratively: the groups of two or more modules that import each
    other (directly or around a loop)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []
    for root in edges:
        if root in index:
            continue
        work = [(root, iter(sorted(edges.get(root, ()))))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(edges.get(child, ())))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                group = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    group.append(member)
                    if member == node:
                        break
                if len(group) > 1:
                    out.append(sorted(group))
    return out
