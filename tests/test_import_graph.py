"""The package's import graph: no cycles, and no module imports another module's private names.

The graph is read from the source (``ast``), not by importing it. What counts:

* every ``import`` and ``from ... import`` of a ``tspbot`` module, at module level and inside
  functions alike (a function-level import is still a dependency; it only hides the cycle until the
  function runs), relative imports resolved against the importing module's package;
  imports under ``if TYPE_CHECKING:`` are left out, since they never run;
* ``from pkg import name`` is an edge to the module ``pkg.name`` when there is one, else to ``pkg``
  (its ``__init__``); ``from pkg.mod import name`` and ``import pkg.mod`` are edges to ``pkg.mod``
  only. The parent packages' ``__init__`` modules that Python runs first are not edges: a package
  re-exporting its submodules, which import each other through their full names, is no cycle.

Private names: ``from M import _name`` (a leading underscore, not a dunder) where ``_name`` is a
function, class or constant defined in another module ``M`` is refused; the name should be public
in its home module or move to the module that uses it. Importing a private *module*
(``from tspbot.export import _plan``, ``from tspbot.path._geom import ...``) is allowed: an underscore
module is private to the package's public API, not to the package itself. A package's
``__init__`` re-exporting a private name of its own submodule is refused too (nothing needs it: a
re-exported name is public and should be named so).
"""

from __future__ import annotations

import ast
from functools import cache
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
PKG = SRC / "tspbot"


def _modules() -> dict[str, Path]:
    out = {}
    for p in sorted(PKG.rglob("*.py")):
        parts = p.relative_to(SRC).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = p
    return out


MODULES = _modules()


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
        isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING")


def _imports(tree: ast.AST):
    """Every Import/ImportFrom node, skipping ``if TYPE_CHECKING:`` bodies."""
    stack = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, ast.If) and _is_type_checking(node):
            stack.extend(node.orelse)
            continue
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        stack.extend(ast.iter_child_nodes(node))


def _package_of(name: str) -> str:
    return name if MODULES[name].name == "__init__.py" else name.rpartition(".")[0]


def _resolve(name: str, node: ast.ImportFrom) -> str:
    if node.level == 0:
        return node.module or ""
    base = _package_of(name).split(".")
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


@cache
def _graph() -> tuple[dict[str, set[str]], list[str]]:
    """Edges module -> modules it imports, and the private-name imports found (as messages)."""
    edges: dict[str, set[str]] = {m: set() for m in MODULES}
    private = []
    for name, path in MODULES.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for node in _imports(tree):
            if isinstance(node, ast.Import):
                for a in node.names:
                    if a.name in MODULES:
                        edges[name].add(a.name)
                continue
            target = _resolve(name, node)
            if target not in MODULES:
                continue
            for a in node.names:
                sub = f"{target}.{a.name}"
                if sub in MODULES:
                    edges[name].add(sub)
                    continue
                edges[name].add(target)
                private_name = a.name.startswith("_") and not a.name.startswith("__")
                if private_name and target != name:
                    private.append(f"{path.relative_to(SRC)}:{node.lineno}: "
                                   f"from {target} import {a.name}")
    for m in edges:
        edges[m].discard(m)
    return edges, private


def _cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on, stack, out = set(), [], []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(edges[v]):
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

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return out


def test_the_graph_is_read():
    edges, _ = _graph()
    assert "tspbot.pipeline" in edges
    assert "tspbot.export._plan" in edges
    assert "tspbot.motion.trajectory" in edges["tspbot.export._plan"]
    # relative imports resolve: the robot package re-exports its model
    assert "tspbot.robot._model" in edges["tspbot.robot"]


def test_no_import_cycles():
    edges, _ = _graph()
    assert _cycles(edges) == []


def test_no_module_imports_another_modules_private_names():
    _, private = _graph()
    assert private == []


@pytest.mark.parametrize("code, cyclic", [
    ({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}, [["a", "b", "c"]]),
    ({"a": {"b"}, "b": set()}, []),
])
def test_cycle_finder(code, cyclic):
    assert _cycles(code) == cyclic
