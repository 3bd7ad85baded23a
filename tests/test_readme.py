"""The README's commands and examples are the ones that work (STYLE.md: examples are tested)."""

from __future__ import annotations

import contextlib
import io
import itertools
import json
import re
import shutil

from conftest import REPO

README = (REPO / "README.md").read_text()


def _blocks(language: str) -> list[str]:
    return re.findall(rf"```{language}\n(.*?)```", README, flags=re.S)


def test_ci_runs_exactly_the_readme_test_command():
    commands = [line for line in _blocks("bash")[0].splitlines() if line and line[0] != "#"]
    assert len(commands) == 2
    main_job, tests = commands
    assert main_job.endswith(".venv/bin/aeroassist study")  # the main job is the study
    assert tests.endswith("python -m pytest")
    ci = (REPO / ".ci" / "run").read_text().splitlines()
    assert tests in ci
    assert ".venv/bin/ruff check ." in ci
    assert "set -euo pipefail" in ci


def _expected(code: str) -> list[str]:
    """The output a block promises: its comment lines right after a print (``# ...``)."""
    lines = code.splitlines()
    out = []
    for prev, line in itertools.pairwise(lines):
        if line.startswith("# ") and prev.rstrip().endswith(")") and not prev.startswith("#"):
            out.append(line[2:])
    return out


def test_readme_python_blocks_run_as_written(tmp_path, monkeypatch):
    """Every ```python block of the README, in order, in one namespace, in a fresh folder with
    the repository's examples (as on a fresh clone); printed lines match the promised output."""
    blocks = _blocks("python")
    assert len(blocks) >= 2
    shutil.copytree(REPO / "examples", tmp_path / "examples")
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    printed: list[list[str]] = []
    for k, code in enumerate(blocks):
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            exec(compile(code, f"README.md python block {k + 1}", "exec"), namespace)
        printed.append(out.getvalue().splitlines())
    quickstart, models = printed[0], printed[1]
    # the quickstart prints what the README says it prints (numbers to the digits shown)
    promised = _expected(blocks[0])
    assert len(promised) == 2 and len(quickstart) == 2
    for got, want in zip(quickstart, promised):
        assert got == want
    # and its study wrote the report and the summary, numbers and all
    summary = json.loads((tmp_path / "my-study" / "summary.json").read_text())
    assert summary["cases"][0]["name"] == "unbounded-c2-1.0" and summary["success"]
    assert (tmp_path / "my-study" / "report.html").is_file()
    # the models block: the time and energy domains reach the same exit speed
    assert len(models) == 2
    status, V_time, V_energy = models[1].split()
    assert status == "exit"
    assert abs(float(V_time) - float(V_energy)) <= 1e-7 * float(V_time)


def test_readme_commands_exist():
    """Every ``aeroassist COMMAND`` the README shows is a registered command."""
    from aeroassist.cli import _COMMANDS

    shown = set(re.findall(r"\$ aeroassist ([a-z]+)", README))
    assert {"study", "solve", "orbit", "simulate"} <= shown
    assert shown <= set(_COMMANDS)
