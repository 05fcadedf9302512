"""The same numbers on another machine: verdicts near their threshold say so, the comparison of two tables
(:mod:`mecanum_twin.studies.reproduction.spread`) and the harness's probe of numpy's math.

docs/outputs.md, "The same numbers on another machine": the figures move by up to a few % between CPU
families; a verdict decided by less than that carries a note, every verdict stays what the rule gives.
"""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from mecanum_twin.studies.reproduction import claims, spread as cm
from mecanum_twin.studies.reproduction.rows import CaseRow, Figures

ROOT = Path(__file__).resolve().parents[1]


def _row(p, m, e, plant="ideal", metrics=None, **figures) -> CaseRow:
    return CaseRow(path=p, method=m, plant=plant, variant=None, scenario=p, overrides=(),
                   complete=math.isfinite(e), message="", metrics=metrics or {},
                   figures=Figures(pos_max_last_10s=e, **figures), voltage_limit_V=None)


def _a1(e, plant="ideal") -> claims.Outcome:
    return claims.evaluate([_row("circle", "pid", e, plant)])["A1"]


def _tolerance(plant, figures=("pos_max_last_10s",)) -> float:
    return claims.SAFETY * sum(max(claims.SPREAD[plant][f], claims.SPREAD_FLOOR) for f in figures)


@pytest.mark.parametrize("plant", ["ideal", "mujoco"])
def test_a_verdict_within_the_spread_of_its_threshold_says_so(plant):
    """A1 (~1e-3 m) flips at 10^-2.5 m: just inside the plant's cross-machine spread of it the verdict is the
    rule's and the note names the comparison; just outside, there is no note."""
    edge = 10 ** -2.5
    tol = _tolerance(plant)
    for factor, verdict in ((1 - tol / 4, claims.HOLDS), (1 + tol / 4, claims.PART)):
        oc = _a1(edge * factor, plant)
        assert oc.verdict == verdict
        assert "Near the threshold" in oc.why and "PID against 1e-3 m x 10^0.5" in oc.why
    for factor in (1 - 2 * tol, 1 + 2 * tol):
        oc = _a1(edge * factor, plant)
        assert "Near the threshold" not in oc.why


def test_the_note_never_changes_a_verdict_or_a_measured_figure():
    """Across A1's whole range the verdict and the measured text are the rule's alone: the same as with the
    recording of comparisons switched off (a tolerance of 0)."""
    for e in (1e-5, 3.0e-4, 10 ** -3.5, 1e-3, 10 ** -2.5, 3.3e-3, 1e-2, 1.2e-2, math.inf):
        oc = _a1(e)
        d = abs(math.log10(e) + 3) if math.isfinite(e) else math.inf
        assert oc.verdict == (claims.HOLDS if d <= 0.5 else claims.PART if d <= 1.0 else claims.NOT)
        assert oc.measured == claims.fe(e) + " m" or (math.isinf(e) and oc.measured == "diverged")


def test_the_twin_is_given_the_wider_spread():
    """The same figure, 10 % from A1's edge: near on the twin (accuracy spread 6 %), not on the ideal model."""
    e = 10 ** -2.5 * 1.1
    assert "Near the threshold" in _a1(e, "mujoco").why
    assert "Near the threshold" not in _a1(e, "ideal").why


def test_comparisons_of_two_runs_add_both_spreads():
    """A3 (STSM-HOSMO slightly better than PID): r = 1 is the edge; r within both runs' spreads is near."""
    tol = _tolerance("mujoco", ("pos_max_last_10s", "pos_max_last_10s"))
    rows = [_row("circle", "pid", 1e-3, "mujoco"), _row("circle", "stsm-hosmo", 1e-3 / (1 + tol / 2), "mujoco")]
    oc = claims.evaluate(rows)["A3"]
    assert oc.verdict == claims.HOLDS and "STSM-HOSMO against PID" in oc.why and "Near the threshold" in oc.why
    rows[1] = _row("circle", "stsm-hosmo", 1e-3 / (1 + 2 * tol), "mujoco")
    assert "Near the threshold" not in claims.evaluate(rows)["A3"].why


def test_margin():
    assert claims.margin(1.0, 1.1) == pytest.approx(0.1) and claims.margin(1.1, 1.0) == pytest.approx(0.1)
    assert claims.margin(0.0, 1.0) == math.inf and claims.margin(math.inf, 1.0) == math.inf
    assert claims.margin(math.nan, 1.0) == math.inf


def test_spread_table_covers_every_figure_a_rule_names(monkeypatch):
    """Each figure a rule passes to Runs.compared (on the committed reproduction's rows) has a measured spread
    for both plants, and every claim records at least one comparison."""
    from mecanum_twin.studies.reproduction.rows import rows_from_json
    named, seen = set(), []
    orig = claims.Runs.compared

    def record(self, what, a, b, fig_a, fig_b=None):
        named.update(f for f in (fig_a, fig_b) if f)
        seen.append(what)
        orig(self, what, a, b, fig_a, fig_b)
    monkeypatch.setattr(claims.Runs, "compared", record)
    rows = rows_from_json(json.loads((ROOT / "docs" / "reproduction" / "results.json").read_text()))
    for plant in ("ideal", "mujoco"):
        runs = claims.Runs([r for r in rows if r.plant == plant])
        for c in claims.CLAIMS:
            n = len(seen)
            c.evaluate(runs)
            assert len(seen) > n, c.id
        assert named <= set(claims.SPREAD[plant])


def test_the_claims_read_the_shipped_spread_file():
    """claims.SPREAD is the file the harness wrote (python -m benchmarks study cross_machine ... --spread), and
    that file names the command and the two tables it was measured from."""
    body = json.loads(cm.SPREAD_FILE.read_text())
    assert claims.SPREAD == body["spread"] and set(body["spread"]) == {"ideal", "mujoco"}
    assert "--spread" in body["command"] and len(body["sources"]) == 2


# ------------------------------------------------------------------ comparing two tables
def test_compare_counts_cells_and_skips_timing(tmp_path):
    head = "label,method,plant,pos_max_last_10s,settling_time_s,wall_time_s,realtime_factor\n"
    (tmp_path / "a.csv").write_text(head + "circle,pid,ideal,1.0e-3,4.0,5.0,8.0\ncircle,pid,mujoco,2.0e-3,nan,9,4\n")
    (tmp_path / "b.csv").write_text(head + "circle,pid,ideal,1.1e-3,4.0,6.0,7.0\ncircle,pid,mujoco,2.0e-3,nan,8,5\n")
    r = cm.compare(tmp_path / "a.csv", tmp_path / "b.csv", "plant")
    assert r["keys"] == ["label", "method", "plant"]
    assert r["cells"] == 4 and r["differ"] == 1          # timing columns left out, NaN == NaN
    n, d, where = r["columns"]["pos_max_last_10s"]
    assert n == 1 and d == pytest.approx(0.1 / 1.1) and where == "circle/pid/ideal"
    assert dict(r["groups"]) == {"ideal": [2, 1], "mujoco": [2, 0]}
    assert cm.spreads(tmp_path / "a.csv", tmp_path / "b.csv")["ideal"]["pos_max_last_10s"] == 0.1
    assert cm.round_up(0.0056) == 0.006 and cm.round_up(0.3) == 0.3 and cm.round_up(0.0) == 0.0


def test_a_run_that_diverges_on_one_machine_only_is_matched_and_named(tmp_path):
    head = "run,method,status,reason,pos_max_last_10s,wall_time_s\n"
    (tmp_path / "a.csv").write_text(head + "0,pid,complete,,1e-3,1\n1,pid,complete,,2e-3,1\n")
    (tmp_path / "b.csv").write_text(head + "0,pid,diverged,diverged at t = 9 s,nan,1\n1,pid,complete,,2e-3,1\n")
    r = cm.compare(tmp_path / "a.csv", tmp_path / "b.csv")
    assert r["keys"] == ["run", "method"] and r["missing"] == 0
    assert r["outcomes"] == ["0/pid: status 'complete' -> 'diverged'", "0/pid: reason '' -> 'diverged at t = 9 s'"]
    assert r["columns"]["pos_max_last_10s"][:2] == (1, math.inf)


def test_probe_agrees_with_the_c_library_without_avx512(tmp_path):
    """numpy 2.x computes sin, cos, exp, cbrt and power (float64) with the C library on a CPU without
    AVX-512; with it, numpy's SVML kernels (exp, cbrt, power, arctan2, ...) may give other bits."""
    from numpy._core._multiarray_umath import __cpu_features__
    if __cpu_features__.get("AVX512_SKX"):
        pytest.skip("AVX-512: numpy uses SVML here, not the C library")
    out = tmp_path / "probe.json"
    subprocess.run([sys.executable, "-m", "benchmarks", "study", "cross_machine", "--probe", "--json", str(out)],
                   cwd=ROOT, check=True, capture_output=True)
    probe = json.loads(out.read_text())["data"]["probe"]
    assert set(probe) == {"sin", "cos", "exp", "cbrt", "power"} and all(p["differ"] == 0 for p in probe.values())
