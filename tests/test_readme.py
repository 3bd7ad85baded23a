"""The README's commands and example are the ones that work (STYLE.md: examples are tested)."""

from __future__ import annotations

import contextlib
import io
import re

from conftest import REPO

README = (REPO / "README.md").read_text()


def _blocks(language: str) -> list[str]:
    return re.findall(rf"```{language}\n(.*?)```", README, flags=re.S)


def test_ci_runs_exactly_the_readme_test_command():
    commands = [line for line in _blocks("bash")[0].splitlines() if line and line[0] != "#"]
    assert len(commands) == 2
    main_job, tests = commands
    assert "aeroassist orbit --config examples/report.toml" in main_job
    assert tests.endswith("python -m pytest")
    ci = (REPO / ".ci" / "run").read_text().splitlines()
    assert tests in ci
    assert ".venv/bin/ruff check ." in ci
    assert "set -euo pipefail" in ci


def test_readme_python_example_runs(monkeypatch):
    (code,) = _blocks("python")
    monkeypatch.chdir(REPO)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, "README.md", "exec"), {})
    lines = out.getvalue().splitlines()
    assert len(lines) == 2
    status, V_time, V_energy = lines[1].split()
    assert status == "exit"
    assert abs(float(V_time) - float(V_energy)) <= 1e-7 * float(V_time)
