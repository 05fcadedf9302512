"""``identify`` on a speed-commanded log beside the voltage one (``python -m benchmarks speed identify``'s
``speed`` part, and the data of the studies ``identify_speed_coverage`` and ``identify_speed_fisher``).

The data: ``excite --drive speed``'s default setpoint program (multisines 0.5-10 Hz in (v_x, v_y, omega) through
E, as wheel-speed setpoints) played through the motor drivers on the ideal model with hidden values
(:data:`TRUTH`: drive_kp +15 %, drive_ki -10 %, m_1 +10 %), wheel speeds and pose logged with white noise
(:data:`NOISE`, the levels given in ``[signals]``); drive_kp, drive_ki and m_1 fitted over 2 s pieces.
"""
from __future__ import annotations

import numpy as np

from mecanum_twin.io.logfile import Log
from mecanum_twin.logs.excite import setpoint_excitation
from mecanum_twin.logs.replay import predict
from mecanum_twin.model.params import Params
from mecanum_twin.studies.identify import parse_fit

P = Params()
TRUTH = P.replace(drive_kp=P.drive_kp * 1.15, drive_ki=P.drive_ki * 0.9, m_1=P.m_1 * 1.1)
FIT = {"plant_params.drive_kp": {"lo": 0.5, "hi": 5.0, "log": True},
       "plant_params.drive_ki": {"lo": 100.0, "hi": 5000.0, "log": True},
       "plant_params.m_1": {"lo": 4.0, "hi": 12.0}}
MOTOR_FIT = {"plant_params.k_a": {"lo": 0.005, "hi": 0.03, "log": True},
             "plant_params.k_v": {"lo": 1e-4, "hi": 1e-2, "log": True}}
NOISE = {"w": 0.05, "pose": 1e-4}      # rad/s, m and rad


def spec(fit: dict = FIT):
    return parse_fit({"plant": "ideal", "fit": fit, "signals": {k: {"noise": v} for k, v in NOISE.items()}})


def data(seconds: float = 60.0, truth: Params = TRUTH, **excite):
    """The setpoint program and what the ideal model with ``truth`` does with it: (program, w, pose)."""
    ex = setpoint_excitation(seconds, **excite)
    pr = predict(ex, "ideal", truth)
    return ex, pr.w[0], pr.pose[0]


def noisy(ex, w, pose, seed: int, noise: dict = NOISE) -> Log:
    rng = np.random.default_rng(seed)
    return Log(ex.t, w_cmd=ex.w_cmd, w=w + rng.normal(0, noise["w"], w.shape),
               pose=pose + rng.normal(0, noise["pose"], pose.shape), metadata={"control_period": float(ex.t[1])})


def truth_of(key: str, truth: Params = TRUTH) -> float:
    return float(getattr(truth, key.removeprefix("plant_params.")))
