"""The package's architecture, checked from its source: every module imports, there are no import
circles, and no package imports one above it (``LAYERS``, bottom first). A new upward import (say
``e2r.assets`` importing ``e2r.metrics``, as before 0.2) or a circle between two modules fails here."""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import e2r

SRC = Path(e2r.__file__).parent
LAYERS = [("errors", "outcome", "_pybullet"), ("core", "assets"), ("algorithms", "metrics"), ("physics",),
          ("runs",), ("analysis",), ("export",), ("cli",), ("__main__",)]
"""Top-level modules and packages of ``e2r``, lowest first; a module may import its own package and
those of lower layers only (``e2r/__init__.py``, the public facade, may import anything)."""
LEVEL = {name: i for i, layer in enumerate(LAYERS) for name in layer}


def _graph() -> dict[str, set[str]]:
    """Module name -> the e2r modules it imports (module level or inside functions)."""
    mods = {}
    for f in SRC.rglob("*.py"):
        name = ".".join(("e2r", *f.relative_to(SRC).with_suffix("").parts)).removesuffix(".__init__")
        deps = set()
        for n in ast.walk(ast.parse(f.read_text())):
            if isinstance(n, ast.ImportFrom) and n.module and n.module.startswith("e2r"):
                deps |= {n.module} | {f"{n.module}.{a.name}" for a in n.names}
            elif isinstance(n, ast.Import):
                deps |= {a.name for a in n.names if a.name.startswith("e2r")}
        mods[name] = deps
    return {m: {d for d in ds if d in mods and d not in (m, "e2r") and not m.startswith(d + ".")}
            for m, ds in mods.items()}


def _top(module: str) -> str:
    return module.split(".")[1]


def test_every_top_level_name_has_a_layer():
    assert {_top(m) for m in _graph() if m != "e2r"} <= set(LEVEL)


def test_no_upward_or_sideways_import():
    bad = [(m, d) for m, ds in _graph().items() if m != "e2r" for d in ds
           if LEVEL[_top(d)] > LEVEL[_top(m)] or (LEVEL[_top(d)] == LEVEL[_top(m)] and _top(d) != _top(m))]
    assert bad == []


def test_no_import_circle():
    g = _graph()
    state: dict[str, int] = {}
    cycles: list[list[str]] = []

    def visit(u: str, stack: list[str]) -> None:
        state[u] = 1
        stack.append(u)
        for v in sorted(g[u]):
            if state.get(v) == 1:
                cycles.append(stack[stack.index(v):] + [v])
            elif v not in state:
                visit(v, stack)
        stack.pop()
        state[u] = 2

    for m in sorted(g):
        if m not in state:
            visit(m, [])
    assert cycles == []


def test_every_module_imports():
    for m in sorted(set(_graph()) - {"e2r.__main__"}):
        importlib.import_module(m)
