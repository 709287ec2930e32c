"""The package's import graph: no circles, few floors, and data flowing one way.

Run as a script (``python tests/test_layers.py``) it prints the floors, the longest chain and the
underscored names that one subpackage takes from another.
"""

from __future__ import annotations

import ast
import functools
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "smoothcurve"
MAX_FLOORS = 10
# the layers, lowest first: a module imports only from its own layer or a lower one
RANK = {
    "_core": 0,
    "reference": 0,
    "_compile": 1,
    "solver": 1,
    "model": 2,
    "contact": 3,
    "statics": 4,
    "planning": 5,
    "trajectory": 6,
    "io": 7,
    "actuators": 7,
    "jobs": 8,
    "testing": 8,
    "plotting": 8,
    "cli": 9,
}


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
    """Module -> the package modules it imports. The top-level ``__init__`` is no target: it
    re-exports the public names, and a module takes only ``__version__`` from it."""
    return {m: {t for t, _ in targets} - {"smoothcurve"} for m, targets in imports().items()}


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


def layer(module: str) -> str:
    """The layer of a package module: its subpackage, or its own name at the top level."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def layer_edges(graph) -> dict[str, set[str]]:
    """Layer -> the other layers its modules import (the top-level ``__init__`` left out)."""
    out = {}
    for m, targets in graph.items():
        if m == "smoothcurve":
            continue
        here = out.setdefault(layer(m), set())
        here |= {layer(t) for t in targets if t != "smoothcurve" and layer(t) != layer(m)}
    return out


def upward_imports(graph) -> list[tuple[str, str]]:
    """(importer, imported) pairs where a lower layer imports a higher one."""
    return [
        (m, t)
        for m, targets in graph.items()
        if m != "smoothcurve"
        for t in targets
        if t != "smoothcurve" and RANK[layer(t)] > RANK[layer(m)]
    ]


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


def test_every_module_belongs_to_a_layer():
    assert {layer(m) for m in edges() if m != "smoothcurve"} <= set(RANK)


def test_no_layer_imports_a_higher_one():
    assert upward_imports(edges()) == []


def test_the_layers_stand_on_at_most_ten_floors():
    layers = layer_edges(edges())
    assert cycles(layers) == []
    assert max(floors(layers).values()) <= MAX_FLOORS


def test_no_underscored_name_crosses_a_subpackage():
    assert foreign_private_names() == []


def test_the_static_imports_of_the_public_names_are_the_lazy_table():
    """``smoothcurve/__init__.py`` imports its public names on first use (``_EXPORTS``) and
    lists the same imports under ``TYPE_CHECKING`` for static tools: the two must agree."""
    import smoothcurve

    tree = ast.parse((PACKAGE / "__init__.py").read_text())
    (block,) = [
        n for n in tree.body if isinstance(n, ast.If) and ast.unparse(n.test) == "TYPE_CHECKING"
    ]
    static = {}
    for node in block.body:
        for alias in node.names:
            module = node.module or ""
            if node.level and not module:  # from . import a_module as name
                static[alias.asname] = (alias.name, None)
            elif (
                alias.asname and (PACKAGE / module.replace(".", "/") / f"{alias.name}.py").exists()
            ):
                static[alias.asname] = (f"{module}.{alias.name}", None)
            else:
                static[alias.asname] = (module, alias.name)
    assert static == smoothcurve._EXPORTS


def test_the_graph_tools_see_a_circle_and_a_chain():
    """The checks above can fail: a made-up graph with a circle and a chain of four."""
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a", "d"}, "d": {"e"}, "e": set()}
    assert cycles(graph) == [["a", "b", "c"]]
    chain = {"a": {"b"}, "b": {"c"}, "c": {"d"}, "d": set()}
    assert floors(chain) == {"a": 4, "b": 3, "c": 2, "d": 1}


if __name__ == "__main__":
    graph = edges()
    levels = floors(graph)
    layers = layer_edges(graph)
    print(
        f"layers: {len(layers)}; floors: {max(floors(layers).values())}; upward imports: "
        f"{upward_imports(graph)}"
    )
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
