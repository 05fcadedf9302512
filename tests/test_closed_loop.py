"""Closed-loop tracking on the ideal model: every method, bounds that a sign error would break."""
import numpy as np
import pytest

from mecanum_twin.sim.scenario import METHODS, build_scenario
from mecanum_twin.sim.simulate import simulate

# Bounds on the max |error| over the last 4 s of a 12 s circle with disturbance (26): measured values are
# 10-100x below these (docs/equations.md); a flipped sign in any law diverges by orders of magnitude.
BOUNDS = {"pid": 5e-3, "stsm-hosmo": 1e-4, "rstsm-hosmo": 1e-4, "rstsm-hgo": 5e-4}


def _run(method, **raw):
    return simulate(build_scenario({"method": method, "duration": 12.0, **raw}, "test"))


@pytest.mark.parametrize("method", list(METHODS))
def test_circle_tracking(method):
    res = _run(method)
    assert res.complete
    late = res.t >= 8.0
    err = np.abs(res.error[late]).max(axis=0)
    assert np.all(err < BOUNDS[method]), err
    # the initial offset (5 cm, 5 cm, 0.05 rad) was really corrected, not absent
    assert np.abs(res.error[0]).max() == pytest.approx(0.05)


@pytest.mark.parametrize("kind", ["eight", "anti_c"])
def test_rstsm_tracks_other_paths(kind):
    res = _run("rstsm-hgo", trajectory={"kind": kind})
    late = res.t >= 8.0
    assert np.abs(res.error[late]).max() < 5e-4


def test_payload_step_is_rejected():
    res = _run("rstsm-hgo", duration=14.0, events=[{"kind": "payload", "time": 10.0, "mass": 50.0}])
    after = res.t >= 12.0
    assert np.abs(res.error[after]).max() < 1e-3


def test_literal_sign_switching_is_also_stable():
    res = _run("rstsm-hgo", controller={"switching": "sign"})
    assert np.abs(res.error[res.t >= 8.0]).max() < 1e-3


def test_direct_pid_cannot_move_the_robot():
    # the literal reading of (24), v applied as a force, leaves the robot far from the path
    res = _run("pid", controller={"mode": "direct"}, duration=4.0)
    assert np.abs(res.error[-1, :2]).max() > 0.01


def test_mismatched_mass_still_tracks():
    # a heavier chassis than the controller believes: small at these accelerations, rejected
    res = _run("rstsm-hgo", plant_params={"m_1": 9.0})
    assert np.abs(res.error[res.t >= 8.0]).max() < 5e-4


def test_mismatched_motor_is_felt():
    # R_a 10 % high: the voltage map's gain is off by ~100 N at cruise, far beyond k_2 / g ~ 18 N
    ok = _run("rstsm-hgo")
    off = _run("rstsm-hgo", plant_params={"R_a": 2.09})
    assert np.abs(off.error[off.t >= 8.0]).max() > 5 * np.abs(ok.error[ok.t >= 8.0]).max()


def test_supply_limit_saturates_and_reports():
    res = _run("rstsm-hgo", supply={"U_max": 40.0}, duration=4.0)
    assert res.metrics["peak_voltage_V"] <= 40.0 + 1e-12
    assert np.abs(res.U).max() == pytest.approx(40.0)


def test_determinism():
    a = _run("rstsm-hosmo", duration=3.0, sensing={"noise_std": [1e-4, 1e-4, 1e-4]}, seed=7)
    b = _run("rstsm-hosmo", duration=3.0, sensing={"noise_std": [1e-4, 1e-4, 1e-4]}, seed=7)
    c = _run("rstsm-hosmo", duration=3.0, sensing={"noise_std": [1e-4, 1e-4, 1e-4]}, seed=8)
    skip = {"wall_time_s", "realtime_factor"}
    assert {k: v for k, v in a.metrics.items() if k not in skip} == {k: v for k, v in b.metrics.items() if k not in skip}
    assert np.array_equal(a.U, b.U)
    assert not np.array_equal(a.U, c.U)


def test_divergence_stops_cleanly():
    # a negative surface gain is out of the validated range, so break the loop another way: an absurd
    # control period for this stiff plant makes the observer/controller pair unstable
    res = simulate(build_scenario({"method": "stsm-hosmo", "duration": 40.0, "control_period": 0.05,
                                   "params": {"k_2": [500.0, 500.0, 5000.0]}}, "t"))
    assert not res.complete
    assert "diverged" in res.message
    assert len(res.t) < 801 and np.all(np.isfinite(res.q))
