"""No Python import cycle among the project's modules (renderer, farm, service).

The imports are read with `ast`, not by importing: a cycle that today happens to work
(because each module touches the other's names only inside functions) still fails here,
since the next module-level use of such a name breaks at import time.

What counts as an edge A -> B:
- an `import B` or `from B import name` that runs when A is imported: at module level,
  inside module-level `if`/`try`/`with` blocks and inside class bodies (they run at import
  time too); not inside functions, which run later;
- `from P import M` where P.M is a module of the project counts as A -> P.M (Python loads
  the submodule, it does not need P's own code to have finished); `from P import name` of
  a name counts as A -> P;
- imports under `if TYPE_CHECKING:` do NOT count: they never run, and they are the
  standard way to name a type of a module that imports this one.
A package's `__init__` is not an implicit target of its submodules' imports: while it
runs it is already in sys.modules, so a submodule importing a sibling does not need it.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("renderer", "farm", "service")


@dataclass(frozen=True)
class Edge:
    target: str
    line: int


def module_name(path: Path) -> str:
    """The import name: the folders are the packages tessera.renderer, tessera.farm, ..."""
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(["tessera", *parts])


def project_modules() -> dict[str, Path]:
    modules: dict[str, Path] = {}
    for package in PACKAGES:
        for path in sorted((REPO / package).rglob("*.py")):
            modules[module_name(path)] = path
    return modules


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def import_time_statements(body: list[ast.stmt]):
    """The statements of a module that run when it is imported (see the docstring)."""
    for node in body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            continue
        if isinstance(node, ast.If):
            if not _is_type_checking(node.test):
                yield from import_time_statements(node.body)
            yield from import_time_statements(node.orelse)
            continue
        if isinstance(node, (ast.Try, ast.TryStar)):
            for block in (node.body, node.orelse, node.finalbody,
                          *(handler.body for handler in node.handlers)):
                yield from import_time_statements(block)
            continue
        if isinstance(node, (ast.With, ast.For, ast.While)):
            yield from import_time_statements(node.body)
            continue
        if isinstance(node, ast.ClassDef):
            yield from import_time_statements(node.body)
            continue
        yield node


def _absolute(module: str, is_package: bool, node: ast.ImportFrom) -> str:
    if not node.level:
        return node.module or ""
    base = module.split(".") if is_package else module.split(".")[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def import_edges(module: str, path: Path, modules: dict[str, Path]) -> list[Edge]:
    tree = ast.parse(path.read_text(), filename=str(path))
    is_package = path.name == "__init__.py"
    edges: list[Edge] = []
    for node in import_time_statements(tree.body):
        if isinstance(node, ast.Import):
            edges += [Edge(alias.name, node.lineno) for alias in node.names
                      if alias.name in modules]
        elif isinstance(node, ast.ImportFrom):
            source = _absolute(module, is_package, node)
            for alias in node.names:
                submodule = f"{source}.{alias.name}"
                if submodule in modules:
                    edges.append(Edge(submodule, node.lineno))
                elif source in modules:
                    edges.append(Edge(source, node.lineno))
    return [e for e in edges if e.target != module]


def import_graph() -> dict[str, list[Edge]]:
    modules = project_modules()
    return {name: import_edges(name, path, modules) for name, path in modules.items()}


def find_cycles(graph: dict[str, list[Edge]]) -> list[list[str]]:
    """One cycle per strongly connected component of more than one module (Tarjan's
    algorithm finds the components; a breadth-first search inside each gives a shortest
    cycle through its first module), so every tangle is reported once."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[list[str]] = []

    def connect(node: str) -> None:  # recursive Tarjan: the graph is a few hundred modules
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for edge in graph.get(node, []):
            if edge.target not in index:
                connect(edge.target)
                low[node] = min(low[node], low[edge.target])
            elif edge.target in on_stack:
                low[node] = min(low[node], index[edge.target])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                components.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            connect(node)
    cycles = []
    for component in components:
        members = set(component)
        start = component[0]
        parents: dict[str, str] = {}
        frontier = [start]
        found = None
        while frontier and found is None:
            following = []
            for node in frontier:
                for edge in graph[node]:
                    if edge.target not in members:
                        continue
                    if edge.target == start:
                        found = node
                        break
                    if edge.target not in parents:
                        parents[edge.target] = node
                        following.append(edge.target)
                if found is not None:
                    break
            frontier = following
        cycle = [found]
        while cycle[-1] != start:
            cycle.append(parents[cycle[-1]])
        cycles.append(cycle[::-1] + [start])
    return cycles


def describe(cycle: list[str], graph: dict[str, list[Edge]], modules: dict[str, Path]) -> str:
    steps = []
    for source, target in zip(cycle, cycle[1:]):
        line = next(e.line for e in graph[source] if e.target == target)
        steps.append(f"  {source} ({modules[source].relative_to(REPO)}:{line}) imports {target}")
    return "\n".join(steps)


@pytest.mark.parametrize("package", PACKAGES)
def test_no_import_cycle(package: str) -> None:
    modules = project_modules()
    graph = import_graph()
    name = f"tessera.{package}"
    cycles = [c for c in find_cycles(graph)
              if any(m == name or m.startswith(name + ".") for m in c)]
    report = "\n\n".join(describe(c, graph, modules) for c in cycles)
    assert not cycles, f"import cycle(s) through {package}:\n{report}"


def test_the_graph_sees_the_projects_imports() -> None:
    """Edges are found at all (an import name the graph does not know would leave it
    empty, and every cycle test would pass)."""
    graph = import_graph()
    assert sum(len(edges) for edges in graph.values()) > 100
    assert any(e.target == "tessera.renderer._usd" for e in graph["tessera.renderer.session"])


def test_the_search_reports_a_cycle_it_is_given() -> None:
    """The graph search itself: a three-module cycle is found and named in order, a
    TYPE_CHECKING import and an import inside a function are not edges."""
    source = (
        "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n    from tessera.renderer import session\n"
        "def later():\n    from tessera.renderer import output\n"
    )
    tree = ast.parse(source)
    assert not [n for n in import_time_statements(tree.body)
                if isinstance(n, ast.ImportFrom) and n.module == "tessera.renderer"]
    graph = {"a": [Edge("b", 1)], "b": [Edge("c", 2)], "c": [Edge("a", 3), Edge("d", 4)],
             "d": []}
    assert find_cycles(graph) == [["a", "b", "c", "a"]]
    assert find_cycles({"a": [Edge("b", 1)], "b": []}) == []
