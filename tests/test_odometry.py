"""The kinematic replay of encoder-only logs and the odometry calibration (logs/kinematic.py,
logs/kinematic_twin.py, studies/odometry, cli/odometry.py; docs/calibration.md, "Odometry from encoders and a
pose")."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from mecanum_twin.cli.main import main
from mecanum_twin.io.logfile import Log, LogError, read_log, write_log
from mecanum_twin.logs.kinematic import (Odometry, body_increments, forward_matrix, integrate, pose_errors,
                                         replay_ideal, wheel_angles)
from mecanum_twin.model.params import E_matrix, Params
from mecanum_twin.studies.odometry import FULL, PLAIN, calibrate, slip_figures
from mecanum_twin.studies.odometry.fit import cross_correlation_offset

NOMINAL = Params()


def _angles(t, k=0):
    """Wheel angles (n, 4) [rad] of a program that moves the chassis along x_c, y_c and turns it (a sum of sines
    per robot-frame direction, their phases shifted by ``k``, mapped through the nominal E; wheel angles from 0)."""
    v = np.stack([0.25 * np.sin(0.7 * t + k) + 0.1 * np.sin(1.9 * t + 1), 0.2 * np.sin(0.45 * t + 2 + 2 * k)
                  + 0.1 * np.sin(1.3 * t), 0.6 * np.sin(0.55 * t + 0.5 + 3 * k) + 0.3 * np.sin(1.7 * t + 2)], -1)
    dt = np.diff(t, prepend=t[0])
    return np.cumsum((v * dt[:, None]) @ E_matrix(NOMINAL).T, axis=0)


def _log(truth: Odometry, seconds=20.0, every=10, noise=(0.0, 0.0, 0.0), seed=0, q0=(0.3, -0.2, 1.0), k=0):
    """An encoder-only log at 1 kHz / ``every``: the pose moved by ``truth``'s odometry at 1 kHz from ``q0``, the
    logged angles the wheels' delayed by ``truth.time_offset``, the pose plus noise."""
    t = np.arange(0.0, seconds + 1e-9, 1e-3)
    Phi = _angles(t, k)
    pose = integrate(np.array(q0), body_increments(Odometry(truth.params, truth.wheel_scale, 0.0, truth.slip),
                                                   np.diff(Phi, axis=0)))
    logged = np.stack([np.interp(t - truth.time_offset, t, Phi[:, j]) for j in range(4)], -1)
    rows = np.arange(0, len(t), every)
    rng = np.random.default_rng(seed)
    return Log(t[rows], phi=logged[rows], pose=pose[rows] + np.asarray(noise) * rng.standard_normal((len(rows), 3)))


# --- the model, against its formulas ------------------------------------------------------------------------
def test_forward_kinematics_is_the_left_inverse_of_E():
    p = Params(r=0.047, l_1=0.2, l_2=0.3)
    assert np.allclose(forward_matrix(p) @ E_matrix(p), np.eye(3), atol=1e-12)
    a = p.l_1 + p.l_2    # E^+ written out: (r/4) [[1, 1, 1, 1], [-1, 1, -1, 1], [-1/a, 1/a, 1/a, -1/a]]
    written = p.r / 4 * np.array([[1, 1, 1, 1], [-1, 1, -1, 1], [-1 / a, 1 / a, 1 / a, -1 / a]])
    assert np.allclose(forward_matrix(p), written, rtol=1e-12)
    dphi = np.array([[0.3, -0.1, 0.2, 0.05]])
    odo = Odometry(p, wheel_scale=(1.0, 0.98, 1.01, 1.0), slip=(1.0, 0.9, 1.0))
    assert np.allclose(body_increments(odo, dphi), (written @ (dphi[0] * odo.wheel_scale)) * [1.0, 0.9, 1.0])


def test_integration_is_the_mid_heading_rule_and_second_order():
    q0 = np.array([1.0, 2.0, 0.3])
    db = np.array([[0.1, 0.02, 0.2], [0.05, -0.03, -0.1]])
    P = integrate(q0, db)
    th1 = 0.3 + 0.2
    m0 = 0.3 + 0.1      # R(theta) (eq. 1) = [[sin, cos], [-cos, sin]] at the mid heading
    x1 = 1.0 + math.sin(m0) * 0.1 + math.cos(m0) * 0.02
    y1 = 2.0 - math.cos(m0) * 0.1 + math.sin(m0) * 0.02
    m1 = th1 - 0.05
    x2 = x1 + math.sin(m1) * 0.05 + math.cos(m1) * -0.03
    y2 = y1 - math.cos(m1) * 0.05 + math.sin(m1) * -0.03
    assert np.allclose(P, [[1.0, 2.0, 0.3], [x1, y1, th1], [x2, y2, th1 - 0.1]], atol=1e-14)
    # a constant twist is a circular arc: the error at its end falls as the step squared
    v, w, T = 0.3, 0.8, 2.0
    errs = []
    for n in (50, 100):
        P = integrate(np.array([0.0, 0.0, math.pi / 2]), np.tile([v * T / n, 0.0, w * T / n], (n, 1)))
        # at theta = pi/2 x_c is the world's x: the arc (v/w sin(wT), v/w (1 - cos(wT)))
        exact = np.array([v / w * math.sin(w * T), v / w * (1 - math.cos(w * T))])
        errs.append(np.hypot(*(P[-1, :2] - exact)))
    assert 3.5 < errs[0] / errs[1] < 4.5


def test_replay_reproduces_its_own_motion_and_a_batch_is_each_alone():
    truth = Odometry(NOMINAL.replace(r=0.0515))
    log = _log(truth, seconds=5.0)
    models = [Odometry(NOMINAL), truth, Odometry(NOMINAL.replace(r=0.0515), time_offset=0.02)]
    both = replay_ideal(log, models)
    for i, m in enumerate(models):
        assert np.array_equal(both[i], replay_ideal(log, m)[0], equal_nan=True)
    e_nom, e_true = pose_errors(log, both[0]), pose_errors(log, both[1])
    assert e_true["position_rms"] < 2e-5 and e_true["position_end"] < 5e-5     # the 100 Hz replay of a 1 kHz motion
    assert e_nom["position_end"] > 100 * e_true["position_end"]          # 3 % of the radius: 3 % of the way
    seg = e_nom["segments"][0]
    assert seg["path_length"] > 0 and seg["position_end"] == e_nom["position_end"]


def test_each_segment_is_replayed_from_its_own_start_and_reported():
    a, b = _log(Odometry(NOMINAL), seconds=3.0), _log(Odometry(NOMINAL), seconds=3.0, q0=(1.0, 1.0, 0.0), k=1)
    log = Log(np.concatenate([a.t, b.t + 5.0]), phi=np.concatenate([a.phi, b.phi + 7.0]),
              pose=np.concatenate([a.pose, b.pose]))
    assert len(log.segments) == 2
    pred = replay_ideal(log, Odometry(NOMINAL))[0]
    e = pose_errors(log, pred)
    assert [s["rows"] for s in e["segments"]] == [[0, len(a.t)], [len(a.t), len(log.t)]]
    assert e["position_rms"] < 2e-5 and np.allclose(pred[len(a.t)], b.pose[0], atol=1e-9)
    assert e["position_end"] == pytest.approx(math.sqrt(np.mean([s["position_end"] ** 2 for s in e["segments"]])))


def test_wheel_angles_from_speeds_are_the_trapezoid_of_each_segment():
    t = np.array([0.0, 0.1, 0.2, 1.0, 1.1])
    w = np.tile(np.array([[1.0], [3.0], [5.0], [2.0], [4.0]]), (1, 4))
    Phi = wheel_angles(t, w, None, ((0, 3), (3, 5)))
    assert np.allclose(Phi[:, 0], [0.0, 0.2, 0.6, 0.0, 0.3])
    with pytest.raises(LogError, match="no wheel motion"):
        wheel_angles(t, None, None, ((0, 5),))


# --- the calibration ---------------------------------------------------------------------------------------------
def test_the_cross_correlation_finds_the_encoders_lag():
    log = _log(Odometry(NOMINAL, time_offset=0.04), noise=(5e-4, 5e-4, 2e-3))
    Phi = wheel_angles(log.t, log.w, log.phi, log.segments)
    assert cross_correlation_offset(log, Phi, NOMINAL) == pytest.approx(0.04, abs=0.005)   # the rows' 10 ms


def test_the_full_fit_recovers_the_truth_and_the_plain_fit_its_two_parameters():
    p = NOMINAL.replace(r=0.0515, l_1=0.23, l_2=0.36)
    truth = Odometry(p, wheel_scale=(1.0, 1.02, 1.0, 1.0), time_offset=0.03, slip=(1.0, 0.95, 1.0))
    log = _log(truth, noise=(5e-4, 5e-4, 2e-3), seed=3)
    fit = calibrate(log, NOMINAL, FULL)
    o = fit.odometry
    radii = np.asarray(o.wheel_scale) * o.params.r
    true_radii = np.asarray(truth.wheel_scale) * p.r
    assert np.allclose(radii, true_radii, rtol=3e-3)
    assert o.params.l_1 + o.params.l_2 == pytest.approx(0.59, rel=3e-3)
    assert o.time_offset == pytest.approx(0.03, abs=3e-3)
    assert o.slip[1] == pytest.approx(0.95, abs=5e-3)
    assert o.params.l_1 / o.params.l_2 == pytest.approx(NOMINAL.l_1 / NOMINAL.l_2)   # the nominal split kept
    # the slip figures: ~1 against the fitted model, the lateral factor against the geometry without it
    s = slip_figures(log, o)
    assert all(v == pytest.approx(1.0, abs=5e-3) for v in s.values())
    plain_truth = Odometry(p)
    plain = calibrate(_log(plain_truth, noise=(5e-4, 5e-4, 2e-3), seed=4), NOMINAL, PLAIN).odometry
    assert plain.params.r == pytest.approx(0.0515, rel=2e-3)
    assert plain.params.l_1 + plain.params.l_2 == pytest.approx(0.59, rel=2e-3)
    assert plain.wheel_scale == (1.0, 1.0, 1.0, 1.0) and plain.time_offset == 0.0


def test_the_command_writes_the_calibration_and_checks_it_on_the_holdout(tmp_path, capsys):
    truth = Odometry(NOMINAL.replace(r=0.0515), wheel_scale=(1.0, 1.02, 1.0, 1.0), time_offset=0.02)
    write_log(tmp_path / "fit.csv", _log(truth, seconds=40.0, noise=(5e-4, 5e-4, 2e-3), seed=5))
    write_log(tmp_path / "hold.csv", _log(truth, seconds=15.0, noise=(5e-4, 5e-4, 2e-3), seed=6, q0=(0, 0, 0), k=1))
    assert main(["odometry", str(tmp_path / "fit.csv"), "--holdout", str(tmp_path / "hold.csv"),
                 "--out", str(tmp_path / "cal")]) == 0
    rep = json.loads((tmp_path / "cal" / "odometry.json").read_text())
    tg = rep["holdout"]["targets"]
    assert tg["met"] and tg["rms_ratio_nominal_over_full"] >= 3 and tg["full_at_most_plain"]
    assert "held-out" in capsys.readouterr().out
    # the calibrated file: replay --params reads its [plant_params], replay --kinematic its [odometry] too
    assert main(["replay", str(tmp_path / "hold.csv"), "--kinematic", "--plant", "ideal", "--params",
                 str(tmp_path / "cal" / "odometry.toml"), "--out", str(tmp_path / "kr")]) == 0
    got = json.loads((tmp_path / "kr" / "kinematic.json").read_text())
    assert got["ideal"]["position_rms"] == pytest.approx(rep["holdout"]["errors"]["full"]["position_rms"], rel=1e-9)
    assert read_log(tmp_path / "hold.csv").U is None


def test_bad_input_is_one_line(tmp_path, capsys):
    t = np.arange(0, 5, 0.01)
    write_log(tmp_path / "nopose.csv", Log(t, phi=np.zeros((len(t), 4))))
    write_log(tmp_path / "nowheels.csv", Log(t, U=np.zeros((len(t), 4)), pose=np.zeros((len(t), 3))))
    for name, what in (("nopose", "no pose"), ("nowheels", "no wheel motion")):
        assert main(["odometry", str(tmp_path / f"{name}.csv"), "--out", str(tmp_path / name)]) == 2
        err = capsys.readouterr().err
        assert what in err and len(err.strip().splitlines()) == 1
        assert not (tmp_path / name / "odometry.toml").exists()
    write_log(tmp_path / "short.csv", _log(Odometry(NOMINAL), seconds=1.0))
    assert main(["odometry", str(tmp_path / "short.csv"), "--out", str(tmp_path / "short")]) == 2
    err = capsys.readouterr().err
    assert "window(s)" in err and len(err.strip().splitlines()) == 1
    (tmp_path / "bad.toml").write_text("[plant_params]\nr = 0.05\n[odometry]\nslip = [1.0, 2.0]\n")
    write_log(tmp_path / "ok.csv", _log(Odometry(NOMINAL), seconds=3.0))
    assert main(["replay", str(tmp_path / "ok.csv"), "--kinematic", "--plant", "ideal", "--params",
                 str(tmp_path / "bad.toml"), "--out", str(tmp_path / "kr")]) == 2
    err = capsys.readouterr().err
    assert "odometry.slip" in err and len(err.strip().splitlines()) == 1


# --- the twin --------------------------------------------------------------------------------------------------
def test_the_twin_servoed_to_the_wheels_follows_their_motion():
    pytest.importorskip("mujoco")
    from mecanum_twin.logs.kinematic_twin import replay_twin

    t = np.arange(0.0, 2.0 + 1e-9, 0.01)          # 0.2 m/s along x_c, then turning at 0.5 rad/s
    v = np.where(t[:, None] < 1.0, [0.2, 0.0, 0.0], [0.2, 0.0, 0.5])
    Phi = np.concatenate([np.zeros((1, 4)), np.cumsum(0.01 * v[:-1] @ E_matrix(NOMINAL).T, axis=0)])
    pose = integrate(np.array([0.0, 0.0, math.pi / 2]), np.diff(Phi, axis=0) @ forward_matrix(NOMINAL).T)
    log = Log(t, phi=Phi, pose=pose)
    twin = replay_twin(log, Odometry(NOMINAL))[0]
    e = pose_errors(log, twin)
    assert np.isfinite(twin).all()
    assert e["position_end"] < 0.02 * float(np.sum(np.hypot(*np.diff(pose[:, :2], axis=0).T)))   # 2 % of the way
    assert e["heading_end"] < 0.02 * 0.5
