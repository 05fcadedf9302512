"""report.md's figures and validation.rrd of ``mecanum-twin identify`` (issue 18, "Outputs"; docs/calibration.md,
"What it writes"): the files are there and valid, the figures draw the fit's own residual cells, the
recording holds the validation replay, and matplotlib missing or a Ctrl-C leave the rest written. Logs as in
tests/test_identify_command.py (3 s of an excite program through the ideal plant with hidden parameters)."""
from __future__ import annotations

import json
import math
import sys

import numpy as np
import pytest
from rerun.chunk import RrdReader

from mecanum_twin.cli.main import main
from mecanum_twin.studies.identify import figures
from mecanum_twin.studies.identify.outputs import validation_recording
from mecanum_twin.studies.identify.run import identify_logs, part_residual, part_series
from mecanum_twin.io.logfile import write_log
from mecanum_twin.logs.replay import logged

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from test_identify_command import FIT, TRUTH, make_log, spec, write_fit  # noqa: E402

PNG = b"\x89PNG\r\n\x1a\n"
FIT2 = {k: FIT[k] for k in ("plant_params.k_a", "plant_params.k_v")}      # two parameters: a quick fit
TRUTH2 = TRUTH.replace(m_1=TRUTH.m_1 / 1.1)


@pytest.fixture(autouse=True)
def _home(tmp_path, monkeypatch):
    """Rerun and matplotlib write nothing into the user's home."""
    for var, sub in (("HOME", "home"), ("XDG_CONFIG_HOME", "cfg"), ("XDG_CACHE_HOME", "cache"),
                     ("XDG_DATA_HOME", "data"), ("MPLCONFIGDIR", "mpl")):
        (tmp_path / sub).mkdir(exist_ok=True)
        monkeypatch.setenv(var, str(tmp_path / sub))


@pytest.fixture(scope="module")
def result():
    """The four-parameter fit of test_identify_command over 0.25 s pieces: 12 pieces, 3 held out (3, 7, 11)."""
    return identify_logs([make_log(TRUTH)], spec(), segment_s=0.25)


def entities(path) -> dict[str, dict]:
    """entity path -> {"t": times [s], component column: values} of the recording's temporal data."""
    out: dict[str, dict] = {}
    for chunk in RrdReader(path).store().stream():
        if chunk.is_static:
            out.setdefault(chunk.entity_path, {})
            continue
        rb = chunk.to_record_batch()
        d = out.setdefault(chunk.entity_path, {})
        for c in rb.column_names:
            if c == "sim_time":
                v = rb.column(c).cast("int64").to_numpy() * 1e-9
                d["t"] = np.concatenate([d.get("t", np.zeros(0)), v])
            elif ":" in c and not c.startswith("rerun.controls"):
                d.setdefault(c, []).extend(rb.column(c).to_pylist())
    return out


def test_figure_residuals_are_the_fits_residual_vector(result):
    """The cells residuals.png draws: over the fitted pieces with the identified parameters they ARE the fit's
    residual vector at the optimum (bit for bit, in its order from part_residual; as a set from
    residual_series), and over the validation pieces they give report.md's validation RMS per signal."""
    data = figures.report_data(result)
    rp = result.pieces
    r = np.concatenate([part_residual(pt, pr, figures.IDENTIFIED)[2] for pt, pr in zip(rp.fit, data.fit)])
    assert np.array_equal(r, result.idf.result.residual)
    series = figures.residual_series(data, figures.IDENTIFIED)
    fitted = np.concatenate([d["r"][~d["validation"]] for d in series.values()])
    assert np.array_equal(np.sort(fitted), np.sort(result.idf.result.residual))
    for k, which in ((figures.NOMINAL, "nominal"), (figures.IDENTIFIED, "identified")):
        series = figures.residual_series(data, k)
        for s, d in series.items():
            f = rp.validation[0].factor[s]
            e = d["r"][d["validation"]] / f
            assert math.isclose(math.sqrt(np.mean(e * e)), result.validation[which][s], rel_tol=1e-9), (which, s)
    # predicted.png's and validation.rrd's series minus the log are the residual's errors, row for row (the pose
    # with each piece's profiled initial offset)
    pt, pred = rp.fit[0], data.fit[0]
    rows, sig, r = part_residual(pt, pred, figures.NOMINAL)          # nominal: errors well above rounding
    got, have = part_series(pt, pred, figures.NOMINAL), logged(pt.log)
    assert pt.offsets == {"x", "y", "theta"}
    for s in ("w1", "x", "theta"):
        m = sig == s
        ulp = np.finfo(float).eps * np.nanmax(np.abs(have[s])) * pt.factor[s]      # the shift's rounding
        np.testing.assert_allclose((got[s] - have[s])[rows[m]] * pt.factor[s], r[m], rtol=0, atol=8 * ulp)
    held = {(float(pt.log.t[a]), float(pt.log.t[b - 1])) for pt in rp.validation for a, b in pt.cut}
    assert held == {(0.75, 0.999), (1.75, 1.999), (2.75, 2.999)}
    d = series["w1"]
    assert np.all(np.diff(d["t"]) >= 0) and set(np.unique(d["t"][d["validation"]] // 1)) == {0.0, 1.0, 2.0}


def test_convergence_marks_are_the_solvers_accepted_points(result):
    """FitResult.trials / accepted index history: accepted points are trial points, their cost never rises
    (least_squares accepts only a decrease), and the last accepted one is the returned optimum."""
    for r in result.idf.rounds:
        assert r.accepted and set(r.accepted) <= set(r.trials) and r.accepted[0] == 0
        cost = [r.history[i] for i in r.accepted]
        assert all(b <= a for a, b in zip(cost, cost[1:]))
        assert cost[-1] == r.cost
        assert len(r.trials) == r.nfev


def test_command_writes_figures_and_the_validation_recording(tmp_path):
    log = make_log(TRUTH2)
    write_log(tmp_path / "a.csv", log)
    fit = write_fit(tmp_path / "fit.toml", FIT2, extra="[options]\nsegment = 0.25\n")
    out = tmp_path / "id"
    assert main(["identify", str(tmp_path / "a.csv"), "--fit", fit, "--out", str(out)]) == 0
    for name in figures.FIGURES:
        assert (out / name).read_bytes()[:8] == PNG, name
    assert not list(out.glob(".*"))                      # no temporary file left
    report = (out / "report.md").read_text()
    for name in figures.FIGURES:
        assert f"![{name}]({name})" in report
    assert "`validation.rrd` (" in report and f"rerun {out / 'validation.rrd'}" in report
    ent = entities(out / "validation.rrd")
    assert {"/scene/logged/robot", "/scene/nominal/robot", "/scene/identified/robot", "/scene/logged/trail",
            "/plots/w1/logged", "/plots/w1/nominal", "/plots/w1/identified"} <= set(ent)
    rows = np.r_[750:1000, 1750:2000, 2750:3000]          # the held-out pieces 3, 7, 11
    w1 = ent["/plots/w1/logged"]
    np.testing.assert_allclose(w1["t"], log.t[rows], atol=1.5e-9)      # whole nanoseconds
    assert np.array_equal(np.ravel(w1["Scalars:scalars"]), log.w[rows, 0])
    ident = np.ravel(ent["/plots/w1/identified"]["Scalars:scalars"])
    nom = np.ravel(ent["/plots/w1/nominal"]["Scalars:scalars"])
    scale = np.max(np.abs(log.w[rows, 0]))
    assert np.max(np.abs(ident - log.w[rows, 0])) < 1e-6 * scale < np.max(np.abs(nom - log.w[rows, 0]))
    # one trail segment per pair of rows within a piece: none across the two restarts
    assert len(ent["/scene/logged/trail"]["t"]) == len(rows) - 3
    j = json.loads((out / "identify.json").read_text())
    assert j["status"] == "converged"


def test_recording_keeps_at_most_its_rows(result, tmp_path, monkeypatch):
    """Above RECORDED_ROWS the recording keeps one row in ``stride`` of each piece, and every piece's last."""
    import mecanum_twin.studies.identify.outputs as outputs

    data = figures.report_data(result)
    monkeypatch.setattr(outputs, "RECORDED_ROWS", 100)
    stride = validation_recording(data, tmp_path / "v.rrd")
    assert stride == 8                                     # 750 rows held out in 3 pieces of 250
    t = entities(tmp_path / "v.rrd")["/plots/w1/logged"]["t"]
    assert len(t) == 3 * (len(range(0, 250, 8)) + 1)
    assert np.any(np.isclose(t, 0.999)) and np.any(np.isclose(t, 2.999))


def test_without_matplotlib_the_report_says_what_to_install(tmp_path, monkeypatch, capsys):
    for mod in [m for m in sys.modules if m == "matplotlib" or m.startswith("matplotlib.")]:
        monkeypatch.delitem(sys.modules, mod)
    monkeypatch.setitem(sys.modules, "matplotlib", None)          # import matplotlib raises ImportError
    write_log(tmp_path / "a.csv", make_log(TRUTH2))
    fit = write_fit(tmp_path / "fit.toml", FIT2, extra="[options]\nsegment = 0.5\n")
    out = tmp_path / "id"
    assert main(["identify", str(tmp_path / "a.csv"), "--fit", fit, "--out", str(out)]) == 0
    lines = [ln for ln in (out / "report.md").read_text().splitlines() if "not drawn" in ln]
    assert len(lines) == 1 and "residuals.png, predicted.png, convergence.png" in lines[0]
    assert "pip install 'mecanum-twin[report]'" in lines[0]
    assert not list(out.glob("*.png")) and (out / "validation.rrd").stat().st_size > 0
    assert (out / "identified.toml").exists() and (out / "identify.json").exists()


def test_not_converged_and_ctrl_c_still_write_the_report(tmp_path, monkeypatch):
    """max_evaluations = 1: exit 1 with every figure; a Ctrl-C in the fit: exit 130, the figures of the best
    estimate; a Ctrl-C in the figures' replays: exit 130, the convergence figure only, report.md says why."""
    write_log(tmp_path / "a.csv", make_log(TRUTH2))
    fit = write_fit(tmp_path / "fit.toml", FIT2, extra="[options]\nsegment = 0.5\nmax_evaluations = 1\n")
    assert main(["identify", str(tmp_path / "a.csv"), "--fit", fit, "--out", str(tmp_path / "o1")]) == 1
    report = (tmp_path / "o1" / "report.md").read_text()
    assert "max_evaluations" in report and all((tmp_path / "o1" / n).exists() for n in figures.FIGURES)

    import mecanum_twin.logs.replay as replay

    real, calls = replay.predict, []

    def interrupted(*a, **k):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(*a, **k)

    monkeypatch.setattr(replay, "predict", interrupted)
    fit = write_fit(tmp_path / "fit2.toml", FIT2, extra="[options]\nsegment = 0.5\n")
    assert main(["identify", str(tmp_path / "a.csv"), "--fit", fit, "--out", str(tmp_path / "o2")]) == 130
    report = (tmp_path / "o2" / "report.md").read_text()
    assert report.startswith("# Identification (interrupted)")
    assert all((tmp_path / "o2" / n).exists() for n in (*figures.FIGURES, "validation.rrd"))
    monkeypatch.setattr(replay, "predict", real)

    def stop(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(figures, "report_data", stop)     # a Ctrl-C while the figures' data is gathered
    assert main(["identify", str(tmp_path / "a.csv"), "--fit", fit, "--out", str(tmp_path / "o3")]) == 130
    out = tmp_path / "o3"
    report = (out / "report.md").read_text()
    assert report.startswith("# Identification (converged)")
    assert "Not drawn (residuals.png, predicted.png): interrupted (Ctrl-C)" in report
    assert "`validation.rrd` not written: interrupted (Ctrl-C)" in report
    assert (out / "convergence.png").exists() and not (out / "residuals.png").exists()
    assert json.loads((out / "identify.json").read_text())["status"] == "converged"
