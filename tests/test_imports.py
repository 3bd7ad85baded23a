"""The solvers' module graph: no import cycle between the entry point and continuation (issue
11), counted over every import of the modules, at the top and inside functions."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import aeroassist.solvers

SOLVERS = Path(aeroassist.solvers.__file__).parent


def _imports(path: Path) -> set[str]:
    """The sibling modules of aeroassist.solvers that ``path`` imports anywhere."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level == 1 and node.module:
            out.add(node.module.split(".")[0])
        elif isinstance(node, ast.ImportFrom) and node.level == 1:
            out.update(a.name for a in node.names)
    return out


def _reach(graph: dict[str, set[str]], start: str) -> set[str]:
    seen, todo = set(), [start]
    while todo:
        for m in graph.get(todo.pop(), ()):
            if m not in seen:
                seen.add(m)
                todo.append(m)
    return seen


def test_continuation_and_the_dispatch_do_not_import_the_entry_point():
    graph = {p.stem: _imports(p) for p in SOLVERS.glob("*.py") if p.stem != "__init__"}
    assert "api" not in _reach(graph, "api")  # no cycle through the entry point
    for name in ("continuation", "dispatch"):
        assert "api" not in _reach(graph, name), name
    assert "continuation" in graph["api"]  # the automatic guess continues from related cases


def test_continuation_imports_alone():
    code = "import aeroassist.solvers.continuation as c; print(c.continue_to.__name__)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "continue_to"


def test_the_figure_workers_import_no_solver():
    """A study's figure worker unpickles a FigureSpec (Solutions inside) and draws it: that path
    imports matplotlib and the Solution type, not the solvers, the study or CasADi."""
    code = ("import sys, aeroassist._figures, aeroassist.solvers.result, aeroassist.problem; "
            "heavy = ('casadi', 'scipy.integrate', 'aeroassist.solvers.api', "
            "'aeroassist.solvers.direct', 'aeroassist.study'); "
            "print(sorted(m for m in heavy if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_the_package_names_are_the_submodules_objects():
    """``from aeroassist.solvers import ...`` (imported on first use) gives the same objects as
    the submodules, for every name of ``__all__``."""
    import importlib

    for name in aeroassist.solvers.__all__:
        module = importlib.import_module(f"aeroassist.solvers.{aeroassist.solvers._LAZY[name]}")
        assert getattr(aeroassist.solvers, name) is getattr(module, name), name
    assert set(aeroassist.solvers.__all__) <= set(dir(aeroassist.solvers))
    assert set(aeroassist.solvers._LAZY) == set(aeroassist.solvers.__all__)
