"""The structural null direction on the twin (docs/calibration.md, "What a log cannot separate"): without
currents, ``k_b`` and ``k_v`` enter the motors only through the damping ``k_a k_b / R_a + k_v``, so a fit of
``m_1, k_v, R_a, k_b`` on a twin log must report the pair as not identifiable, whatever the contacts' jitter
does to the finite-difference Jacobian's columns."""
from __future__ import annotations

import numpy as np

from mecanum_twin.io.logfile import Log
from mecanum_twin.logs.excite import excitation
from mecanum_twin.logs.replay import predict
from mecanum_twin.model.params import Params
from mecanum_twin.studies.identify import parse_fit
from mecanum_twin.studies.identify.run import identify_logs

P = Params()
TRUTH = P.replace(m_1=P.m_1 * 1.1, k_v=P.k_v * 1.3)
FIT = {"plant_params.m_1": {"lo": 4.0, "hi": 12.0},
       "plant_params.k_v": {"lo": 1e-4, "hi": 1e-2, "log": True},
       "plant_params.R_a": {"lo": 1.0, "hi": 4.0, "log": True},
       "plant_params.k_b": {"lo": 0.005, "hi": 0.04, "log": True}}


def twin_log() -> Log:
    """A 2.5 s excite program played on the twin with ``TRUTH``: wheel speeds and pose, no currents."""
    ex = excitation(seconds=2.5, dt=0.001, band=(2.0, 100.0), rest=0.2, seed=3)
    pr = predict(ex, "mujoco", TRUTH)
    return Log(ex.t, ex.U, w=pr.w[0], pose=pr.pose[0], metadata={"control_period": 0.001})


def test_the_damping_pair_is_flagged_on_the_twin():
    log = twin_log()
    # the null direction is exact: k_b up 45 %, k_v down to keep the damping, the same prediction
    k_b = TRUTH.k_b * 1.45
    up = TRUTH.replace(k_b=k_b, k_v=TRUTH.k_v - TRUTH.k_a * (k_b - TRUTH.k_b) / TRUTH.R_a)
    assert up.k_v > 0 and abs(up.motor_damping / TRUTH.motor_damping - 1) < 1e-12
    a, b = predict(log, "mujoco", TRUTH), predict(log, "mujoco", up)
    assert np.allclose(a.w, b.w, rtol=0, atol=1e-9)
    res = identify_logs([log], parse_fit({"plant": "mujoco", "fit": FIT}), segment_s=0.5)
    par = res.idf.parameters()
    flagged = [k for k in ("plant_params.k_b", "plant_params.k_v") if par[k]["identifiable"] is False]
    assert flagged, {k: (v["identifiable"], v["reason"]) for k, v in par.items()}
    assert any("k_b" in par[k]["reason"] and "k_v" in par[k]["reason"] for k in flagged)
    assert par["plant_params.m_1"]["identifiable"] is True
