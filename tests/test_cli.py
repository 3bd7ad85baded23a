"""The command line: in-process through ``main(argv)``, and as the installed console script."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from aeroassist import TransferProblem
from aeroassist.cli import _COMMANDS, Command, build_parser, main, register
from aeroassist.orbits import final_orbit_altitude, impulse_budget
from conftest import REPO

REPORT_TOML = str(REPO / "examples" / "report.toml")
SCRIPT = Path(sys.executable).with_name("aeroassist")


def run(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def assert_user_error(code: int, out: str, err: str, *needles: str) -> None:
    """Exit 2, nothing on stdout, one line 'aeroassist: error: ...' on stderr, no traceback."""
    assert code == 2
    assert out == ""
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("aeroassist: error: ")
    assert "Traceback" not in err
    for needle in needles:
        assert needle in lines[0], lines[0]


# -- help --------------------------------------------------------------------------------------
def test_help_reads_like_a_man_page(capsys):
    code, out, err = run(capsys, "--help")
    assert code == 0 and err == ""
    assert out.startswith("usage: aeroassist")
    for text in ("aeroassisted coplanar orbital transfer", "commands:", "orbit", "simulate",
                 "examples:", "aeroassist orbit --config examples/report.toml --json",
                 "exit status:"):
        assert text in out
    for name in ("orbit", "simulate"):
        code, sub, _ = run(capsys, name, "--help")
        assert code == 0 and sub.startswith(f"usage: aeroassist {name}")
        assert "--config FILE" in sub and "--json" in sub and "examples:" in sub


def test_version(capsys):
    from aeroassist import __version__

    code, out, _ = run(capsys, "--version")
    assert code == 0 and out.strip() == f"aeroassist {__version__}"


def test_commands_come_from_one_registry(capsys):
    assert list(_COMMANDS)[:2] == ["orbit", "simulate"]
    with pytest.raises(ValueError, match="already registered"):
        register(_COMMANDS["orbit"])
    seen = []

    def add(parser):
        parser.add_argument("--n", type=int, default=1)

    def go(args, out):
        seen.append(args.n)
        out.write("ok\n")
        return 0

    register(Command("hello", "say hello", "A test command.", add, go, ("aeroassist hello",)))
    try:
        assert "hello" in build_parser().format_help()
        code, out, _ = run(capsys, "hello", "--n", "3")
        assert (code, out, seen) == (0, "ok\n", [3])
    finally:
        del _COMMANDS["hello"]


# -- orbit -------------------------------------------------------------------------------------
def test_orbit_table(capsys):
    code, out, err = run(capsys, "orbit", "--config", REPORT_TOML)
    assert code == 0 and err == ""
    b = impulse_budget(TransferProblem.report_case())
    for text in (f"{b.delta_v1_km_s:.4f}", f"{b.delta_v2_km_s:.4f}",
                 f"{b.aeroassisted_total_km_s:.4f}", f"{b.hohmann_total_km_s:.4f}",
                 "723.4", "715.6", "18.0000", "10.0000", "-6.0000", "8.0000", "0.5730"):
        assert text in out, text
    # the values are right-aligned in one column, the units start in one column
    rows = [re.match(r"^  (.*?)\s{2,}(\S+)  (\S.*)$", line) for line in out.splitlines()
            if line.startswith("  ")]
    assert len(rows) >= 15 and all(rows)
    assert len({m.end(2) for m in rows}) == 1 and len({m.start(3) for m in rows}) == 1


def test_orbit_json(capsys):
    code, out, _ = run(capsys, "orbit", "--config", REPORT_TOML, "--json")
    assert code == 0
    data = json.loads(out)
    p = TransferProblem.report_case()
    assert data["config"] == REPORT_TOML
    assert data["impulse_budget"]["delta_v1_km_s"] == pytest.approx(
        impulse_budget(p).delta_v1_km_s, rel=1e-15)
    assert data["orbits"]["final_altitude_km"] == pytest.approx(final_orbit_altitude(p))
    assert round(data["orbits"]["final_altitude_horizontal_exit_km"], 1) == 715.6
    assert round(data["entry_from_orbits"]["speed_km_s"], 2) == 10.00
    assert round(data["entry_from_orbits"]["gamma_deg"], 2) == -6.00
    assert data["energy"]["dissipated_km2_s2"] == pytest.approx(18.0, abs=1e-12)
    assert data["problem"]["vehicle"] == {"C_D0": 0.05, "K": 1.4, "mass_to_area_kg_m2": 300.0}
    # without --config: the report's case
    code, out2, _ = run(capsys, "orbit", "--json")
    assert json.loads(out2)["impulse_budget"] == data["impulse_budget"]


# -- simulate ------------------------------------------------------------------------------------
def test_simulate_table_and_json(capsys):
    code, out, err = run(capsys, "simulate", "--cl", "0.5")
    assert code == 0 and err == ""
    assert "exit" in out and "minimum altitude" in out and "peak heating rate" in out
    code, out, _ = run(capsys, "simulate", "--config", REPORT_TOML, "--cl", "0.5", "--json")
    data = json.loads(out)
    assert data["status"] == "exit" and data["model"] == "planar" and data["C_L"] == 0.5
    assert data["exit_state"]["altitude_km"] == pytest.approx(127.0, abs=1e-9)
    from aeroassist.dynamics import simulate

    tr = simulate(TransferProblem.report_case(), 0.5)
    assert data["exit_state"]["speed_km_s"] == pytest.approx(tr.V[-1], rel=1e-12)
    assert data["flight_time_s"] == pytest.approx(tr.flight_time_s, rel=1e-12)
    # the refined extrema lie beyond the sampled ones, but only just
    assert tr.altitude_km.min() - 1e-2 < data["min_altitude_km"] <= tr.altitude_km.min()
    assert tr.qdot_w_cm2.max() <= data["peak_qdot_w_cm2"] < tr.qdot_w_cm2.max() * 1.01
    assert data["final_apogee_altitude_km"] > 127.0 and data["delta_v2_km_s"] > 0.0


def test_simulate_impact_and_full_model(capsys):
    code, out, _ = run(capsys, "simulate", "--cl", "0", "--json")
    data = json.loads(out)
    assert code == 0 and data["status"] == "impact"
    assert data["impact_state"]["altitude_km"] == pytest.approx(0.0, abs=1e-6)
    assert data["final_apogee_altitude_km"] is None
    code, out, _ = run(capsys, "simulate", "--cl", "0.5", "--model", "full", "--json")
    full = json.loads(out)
    assert code == 0 and full["model"] == "full" and full["status"] == "exit"
    code, out, _ = run(capsys, "simulate", "--cl", "0.5", "--t-max", "20", "--json")
    assert json.loads(out)["status"] == "timeout"


# -- user errors: one line on stderr, exit 2 --------------------------------------------------
@pytest.mark.parametrize(("argv", "needles"), [
    ((), ("no command given",)),
    (("frobnicate",), ("invalid choice: 'frobnicate'",)),
    (("orbit", "--bogus"), ("unrecognized arguments: --bogus",)),
    (("simulate",), ("required: --cl",)),
    (("simulate", "--cl", "abc"), ("--cl", "'abc' is not a number")),
    (("simulate", "--cl", "nan"), ("--cl", "'nan' is not a finite number")),
    (("simulate", "--cl", "0.5", "--model", "flat"), ("--model", "invalid choice: 'flat'")),
    (("simulate", "--cl", "0.5", "--t-max", "-1"), ("--t-max", "must be > 0")),
    (("orbit", "--config", "no/such/file.toml"), ("no/such/file.toml: no such file",)),
])
def test_usage_errors(capsys, argv, needles):
    assert_user_error(*run(capsys, *argv), *needles)


def test_simulate_respects_the_vehicle_bounds(capsys, tmp_path):
    path = tmp_path / "bounded.toml"
    path.write_text("[vehicle]\nC_L_min = -0.5\nC_L_max = 1.0\n")
    assert_user_error(*run(capsys, "simulate", "--config", str(path), "--cl", "1.5"),
                      "--cl 1.5: outside the vehicle's bounds [C_L_min, C_L_max] = [-0.5, 1]")
    code, out, _ = run(capsys, "simulate", "--config", str(path), "--cl", "1.0", "--json")
    assert code == 0 and json.loads(out)["status"] == "exit"


@pytest.mark.parametrize(("text", "needles"), [
    ("[vehicle]\nK = -1\n", ("bad.toml: [vehicle] K = -1: must be in (0, 100]",)),
    ("[vehicle\n", ("bad.toml: not valid TOML",)),
    ("[exit]\nspeed_km_s = 11.0\n", ("bad.toml: [exit] speed_km_s = 11 km/s",)),
    ("[orbitz]\n", ("bad.toml: unknown section [orbitz]",)),
])
@pytest.mark.parametrize("command", [("orbit",), ("simulate", "--cl", "0.5")],
                         ids=["orbit", "simulate"])
def test_configuration_errors(capsys, tmp_path, text, needles, command):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    code, out, err = run(capsys, *command, "--config", str(path))
    assert_user_error(code, out, err, *needles)


# -- the installed console script and python -m ---------------------------------------------
def test_console_script_orbit_json_parses():
    """`aeroassist orbit --config examples/report.toml --json` parses as JSON (acceptance)."""
    assert SCRIPT.exists(), f"console script not installed next to {sys.executable}"
    proc = subprocess.run([str(SCRIPT), "orbit", "--config", "examples/report.toml", "--json"],
                          cwd=REPO, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    assert round(data["orbits"]["final_altitude_km"], 1) == 723.4


def test_console_script_user_error_has_no_traceback(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[atmosphere]\nscale_height_km = -7.5\n")
    proc = subprocess.run([str(SCRIPT), "simulate", "--config", str(bad), "--cl", "0.5"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.splitlines() == [
        f"aeroassist: error: {bad}: [atmosphere] scale_height_km = -7.5 km: must be in "
        f"(0, 1000] km"]


def test_python_dash_m():
    proc = subprocess.run([sys.executable, "-m", "aeroassist", "--help"], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0 and proc.stdout.startswith("usage: aeroassist")


def test_long_solves_show_a_spinner_on_a_terminal_only():
    """``aeroassist solve`` shows a live spinner with the elapsed time on a terminal; nothing
    on a pipe or with --quiet (the result lines are the same)."""
    import io

    from aeroassist.cli.progress import working

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    term, pipe, quiet = Terminal(), io.StringIO(), Terminal()
    for stream, q in ((term, False), (pipe, False), (quiet, True)):
        with working(stream, "solving (auto)", quiet=q):
            pass
    assert "solving (auto)" in term.getvalue()
    assert pipe.getvalue() == "" and quiet.getvalue() == ""


@pytest.mark.parametrize("command", ["guide", "montecarlo"])
def test_the_guidance_commands_fly_the_closed_loop_without_a_law(capsys, command):
    """Issue 10's check is `aeroassist montecarlo --model full --samples 40 ...` with no --law:
    the closed loop is the default law, an unknown law is refused."""
    parser = build_parser(only=command)
    more = ["--samples", "40"] if command == "montecarlo" else []
    assert parser.parse_args([command, "--model", "full", *more]).law == "closed-loop"
    assert parser.parse_args([command, "--law", "open-loop", *more]).law == "open-loop"
    code, out, err = run(capsys, command, "--law", "bang-bang", *more)
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1 and "--law" in err
