"""``mecanum-twin reproduce`` on a tiny matrix (2 methods x 2 paths x 2 plants, 2 s runs), the claims' verdict
rules on synthetic numbers, and the missing-matplotlib message."""
from __future__ import annotations

import csv
import json
import math
import sys
from pathlib import Path

import pytest

from mecanum_twin.cli.main import main
from mecanum_twin.sim.outputs import dumps_json
from mecanum_twin.studies.reproduction import causes, claims
from mecanum_twin.studies.reproduction.cases import PATHS, VARIANTS, build_cases, duration_overrides
from mecanum_twin.studies.reproduction.rows import CaseRow, Figures, LoadEffect, label_of, parse_label, rows_from_json

METHODS = ("pid", "rstsm-hgo")
TINY = ["--methods", ",".join(METHODS), "--paths", "circle,circle_load", "--duration", "2", "--jobs", "2", "--quiet"]
VERDICTS = {claims.HOLDS, claims.PART, claims.NOT, claims.NA}
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    pytest.importorskip("matplotlib")
    out = tmp_path_factory.mktemp("repro") / "out"
    md = out.parent / "doc.md"
    rc = main(["reproduce", "--out", str(out), "--markdown", str(md), *TINY])
    return rc, out, md


def _strict_json(path):
    def bad(const):
        raise ValueError(f"non-JSON constant {const}")
    return json.loads(Path(path).read_text(), parse_constant=bad)


# ------------------------------------------------------------------ the tiny matrix
def test_writes_results_report_and_figures(tiny):
    rc, out, md = tiny
    assert rc == 0
    for f in ("results.csv", "results.json", "report.md"):
        assert (out / f).is_file(), f
    with open(out / "results.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    matrix = [r for r in rows if r["label"] in PATHS]
    assert len(matrix) == 2 * 2 * 2                       # methods x paths x plants
    assert {(r["label"], r["method"], r["plant"]) for r in matrix} == {
        (p, m, pl) for p in ("circle", "circle_load") for m in METHODS for pl in ("ideal", "mujoco")}
    for r in matrix:
        assert r["complete"] == "true"
        assert float(r["pos_max_last_10s"]) > 0 and float(r["peak_voltage_V"]) > 0
        # the accuracy figure is metrics.max_xy_error of max_error_last_10s, exactly
        assert float(r["pos_max_last_10s"]) == max(float(r["max_error_last_10s_x"]), float(r["max_error_last_10s_y"]))
    labels = {r["label"] for r in rows}
    assert {"circle/noC", "circle_load/noC", "circle/supply24", "circle/rollers24", "circle/step0.25ms"} <= labels
    twin = [r for r in matrix if r["plant"] == "mujoco"]
    assert all(float(r["slip_p99_last_10s"]) >= 0 and float(r["chassis_height_mean_m"]) > 0 for r in twin)


def test_json_rows_and_claims(tiny):
    _, out, _ = tiny
    rec = _strict_json(out / "results.json")
    assert len(rec["rows"]) == len(list(csv.DictReader(open(out / "results.csv"))))
    assert all("series" not in r and "load_series" not in r for r in rec["rows"])
    assert set(rec["claims"]) == {"ideal", "mujoco"}
    for pl, oc in rec["claims"].items():
        assert set(oc) == {c.id for c in claims.CLAIMS}
        assert all(o["verdict"] in VERDICTS and o["why"] for o in oc.values())
        # claims about methods that were not run are "not measurable", never a pass
        assert oc["A2"]["verdict"] == claims.NA and oc["A4"]["verdict"] == claims.NA
        assert oc["A1"]["verdict"] != claims.NA and oc["A5"]["verdict"] != claims.NA


def test_floor_is_the_twin_engine_time_over_the_processes(tiny):
    """The command states its floor: the twin runs' measured time inside MuJoCo's step calls over the processes
    (the ideal runs have no engine), and the wall time's ratio to it."""
    _, out, _ = tiny
    meta = _strict_json(out / "results.json")["meta"]
    assert meta["engine_s"] > 0 and meta["floor_s"] == pytest.approx(meta["engine_s"] / meta["jobs"])
    assert meta["floor_s"] < meta["wall_s"]
    report = (out / "report.md").read_text()
    assert f"Floor {meta['floor_s']:.0f} s" in report and f"{meta['wall_s'] / meta['floor_s']:.2f}x the floor" in report


def test_verdicts_are_recomputed_from_the_written_numbers(tiny):
    """The report's verdicts are what the rules give on the rows in results.json, nothing else."""
    _, out, _ = tiny
    rec = _strict_json(out / "results.json")
    report = (out / "report.md").read_text()
    rows = rows_from_json(rec)
    for pl in ("ideal", "mujoco"):
        again = claims.evaluate([r for r in rows if r.plant == pl])
        for cid, o in again.items():
            assert o.verdict == rec["claims"][pl][cid]["verdict"], (pl, cid)
    # PID at 2 s is nowhere near 1e-3 m: the rule says so
    e = next(r["pos_max_last_10s"] for r in rec["rows"] if r["label"] == "circle" and r["method"] == "pid"
             and r["plant"] == "ideal")
    assert e > 10 ** -2.5 and rec["claims"]["ideal"]["A1"]["verdict"] == claims.NOT
    for c in claims.CLAIMS:
        assert f"| {c.id} | {c.text} |" in report
    for rule in claims.RULES.values():
        assert rule in report


def test_rows_read_back_from_results_json(tiny):
    """results.json is written from the rows and reads back to the same rows (non-finite values as null)."""
    _, out, _ = tiny
    rec = _strict_json(out / "results.json")
    rows = rows_from_json(rec)
    assert json.loads(dumps_json([r.public() for r in rows])) == rec["rows"]
    assert {r.variant for r in rows} == {None, *VARIANTS}
    assert all(r.load is not None for r in rows if r.path == "circle_load" and r.variant is None)
    assert all(r.load is None for r in rows if r.path != "circle_load" or r.variant is not None)


def test_cases_name_their_variant():
    cases = build_cases(("ideal",), ("pid",), ("circle", "eight"))
    assert [c.label for c in cases if c.variant is None] == ["circle", "eight"]
    for c in cases:
        assert parse_label(c.label) == (c.path, c.variant)
        if c.variant is not None:
            v = VARIANTS[c.variant]
            assert "ideal" in v.plants and c.path in v.paths and c.overrides[-len(v.overrides):] == v.overrides
    assert {c.variant for c in cases} == {None, "noC", "supply24"}       # the twin-only variants left out
    assert parse_label(label_of("circle", None)) == ("circle", None)


def test_load_effect_is_measured_against_the_run_without_load(tiny):
    _, out, _ = tiny
    rec = _strict_json(out / "results.json")
    for r in rec["rows"]:
        if r["label"] == "circle_load":
            assert r["load_time_s"] == pytest.approx(1.0)          # 20 s of 40 moved to 1 s of 2
            assert r["load_effect_before_m"] == 0.0               # identical runs until the step
            assert r["load_effect_m"] > 0.0


def test_report_sections_and_figure_links(tiny):
    _, out, md = tiny
    text = (out / "report.md").read_text()
    for head in ("## The paper's claims", "### Verdict rules", "## Ideal model versus contact physics",
                 "### What causes the difference (measured)", "## The load step", "## Figures", "## Timing"):
        assert head in text, head
    assert "Not the paper's setting" in text and "--duration 2" in text
    assert "Wall time: **" in text and "machine:" in text
    assert "C removed: change" in text and "twin, 24 rollers" in text
    pngs = sorted(out.glob("*.png"))
    names = {p.name for p in pngs}
    assert {"fig03_circle.png", "fig06_errors.png", "fig07_surfaces.png", "fig08_c_hat.png", "fig09_observers.png",
            "fig10_voltages.png", "fig10_tau.png", "fig11_load_paths.png", "fig12_load_errors.png",
            "fig13_c_hat_load.png", "twin_slip.png"} == names      # eight, anti-C not run: their figures skipped
    for p in pngs:
        data = p.read_bytes()
        assert data[:8] == PNG_MAGIC and len(data) > 10_000, p.name
        assert f"]({p.name})" in text
    # the --markdown copy links the same figures relative to its own place
    doc = md.read_text()
    assert f"](out/{pngs[0].name})" in doc


def test_figures_are_readable_images(tiny):
    image = pytest.importorskip("matplotlib.image")
    _, out, _ = tiny
    img = image.imread(out / "fig06_errors.png")
    assert img.ndim == 3 and img.shape[0] > 300 and img.shape[1] > 600      # two columns: wide


# ------------------------------------------------------------------ options and errors
def test_missing_matplotlib_says_what_to_install(tmp_path, monkeypatch, capsys):
    for mod in [m for m in sys.modules if m == "matplotlib" or m.startswith("matplotlib.")]:
        monkeypatch.delitem(sys.modules, mod)
    monkeypatch.setitem(sys.modules, "matplotlib", None)         # import matplotlib -> ImportError
    monkeypatch.setitem(sys.modules, "matplotlib.figure", None)
    rc = main(["reproduce", "--out", str(tmp_path / "o"), *TINY])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count("\n") == 1 and "matplotlib" in err and "pip install" in err and "mecanum-twin[report]" in err
    assert not (tmp_path / "o" / "results.csv").exists()          # failed before running anything
    # without figures it needs no matplotlib
    rc = main(["reproduce", "--out", str(tmp_path / "p"), "--plants", "ideal", "--methods", "pid", "--paths",
               "circle", "--duration", "0.5", "--no-diagnostics", "--no-figures", "--quiet"])
    assert rc == 0 and (tmp_path / "p" / "report.md").is_file() and not list((tmp_path / "p").glob("*.png"))
    assert "Not drawn" in (tmp_path / "p" / "report.md").read_text()


@pytest.mark.parametrize("argv, needle", [
    (["--plants", "ideal,robot"], "--plants"),
    (["--methods", "lqr"], "--methods"),
    (["--paths", ""], "--paths"),
    (["--jobs", "0"], "--jobs"),
    (["--duration", "-1"], "--duration"),
    (["--set", "params.no_such_key=1"], "no_such_key"),
])
def test_bad_input_is_one_line_exit_2(tmp_path, capsys, argv, needle):
    rc = main(["reproduce", "--out", str(tmp_path / "o"), "--no-figures", "--quiet", *argv])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and needle in err and "Traceback" not in err


def test_duration_moves_the_load_step():
    assert duration_overrides("circle", 4.0) == ("duration=4.0",)
    over = duration_overrides("circle_load", 4.0)
    assert over[0] == "duration=4.0" and "time=2.0" in over[1] and "mass=50.0" in over[1]
    assert set(PATHS) == {"circle", "eight", "anti_c", "circle_load"}


# ------------------------------------------------------------------ verdict rules on synthetic numbers
def _row(p, m, e, plant="ideal", variant=None, metrics=None, load=None, **figures) -> CaseRow:
    return CaseRow(path=p, method=m, plant=plant, variant=variant, scenario=p, overrides=(),
                   complete=math.isfinite(e), message="", metrics=metrics or {},
                   figures=Figures(pos_max_last_10s=e, **figures), voltage_limit_V=None, load=load)


def _rows(err: dict, extra: dict | None = None) -> list[CaseRow]:
    """Matrix rows with the given accuracy figure per (path, method); other figures as ``extra`` gives them
    (``metrics=``, ``load=``, or Figures fields)."""
    return [_row(p, m, e, **(extra or {}).get((p, m), {})) for (p, m), e in err.items()]


@pytest.mark.parametrize("e, verdict", [(1.2e-3, claims.HOLDS), (3.0e-3, claims.HOLDS), (8e-3, claims.PART),
                                        (2e-4, claims.PART), (5e-2, claims.NOT), (1e-6, claims.NOT),
                                        (math.inf, claims.NOT)])
def test_order_of_magnitude_rule(e, verdict):
    assert claims.evaluate(_rows({("circle", "pid"): e}))["A1"].verdict == verdict


@pytest.mark.parametrize("stsm, verdict", [(0.5e-3, claims.HOLDS), (1e-5, claims.PART), (2e-3, claims.NOT)])
def test_slightly_better_rule(stsm, verdict):
    oc = claims.evaluate(_rows({("circle", "pid"): 1e-3, ("circle", "stsm-hosmo"): stsm}))
    assert oc["A3"].verdict == verdict


def test_composite_rules_count_their_comparisons():
    times = {"pid": 0.2, "stsm-hosmo": 1.0, "rstsm-hosmo": 0.1, "rstsm-hgo": 0.5}
    err = {("circle", m): 1e-3 for m in times}
    extra = {("circle", m): {"metrics": {"response_time_s": t}} for m, t in times.items()}
    oc = claims.evaluate(_rows(err, extra))
    assert oc["R1"].verdict == claims.PART            # faster than 2 of 3
    assert oc["R3"].verdict == claims.HOLDS
    extra[("circle", "pid")]["metrics"]["response_time_s"] = None   # never responds: infinitely slow
    assert claims.evaluate(_rows(err, extra))["R1"].verdict == claims.NOT


def test_paths_rules():
    base = {"pid": 1e-3, "stsm-hosmo": 1e-3, "rstsm-hosmo": 1e-5, "rstsm-hgo": 1e-6}
    err = {("circle", m): e for m, e in base.items()}
    for p in ("eight", "anti_c"):
        err.update({(p, "pid"): 1e-1, (p, "stsm-hosmo"): math.inf, (p, "rstsm-hosmo"): 2e-5, (p, "rstsm-hgo"): 2e-6})
    oc = claims.evaluate(_rows(err))
    assert oc["P1"].verdict == claims.HOLDS and oc["P2"].verdict == claims.HOLDS
    err[("eight", "rstsm-hgo")] = 1e-4                 # loses two decades on the eight
    assert claims.evaluate(_rows(err))["P2"].verdict == claims.PART


def test_load_rules():
    err = {("circle_load", m): 1e-3 for m in ("pid", "stsm-hosmo", "rstsm-hosmo", "rstsm-hgo")}
    eff = {"stsm-hosmo": 3e-3, "pid": 1e-3, "rstsm-hosmo": 1e-5, "rstsm-hgo": 2e-5}
    extra = {("circle_load", m): {"load": LoadEffect(load_window_s=10.0, load_effect_m=e, load_effect_before_m=0.0,
                                                     pos_max_after_load_m=2e-5, pos_max_same_window_no_load_m=1e-5,
                                                     c_hat_load_change_rel=0.02)}
             for m, e in eff.items()}
    oc = claims.evaluate(_rows(err, extra))
    assert oc["L1"].verdict == claims.HOLDS and oc["L2"].verdict == claims.HOLDS and oc["L3"].verdict == claims.HOLDS
    extra[("circle_load", "rstsm-hgo")]["load"].pos_max_after_load_m = 1e-3        # x100 after the step
    extra[("circle_load", "rstsm-hgo")]["load"].c_hat_load_change_rel = 1e-4
    oc = claims.evaluate(_rows(err, extra))
    assert oc["L2"].verdict == claims.PART and oc["L3"].verdict == claims.PART


def test_twin_breaks_lists_claims_lost_on_the_twin():
    ideal = {"A1": claims.Outcome(claims.HOLDS, "", ""), "A2": claims.Outcome(claims.NOT, "", "")}
    twin = {"A1": claims.Outcome(claims.PART, "", ""), "A2": claims.Outcome(claims.HOLDS, "", "")}
    assert claims.twin_breaks(ideal, twin) == ["A1"]
    assert claims.twin_only(ideal, twin) == ["A2"]


def test_diagnostic_variants_are_not_matrix_runs():
    """A variant row of the same path and method never stands in for the matrix run in the claims."""
    rows = _rows({("circle", "pid"): 1.2e-3}) + [_row("circle", "pid", 5e-1, variant="supply24")]
    assert claims.evaluate(rows)["A1"].verdict == claims.HOLDS


# ------------------------------------------------------------------ the causes' rules on synthetic numbers
def _both(path, m, ideal, twin, **twin_figures):
    return [_row(path, m, ideal, peak_voltage_last_10s_V=100.0),
            _row(path, m, twin, plant="mujoco", peak_voltage_last_10s_V=101.0, **twin_figures)]


@pytest.mark.parametrize("no_c, verdict", [(1.02e-6, "it is not what separates"), (1.5e-6, "part of the gap")])
def test_c_term_rule(no_c, verdict):
    # gap: twin/ideal = 3 (|ratio - 1| = 2); the C term's change 2 % (< 0.1 x 2) or 50 % (> 0.1 x 2)
    assert causes.RULES["c_term"].value == 0.1
    rows = _both("circle", "pid", 1e-6, 3e-6) + [_row("circle", "pid", no_c, variant="noC")]
    text = " ".join(causes.causes(rows, ["circle"], ["pid"]))
    assert verdict in text


@pytest.mark.parametrize("clipped, tracks", [(2e-6, True), (1e-3, False)])
def test_saturation_tracking_is_measured(clipped, tracks):
    rows = _both("circle", "pid", 1e-6, 3e-6) + [_row("circle", "pid", clipped, variant="supply24")]
    text = " ".join(causes.causes(rows, ["circle"], ["pid"]))
    assert ("no method tracks the circle" in text) is not tracks
    assert "within 1.0% of the ideal model's" in text and "not what separates" in text


def test_cause_rules_are_printed_with_their_values():
    for r in causes.RULES.values():
        assert "{" not in str(r) and str(r).startswith("**")
