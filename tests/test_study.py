"""The study, its figures and its report: a reduced study (one case, coarse) end to end through
the CLI, the files it writes opened and parsed, the HTML's numbers equal to summary.json's; the
case specification; a failed case shown as failed; the progress display."""

from __future__ import annotations

import base64
import csv
import dataclasses
import io
import json
import xml.etree.ElementTree as ET
from html.parser import HTMLParser

import numpy as np
import pytest

from aeroassist import PathLimits, TransferProblem
from aeroassist.cli import ProgressBar, main
from aeroassist.report import CSV_COLUMNS, figure_specs, write_study
from aeroassist.study import (
    NUMBER_FIELDS,
    SolveOptions,
    StudyCase,
    StudyProgress,
    default_cases,
    run_study,
)

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


# -- parsing the report -------------------------------------------------------------------------
class _Cells(HTMLParser):
    """Every element with a data-key (its key, exact value, format and text), and the images."""

    def __init__(self) -> None:
        super().__init__()
        self.cells: list[dict] = []
        self.images: list[str] = []
        self._open: list[dict] = []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "img":
            self.images.append(a.get("src", ""))
        if "data-key" in a:
            cell = {"key": a["data-key"], "value": a["data-value"], "format": a["data-format"],
                    "text": ""}
            self.cells.append(cell)
            self._open.append(cell)

    def handle_data(self, data):
        for cell in self._open:
            cell["text"] += data

    def handle_endtag(self, tag):
        if tag in ("td", "span") and self._open:
            self._open.pop()


def _lookup(data, key: str):
    for part in key.split("."):
        data = data[int(part)] if isinstance(data, list) else data[part]
    return data


# -- the reduced study through the command line --------------------------------------------------
@pytest.fixture(scope="module")
def reduced(tmp_path_factory):
    """``aeroassist study`` with one case (c2bar = 1, C_L unbounded), coarse settings."""
    out = tmp_path_factory.mktemp("study")
    stdout = io.StringIO()
    import contextlib

    from aeroassist.solvers import nlp
    from aeroassist.solvers.nlp import BlockNLP

    # the interval derivatives are cached per process: start from an empty cache so the count
    # does not depend on which tests ran before (in the whole suite the direct tests fill it)
    nlp._INTERVAL_CACHE.clear()
    before = (BlockNLP.assembled, BlockNLP.derived)
    with contextlib.redirect_stdout(stdout):
        status = main(["study", "--groups", "unbounded", "--c2", "1", "--coarse",
                       "--out", str(out)])
    _NLP_WORK["assembled"] = BlockNLP.assembled - before[0]
    _NLP_WORK["derived"] = BlockNLP.derived - before[1]
    return status, out, stdout.getvalue()


#: The block NLPs the reduced study assembled and the interval derivatives it built.
_NLP_WORK: dict[str, int] = {}


def test_reduced_study_succeeds_and_says_so(reduced):
    status, out, text = reduced
    assert status == 0, text
    assert "unbounded-c2-1.0" in text and "FAILED" not in text
    assert f"wrote {out / 'report.html'}" in text
    # plain progress lines (stdout is not a terminal here)
    assert "[ 1/1] unbounded-c2-1.0: indirect:" in text
    assert "\r" not in text


def test_summary_json_numbers(reduced):
    _, out, _ = reduced
    summary = json.loads((out / "summary.json").read_text())
    (case,) = summary["cases"]
    assert case["name"] == "unbounded-c2-1.0" and case["success"] is True
    assert set(case["numbers"]) == set(NUMBER_FIELDS)
    n = case["numbers"]
    # Regression value, not an independent reference (the report prints no J): the indirect J
    # of the report's case c2bar = 1, printed as 10.9050808 by
    #   python -c "from aeroassist import TransferProblem; from aeroassist.solvers import solve;
    #              print(solve(TransferProblem.report_case(c2=1.0)).cost)"
    # (solvers.direct.solve_direct gives 10.9050809). The independent check of J is the
    # cross-check below: direct method and time-domain cost (30).
    assert n["J"] == pytest.approx(10.9050808, rel=1e-6)
    assert 80.0 < n["peak_qdot_w_cm2"] < 100.0  # "under 100 W/cm^2" (report section 5)
    assert n["aeroassisted_total_km_s"] == pytest.approx(n["delta_v1_km_s"] + n["delta_v2_km_s"])
    assert n["aeroassisted_total_km_s"] < n["hohmann_total_km_s"]
    # the cross-check: indirect, direct and the time-domain cost (30) agree
    x = case["cross_check"]
    assert x["agree"] is True and x["values_compared"] >= 3
    for k in ("J_indirect", "J_direct", "J_time_domain"):
        assert x[k] == pytest.approx(n["J"], rel=1e-6)
    # the re-integration reaches e2 at the top of the atmosphere (both events coincide)
    assert case["time_domain"]["indirect"]["status"] in ("energy", "exit")
    assert abs(case["time_domain"]["indirect"]["exit_V_error"]) < 1e-5


def test_html_numbers_equal_summary_json(reduced):
    _, out, _ = reduced
    summary = json.loads((out / "summary.json").read_text())
    parser = _Cells()
    parser.feed((out / "report.html").read_text(encoding="utf-8"))
    assert len(parser.cells) > 40
    for cell in parser.cells:
        value = _lookup(summary, cell["key"])
        if value is None:
            assert cell["value"] == "null" and cell["text"].strip() == "—", cell
            continue
        exact = int(cell["value"]) if cell["format"] == "d" else float(cell["value"])
        assert exact == value, cell
        assert cell["text"].strip() == format(exact, cell["format"]), cell
    # every number of the case's table is in the HTML
    shown = {c["key"] for c in parser.cells}
    for k in NUMBER_FIELDS:
        if summary["cases"][0]["numbers"][k] is not None:
            assert f"cases.0.numbers.{k}" in shown, k


def test_every_file_exists_and_parses(reduced):
    _, out, _ = reduced
    summary = json.loads((out / "summary.json").read_text())
    files = summary["files"]
    assert files["report"] == "report.html"
    # one CSV per successful solution: indirect and direct (and the direct time-domain one
    # where that transcription is installed)
    case = summary["cases"][0]
    solved = [m for m in ("indirect", "direct", "direct_time") if (case[m] or {}).get("success")]
    assert {"indirect", "direct"} <= set(solved)
    assert sorted(files["csv"]) == sorted(f"trajectories/unbounded-c2-1.0_{m}.csv"
                                          for m in solved)
    for name in files["csv"]:
        with open(out / name, newline="") as f:
            rows = list(csv.reader(f))
        assert rows[0] == [c[0] for c in CSV_COLUMNS]
        data = np.array(rows[1:], dtype=float)
        assert data.shape[0] > 100 and np.all(np.isfinite(data))
        e = data[:, 0]
        assert np.all(np.diff(e) > 0)  # energy increases along the pass
    # figures: per case (time, energy, altitude-speed) and the overlays, PNG and SVG
    stems = {p.rsplit("/", 1)[-1].rsplit(".", 1)[0] for p in files["figures"]}
    assert {"unbounded-c2-1.0_time", "unbounded-c2-1.0_energy",
            "unbounded-c2-1.0_altitude_speed", "overlay_unbounded_time",
            "overlay_unbounded_energy", "overlay_unbounded_altitude_speed"} == stems
    for name in files["figures"]:
        path = out / name
        if name.endswith(".png"):
            assert path.read_bytes()[:8] == PNG_MAGIC
        else:
            root = ET.parse(path).getroot()
            assert root.tag.endswith("svg")
            text = path.read_text()  # the labelled axes, with units
            labels = {"_time": ("time t (s)", "heating rate Q̇ (W/cm²)", "speed V (km/s)"),
                      "_energy": ("energy e = −E/m (km²/s²)", "lift coefficient C_L"),
                      "_altitude_speed": ("speed V (km/s)", "altitude h (km)", "entry")}
            kind = next(k for k in labels if name.endswith(k + ".svg"))
            for label in labels[kind]:
                assert label in text, (name, label)
    # the HTML is self-contained: every figure embedded as a valid PNG
    parser = _Cells()
    parser.feed((out / "report.html").read_text(encoding="utf-8"))
    embedded = [s for s in parser.images if s.startswith("data:image/png;base64,")]
    assert len(embedded) == len([f for f in files["figures"] if f.endswith(".png")])
    for src in embedded:
        assert base64.b64decode(src.split(",", 1)[1])[:8] == PNG_MAGIC


def test_report_shows_the_problem_with_units(reduced):
    _, out, _ = reduced
    text = (out / "report.html").read_text(encoding="utf-8")
    for needle in ("gravitational parameter", "km³/s²", "scale height", "kg/km³",
                   "mass-to-area ratio", "kg/m²", "Cross-check of J", "W/cm²"):
        assert needle in text, needle


# -- the specification of cases ------------------------------------------------------------------
def test_default_cases_are_the_report_study_and_beyond():
    cases = default_cases()
    names = [c.name for c in cases]
    assert names == [
        "unbounded-c2-2.0", "unbounded-c2-1.0", "unbounded-c2-0.6", "unbounded-c2-0.0",
        "bounded-c2-2.0", "bounded-c2-1.0", "bounded-c2-0.6", "bounded-c2-0.0",
        "heating-limited-c2-1.0", "min-peak-qdot-unbounded", "min-peak-qdot-bounded"]
    by = {c.name: c for c in cases}
    for c in cases[:4]:
        assert c.problem.cl_bounds is None and c.problem.cost.c1bar == 0.001
        assert c.options.indirect and c.options.direct
    assert [c.problem.cost.c2bar for c in cases[:4]] == [2.0, 1.0, 0.6, 0.0]
    assert all(c.problem.cl_bounds == (-1.0, 1.0) for c in cases[4:8])
    heat = by["heating-limited-c2-1.0"]
    assert heat.qdot_fraction == ("unbounded-c2-1.0", 0.9)
    assert not heat.options.indirect  # path limits: the direct method solves it
    assert by["min-peak-qdot-bounded"].problem.cl_bounds == (-1.0, 1.0)
    assert by["min-peak-qdot-unbounded"].objective == "min_peak_qdot"
    # every reference points backwards
    seen: set[str] = set()
    for c in cases:
        assert set(c.references) <= seen
        seen.add(c.name)


def test_default_cases_follow_the_configuration():
    base = TransferProblem.report_case(0.5, cl_bounds=(-0.8, 1.2)).replace(
        limits=PathLimits(qdot_max_w_cm2=80.0, load_max_g=8.0))
    cases = default_cases(base, c2_values=(2.0,))
    by = {c.name: c for c in cases}
    # the config's c2bar is the heating cases' reference, added to the series
    assert "unbounded-c2-0.5" in by and "bounded-c2-0.5" in by
    assert by["bounded-c2-2.0"].problem.cl_bounds == (-0.8, 1.2)
    # the series have no path limits; the heating case takes the config's limits
    assert not by["unbounded-c2-2.0"].problem.limits.any
    heat = by["heating-limited-c2-0.5"]
    assert heat.qdot_fraction is None
    assert heat.problem.limits.qdot_max_w_cm2 == 80.0 and heat.problem.limits.load_max_g == 8.0
    assert by["min-peak-qdot-unbounded"].problem.limits.qdot_max_w_cm2 is None
    assert by["min-peak-qdot-unbounded"].problem.limits.load_max_g == 8.0


def test_case_validation():
    p = TransferProblem.report_case()
    with pytest.raises(ValueError, match="letters, digits"):
        StudyCase("a b", "t", p)
    with pytest.raises(ValueError, match="path limits"):
        StudyCase("x", "t", p.replace(limits=PathLimits(qdot_max_w_cm2=80.0)))
    with pytest.raises(ValueError, match="objective"):
        StudyCase("x", "t", p, objective="fast")
    with pytest.raises(ValueError, match="not an earlier case"):
        run_study([StudyCase("x", "t", p, warm_from=("y",))])
    with pytest.raises(ValueError, match="unique"):
        run_study([StudyCase("x", "t", p), StudyCase("x", "t", p)])
    with pytest.raises(ValueError, match="groups"):
        default_cases(groups=("everything",))
    with pytest.raises(ValueError, match="indirect_starts"):
        SolveOptions(indirect_starts=("guess",))


# -- a failed case is shown as failed --------------------------------------------------------------
def _failed_solution(problem, method):
    from aeroassist.solvers.api import _no_guess

    return _no_guess(problem, method)


@pytest.fixture
def failing_solvers(monkeypatch):
    """Both methods fail (without spending time on it)."""
    import aeroassist.solvers
    import aeroassist.study.runner

    monkeypatch.setattr(aeroassist.solvers, "solve",
                        lambda problem, method="collocation", **kw:
                        _failed_solution(problem, method))
    monkeypatch.setattr(aeroassist.study.runner, "_run_direct",
                        lambda problem, case, guess: _failed_solution(problem, "direct"))
    monkeypatch.setattr(aeroassist.study.runner, "_direct_time_solver", lambda: None)


def test_a_failed_case_is_failed_everywhere(failing_solvers, tmp_path):
    events: list[StudyProgress] = []
    cases = default_cases(groups=("unbounded", "heating"), c2_values=(1.0,),
                          options=SolveOptions.coarse())
    result = run_study(cases, progress=events.append)
    assert not result.success
    assert all(not c.success for c in result.cases)
    assert events[-1].stage == "failed"
    heat = result["heating-limited-c2-1.0"]
    assert heat.attempts == () and "reference case" in " ".join(heat.notes)
    first = result["unbounded-c2-1.0"]
    assert "no initial guess" in first.message
    assert all(v is None for v in first.numbers().values())
    assert figure_specs(result) == []  # no figure of a failed solve
    files = write_study(result, tmp_path)
    assert files.csvs == () and files.figures == ()
    summary = json.loads(files.summary.read_text())
    assert summary["success"] is False
    assert [c["status"] for c in summary["cases"]] == ["FAILED"] * len(cases)
    html_text = files.report.read_text(encoding="utf-8")
    assert html_text.count("class='failbox'") >= len(cases)
    assert "no initial guess" in html_text


def test_cli_exit_status_of_a_failed_study(failing_solvers, tmp_path, capsys):
    status = main(["study", "--groups", "unbounded", "--c2", "1", "--coarse", "--out",
                   str(tmp_path), "--vector", "none"])
    captured = capsys.readouterr()
    assert status == 1
    assert "FAILED unbounded-c2-1.0" in captured.out
    assert "1 of 1 cases FAILED" in captured.err
    assert (tmp_path / "report.html").exists() and (tmp_path / "summary.json").exists()


# -- plots refuse failed solutions; the progress display -------------------------------------
def test_plots_refuse_a_failed_solution():
    from aeroassist.plots import Curve

    sol = _failed_solution(TransferProblem.report_case(), "collocation")
    with pytest.raises(ValueError, match="not drawn"):
        Curve("x", sol)


def test_progress_bar_on_a_terminal_and_off():
    ev = StudyProgress(0, 2, "case-a", "indirect", "multiple-shooting, warm start", 1.0)
    done = dataclasses.replace(ev, stage="done", state="J = 1.0")
    plain = io.StringIO()
    bar = ProgressBar(plain, 2, tty=False)
    bar.update(ev)
    bar.update(done)
    bar.close()
    lines = plain.getvalue().splitlines()
    assert lines == ["       [ 1/2] case-a: indirect: multiple-shooting, warm start  (1.0 s)",
                     "ok     [ 1/2] case-a: J = 1.0  (1.0 s)"]
    term = io.StringIO()
    bar = ProgressBar(term, 2, tty=True)
    bar.update(ev)
    bar.update(done)
    bar.close()
    text = term.getvalue()
    # a live bar (rich), redrawn in place: the count, the case and its state, the time left
    assert "\x1b[2K" in text and "0/2" in text and "1/2" in text
    assert "case-a · indirect: multiple-shooting" in text and "left" in text
    # the finished case leaves its line above the bar
    assert "ok     [ 1/2] case-a: J = 1.0  (1.0 s)\n" in text
    quiet = io.StringIO()
    bar = ProgressBar(quiet, 2, quiet=True)
    bar.update(ev)
    bar.update(done)
    bar.close()
    assert quiet.getvalue() == ""


# -- --cl-trust: the direct method's trust box, validated like `aeroassist solve --cl-trust` -------
@pytest.mark.parametrize("value, says", [("0", "must be > 0"), ("200", "must be <= 100"),
                                         ("nan", "--cl-trust")])
def test_study_cl_trust_bad_values_are_one_line_errors(value, says, tmp_path, capsys):
    status = main(["study", "--cl-trust", value, "--out", str(tmp_path / "out")])
    out, err = capsys.readouterr()
    assert status == 2 and out == ""
    assert len(err.splitlines()) == 1 and err.startswith("aeroassist: error: ")
    assert says in err and "Traceback" not in err


def test_study_cl_trust_reaches_the_direct_method(monkeypatch, tmp_path):
    """The option is the case options' cl_trust, and solve_direct receives it."""
    import aeroassist.solvers.direct
    import aeroassist.study.runner

    seen = []

    def fake_direct(problem, **kw):
        seen.append(kw["cl_trust"])
        return _failed_solution(problem, "direct")

    monkeypatch.setattr(aeroassist.solvers.direct, "solve_direct", fake_direct)
    monkeypatch.setattr(aeroassist.study.runner, "_direct_time_solver", lambda: None)
    import aeroassist.solvers

    monkeypatch.setattr(aeroassist.solvers, "solve",
                        lambda problem, method="collocation", **kw:
                        _failed_solution(problem, method))
    status = main(["study", "--groups", "unbounded", "--c2", "1", "--coarse", "--cl-trust",
                   "4.5", "--out", str(tmp_path), "--vector", "none", "--quiet"])
    assert status == 1  # every solve failed (the fakes)
    assert seen and all(v == 4.5 for v in seen)
    with pytest.raises(ValueError, match="cl_trust"):
        SolveOptions(cl_trust=101.0)


# -- the study's work: NLPs, figures, lanes ---------------------------------------------------
def test_reduced_study_work_counters(reduced):
    """Work, not time: the figures are each drawn once (3 of the case and 3 overlays, a PNG and
    an SVG each), and the direct solves re-use the interval derivatives across their meshes."""
    status, out, _ = reduced
    assert status == 0
    t = json.loads((out / "summary.json").read_text())["timings"]
    assert t["figures_drawn"] == 6 and t["figures_redrawn"] == 0
    assert len(list((out / "figures").glob("*.png"))) == 6
    assert len(list((out / "figures").glob("*.svg"))) == 6
    for k in ("solve_cpu_s", "figures_cpu_s", "csv_cpu_s", "html_cpu_s"):
        assert t[k] >= 0.0
    # Regression values (this fixture's coarse one-case study, counted by BlockNLP.assembled /
    # derived when the re-use came in): 9 NLPs of the direct and the time-domain
    # transcriptions, whose 4 interval functions (hodograph and lift form of each) are derived
    # symbolically once each; before, every NLP derived its own (9).
    assert _NLP_WORK == {"assembled": 9, "derived": 4}


def test_study_lanes_are_the_two_chains_of_the_default_study():
    from aeroassist.study.runner import study_lanes

    cases = default_cases()
    names = [[cases[i].name for i in lane] for lane in study_lanes(cases, 2)]
    assert names == [
        ["unbounded-c2-2.0", "unbounded-c2-1.0", "unbounded-c2-0.6", "unbounded-c2-0.0",
         "heating-limited-c2-1.0", "min-peak-qdot-unbounded"],
        ["bounded-c2-2.0", "bounded-c2-1.0", "bounded-c2-0.6", "bounded-c2-0.0",
         "min-peak-qdot-bounded"],
    ]
    assert study_lanes(cases, 1) == [list(range(len(cases)))]
    assert len(study_lanes(cases, 8)) == 2  # no more lanes than independent chains
    with pytest.raises(ValueError, match="workers"):
        run_study(cases, workers=0)


def test_a_case_needing_another_lane_is_deferred_and_solved_as_in_order(tmp_path):
    """A homotopy start from a case of another lane: the worker stops there, the main process
    solves the case after the lanes, from the same start, to the same J as in order."""
    p = TransferProblem.report_case()
    opts = SolveOptions.coarse(direct=False)
    cases = [StudyCase("a", "c2bar = 1", p, options=opts),
             StudyCase("b", "c2bar = 0.6 by homotopy", p.with_weights(c2bar=0.6),
                       options=dataclasses.replace(opts, indirect_starts=("continuation",)),
                       continue_from=("a",))]
    seq = run_study(cases)
    par = run_study(cases, workers=2)
    assert par.timings["lanes"] == [["a"], ["b"]]
    for name in ("a", "b"):
        assert par[name].success and seq[name].success
        assert par[name].indirect.cost == seq[name].indirect.cost
        assert ([(x.family, x.start) for x in par[name].attempts]
                == [(x.family, x.start) for x in seq[name].attempts])
    assert par["b"].attempts[0].start == "homotopy from a"


def test_the_heating_reference_peak_does_not_depend_on_the_sampling():
    """The heating-limited case's limit is a fraction of the reference pass's peak Qdot: that
    peak comes from the solution's interpolant (``peak_qdot``), so the compiled engine's Radau
    nodes alone (416 samples) and the same solution sampled 16 times per interval (1,744) give
    the same limit, where their largest samples differ by ~4e-6.  Checked against the
    time-domain re-flight's peak (an independent integration, 2,000 steps with a parabola
    through the largest: 7e-8 below)."""
    from aeroassist.solvers import solve
    from aeroassist.solvers.engine import Engine
    from aeroassist.study.results import min_altitude, peak_qdot

    pr = TransferProblem.report_case().replace(limits=PathLimits()).with_cl_bounds(None, None)
    nodes = solve(pr, opts=Engine(samples=0))
    dense = solve(pr, method="engine", guess=nodes, opts=Engine(samples=16))
    assert nodes.method == dense.method == "engine"
    assert dense.trajectory["e"].size > 3 * nodes.trajectory["e"].size
    q_nodes, q_dense = (float(np.max(s.trajectory["qdot_w_cm2"])) for s in (nodes, dense))
    assert abs(q_nodes / q_dense - 1.0) > 1e-6  # the sample maxima depend on the sampling
    assert peak_qdot(nodes) == pytest.approx(peak_qdot(dense), rel=1e-8)
    flown = nodes.verification["time_domain_peak_qdot_w_cm2"]
    assert peak_qdot(nodes) == pytest.approx(flown, rel=2e-7)
    assert peak_qdot(nodes) >= q_dense >= q_nodes
    # the lowest altitude (the study's table) likewise: nodes and samples differ by ~5e-5 km,
    # refined they agree; the re-flight's grid minimum is an independent check
    h_nodes, h_dense = (float(np.min(s.trajectory["altitude_km"])) for s in (nodes, dense))
    assert h_nodes - h_dense > 1e-5
    assert min_altitude(nodes) == pytest.approx(min_altitude(dense), abs=1e-6)
    assert min_altitude(nodes) <= h_dense <= h_nodes
    assert min_altitude(nodes) == pytest.approx(
        nodes.verification["time_domain_min_altitude_km"], abs=1e-6)
