"""The house's rules (issue 30 §1): the layers hold and no two modules import each other in a circle.

``lint-imports`` (the contracts in pyproject.toml) runs in ``make lint``; these tests check the same
layer order from the test suite and, beyond what a layers contract can say, that the module import
graph of derive, impactgen and verify has no strongly connected component of two or more modules,
counting imports inside functions (grimp, import-linter's graph, records every import statement of
a module wherever it stands).
"""

from __future__ import annotations

import ast
from collections.abc import Iterable, Mapping
from pathlib import Path

import grimp
import pytest

from tests.paths import ROOT

PACKAGES = ("derive", "impactgen", "verify")
#: Lowest first: a module may import from its own layer and the layers before it.
LAYERS = ("derive", "impactgen.runtime", "impactgen.analysis", "verify", "impactgen.cli")


def strongly_connected(edges: Mapping[str, Iterable[str]]) -> list[list[str]]:
    """The strongly connected components with two or more nodes (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []
    counter = 0
    for root in edges:
        if root in index:
            continue
        work = [(root, iter(edges.get(root, ())))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            node, it = work[-1]
            for nxt in it:
                if nxt not in index:
                    index[nxt] = low[nxt] = counter
                    counter += 1
                    stack.append(nxt)
                    on_stack.add(nxt)
                    work.append((nxt, iter(edges.get(nxt, ()))))
                    break
                if nxt in on_stack:
                    low[node] = min(low[node], index[nxt])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    comp = []
                    while True:
                        m = stack.pop()
                        on_stack.discard(m)
                        comp.append(m)
                        if m == node:
                            break
                    if len(comp) > 1:
                        out.append(sorted(comp))
    return out


@pytest.fixture(scope="module")
def graph() -> dict[str, set[str]]:
    g = grimp.build_graph(*PACKAGES, cache_dir=None)
    return {m: set(g.find_modules_directly_imported_by(m)) - {m} for m in g.modules}


def test_the_cycle_finder_finds_cycles() -> None:
    edges = {"a": ["b"], "b": ["c"], "c": ["a", "d"], "d": ["e"], "e": ["d"], "f": ["a"]}
    assert sorted(strongly_connected(edges)) == [["a", "b", "c"], ["d", "e"]]
    assert strongly_connected({"a": ["b"], "b": []}) == []


def test_the_graph_counts_imports_inside_functions(graph: dict[str, set[str]]) -> None:
    """An import inside a function is an edge: impactgen.cli imports impactgen.cli.stability only there."""
    tree = ast.parse((ROOT / "impactgen" / "cli" / "__init__.py").read_text())
    top_level = {
        node.module for node in tree.body if isinstance(node, ast.ImportFrom) and node.module is not None
    } | {f"{n.module}.{a.name}" for n in tree.body if isinstance(n, ast.ImportFrom) for a in n.names}
    assert "impactgen.cli.stability" not in top_level
    assert "impactgen.cli.stability" in graph["impactgen.cli"]


def test_no_import_cycle(graph: dict[str, set[str]]) -> None:
    assert len(graph) > 80  # every module of the three packages (86 when this was written)
    cycles = strongly_connected(graph)
    assert not cycles, f"modules importing each other in a circle: {cycles}"


def _layer(module: str) -> int | None:
    best = None
    for i, name in enumerate(LAYERS):
        if module == name or module.startswith(name + "."):
            best = i  # the most specific (impactgen.cli over nothing; runtime, analysis, cli are disjoint)
    return best


def test_no_module_imports_a_higher_layer(graph: dict[str, set[str]]) -> None:
    layered = [m for m in graph if _layer(m) is not None]
    assert {_layer(m) for m in layered} == set(range(len(LAYERS)))
    upward = [
        f"{m} -> {d}"
        for m in layered
        for d in graph[m]
        if _layer(d) is not None and _layer(d) > _layer(m)  # type: ignore[operator]
    ]
    assert not upward, upward


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for f in (ROOT / pkg).rglob("*.py"):
            name = ".".join(f.relative_to(ROOT).with_suffix("").parts)
            out[name.removesuffix(".__init__")] = f
    return out


def private_reads(name: str, source: str, modules: Iterable[str]) -> list[str]:
    """The names with a leading underscore (not dunder) that module ``name`` takes from another
    project module: ``from m import _x``, or ``alias._x`` where ``alias`` is a project module."""
    known = set(modules)
    tree = ast.parse(source)
    aliases: dict[str, str] = {}
    found = []

    def private(attr: str) -> bool:
        return attr.startswith("_") and not attr.startswith("__")

    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module.split(".")[0] not in PACKAGES:
                continue
            for a in node.names:
                if private(a.name):
                    found.append(f"{name}:{node.lineno} from {node.module} import {a.name}")
                if f"{node.module}.{a.name}" in known:
                    aliases[a.asname or a.name] = f"{node.module}.{a.name}"
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] in PACKAGES:
                    aliases[a.asname or a.name.split(".")[0]] = a.name if a.asname else a.name.split(".")[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and private(node.attr) and isinstance(node.value, ast.Name):
            target = aliases.get(node.value.id)
            if target is not None and target != name:
                found.append(f"{name}:{node.lineno} {node.value.id}.{node.attr}")
    return found


def test_the_private_name_finder_finds_private_reads() -> None:
    src = "from derive.poincare import _x\nfrom derive import loader as L\nimport impactgen.runtime.output as o\nL._y\no._z\nL.public\n"
    mods = ["derive.poincare", "derive.loader", "impactgen.runtime.output", "m"]
    assert private_reads("m", src, mods) == [
        "m:1 from derive.poincare import _x",
        "m:4 L._y",
        "m:5 o._z",
    ]


def test_no_module_reads_another_modules_private_names() -> None:
    """Issue 30 §4: what one module shares with another is public (no leading underscore)."""
    modules = _modules()
    assert len(modules) > 80
    reads = [r for name, f in modules.items() for r in private_reads(name, f.read_text(encoding="utf-8"), modules)]
    assert not reads, reads
