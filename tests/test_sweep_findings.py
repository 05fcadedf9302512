"""A sweep's findings (mecanum_twin.studies.sweep.findings): counts per method and plant, the varied keys that separate
the failed runs from the complete ones, best and worst; written by the sweep to sweep.json and findings.md and
recomputed identically from the directory."""
from __future__ import annotations

import json

import numpy as np
import pytest

from mecanum_twin.io.files import csv_cell, dumps_json
from mecanum_twin.studies.sweep import run_sweep
from mecanum_twin.studies.sweep import findings as fd
from mecanum_twin.studies.sweep.outputs import incomplete_message, read_findings

KEYS = ["plant_params.m_1", "plant_params.k_a", "plant_params.R_a"]
HEAD = ["run", "point", "draw", "method", "plant", *KEYS, "seed", "status", "reason", "max_xy_error"]


def _mc_table(n: int = 40, seed: int = 3):
    """A Monte Carlo table of two methods over the same n draws: "pid" diverges exactly when k_a/R_a is above
    1.12x its nominal 0.013/1.9 (k_a and R_a each +-20 %), "smc" always completes; m_1 has no effect."""
    rng = np.random.default_rng(seed)
    draws = [dict(zip(KEYS, (7.0 * rng.uniform(0.8, 1.2), 0.013 * rng.uniform(0.8, 1.2), 1.9 * rng.uniform(0.8, 1.2))))
             for _ in range(n)]
    rows = []
    for m, method in enumerate(("pid", "smc")):
        for d, v in enumerate(draws):
            gain = v["plant_params.k_a"] / v["plant_params.R_a"] / (0.013 / 1.9)
            bad = method == "pid" and gain > 1.12
            rows.append({"run": m * n + d, "point": 0, "draw": d, "method": method, "plant": "ideal", **v, "seed": 0,
                         "status": "diverged" if bad else "complete", "reason": "diverged at t = 3 s" if bad else "",
                         "max_xy_error": float("nan") if bad else 1e-3 * gain * (1 + m)})
    return rows, draws


def test_synthetic_monte_carlo_names_the_separating_key_and_the_counts():
    rows, draws = _mc_table()
    n_bad = sum(r["status"] == "diverged" for r in rows)
    assert 3 <= n_bad <= 30                     # the table has both kinds for the test to mean anything
    f = fd.findings(HEAD, rows, {"sweep": {"name": "syn"}, "runs": len(rows)})
    pid, smc = f["groups"]
    assert (pid["method"], pid["counts"]) == ("pid", {"complete": 40 - n_bad, "diverged": n_bad})
    assert smc["counts"] == {"complete": 40} and smc["separation"] == [] and smc["failed_runs"] == []
    top = pid["separation"][0]
    assert top["key"] == "plant_params.k_a/R_a" and top["flag"] == "separates" and top["failed_side"] == "high"
    assert top["in_common_range"] == 0
    ratio = [v["plant_params.k_a"] / v["plant_params.R_a"] for v in draws]
    bad = [x for x, r in zip(ratio, rows) if r["status"] == "diverged"]
    assert top["failed"] == [min(bad), max(bad)]
    m1 = next(s for s in pid["separation"] if s["key"] == "plant_params.m_1")
    assert m1["flag"] == "" and m1["in_common_range"] > 0.5 * 40
    assert [r["run"] for r in pid["failed_runs"]] == [r["run"] for r in rows if r["status"] == "diverged"]
    # words: the paragraph and the exit line name the key and the counts
    assert f"pid: {40 - n_bad} of 40 complete, {n_bad} diverged; the failed runs have plant_params.k_a/R_a high" \
        in f["text"]
    assert "smc: 40 of 40 complete" in f["text"]
    assert fd.incomplete_message(f) == f"{n_bad} of 40 pid runs diverged: see findings.md"
    # one point: best and worst are runs (draws), on the figure of the complete runs
    ok = [r for r in rows if r["method"] == "smc"]
    assert smc["per"] == "run"
    assert smc["best"]["run"] == min(ok, key=lambda r: r["max_xy_error"])["run"]
    assert smc["worst"]["value"] == max(r["max_xy_error"] for r in ok)
    md = fd.markdown(f)
    assert "| `plant_params.k_a/R_a` |" in md and f"## Failed runs ({n_bad})" in md


def test_grid_best_and_worst_point_errors_and_plants():
    head = ["run", "point", "draw", "method", "plant", "events[0].mass", "seed", "status", "reason", "max_xy_error"]
    rows, i = [], 0
    for plant in ("ideal", "mujoco"):
        for p, mass in enumerate((0.0, 40.0, 80.0)):
            err = {0: 2e-3, 1: 1e-3, 2: 3e-3}[p]
            status = "error" if plant == "mujoco" and p == 2 else "complete"
            rows.append({"run": i, "point": p, "draw": 0, "method": "pid", "plant": plant, "events[0].mass": mass,
                         "seed": 0, "status": status, "reason": "boom" if status == "error" else "",
                         "max_xy_error": err})
            i += 1
    f = fd.findings(head, rows)
    ideal, twin = f["groups"]
    assert ideal["per"] == "point" and ideal["best"]["point"] == 1 and ideal["worst"]["point"] == 2
    assert ideal["best"]["values"] == {"events[0].mass": 40.0} and ideal["best"]["mean"] == 1e-3
    assert twin["counts"] == {"complete": 2, "error": 1}
    assert twin["worst"]["point"] == 0              # the errored point has no figure: not the worst, but counted
    assert twin["separation"][0]["key"] == "events[0].mass" and twin["separation"][0]["flag"] == "separates"
    assert fd.incomplete_message(f) == "1 of 3 pid (mujoco) runs error: see findings.md"
    assert "pid (ideal): 3 of 3 complete" in f["text"] and "pid (mujoco): 2 of 3 complete, 1 error" in f["text"]


def test_cells_read_back_exactly():
    for v in (0.1 + 0.2, 1e-300, -3.5e12, 7, float("inf")):
        assert fd.parse_cell(csv_cell(v)) == v
    assert np.isnan(fd.parse_cell(csv_cell(float("nan"))))
    assert fd.parse_cell('[0.0, 1e-05, 0.3]') == [0.0, 1e-05, 0.3]
    assert fd.parse_cell("diverged at t = 3 s") == "diverged at t = 3 s"


SMALL = """
name = "tiny"
base = "circle"
methods = ["pid"]
seed = 1
batch_size = 2
[set]
duration = 0.3
[grid]
"params.k_p" = [[13.0, 13.0, 50.0], [1e6, 1e6, 1e6]]
"params.eps" = [0.05, 0.02]
"""


def test_a_real_sweep_writes_its_findings(tmp_path, capsys):
    """4 runs of 0.3 s; PID with k_p = 1e6 diverges within 0.06 s, the paper's gains complete."""
    src = tmp_path / "tiny.toml"
    src.write_text(SMALL)
    out = tmp_path / "o"
    res = run_sweep(src, out, jobs=1)
    meta = json.loads((out / "sweep.json").read_text())
    f = meta["findings"]
    assert f["sweep"] == "tiny" and f["runs"] == f["runs_done"] == 4 and f["varied"] == ["params.k_p", "params.eps"]
    (grp,) = f["groups"]
    assert grp["counts"] == {"complete": 2, "diverged": 2} == {
        s: sum(r["status"] == s for r in res.records.values()) for s in ("complete", "diverged")}
    assert grp["separation"][0]["key"] == "params.k_p[0]" and grp["separation"][0]["flag"] == "separates"
    assert "2 of 4 complete, 2 diverged; the failed runs have params.k_p[0] high" in f["text"]
    assert incomplete_message(f, "o/findings.md") == "2 of 4 pid runs diverged: see o/findings.md"
    assert (out / "findings.md").read_text() == fd.markdown(f)
    # the same from the directory alone, as `python -m mecanum_twin.studies.sweep.findings DIR` computes it
    assert json.loads(dumps_json(fd.from_dir(out))) == f
    assert read_findings(out) == f
    assert fd.main([str(out)]) == 0
    assert capsys.readouterr().out == (out / "findings.md").read_text()
    assert fd.main([str(tmp_path / "none")]) == 2
    assert "no runs.csv" in capsys.readouterr().err


def test_no_failed_runs_no_message():
    rows, _ = _mc_table(6)
    rows = [dict(r, status="complete", max_xy_error=1e-3) for r in rows]
    f = fd.findings(HEAD, rows)
    assert fd.incomplete_message(f) == "" and all(g["separation"] == [] for g in f["groups"])
    empty = fd.findings(HEAD, [], {"sweep": {"name": "e"}, "runs": 12})
    assert empty["text"] == "Findings of sweep e: no run finished (0 runs of 12)."
    assert fd.incomplete_message(empty) == ""
    assert "# Findings: sweep `e`" in fd.markdown(empty)


def test_a_complete_run_far_off_its_median_is_named():
    rows, _ = _mc_table(10)
    rows = [dict(r, status="complete", max_xy_error=1e-3 * (1 + 0.01 * r["draw"]))
            for r in rows if r["method"] == "smc"]
    rows[4]["max_xy_error"] = 0.5                  # 500x the others: "complete", but not tracking
    f = fd.findings(HEAD, rows)
    (grp,) = f["groups"]
    assert [r["run"] for r in grp["far_off_runs"]] == [rows[4]["run"]] and grp["worst"]["run"] == rows[4]["run"]
    assert f"1 complete run over 10x the median (0.5 m: run {rows[4]['run']})" in f["text"]
    assert "## Complete runs far off (1:" in fd.markdown(f)


def test_trends_monotone_and_u_shaped():
    """The figure rising with one key, and worst at both ends of another (a mismatch either way)."""
    head = ["run", "point", "draw", "method", "plant", "a", "b", "seed", "status", "reason", "max_xy_error"]
    rng = np.random.default_rng(0)
    rows = []
    for i in range(30):
        a, b = rng.uniform(0, 1), rng.uniform(0.8, 1.2)
        rows.append({"run": i, "point": 0, "draw": i, "method": "m", "plant": "ideal", "a": a, "b": b, "seed": 0,
                     "status": "complete", "reason": "", "max_xy_error": 1e-3 * (1 + a) if i < 15 else 1e-3 * a})
    f = fd.findings(head, rows)
    (t_a,) = [t for t in f["groups"][0]["trends"] if t["key"] == "a"]
    assert t_a["rho"] > 0.5
    mid = float(np.median([r["b"] for r in rows]))
    for r in rows:
        r["max_xy_error"] = 1e-3 * abs(r["b"] - mid)
    f = fd.findings(head, rows)
    top = f["groups"][0]["trends"][0]
    assert top["key"] == "b" and top["rho_mid"] == pytest.approx(1.0) and abs(top["rho"]) < 0.5
    assert top["mid"] == pytest.approx(mid)
    assert (f"it rises with the distance of b from {fd.g(top['mid'])} (rank correlation {top['rho_mid']:+.2f}"
            in f["text"])
    assert fd.rank_correlation([1, 2, 3, 4], [10, 20, 30, 40]) == pytest.approx(1.0)
    assert fd.rank_correlation([1, 2, 2, 3], [4, 3, 3, 1]) == pytest.approx(-1.0)
