"""The import graph of ``herdctl/``: no cycle, and no arrow against the README's layer order.

Every ``import`` and ``from ... import`` statement counts, at the top of a module or inside a function (a
function-level import that closes a cycle is still a cycle, only one hidden from the import machinery),
and so do imports under ``if TYPE_CHECKING:`` (a type the lower layer needs is a dependency all the same).
A unit is a subpackage (``herdctl/train/``) or a top-level module (``herdctl/metrics.py``).
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGE = REPO / "herdctl"

# Lowest first: a unit may import from the units of earlier layers only (and from itself); the units of one
# layer import none of each other. The README's "Layout" block lists the units in this order.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("_version", "errors", "jit"),
    ("herdctl",),
    ("config",),
    ("memory", "metrics", "progress", "tracking"),
    ("world",),
    ("env",),
    ("control",),
    ("protocol",),
    ("train",),
    ("evaluate",),
    ("report",),
    ("registry",),
    ("benchmark",),
    ("cli",),
)
RANK = {unit: rank for rank, layer in enumerate(LAYERS) for unit in layer}


def _modules() -> dict[str, Path]:
    """Dotted module name -> file, for every module of the package (a package by its ``__init__``)."""
    found = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = list(path.relative_to(REPO).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        found[".".join(parts)] = path
    return found


def _imports(module: str, path: Path, modules: dict[str, Path]) -> dict[str, int]:
    """The herdctl modules ``module`` imports (each resolved to the deepest module that exists), with the line
    of the first such import."""
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    named: list[tuple[str, int]] = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            named += [(alias.name, node.lineno) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[: len(parts) - node.level + 1] + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            # `from a import b`: b is a module of a, or a name defined in a
            named += [(f"{base}.{alias.name}", node.lineno) for alias in node.names]
    out: dict[str, int] = {}
    for name, line in named:
        while name and name not in modules:
            name = name.rpartition(".")[0]
        if name and name != module:
            out.setdefault(name, line)
    return out


def _unit(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else parts[0]


@pytest.fixture(scope="module")
def graph() -> dict[str, dict[str, int]]:
    modules = _modules()
    return {m: _imports(m, p, modules) for m, p in modules.items()}


def _cycles(graph: dict[str, dict[str, int]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(graph[root]))]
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
                    work.append((child, iter(graph[child])))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    top = stack.pop()
                    on_stack.discard(top)
                    component.append(top)
                    if top == node:
                        break
                if len(component) > 1:
                    found.append(sorted(component))
    return found


def test_every_unit_has_a_layer(graph):
    missing = sorted({_unit(m) for m in graph} - set(RANK))
    assert not missing, f"units with no place in LAYERS (and the README's Layout): {missing}"


def test_no_import_cycle(graph):
    assert _cycles(graph) == []  # between modules
    units: dict[str, dict[str, int]] = {_unit(m): {} for m in graph}
    for module, targets in graph.items():
        for target, line in targets.items():
            if _unit(target) != _unit(module):
                units[_unit(module)][_unit(target)] = line
    assert _cycles(units) == []  # between packages (control -> train -> control was one)


def test_the_cycle_finder_finds_a_hidden_cycle():
    # a imports b at the top, b imports a inside a function: a cycle, whatever Python lets through
    assert _cycles({"a": {"b": 1}, "b": {"a": 9}, "c": {"a": 1}}) == [["a", "b"]]
    assert _cycles({"a": {"b": 1}, "b": {}, "c": {"a": 1, "b": 2}}) == []


def test_no_import_against_the_layer_order(graph):
    against = [
        f"{module}:{line} imports {target} ({_unit(module)} may not import {_unit(target)})"
        for module, targets in graph.items()
        for target, line in targets.items()
        if _unit(module) != _unit(target) and RANK.get(_unit(target), -1) >= RANK.get(_unit(module), -1)
    ]
    assert against == []


def test_function_level_imports_are_in_the_graph(graph):
    # herdctl.evaluate.command imports the learned controller inside a function; the graph must see it
    assert "herdctl.control.learned" in graph["herdctl.evaluate.command"]


def test_the_readme_lists_the_units_in_layer_order():
    text = (REPO / "README.md").read_text(encoding="utf-8")
    block = re.search(r"^## Layout\n.*?^```\nherdctl/\n(?P<body>.*?)^\S", text, re.M | re.S)
    assert block, "README.md has no Layout block starting with herdctl/"
    listed = [m.group(1) for m in re.finditer(r"^  (\w+)(?:/|\.py)\s", block.group("body"), re.M)]
    present = {_unit(m) for m in _modules()}
    expected = [unit for layer in LAYERS for unit in layer if unit in present and unit != "herdctl"]
    assert listed == expected
