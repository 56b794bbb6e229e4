"""The house's layers (docs/architecture.md, "Layers"): no circle of imports among the modules of paak/ and app/,
and no module of theirs much over 600 lines.

What counts as an import: every ``import`` and ``from ... import`` statement in a module's source, read with
``ast`` (nothing is imported to find them), wherever it stands: at module level, inside a function or method (an
import on demand still ties the two modules together: whatever runs that function needs both, and the circle
between ``paak.batch`` and ``paak.cli`` ran through such imports), and under ``if TYPE_CHECKING:`` (it never runs,
but a module that names another's types for its annotations still depends on it, and a circle through annotations
is the same tangle of floors). ``from package import name`` counts as importing the module ``package.name`` when
there is one, else the package. Imports of anything outside paak/ and app/ are left out.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("paak", "app")
MAX_LINES = 600
# Modules allowed over MAX_LINES, each with its reason in docs/architecture.md ("Layers").
LONG_MODULES: dict[str, str] = {}


def _modules() -> dict[str, Path]:
    """Every module of the packages by its dotted name (a package by its own name, from its __init__.py)."""
    found = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            found[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return found


def _imported(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """The modules of ``modules`` that the module ``name`` (its source at ``path``) imports anywhere in its source."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    targets: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            targets.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: from the module's package, one level up per dot after the first
                anchor = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                base = ".".join([*anchor, *([base] if base else [])])
            targets.update(f"{base}.{alias.name}" if f"{base}.{alias.name}" in modules else base
                           for alias in node.names)
    return {target for target in targets if target in modules and target != name}


def import_graph() -> dict[str, set[str]]:
    """Each module of paak/ and app/ and the modules of theirs it imports."""
    modules = _modules()
    return {name: _imported(name, path, modules) for name, path in modules.items()}


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected groups of more than one module (Tarjan), each as one circle through its members."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    groups: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for target in sorted(graph[node]):
            if target not in index:
                visit(target)
                low[node] = min(low[node], low[target])
            elif target in on_stack:
                low[node] = min(low[node], index[target])
        if low[node] == index[node]:
            group = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                group.append(member)
                if member == node:
                    break
            if len(group) > 1:
                groups.append(_circle_through(sorted(group), graph))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return groups


def _circle_through(group: list[str], graph: dict[str, set[str]]) -> list[str]:
    """One circle of imports from the group's first module back to it, found breadth first within the group."""
    start, members = group[0], set(group)
    came_from: dict[str, str] = {}
    frontier = [start]
    while frontier:
        following = []
        for node in frontier:
            for target in sorted(graph[node] & members):
                if target == start:
                    path = [node]
                    while path[-1] != start:
                        path.append(came_from[path[-1]])
                    return [*reversed(path), start]
                if target not in came_from:
                    came_from[target] = node
                    following.append(target)
        frontier = following
    raise AssertionError(f"{group} is no circle")  # a strongly connected group always has one


def test_no_circle_of_imports() -> None:
    found = circles(import_graph())
    assert not found, "circles of imports:\n" + "\n".join(" -> ".join(circle) for circle in found)


def test_the_walk_finds_a_circle_and_every_kind_of_import(tmp_path: Path) -> None:
    """The walk itself: a circle closed through a function's import and a TYPE_CHECKING one is found and named."""
    graph = {"paak.a": {"paak.b"}, "paak.b": {"paak.c"}, "paak.c": {"paak.a", "paak.d"}, "paak.d": set()}
    assert circles(graph) == [["paak.a", "paak.b", "paak.c", "paak.a"]]
    source = tmp_path / "x.py"
    source.write_text("from typing import TYPE_CHECKING\nimport paak.io.clips\nfrom paak.io import bvh\n"
                      "from paak.errors import InputError\nif TYPE_CHECKING:\n    from paak.scene import Scene\n"
                      "def f():\n    from paak.cli import main\n    from . import jobs\n")
    modules = {name: Path() for name in ("paak", "paak.io", "paak.io.clips", "paak.io.bvh", "paak.errors",
                                         "paak.scene", "paak.cli", "paak.jobs", "paak.x")}
    assert _imported("paak.x", source, modules) == {"paak.io.clips", "paak.io.bvh", "paak.errors", "paak.scene",
                                                    "paak.cli", "paak.jobs"}


def test_no_module_is_over_600_lines() -> None:
    lengths = {str(path.relative_to(ROOT)): len(path.read_text(encoding="utf-8").splitlines())
               for path in _modules().values()}
    long = {path: count for path, count in lengths.items() if count > MAX_LINES and path not in LONG_MODULES}
    assert not long, f"modules over {MAX_LINES} lines: {long}"
    assert set(LONG_MODULES) <= set(lengths), "an exception names a module that is gone"
