"""Run metrics: tracking error, settling, effort, chattering (docs/outputs.md defines each)."""
from __future__ import annotations

import numpy as np


LAST_WINDOW_S = 10.0   # [s] the paper's steady-state window: "over the last 10 s" in every table and claim


def position_error(e):
    """Position error magnitude ``|(e_x, e_y)|`` [m] of a tracking error (..., 3): the one definition behind
    every RMS, settling and response figure."""
    e = np.asarray(e)
    return np.hypot(e[..., 0], e[..., 1])


def max_xy_error(max_error_last_window) -> float:
    """The larger of the x and y entries of ``max_error_last_10s`` [m]: the accuracy figure of the README
    table and the paper's claims (the paper reads its error plots per axis)."""
    return float(max(max_error_last_window[0], max_error_last_window[1]))


def wrap_angle(a):
    """Angle error mapped to (-pi, pi]."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def tracking_error(q_ref, q):
    """``eps_p = q_d - q`` with the heading error wrapped."""
    e = np.asarray(q_ref) - np.asarray(q)
    e[..., 2] = wrap_angle(e[..., 2])
    return e


def settling_time(t, err_norm, fraction: float = 0.02, floor: float = 1e-6) -> float:
    """First time after which ``err_norm`` stays within ``fraction`` of its initial value (the 2 % criterion),
    or ``floor`` if that is larger. NaN if it never settles."""
    band = max(fraction * float(err_norm[0]), floor)
    outside = np.nonzero(err_norm > band)[0]
    if len(outside) == 0:
        return 0.0
    last = outside[-1]
    return float(t[last + 1]) if last + 1 < len(t) else float("nan")


def response_time(t, err_norm, fraction: float = 0.1) -> float:
    """First time the error falls below ``fraction`` of its initial value (rise-time analogue)."""
    idx = np.nonzero(err_norm <= fraction * float(err_norm[0]))[0]
    return float(t[idx[0]]) if len(idx) else float("nan")


def chattering_index(U, dt: float, cutoff_hz: float = 5.0) -> float:
    """RMS of the part of ``U`` above ``cutoff_hz`` (V): high-frequency content of the voltages."""
    U = np.asarray(U)
    if len(U) < 4:
        return 0.0
    spec = np.fft.rfft(U - U.mean(0), axis=0)
    freq = np.fft.rfftfreq(len(U), dt)
    spec[freq < cutoff_hz] = 0
    hf = np.fft.irfft(spec, n=len(U), axis=0)
    return float(np.sqrt(np.mean(hf**2)))


def compute_metrics(res) -> dict:
    """The ``metrics.json`` figures of a :class:`~mecanum_twin.simulate.Result`."""
    t, e = res.t, res.error
    n = len(t)
    if n == 0:
        return {}
    last = t >= (t[-1] - LAST_WINDOW_S)
    pos = position_error(e)
    dt = float(t[1] - t[0]) if n > 1 else 0.0
    return {
        "rms_error": np.sqrt(np.mean(e**2, axis=0)).tolist(),
        "max_error_last_10s": np.max(np.abs(e[last]), axis=0).tolist(),
        "rms_position_error_last_10s": float(np.sqrt(np.mean(pos[last] ** 2))),
        "settling_time_s": settling_time(t, pos),
        "response_time_s": response_time(t, pos),
        "peak_voltage_V": float(np.max(np.abs(res.U))) if len(res.U) else 0.0,
        "peak_tau": np.max(np.abs(res.tau), axis=0).tolist(),
        "control_effort_Vs": float(np.sum(np.abs(res.U)) * dt),
        "chattering_index_V": chattering_index(res.U, dt) if dt > 0 else 0.0,
        "velocity_estimation_rms": np.sqrt(np.mean((res.q_v - res.q_v_hat) ** 2, axis=0)).tolist(),
        "sim_time_s": float(t[-1]),
        "wall_time_s": res.wall_time_s,
        "realtime_factor": float(t[-1] / res.wall_time_s) if res.wall_time_s > 0 else float("inf"),
        "complete": res.complete,
        "method": res.method,
        "plant": res.plant,
    }
