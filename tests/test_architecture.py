"""The package layout: the import graph of rig's packages, built from the source, has no cycle; each
package imports only those above it in the layer order README's "What is where" shows; the floor
(rig.core) imports nothing of rig but rig.errors; the car and the controller do not import each other."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "rig"
LAYERS = (
    ("rig.core",),
    ("rig.model",),
    ("rig.can",),
    ("rig.daq",),
    ("rig.car", "rig.controller"),
    ("rig.analysis",),
    ("rig.io",),
    ("rig.session",),
    ("rig.study",),
    ("rig.diagnose",),
    ("rig.track",),
    ("rig.iterate",),
    ("rig.cli",),
    ("rig.__main__",),
)
"""Bottom first, as README's "What is where" lists them; ``rig`` (the version) and ``rig.errors`` stand
under everything."""


def _unit(module: str) -> str:
    """The graph node of a module: ``rig.<package>`` or a top-level module such as ``rig.session``."""
    parts = module.split(".")
    return ".".join(parts[:2])


def import_graph() -> dict[str, set[str]]:
    """Package -> packages it imports anywhere in its source (function-level and TYPE_CHECKING imports
    included: a dependency is a dependency)."""
    graph: dict[str, set[str]] = {}
    for path in ROOT.rglob("*.py"):
        module = ".".join(path.relative_to(ROOT.parent).with_suffix("").parts).removesuffix(".__init__")
        source = _unit(module)
        targets = graph.setdefault(source, set())
        package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")[: len(package.split(".")) - node.level + 1]
                    name = ".".join([*base, node.module] if node.module else base)
                else:
                    name = node.module or ""
                names = [name]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            else:
                continue
            for name in names:
                if name == "rig" or name.startswith("rig."):
                    target = _unit(name)
                    if target != source:
                        targets.add(target)
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of ``graph`` as a path ``[a, b, ..., a]``, or None (depth-first search)."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return [*stack[stack.index(nxt) :], nxt]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state:
            found = visit(node)
            if found:
                return found
    return None


def test_the_cycle_finder_finds_a_cycle():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None


def test_no_import_cycle_between_rig_packages():
    graph = import_graph()
    assert {"rig.core", "rig.model", "rig.can", "rig.car", "rig.controller", "rig.cli"} <= set(graph)
    cycle = find_cycle(graph)
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_the_floor_stands_on_nothing_but_errors():
    assert import_graph()["rig.core"] <= {"rig.errors"}


@pytest.mark.parametrize(("a", "b"), [("rig.car", "rig.controller"), ("rig.controller", "rig.car")])
def test_car_and_controller_share_the_floor_not_each_other(a, b):
    graph = import_graph()
    assert b not in graph[a]
    assert "rig.core" in graph[a]


def test_each_package_imports_only_packages_below_it():
    graph = import_graph()
    level = {pkg: i for i, layer in enumerate(LAYERS) for pkg in layer}
    assert set(graph) - {"rig", "rig.errors"} == set(level), "a package is missing from LAYERS"
    sideways_or_up = sorted(
        f"{a} -> {b}"
        for a, targets in graph.items()
        if a in level
        for b in targets
        if b in level and level[b] >= level[a]
    )
    assert sideways_or_up == []
