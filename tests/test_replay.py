"""Replay (docs/logs.md, "Replay"): a twin's own run replayed on the same plant gives back its numbers; pieces
batched equal pieces replayed alone; the initial state, currents and noise estimate; replay.json's shape; the
bad inputs and Ctrl-C."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from mecanum_twin.cli.main import main
from mecanum_twin.logs import Log, LogError, write_log
from mecanum_twin.logs import replay
from mecanum_twin.logs.replay import compare, initial_state, motor_current, noise_level, pieces, predict
from mecanum_twin.logs.run import run_to_log
from mecanum_twin.model.params import Params


def _run(tmp_path_factory, plant):
    out = tmp_path_factory.mktemp(f"run-{plant}")
    assert main(["run", "circle", "--plant", plant, "--set", "duration=1", "--out", str(out)]) == 0
    return run_to_log(out), out


@pytest.fixture(scope="module")
def twin_run(tmp_path_factory):
    return _run(tmp_path_factory, "mujoco")


@pytest.fixture(scope="module")
def ideal_run(tmp_path_factory):
    return _run(tmp_path_factory, "ideal")


@pytest.mark.parametrize("plant", ["ideal", "mujoco"])
def test_a_run_replayed_on_its_plant_gives_its_numbers_bit_for_bit(plant, twin_run, ideal_run):
    # The log is the run's timeseries (pose before noise, U applied) with the scenario's disturbance in its
    # metadata; the circle starts at rest, so the initial velocity from the logged wheel speeds is exactly 0,
    # and replay steps the plant with the same U, the same (k h, h) calls and the same disturbance times as
    # the closed loop did: nothing can differ.
    log = (twin_run if plant == "mujoco" else ideal_run)[0]
    pred = predict(log, plant)
    assert pred.disturbance == "Sinusoidal" and pred.initial_velocity == "wheel speeds" and pred.time_shift_s < 1e-15
    np.testing.assert_array_equal(pred.pose[0], log.pose)
    np.testing.assert_array_equal(pred.w[0], log.w)


@pytest.mark.parametrize("plant", ["ideal", "mujoco"])
def test_pieces_in_one_batch_equal_each_piece_replayed_alone(plant, twin_run):
    log = twin_run[0]
    pred = predict(log, plant, segment_s=0.3)
    assert pred.pieces == ((0, 300), (300, 600), (600, 900), (900, 1001)) and pred.batch_size == 4
    for a, b in pred.pieces:
        alone = predict(log.slice(a, b), plant)
        np.testing.assert_array_equal(pred.pose[0, a:b], alone.pose[0])
        np.testing.assert_array_equal(pred.w[0, a:b], alone.w[0])
        np.testing.assert_array_equal(pred.pose[0, a], log.pose[a])       # each restarts from the log


def test_a_list_of_params_is_one_batch_of_params_times_pieces(ideal_run):
    log = ideal_run[0]
    ps = [Params(), Params(R_a=2.1)]
    both = predict(log, "ideal", ps, segment_s=0.5)
    assert both.batch_size == 2 * len(both.pieces)
    for k, p in enumerate(ps):
        np.testing.assert_array_equal(both.pose[k], predict(log, "ideal", p, segment_s=0.5).pose[0])
    assert not np.array_equal(both.pose[0], both.pose[1])


def test_a_twin_log_on_the_ideal_model_shows_a_small_nonzero_gap(twin_run):
    log = twin_run[0]
    errs = compare(log, {"ideal": predict(log, "ideal")})["ideal"]
    for j in range(1, 5):
        assert 0.05 < errs[f"w{j}"]["rms_error_pct"] < 5.0       # wheel speeds: a few tenths of a percent
    assert 1e-6 < errs["x"]["max_error"] < 0.01 and 1e-6 < errs["y"]["max_error"] < 0.01   # m, after 1 s


def test_initial_velocity_is_the_no_slip_inverse_of_the_wheel_speeds_or_zero(ideal_run):
    log = ideal_run[0]
    a = 500                                                   # in motion
    p = Params()
    q, q_v = initial_state(log, p, a, 0, len(log))
    from mecanum_twin.model.kinematics import wheel_speeds

    np.testing.assert_allclose(wheel_speeds(p, q[2], q_v), log.w[a], rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(q, log.pose[a])
    moving = log.slice(a, len(log))
    assert predict(moving, "ideal").initial_velocity == "wheel speeds"
    rest = Log(moving.t, moving.U, pose=moving.pose, metadata=moving.metadata)
    q, q_v = initial_state(rest, p, 0, 0, len(rest))
    assert predict(rest, "ideal").initial_velocity == "rest" and not q_v.any()


def test_currents_follow_the_motor_law(ideal_run):
    log = ideal_run[0]
    p = Params()
    cur = motor_current(p, log.U, log.w)
    np.testing.assert_allclose(cur[7], (log.U[7] - p.k_b * p.r_e * log.w[7]) / p.R_a)
    with_i = Log(log.t, log.U, w=log.w, pose=log.pose, i=cur, metadata=log.metadata)
    errs = compare(with_i, {"ideal": predict(with_i, "ideal")})["ideal"]
    assert errs["i1"]["rms_error"] == 0.0


def test_noise_estimate_recovers_white_noise_on_a_smooth_signal():
    rng = np.random.default_rng(1)
    t = np.arange(4000) * 1e-3
    w = np.column_stack([10 * np.sin(2 * np.pi * 0.5 * t)] * 4) + rng.normal(0, 0.02, (len(t), 4))
    est = noise_level(Log(t, np.zeros((len(t), 4)), w=w))
    for j in range(1, 5):
        assert est[f"w{j}"] == pytest.approx(0.02, rel=0.05)


def test_irregular_times_go_to_the_grid_and_say_how_far(ideal_run):
    log = ideal_run[0]
    rng = np.random.default_rng(0)
    t = log.t + rng.uniform(-2e-4, 2e-4, len(log.t)) * (np.arange(len(log.t)) > 0)
    jitter = Log(t, log.U, w=log.w, pose=log.pose, metadata=log.metadata)
    pred = predict(jitter, "ideal")
    assert 1e-4 < pred.time_shift_s <= 2e-4 + 1e-12
    np.testing.assert_array_equal(pred.pose[0], log.pose)     # the same grid points: the same numbers


def test_segments_split_at_gaps_and_every_s_seconds():
    t = np.concatenate([np.arange(100) * 0.01, 5 + np.arange(50) * 0.01])
    log = Log(t, np.zeros((150, 4)))
    assert pieces(log) == ((0, 100), (100, 150))
    assert pieces(log, 0.4) == ((0, 40), (40, 80), (80, 100), (100, 140), (140, 150))


def test_the_command_writes_replay_json_csv_and_a_recording(twin_run, tmp_path):
    out = tmp_path / "out"
    rrd = tmp_path / "r.rrd"
    assert main(["replay", str(twin_run[1]), "--plant", "both", "--segment", "0.5", "--out", str(out),
                 "--rrd", str(rrd)]) == 0
    doc = json.loads((out / "replay.json").read_text())
    for plant in ("ideal", "mujoco"):
        assert set(doc[plant]) == {"w1", "w2", "w3", "w4", "x", "y", "theta"}
        for v in doc[plant].values():
            assert {"rms_error", "max_error", "rms_error_pct"} <= set(v)
        assert len(doc["pose_drift"][plant]) == 2
    assert set(doc["log_noise"]) == set(doc["ideal"]) and doc["replay"]["interrupted"] is False
    header = (out / "replay.csv").read_text().splitlines()[0].split(",")
    assert header[:6] == ["t", "piece", "U1", "U2", "U3", "U4"] and "mujoco_theta" in header
    assert rrd.stat().st_size > 0


def test_params_file_and_set_change_the_plant(ideal_run, tmp_path, capsys):
    log_path = tmp_path / "log.csv"
    write_log(log_path, ideal_run[0])
    pf = tmp_path / "fit.toml"
    pf.write_text("[plant_params]\nR_a = 2.5\n")
    for extra in (["--params", str(pf)], ["--set", "plant_params.R_a=2.5"]):
        out = tmp_path / f"o{len(extra[1])}"
        assert main(["replay", str(log_path), "--plant", "ideal", "--out", str(out), *extra]) == 0
        assert json.loads((out / "replay.json").read_text())["ideal"]["w1"]["rms_error"] > 0.1


@pytest.mark.parametrize("case, needle", [
    ("no_U", "U1"),
    ("set_key", "plant_params.R_b"),
    ("set_table", "unknown key"),
    ("params_no_table", "[plant_params]"),
    ("params_key", "plant_params.R_b"),
    ("set_option", "plant_options.mujoco.nonsense"),
])
def test_bad_input_is_one_line_exit_2_nothing_written(case, needle, ideal_run, tmp_path, capsys):
    log_path = tmp_path / "log.csv"
    write_log(log_path, ideal_run[0])
    pf = tmp_path / "fit.toml"
    args = [str(log_path), "--plant", "ideal"]
    if case == "no_U":
        log_path.write_text("t,w1,w2,w3,w4\n0,0,0,0,0\n0.001,0,0,0,0\n")
    elif case == "set_key":
        args += ["--set", "plant_params.R_b=1"]
    elif case == "set_table":
        args += ["--set", "trajectory.omega=1"]
    elif case == "params_no_table":
        pf.write_text("[params]\nR_a = 2.0\n")
        args += ["--params", str(pf)]
    elif case == "params_key":
        pf.write_text("[plant_params]\nR_b = 2.0\n")
        args += ["--params", str(pf)]
    elif case == "set_option":
        args += ["--set", "plant_options.mujoco.nonsense=1"]
    out = tmp_path / "out"
    assert main(["replay", *args, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err and "Traceback" not in err
    assert not (out / "replay.json").exists()


def test_ctrl_c_writes_what_it_has_marked_interrupted(ideal_run, tmp_path, monkeypatch, capsys):
    real = replay.make_plant

    def make_plant(*a, **kw):
        pl = real(*a, **kw)
        step, calls = pl.step, [0]

        def interrupting(*args, **kwargs):
            calls[0] += 1
            if calls[0] == 400:
                raise KeyboardInterrupt
            return step(*args, **kwargs)
        pl.step = interrupting
        return pl
    monkeypatch.setattr(replay, "make_plant", make_plant)
    out = tmp_path / "out"
    assert main(["replay", str(ideal_run[1]), "--plant", "ideal", "--out", str(out)]) == 130
    doc = json.loads((out / "replay.json").read_text())
    assert doc["replay"]["interrupted"] is True and doc["ideal"]["x"]["samples"] == 400
    rows = (out / "replay.csv").read_text().splitlines()
    assert rows[400].split(",")[-1] != "nan" and rows[401].split(",")[-1] == "nan"


def test_unknown_plant_and_bad_segment_are_log_errors(ideal_run):
    with pytest.raises(LogError):
        predict(ideal_run[0], "nope")
    with pytest.raises(LogError):
        pieces(ideal_run[0], -1.0)
    assert math.isfinite(predict(ideal_run[0], "ideal", segment_s=0.5).pose[0, -1, 0])


def test_a_payload_event_of_the_log_replays_exactly(tmp_path):
    out = tmp_path / "run"
    assert main(["run", "circle", "--set", "duration=1", "--set",
                 'events=[{kind="payload", time=0.5, mass=20.0}]', "--out", str(out)]) == 0
    log = run_to_log(out)
    assert log.metadata["events"]
    np.testing.assert_array_equal(predict(log, "ideal").pose[0], log.pose)
    log.metadata.pop("events")
    assert not np.array_equal(predict(log, "ideal").pose[0], log.pose)


def test_samples_closer_than_half_the_step_name_the_file_and_row(tmp_path, capsys):
    t = np.array([0.0, 0.001, 0.0012, 0.002, 0.003])
    path = tmp_path / "close.csv"
    write_log(path, Log(t, np.zeros((5, 4)), metadata={"control_period": 0.001}))
    assert main(["replay", str(path), "--plant", "ideal", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and str(path) in err and "row 2" in err


def test_a_twin_log_replays_with_its_own_step_and_plant_options(tmp_path):
    """A twin run with a non-default physics step and plant option: its log carries both, and replay uses
    them, so the run still replays on the twin bit for bit."""
    from mecanum_twin.cli.main import main
    from mecanum_twin.logs import read_log
    from mecanum_twin.logs.replay import predict

    pytest.importorskip("mujoco")
    log_path = tmp_path / "log.csv"
    assert main(["run", "circle", "--plant", "mujoco", "--quiet", "--set", "duration=0.2", "--set",
                 "integration_step=0.0005", "--set", 'plant_options.mujoco.fidelity="fast"',
                 "--out", str(tmp_path / "run"), "--log-out", str(log_path)]) == 0
    log = read_log(log_path)
    assert log.metadata["integration_step"] == 0.0005
    assert log.metadata["plant_options"]["mujoco"] == {"fidelity": "fast"}
    pred = predict(log, "mujoco")
    np.testing.assert_array_equal(pred.w[0], log.w)
    other = predict(log, "mujoco", plant_options={})          # the default fidelity: a different twin
    assert not np.array_equal(other.w[0], log.w)


# --- where the parameters come from (docs/logs.md, "Replay": Parameters) ----------------------------------
@pytest.fixture(scope="module")
def heavy_run(tmp_path_factory):
    """A twin's log (the ideal plant) whose header names a chassis of 11 kg (Table 1: 7 kg)."""
    out = tmp_path_factory.mktemp("heavy")
    assert main(["run", "circle", "--quiet", "--set", "duration=1", "--set", "params.m_1=11.0", "--out", str(out)]) == 0
    return out


def _replayed(args, out, capsys):
    assert main(["replay", *args, "--plant", "ideal", "--out", str(out)]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    doc = json.loads((out / "replay.json").read_text())
    return first, doc["replay"]["params"], doc["ideal"]


def test_a_params_file_fills_the_rest_from_the_defaults_not_the_logs_header(heavy_run, tmp_path, capsys):
    kv = tmp_path / "kv.toml"
    kv.write_text("[plant_params]\nk_v = 0.0012\n")
    line, src, err = _replayed([str(heavy_run), "--params", str(kv)], tmp_path / "a", capsys)
    assert src["values"]["m_1"] == Params().m_1 != 11.0 and src["values"]["k_v"] == 0.0012
    assert src["by_parameter"]["m_1"] == "Params() defaults" and src["by_parameter"]["k_v"] == str(kv)
    assert line.startswith(f"parameters: k_v from {kv}; the other ") and "from Params() defaults" in line
    assert err["w1"]["rms_error"] > 0.01
    # the header only when asked: then it replays the run's pose bit for bit, and a file after it overrides it
    line, src, err = _replayed([str(heavy_run), "--params", "log"], tmp_path / "b", capsys)
    assert src["values"]["m_1"] == 11.0 and src["by_parameter"]["m_1"] == f"{heavy_run}'s metadata"
    assert all(err[s]["rms_error"] == 0.0 for s in ("x", "y", "theta")) and err["w1"]["rms_error"] < 1e-12
    line, src, _ = _replayed([str(heavy_run), "--params", "log", "--params", str(kv), "--set", "plant_params.R_a=2.0"],
                             tmp_path / "c", capsys)
    assert (src["values"]["m_1"], src["values"]["k_v"], src["values"]["R_a"]) == (11.0, 0.0012, 2.0)
    assert src["applied"] == ["Params() defaults", f"{heavy_run}'s metadata", str(kv), "--set"]
    assert line.startswith(f"parameters: R_a from --set; k_v from {kv}; ")
    # no source at all: Table 1, for replay as for identify's nominal
    _, src, _ = _replayed([str(heavy_run)], tmp_path / "d", capsys)
    assert src["values"]["m_1"] == Params().m_1 and set(src["by_parameter"].values()) == {"Params() defaults"}


def test_identify_takes_the_same_nominal(heavy_run):
    from mecanum_twin.cli.identify import _nominal

    assert _nominal(None) == Params()          # the rule's base: the log's header is not the nominal


def test_params_log_of_a_log_without_params_is_one_line(tmp_path, capsys):
    p = tmp_path / "robot.csv"
    p.write_text("t,U1,U2,U3,U4,w1,w2,w3,w4\n0,1,1,1,1,0,0,0,0\n0.1,1,1,1,1,1,1,1,1\n0.2,1,1,1,1,1,1,1,1\n")
    assert main(["replay", str(p), "--params", "log", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and f"--params log: {p} names no parameters" in err and not (tmp_path / "o").exists()
