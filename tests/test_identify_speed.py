"""identify on a speed-commanded log (docs/calibration.md, "A speed-driven robot"): the drivers' drive_kp, drive_ki
and the chassis' m_1 from 60 s of an excite setpoint program played through the drivers on the ideal model with
hidden values, the 95 % intervals covering the truth over seeds (the full study: python -m benchmarks study
identify_speed_coverage); the setpoint program's bounds; what a voltage log cannot fit; the Fisher information's
standard errors against the fit's."""
from __future__ import annotations

import numpy as np
import pytest

from mecanum_twin.io.logfile import Log
from mecanum_twin.logs.excite import ExcitationError, setpoint_excitation
from mecanum_twin.logs.replay import predict
from mecanum_twin.model.kinematics import E_pinv_T
from mecanum_twin.model.params import Params
from mecanum_twin.studies.identify import parse_fit
from mecanum_twin.studies.identify.run import fisher_errors, identify_logs
from mecanum_twin.studies.identify.spec import FitError

P = Params()
TRUTH = P.replace(drive_kp=P.drive_kp * 1.15, drive_ki=P.drive_ki * 0.9, m_1=P.m_1 * 1.1)
FIT = {"plant_params.drive_kp": {"lo": 0.5, "hi": 5.0, "log": True},
       "plant_params.drive_ki": {"lo": 100.0, "hi": 5000.0, "log": True},
       "plant_params.m_1": {"lo": 4.0, "hi": 12.0}}
NOISE = {"w": 0.05, "pose": 1e-4}
SEEDS = 3


def _spec():
    return parse_fit({"plant": "ideal", "fit": FIT, "signals": {k: {"noise": v} for k, v in NOISE.items()}})


@pytest.fixture(scope="module")
def program():
    ex = setpoint_excitation(60.0)
    pr = predict(ex, "ideal", TRUTH)
    return ex, pr.w[0], pr.pose[0]


def _noisy(program, seed):
    ex, w, pose = program
    rng = np.random.default_rng(seed)
    return Log(ex.t, w_cmd=ex.w_cmd, w=w + rng.normal(0, NOISE["w"], w.shape),
               pose=pose + rng.normal(0, NOISE["pose"], pose.shape), metadata={"control_period": 0.001})


def test_the_setpoint_program_is_shaped_and_within_the_floor(program):
    ex = program[0]
    assert ex.inputs == "wheel_speed" and ex.U is None
    np.testing.assert_allclose(ex.twist_cmd, ex.w_cmd @ E_pinv_T(P), rtol=0, atol=1e-12)
    e = ex.metadata["excitation"]
    assert e["drive"] == "speed" and e["excursion"]["traction"] < 1.0 and e["excursion"]["distance"] < e["area"]
    assert np.abs(ex.w_cmd[0]).max() == 0.0 and np.abs(ex.w_cmd[-1]).max() == 0.0      # rests at both ends
    with pytest.raises(ExcitationError, match=r"rad/s needs .* times the floor's friction"):
        setpoint_excitation(20.0, amplitude=2.0, band=(0.5, 20.0))
    with pytest.raises(ExcitationError, match=r"rad/s drives the chassis at .* m/s"):
        setpoint_excitation(20.0, amplitude=8.0)


def test_drive_gains_kp_ki_and_m_1_from_60_s_speed_logs_cover_the_truth(program):
    covered = np.zeros((SEEDS, 3), bool)
    for seed in range(SEEDS):
        res = identify_logs([_noisy(program, seed)], _spec(), segment_s=2.0)
        assert res.status == "converged"
        for j, (key, e) in enumerate(res.idf.parameters().items()):
            t = float(getattr(TRUTH, key.removeprefix("plant_params.")))
            assert e["identifiable"] and e["ci95"] is not None
            lo, hi = e["ci95"]
            covered[seed, j] = lo <= t <= hi
            assert (hi - lo) / 2 < 0.2 * t                         # an interval that says something
    # a 95 % interval misses about 1 in 20: over 3 seeds at least 2 of 3 per parameter (0.993 for a true 95 %)
    assert covered.sum(0).min() >= SEEDS - 1, covered


def test_the_fisher_errors_are_the_fits_intervals(program):
    log = _noisy(program, 0)
    se = fisher_errors([log], _spec(), TRUTH, segment_s=2.0)
    res = identify_logs([log], _spec(), segment_s=2.0)
    for key, e in res.idf.parameters().items():
        half_rel = (e["ci95"][1] - e["ci95"][0]) / 2 / e["value"]
        assert 0.5 < 1.96 * se[key.removeprefix("plant_params.")] / half_rel < 2.0


def test_a_drivers_gain_on_a_voltage_log_is_refused(program):
    ex, w, pose = program
    U = np.ones((len(ex.t), 4)) * np.sin(ex.t)[:, None]
    log = Log(ex.t, U, w=w, metadata={"control_period": 0.001})
    with pytest.raises(FitError, match="drive_kp: a motor driver's gain, and the fit logs are replayed by their volt"):
        identify_logs([log], _spec())
    flat = Log(ex.t, w_cmd=np.ones((len(ex.t), 4)), w=w, metadata={"control_period": 0.001})
    with pytest.raises(FitError, match="no excitation: the wheel-speed commands are constant"):
        identify_logs([flat], _spec())
