"""The live twin's predictor and detector (mecanum_twin/live/predict.py, detect.py; docs/live.md): the thresholds
against their formulas, the false-alarm rate and the delay on synthetic noise, the kind guess, the tracker
against replay bit for bit, batched runs against runs alone."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from mecanum_twin.io.logfile import Log
from mecanum_twin.live import detect
from mecanum_twin.live.detect import Detector, calibrate, guess_kind
from mecanum_twin.live.predict import (Horizon, ShiftedReference, Tracker, measured_velocity, shifted_disturbance,
                                       wheel_null)
from mecanum_twin.logs import replay
from mecanum_twin.model import disturbances as dist
from mecanum_twin.model.params import Params
from mecanum_twin.sim.scenario import load_scenario
from mecanum_twin.sim.simulate import simulate

SIGNALS = ("x", "y", "theta", "w1", "w2", "w3", "w4")


# ------------------------------------------------------------------ the thresholds against their formulas
def test_chi2_thresholds_against_formulas():
    # two degrees of freedom: P(chi2_2 > x) = exp(-x / 2), so the threshold is -2 ln(alpha)
    for alpha in (0.05, 1e-3, 1e-6):
        assert detect.chi2_threshold(alpha, 2) == pytest.approx(-2.0 * math.log(alpha), rel=1e-12)
    assert detect.chi2_threshold(0.05, 1) == pytest.approx(3.841458820694124, rel=1e-12)    # the table's value
    # scaled: T / c ~ chi2(d / c); at d / c = 2 the threshold is c (-2 ln alpha)
    assert detect.scaled_chi2_threshold(1e-4, 6.0, 3.0) == pytest.approx(3.0 * -2.0 * math.log(1e-4), rel=1e-12)
    assert detect.scaled_chi2_threshold(1e-4, 7.0) == detect.chi2_threshold(1e-4, 7.0)


def test_siegmund_arl_against_its_formula():
    h, k = 4.0, 0.5
    b = h + 1.166
    assert detect.siegmund_arl(h, k) == pytest.approx((math.exp(2 * k * b) - 2 * k * b - 1) / (2 * k * k), rel=1e-14)
    assert detect.siegmund_arl(h, k, mu=k) == pytest.approx(b * b, rel=1e-14)      # the drift cancelled
    mu = 1.5
    d = mu - k
    assert detect.siegmund_arl(h, k, mu) == pytest.approx((math.exp(-2 * d * b) + 2 * d * b - 1) / (2 * d * d))
    for arl0 in (50.0, 1e4, 1e7):
        h0 = detect.cusum_threshold(arl0, k)
        assert detect.siegmund_arl(h0, k) == pytest.approx(arl0, rel=1e-9)


def test_siegmund_arl_against_a_simulated_cusum():
    """The in-control run length of a one-sided CUSUM of N(0, 1) steps, simulated, within 10 % of Siegmund's."""
    k, h = 0.5, 3.0
    rng = np.random.default_rng(7)
    runs = 4000
    g = np.zeros(runs)
    length = np.zeros(runs)
    alive = np.ones(runs, bool)
    n = 0
    while alive.any():
        n += 1
        g = np.where(alive, np.maximum(0.0, g + rng.standard_normal(runs) - k), g)
        stop = alive & (g > h)
        length[stop] = n
        alive &= ~stop
    assert length.mean() == pytest.approx(detect.siegmund_arl(h, k), rel=0.1)


def test_the_budget_splits_the_rate():
    alpha, arl0 = detect.budget(2.0, 0.1, 7)
    assert alpha == pytest.approx(1.0 * 0.1 / 3600.0)                  # half of F per window
    assert arl0 == pytest.approx(36000.0 * 14 / 1.0)                   # 2 m CUSUMs share the other half
    d = Detector(SIGNALS, np.ones(7), dt=0.01, window_s=0.1, false_alarms_per_hour=2.0)
    assert d.h == pytest.approx(detect.cusum_threshold(arl0, 0.5))
    assert d.chi2_threshold(70) == pytest.approx(detect.chi2_threshold(alpha, 70))


# ------------------------------------------------------------------ on synthetic noise
def _noise(seconds, rate, seed, sigma):
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * rate)) / rate
    return t, rng.standard_normal((len(t), len(sigma))) * np.asarray(sigma)


SIGMA = (5e-4, 5e-4, 2e-3, 0.05, 0.05, 0.05, 0.05)


def test_no_detection_on_nominal_white_noise_over_ten_minutes():
    """600 s of white noise at the stated levels, 100 Hz, at one false alarm an hour: none (seed 0)."""
    t, e = _noise(600.0, 100.0, 0, SIGMA)
    d = Detector(SIGNALS, SIGMA, dt=0.01)
    assert d.run(t, e) == []


def test_the_false_alarm_rate_is_the_configured_one():
    """At 360 false alarms an hour, 10 min of white noise gives 60 expected: the count is within Poisson's
    99.9 % range (37 to 88)."""
    t, e = _noise(600.0, 100.0, 1, SIGMA)
    d = Detector(SIGNALS, SIGMA, dt=0.01, false_alarms_per_hour=360.0)
    assert 37 <= len(d.run(t, e)) <= 88


def test_a_step_in_one_wheel_is_detected_within_two_windows_and_named():
    t, e = _noise(20.0, 100.0, 2, SIGMA)
    onset = 12.34
    e[t >= onset, 4] += 3 * SIGMA[4]          # w2 steps by 3 sigma
    d = Detector(SIGNALS, SIGMA, dt=0.01)
    dets = d.run(t, e)
    assert dets and dets[0].t > onset
    assert dets[0].t - onset <= 2 * d.window_s
    assert "w2" in dets[0].signals and dets[0].kind == "wheel" and "wheel 2" in dets[0].guess


def test_a_change_in_every_wheel_and_the_pose_is_the_body():
    t, e = _noise(20.0, 100.0, 3, SIGMA)
    onset = 10.05
    e[t >= onset] += 2.5 * np.asarray(SIGMA)
    det = Detector(SIGNALS, SIGMA, dt=0.01).run(t, e)[0]
    assert det.t - onset <= 0.2 and det.kind == "body"


def test_guess_kind_one_wheel_against_all_wheels():
    assert guess_kind(("w3",))[0] == "wheel"
    assert "wheel 3" in guess_kind(("w3",))[1]
    assert guess_kind(("x", "w1"))[0] == "wheel slip"
    assert guess_kind(("w1", "w2", "w3", "w4"))[0] == "body"
    assert guess_kind(("x", "y", "theta", "w1", "w2", "w3", "w4"))[0] == "body"
    assert guess_kind(("x", "theta"))[0] == "pose"
    # four wheels crossed, but wheel 2 dominates: the others move with it
    scores = {"w1": 3.0, "w2": 400.0, "w3": 2.0, "w4": 5.0}
    assert guess_kind(("w1", "w2", "w3", "w4"), scores)[1].startswith("wheel 2")
    assert guess_kind(("w1", "w2", "w3", "w4"), {**scores, "w2": 30.0})[0] == "body"
    # the wheels off every rigid motion: a slip, not the body
    assert guess_kind(("w1", "w2", "w3", "w4"), rigid_misfit=0.9)[0] == "wheel slip"
    assert guess_kind(("w1", "w2", "w3", "w4"), rigid_misfit=0.5)[0] == "body"


def test_wheel_null_is_off_every_rigid_motion():
    from mecanum_twin.model.params import E_matrix
    p = Params().replace(l_1=0.3, r=0.06)
    n = wheel_null(p)
    assert np.allclose(E_matrix(p).T @ n, 0.0, atol=1e-12) and np.linalg.norm(n) == pytest.approx(1.0)
    assert np.allclose(np.abs(n), 0.5)
    t, e = _noise(20.0, 100.0, 6, SIGMA)
    e[t >= 10.0, 3:] += 3 * SIGMA[3] * n / 0.5            # every wheel by 3 sigma along the null direction
    det = Detector(SIGNALS, SIGMA, dt=0.01, wheel_null=n).run(t, e)[0]
    assert det.kind == "wheel slip" and det.t - 10.0 <= 0.2


def test_update_and_run_give_the_same_detections():
    t, e = _noise(30.0, 100.0, 4, SIGMA)
    e[::3, :3] = np.nan                        # the pose sampled less often
    e[t >= 20.0, 5] += 2 * SIGMA[5]
    a = Detector(SIGNALS, SIGMA, dt=0.01, false_alarms_per_hour=50.0)
    b = Detector(SIGNALS, SIGMA, dt=0.01, false_alarms_per_hour=50.0)
    got = [x for k in range(len(t)) for x in a.update(t[k], e[k])]
    assert got and got == b.run(t, e) and a.state() == b.state()


def test_calibration_of_white_and_of_correlated_noise():
    t, e = _noise(300.0, 100.0, 5, SIGMA)
    white = calibrate(SIGNALS, t, e)
    assert np.allclose(white.sigma, SIGMA, rtol=0.03)
    assert white.chi2_scale == pytest.approx(1.0, abs=0.1)
    assert np.allclose(white.inflation, 1.0, atol=0.35)
    held = e.copy()
    held[:, :3] = e[(np.arange(len(t)) // 5) * 5, :3]     # the pose held for 5 samples: correlated in time
    c = calibrate(SIGNALS, t, held)
    assert c.chi2_scale > 1.5
    d = Detector(SIGNALS, calibration=c, dt=0.01)
    assert d.chi2_threshold(70) > detect.chi2_threshold(d.alpha, 70)
    with pytest.raises(ValueError, match="calibration of"):
        Detector(SIGNALS[:3], calibration=c)


def test_a_short_calibration_raises_no_false_alarm_over_a_minute():
    """A 5 s calibration (five groups of 1 s for the inflation) on white noise: of ten such calibrations, the one
    whose measured inflation is lowest (one signal's well below 1, by chance) is floored at 1 (calibrate's
    rule), and its detector at one false alarm an hour raises none over 60 s of other nominal noise; with the
    estimates before the floor the same detector fires on that minute."""
    cals = [calibrate(SIGNALS, *_noise(5.0, 100.0, 100 + seed, SIGMA)) for seed in range(10)]
    low = min(cals, key=lambda c: c.measured_inflation.min())
    assert low.measured_inflation.min() < 0.2
    assert (low.inflation >= 1.0).all() and low.chi2_scale >= 1.0
    assert np.array_equal(low.inflation, np.maximum(low.measured_inflation, 1.0))
    t, e = _noise(60.0, 100.0, 200, SIGMA)
    assert Detector(SIGNALS, dt=0.01, calibration=low).run(t, e) == []
    raw = dataclasses.replace(low, inflation=low.measured_inflation, chi2_scale=low.measured_chi2_scale)
    assert len(Detector(SIGNALS, dt=0.01, calibration=raw).run(t, e)) > 0


# ------------------------------------------------------------------ the predictor
def _log(seconds=2.5, dt=1e-3, seed=0, jitter=0.0):
    """A log whose rows need not be physics: voltages, a pose and wheel speeds to restart from; ``jitter``: each
    sample time off its grid point by up to this fraction of ``dt``."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(round(seconds / dt)) + 1) * dt
    t = t + jitter * dt * rng.uniform(-1.0, 1.0, len(t))
    U = np.column_stack([3 * np.sin(2 * t + j) for j in range(4)])
    pose = np.column_stack([0.1 * t, 0.5 + 0.02 * np.sin(t), -np.pi / 2 - 0.3 * t])
    pose += 1e-4 * rng.standard_normal((len(t), 3))
    w = np.column_stack([2 + np.cos(t + j) for j in range(4)]) + 0.05 * rng.standard_normal((len(t), 4))
    return Log(t, U, w=w, pose=pose, metadata={"control_period": dt})


def _track(tr, log, rows, velocity=False):
    got = [tr.update(log.t[k], log.U[k], log.pose[k], log.w[k]) for k in rows]
    out = np.stack([s.pose for s in got], 1), np.stack([s.w for s in got], 1)
    return (*out, np.stack([s.q_v for s in got], 1)) if velocity else out


@pytest.mark.parametrize("plant, seconds, segment, jitter", [("ideal", 2.5, 1.0, 0.0), ("ideal", 2.5, 0.37, 0.3),
                                                             ("mujoco", 0.25, 0.1, 0.0)])
def test_the_tracker_is_replay_bit_for_bit(plant, seconds, segment, jitter):
    """Fed a log's rows one by one, the tracker gives replay's predictions of the same pieces (every piece of two
    samples or more: replay joins a last piece of one sample to the one before, the stream cannot know it). The
    ideal plant's wheel speeds are eq. (4) of its pose and velocity, per sample here and over the whole log in
    replay: the same to the last bits of the matrix product."""
    log = _log(seconds, jitter=jitter)
    p = Params()
    pred = replay.predict(log, plant, p, segment_s=segment)
    assert len(pred.pieces) >= 3
    rows = range(pred.pieces[-1][1])
    pose, w, q_v = _track(Tracker(plant, p, segment_s=segment, step=pred.h), log, rows, velocity=True)
    assert np.array_equal(pose[0], pred.pose[0]) and np.array_equal(q_v[0], pred.q_v[0])
    if plant == "mujoco":
        assert np.array_equal(w[0], pred.w[0])
    else:
        assert np.allclose(w[0], pred.w[0], rtol=0, atol=4 * np.finfo(float).eps * np.abs(pred.w[0]).max())


def test_the_twin_restarts_at_the_measured_wheel_angles():
    """Wheel angles 0 are the twin's default restart (the same bits); others move its rollers' phase."""
    log = _log(0.15)
    rows = range(len(log.t))

    def track(phi):
        tr = Tracker("mujoco", Params(), segment_s=0.05, step=1e-3)
        return np.stack([tr.update(log.t[k], log.U[k], log.pose[k], log.w[k], phi).w[0] for k in rows])
    none = track(None)
    assert np.array_equal(track(np.zeros(4)), none)
    assert not np.allclose(track(np.array([0.1, 0.2, 0.3, 0.4])), none, rtol=0, atol=1e-6)


def test_the_tracker_finds_its_step_and_restarts_on_a_pause():
    log = _log(1.5)
    tr = Tracker("ideal", Params())
    first = tr.update(log.t[0], log.U[0], log.pose[0], log.w[0])
    assert first.restarted and np.array_equal(first.pose[0], log.pose[0])
    tr.update(log.t[1], log.U[1], log.pose[1], log.w[1])
    assert tr.h == pytest.approx(1e-3)
    s = tr.update(log.t[1] + 0.7, log.U[2], log.pose[2], log.w[2])       # 0.7 s without a sample
    assert s.restarted and s.piece == 1
    with pytest.raises(ValueError, match="strictly increasing"):
        tr.update(log.t[1], log.U[2])


def test_the_innovation_of_a_step():
    tr = Tracker("ideal", Params(), step=1e-3)
    s = tr.update(0.0, np.zeros(4), [0.1, 0.2, 3.0], [1.0, 2.0, 3.0, 4.0])
    e = s.innovation([0.15, 0.2, 3.0 - 2 * np.pi + 0.01], None)
    assert np.allclose(e[:3], [0.05, 0.0, 0.01]) and np.isnan(e[3:]).all()
    assert np.allclose(s.innovation(None, s.w[0] + 1.0)[3:], 1.0)


def test_the_tracker_batched_equals_alone():
    log = _log(1.2)
    ps = [Params(), Params().replace(m_1=9.0, k_v=0.002)]
    rows = range(len(log.t))
    pose, w = _track(Tracker("ideal", ps, step=1e-3), log, rows)
    for b, p in enumerate(ps):
        alone_pose, alone_w = _track(Tracker("ideal", p, step=1e-3), log, rows)
        assert np.array_equal(pose[b], alone_pose[0]) and np.array_equal(w[b], alone_w[0])


def test_the_open_loop_horizon_batched_equals_alone_and_holds_the_voltages():
    ps = [Params(), Params().replace(m_1=9.0)]
    q, w, U = np.array([0.1, 0.4, -1.4]), np.array([2.0, -1.0, 1.5, 0.5]), np.array([2.0, 1.0, -1.0, 0.5])
    f = Horizon("ideal", ps).predict(3.0, q, w, U)
    assert f.mode == "open loop" and f.pose.shape == (2, 101, 3) and f.t[-1] == pytest.approx(4.0)
    assert np.array_equal(f.pose[:, 0], np.tile(q, (2, 1)))
    assert np.allclose(f.q_v[:, 0], [measured_velocity(p, q[2], w) for p in ps])
    for b, p in enumerate(ps):
        alone = Horizon("ideal", p).predict(3.0, q, w, U)
        assert np.array_equal(f.pose[b], alone.pose[0]) and np.array_equal(f.w[b], alone.w[0])
    with pytest.raises(ValueError, match="sample_s"):
        Horizon("ideal", ps, horizon_s=1.0, sample_s=0.3)


def test_the_closed_loop_horizon_from_the_start_is_the_scenario_run():
    """From the scenario's own initial state at t = 0 (at rest: the observer's start is the loop's), the
    closed-loop prediction is the scenario's first second, bit for bit; batched equals alone."""
    sc = load_scenario("circle", ["duration=1.0"])
    run = simulate(sc)
    h = Horizon("ideal", [sc.plant_params, sc.plant_params.replace(m_1=8.0)], scenario=sc)
    f = h.predict(0.0, sc.q0, np.zeros(4))
    assert f.mode == "closed loop" and np.array_equal(f.pose[0], run.q[::10])     # every 10 ms of the 1 ms loop
    alone = Horizon("ideal", sc.plant_params.replace(m_1=8.0), scenario=sc).predict(0.0, sc.q0, np.zeros(4))
    assert np.array_equal(f.pose[1], alone.pose[0])


def test_the_shifted_reference_and_disturbance():
    sc = load_scenario("circle")
    ref = ShiftedReference(sc.reference, 3.5)
    t = np.linspace(0.0, 1.0, 11)
    assert np.array_equal(ref(t).q, sc.reference(3.5 + t).q)
    d = shifted_disturbance(sc.disturbance, 3.5)
    assert isinstance(d, dist.Sinusoidal) and np.allclose(d(t), sc.disturbance(3.5 + t), atol=1e-12)
    assert shifted_disturbance(dist.NoDisturbance(), 2.0) == dist.NoDisturbance()
    with pytest.raises(ValueError, match="shifts only"):
        shifted_disturbance(dataclasses.replace(dist.PayloadStep(time=1.0, mass=2.0)), 1.0)
