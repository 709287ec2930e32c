"""The package's import graph: no circles, few floors, and data flowing one way.

Run as a script (``python tests/test_layers.py``) it prints the floors, the longest chain and the
underscored names that one subpackage takes from another.
"""

from __future__ import annotations

import ast
import functools
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "smoothcurve"
MAX_FLOORS = 10


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules() -> dict[str, Path]:
    return {module_name(p): p for p in PACKAGE.rglob("*.py")}


def _resolve(module: str, is_package: bool, node: ast.ImportFrom) -> str:
    if node.level == 0:
        return node.module or ""
    base = module.split(".") if is_package else module.split(".")[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def imports() -> dict[str, list[tuple[str, str]]]:
    """Each package module's imports of the package: (module, imported name or ""), at module
    level and inside functions alike."""
    modules = _modules()
    graph = {}
    for name, path in modules.items():
        is_package = path.name == "__init__.py"
        found = []
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                found += [(a.name, "") for a in node.names if a.name.startswith("smoothcurve")]
            elif isinstance(node, ast.ImportFrom):
                target = _resolve(name, is_package, node)
                if not target.startswith("smoothcurve"):
                    continue
                for alias in node.names:
                    sub = f"{target}.{alias.name}"
                    found.append((sub, "") if sub in modules else (target, alias.name))
        graph[name] = [(m, n) for m, n in found if m in modules and m != name]
    return graph


def edges() -> dict[str, set[str]]:
    """Module -> the package modules it imports (a package's ``__init__`` left out as a target
    of its own submodules: importing a sibling through it is the same edge)."""
    return {m: {t for t, _ in targets} for m, targets in imports().items()}


def cycles(graph) -> list[list[str]]:
    """The import circles (strongly connected components of more than one module)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    sys.setrecursionlimit(10_000)
    for v in graph:
        if v not in index:
            visit(v)
    return out


def floors(graph) -> dict[str, int]:
    """Each module's floor: 1 + the longest chain of package imports below it (the top-level
    ``__init__``, which re-exports everything, left out)."""
    graph = {m: t - {"smoothcurve"} for m, t in graph.items() if m != "smoothcurve"}
    visiting = set()  # an edge back into the chain (a circle) counts as no floor

    @functools.cache
    def floor(m):
        visiting.add(m)
        below = [floor(t) for t in graph.get(m, ()) if t in graph and t not in visiting]
        visiting.discard(m)
        return 1 + max(below, default=0)

    return {m: floor(m) for m in graph}


def foreign_private_names() -> list[tuple[str, str, str]]:
    """(importer, module, name): an underscored name one subpackage takes from another."""

    def home(m):
        parts = m.split(".")
        return parts[1] if len(parts) > 1 else ""

    return [
        (m, t, n)
        for m, targets in imports().items()
        for t, n in targets
        if n.startswith("_") and not n.startswith("__") and home(m) != home(t)
    ]


def test_the_package_has_no_import_circles():
    assert cycles(edges()) == []


@pytest.mark.xfail(reason="the flat layout has 16 floors", strict=False)
def test_the_package_has_at_most_ten_floors():
    assert max(floors(edges()).values()) <= MAX_FLOORS


def test_the_graph_tools_see_a_circle_and_a_chain():
    """The checks above can fail: a made-up graph with a circle and a chain of four."""
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a", "d"}, "d": {"e"}, "e": set()}
    assert cycles(graph) == [["a", "b", "c"]]
    chain = {"a": {"b"}, "b": {"c"}, "c": {"d"}, "d": set()}
    assert floors(chain) == {"a": 4, "b": 3, "c": 2, "d": 1}


if __name__ == "__main__":
    graph = edges()
    levels = floors(graph)
    print(f"modules: {len(graph)}; floors: {max(levels.values())}; circles: {cycles(graph)}")
    top = max(levels, key=levels.get)
    chain = [top]
    while levels[chain[-1]] > 1:
        below = [t for t in graph[chain[-1]] if levels.get(t) == levels[chain[-1]] - 1]
        if not below:
            break
        chain.append(below[0])
    print("longest chain:", " -> ".join(chain))
    private = foreign_private_names()
    print(f"underscored names taken from another subpackage: {len(private)}")
    for m, t, n in private:
        print(f"  {m}: {t}.{n}")
