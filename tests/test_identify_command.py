"""``mecanum-twin identify`` and :func:`mecanum_twin.studies.identify.run.identify_logs` (issue 18; docs/calibration.md,
"The command"): logs made here from an ``excite`` program (logs.excite.excitation) driven through the ideal
plant with hidden parameters (logs.replay.predict), so every case is a few seconds."""
from __future__ import annotations

import json
import tomllib

import numpy as np
import pytest

from mecanum_twin.cli.main import main
from mecanum_twin.studies.identify import parse_fit
from mecanum_twin.studies.identify.run import identify_logs, split_pieces
from mecanum_twin.logs.excite import excitation
from mecanum_twin.io.logfile import Log, write_log
from mecanum_twin.logs.replay import motor_current, predict
from mecanum_twin.model.params import Params

P = Params()
TRUTH = P.replace(k_a=P.k_a * 1.08, k_v=P.k_v * 1.3, m_1=P.m_1 * 1.1)
FIT = {"plant_params.k_a": {"lo": 0.005, "hi": 0.03, "log": True},
       "plant_params.R_a": {"lo": 1.0, "hi": 4.0, "log": True},
       "plant_params.k_v": {"lo": 1e-4, "hi": 1e-2, "log": True},
       "plant_params.m_1": {"lo": 4.0, "hi": 12.0}}


def program(seed: int = 0) -> Log:
    """A 3 s excite program (multisines 2-200 Hz in (v_x, v_y, omega) through E, rests of 0.2 s)."""
    return excitation(seconds=3.0, dt=0.001, band=(2.0, 200.0), rest=0.2, seed=seed)


def make_log(truth: Params, *, currents: bool = False, pose: bool = True, wheels: bool = True, seed: int = 0) -> Log:
    """The program's voltages played on the ideal plant with ``truth``: the logged signals, noise-free."""
    ex = program(seed)
    pr = predict(ex, "ideal", truth)
    return Log(ex.t, ex.U, w=pr.w[0] if wheels else None, pose=pr.pose[0] if pose else None,
               i=motor_current(truth, ex.U, pr.w[0]) if currents else None, metadata={"control_period": 0.001})


def spec(fit=FIT, **options):
    return parse_fit({"plant": "ideal", "fit": fit, **({"options": options} if options else {})})


def write_fit(path, fit=FIT, extra: str = "") -> str:
    lines = ['plant = "ideal"', "[fit]"]
    for k, v in fit.items():
        cells = ", ".join(f"{a} = {str(b).lower() if isinstance(b, bool) else repr(b)}" for a, b in v.items())
        lines.append(f'"{k}" = {{ {cells} }}')
    path.write_text("\n".join(lines) + "\n" + extra)
    return str(path)


def test_noise_free_recovery_and_k_a_R_a_flagged_without_currents():
    """Without currents only k_a/R_a and the damping are determined: R_a is frozen with the sentence; the motor
    gain, the damping and the chassis mass come back to 0.5 % (far better in fact), and a held-out piece
    validates it."""
    res = identify_logs([make_log(TRUTH)], spec(), segment_s=0.5)
    par = res.idf.parameters()
    assert res.status == "converged"
    assert par["plant_params.R_a"]["identifiable"] is False
    assert "k_a/R_a is determined, k_a and R_a separately are not" in par["plant_params.R_a"]["reason"]
    got = res.identified
    for name in ("motor_gain", "motor_damping", "m_1"):
        assert abs(getattr(got, name) / getattr(TRUTH, name) - 1) < 5e-3, name
    assert res.pieces_held == 1 and res.validation is not None
    assert res.validation["identified"]["weighted"] < 1e-3 * res.validation["nominal"]["weighted"]


def test_currents_separate_k_a_and_R_a():
    truth = TRUTH.replace(R_a=P.R_a * 0.95)
    res = identify_logs([make_log(truth, currents=True)], spec(), segment_s=0.5)
    assert res.status == "converged" and not res.idf.frozen
    for name in ("k_a", "R_a", "k_v", "m_1"):
        assert abs(getattr(res.identified, name) / getattr(truth, name) - 1) < 5e-3, name


def test_unmodelled_dry_friction_shows_in_the_validation():
    """Dry friction F_c in the data, not in the fit: the held-out piece's error stays far above the clean case's
    (at rounding level): 1000x and more, on every wheel."""
    fit = {k: FIT[k] for k in ("plant_params.k_a", "plant_params.k_v")}
    truth = P.replace(k_a=P.k_a * 1.08, k_v=P.k_v * 1.3)
    clean = identify_logs([make_log(truth)], spec(fit), segment_s=0.5)
    dirty = identify_logs([make_log(truth.replace(F_c=0.02))], spec(fit), segment_s=0.5)
    v_clean = clean.validation["identified"]["weighted"]
    v_dirty = dirty.validation["identified"]["weighted"]
    assert v_dirty > 1e3 * max(v_clean, 1e-9)
    for s in ("w1", "w2", "w3", "w4"):
        assert dirty.validation["identified"][s] > 1e3 * clean.validation["identified"][s]


def test_hold_out_every_fourth_piece():
    log = make_log(TRUTH)
    fit, held = split_pieces([log, log], 0.5, hold_out=True)
    # 6 pieces per log, 12 in all: pieces 3, 7, 11 held (counted over both logs in order)
    assert [len(f) for f in fit] == [5, 4] and [len(h) for h in held] == [1, 2]
    assert held == [((1500, 2000),), ((500, 1000), (2500, 3000))]


def test_command_writes_outputs_and_identified_toml_replays(tmp_path):
    log = make_log(TRUTH)
    write_log(tmp_path / "a.csv", log)
    fit = write_fit(tmp_path / "fit.toml", extra="[options]\nsegment = 0.5\n")
    out = tmp_path / "id"
    assert main(["identify", str(tmp_path / "a.csv"), "--fit", fit, "--out", str(out)]) == 0
    j = json.loads((out / "identify.json").read_text())
    assert set(j) >= {"parameters", "fit", "validation", "iterations", "evaluations", "wall_s", "engine_s", "status"}
    assert set(j["validation"]) == {"nominal", "identified"} and j["status"] == "converged"
    for e in j["parameters"].values():
        assert set(e) >= {"nominal", "value", "ci95", "identifiable", "reason"}
    ident = tomllib.loads((out / "identified.toml").read_text())["plant_params"]
    assert abs(ident["k_a"] / ident["R_a"] / (TRUTH.k_a / TRUTH.R_a) - 1) < 5e-3
    report = (out / "report.md").read_text()
    assert "## Parameters" in report and "## Correlation" in report and "noise floor" in report
    # the identified twin replays the log better than the nominal one
    assert main(["replay", str(tmp_path / "a.csv"), "--plant", "ideal", "--params", str(out / "identified.toml"),
                 "--out", str(tmp_path / "r1")]) == 0
    assert main(["replay", str(tmp_path / "a.csv"), "--plant", "ideal", "--out", str(tmp_path / "r0")]) == 0
    e1 = json.loads((tmp_path / "r1" / "replay.json").read_text())["ideal"]["w1"]["rms_error"]
    e0 = json.loads((tmp_path / "r0" / "replay.json").read_text())["ideal"]["w1"]["rms_error"]
    assert e1 < 1e-3 * e0


def test_bad_inputs_are_one_line_exit_2(tmp_path, capsys):
    fit = write_fit(tmp_path / "fit.toml")
    ex = program()
    flat = Log(ex.t, np.full_like(ex.U, 1.5), w=np.zeros((len(ex.t), 4)), metadata={"control_period": 0.001})
    write_log(tmp_path / "flat.csv", flat)
    assert main(["identify", str(tmp_path / "flat.csv"), "--fit", fit, "--out", str(tmp_path / "o1")]) == 2
    assert "no excitation" in capsys.readouterr().err
    assert not (tmp_path / "o1").exists()
    # F_c needs wheel speeds: a pose-only log is refused
    write_log(tmp_path / "pose.csv", make_log(TRUTH, wheels=False))
    fc = write_fit(tmp_path / "fc.toml", {"plant_params.F_c": {"lo": 0.0, "hi": 0.1}})
    assert main(["identify", str(tmp_path / "pose.csv"), "--fit", fc, "--out", str(tmp_path / "o2")]) == 2
    err = capsys.readouterr().err
    assert "F_c" in err and "wheel speeds" in err and len(err.strip().splitlines()) == 1
    # a --validate log with other columns
    write_log(tmp_path / "a.csv", make_log(TRUTH))
    assert main(["identify", str(tmp_path / "a.csv"), "--fit", fit, "--validate", str(tmp_path / "pose.csv"),
                 "--out", str(tmp_path / "o3")]) == 2
    assert "--validate" in capsys.readouterr().err
    # an unknown parameter, lo >= hi
    bad = write_fit(tmp_path / "bad.toml", {"plant_params.nope": {"lo": 0.0, "hi": 1.0}})
    assert main(["identify", str(tmp_path / "a.csv"), "--fit", bad, "--out", str(tmp_path / "o4")]) == 2
    bad = write_fit(tmp_path / "bad2.toml", {"plant_params.m_1": {"lo": 5.0, "hi": 4.0}})
    assert main(["identify", str(tmp_path / "a.csv"), "--fit", bad, "--out", str(tmp_path / "o5")]) == 2


def test_not_converged_exit_1_and_interrupt_exit_130(tmp_path, monkeypatch):
    write_log(tmp_path / "a.csv", make_log(TRUTH))
    fit = write_fit(tmp_path / "fit.toml", extra="[options]\nsegment = 0.5\nmax_evaluations = 1\n")
    assert main(["identify", str(tmp_path / "a.csv"), "--fit", fit, "--out", str(tmp_path / "o1")]) == 1
    assert json.loads((tmp_path / "o1" / "identify.json").read_text())["status"] == "max_evaluations"
    import mecanum_twin.logs.replay as replay

    real, calls = replay.predict, []

    def interrupted(*a, **k):
        calls.append(1)
        if len(calls) == 4:
            raise KeyboardInterrupt
        return real(*a, **k)

    monkeypatch.setattr(replay, "predict", interrupted)
    fit = write_fit(tmp_path / "fit2.toml", extra="[options]\nsegment = 0.5\n")
    assert main(["identify", str(tmp_path / "a.csv"), "--fit", fit, "--out", str(tmp_path / "o2")]) == 130
    text = (tmp_path / "o2" / "identified.toml").read_text()
    assert "INTERRUPTED" in text and "status: interrupted" in text
    assert json.loads((tmp_path / "o2" / "identify.json").read_text())["status"] == "interrupted"


def test_noise_weights_from_the_log_not_the_norm():
    """The residual divides each signal by its noise: a log with wheel-speed noise 0.05 rad/s and pose noise
    1e-4 m gets noise floors near those (the estimate from second differences), never the signals' RMS."""
    from mecanum_twin.studies.identify.run import noise_floor

    log = make_log(TRUTH)
    rng = np.random.default_rng(1)
    noisy = Log(log.t, log.U, w=log.w + 0.05 * rng.standard_normal(log.w.shape),
                pose=log.pose + 1e-4 * rng.standard_normal(log.pose.shape), metadata=log.metadata)
    nz = noise_floor(spec(), noisy)
    assert all(0.04 < nz[f"w{j}"] < 0.08 for j in range(1, 5)), nz
    assert 0.8e-4 < nz["x"] < 1.3e-4 and 0.8e-4 < nz["y"] < 1.3e-4, nz
    given = parse_fit({"plant": "ideal", "fit": FIT, "signals": {"w": {"noise": 0.1}}})
    assert noise_floor(given, noisy)["w1"] == 0.1


def test_run_params_reads_identified_toml(tmp_path):
    """``run --params identified.toml`` gives the plant the identified values (before --set): the twin's log
    of the run names them, bit for bit."""
    from mecanum_twin.logs.excite import write_experiment
    from mecanum_twin.io.logfile import read_log

    _, scenario = write_experiment(tmp_path / "ex", 10.0)
    (tmp_path / "identified.toml").write_text("[plant_params]\nk_a = 0.014197383990968787\nm_1 = 8.1\n"
                                              "k_a_scale = [1.0, 1.01, 1.0, 0.99]\n")
    assert main(["run", str(scenario), "--quiet", "--params", str(tmp_path / "identified.toml"), "--set",
                 "plant_params.m_1=8.2", "--out", str(tmp_path / "r"), "--log-out", str(tmp_path / "r.csv")]) == 0
    p = read_log(tmp_path / "r.csv").metadata["params"]
    assert p["k_a"] == 0.014197383990968787 and p["m_1"] == 8.2 and p["k_a_scale"] == [1.0, 1.01, 1.0, 0.99]
    (tmp_path / "bad.toml").write_text("[params]\nk_a = 1.0\n")
    assert main(["run", str(scenario), "--quiet", "--params", str(tmp_path / "bad.toml"), "--out",
                 str(tmp_path / "r2")]) == 2


def test_same_result_for_one_and_two_jobs():
    """--jobs 2 splits each log's pieces over two processes; the residual's order is piece-major, so the fit
    is the same, bit for bit (values, intervals, errors)."""
    log = make_log(TRUTH)
    one = identify_logs([log], spec(), segment_s=0.5, jobs=1)
    two = identify_logs([log], spec(), segment_s=0.5, jobs=2)
    assert np.array_equal(one.idf.result.values, two.idf.result.values)
    assert one.idf.parameters() == two.idf.parameters() and one.fit == two.fit and one.validation == two.validation


def test_twin_noise_free_recovery_with_a_validation_log():
    """On the twin: 0.5 s of the program's x part (data from the twin itself, one piece each, so the replay
    restarts where the data started), k_a +8 %, k_v +30 %; fitting k_a, R_a, k_v from wheel speeds and pose
    flags the pair and brings the motor gain and the damping back to 0.5 % (measured: 3e-6); the validation log
    (the y part of another seed) drops to rounding level. The noise is given in [signals]: the levels
    estimated from noise-free twin data are rounding noise (1e-10 on a heading that hardly moves), whose
    weights would let the contact jitter rule the fit."""
    pytest.importorskip("mujoco")
    truth = P.replace(k_a=P.k_a * 1.08, k_v=P.k_v * 1.3)

    def twin_log(seed, a, b):
        ex = program(seed).slice(a, b)
        pr = predict(ex, "mujoco", truth)
        return Log(ex.t, ex.U, w=pr.w[0], pose=pr.pose[0], metadata={"control_period": 0.001})

    s = parse_fit({"plant": "mujoco", "signals": {"w": {"noise": 0.01}, "pose": {"noise": 1e-4}},
                   "fit": {k: FIT[k] for k in ("plant_params.k_a", "plant_params.R_a", "plant_params.k_v")}})
    res = identify_logs([twin_log(0, 200, 700)], s, validate=[twin_log(1, 900, 1400)], segment_s=10.0)
    assert res.status == "converged" and list(res.idf.frozen) == [1]
    for name in ("motor_gain", "motor_damping"):
        assert abs(getattr(res.identified, name) / getattr(truth, name) - 1) < 5e-3, name
    assert res.validation["identified"]["weighted"] < 1e-3 * res.validation["nominal"]["weighted"]
    assert res.engine_s > 0


def test_the_command_prints_each_iteration_unless_quiet(tmp_path, capsys):
    write_log(tmp_path / "a.csv", make_log(TRUTH))
    fit = write_fit(tmp_path / "fit.toml", extra="[options]\nsegment = 0.5\n")
    assert main(["identify", str(tmp_path / "a.csv"), "--fit", fit, "--out", str(tmp_path / "a")]) == 0
    err = capsys.readouterr().err.splitlines()
    lines = [e for e in err if e.startswith("identify: iteration ")]
    j = json.loads((tmp_path / "a" / "identify.json").read_text())
    assert len(lines) >= j["iterations"] > 1 and lines[0].startswith("identify: iteration 0, cost ")
    assert "\r" not in "".join(err) and all(", step " in e and "k_a " in e for e in lines)
    assert main(["identify", str(tmp_path / "a.csv"), "--fit", fit, "--out", str(tmp_path / "q"), "--quiet"]) == 0
    assert "identify: iteration" not in capsys.readouterr().err
    q = json.loads((tmp_path / "q" / "identify.json").read_text())
    assert q["parameters"] == j["parameters"] and q["fit"] == j["fit"]
