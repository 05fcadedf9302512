"""Run metrics: tracking error, settling, effort, chattering (docs/outputs.md defines each).

They are computed as the run goes (:class:`RunningMetrics`, one update per chunk of control steps for the
whole batch), so a thousand runs never need a thousand full time series. Chunks are laid out (B, axes, K):
every reduction runs along the last, contiguous axis, the same way for a run alone as for it in a batch.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.signal import butter, sosfilt, sosfilt_zi

LAST_WINDOW_S = 10.0    # [s] the paper's steady-state window: "over the last 10 s" in every table and claim
SETTLING_FRACTION = 0.02, 1e-6   # the 2 % band of the initial position error, and its floor [m]
RESPONSE_FRACTION = 0.1          # response time: error first below 10 % of its initial value
CHATTER_CUTOFF_HZ = 5.0          # chattering index: voltage content above this frequency


def position_error(e):
    """Position error magnitude ``|(e_x, e_y)|`` [m] of a tracking error (..., 3): the one definition behind
    every RMS, settling and response figure (the streamed metrics compute the same hypot)."""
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
    """``eps_p = q_d - q`` (..., 3) with the heading error wrapped."""
    e = np.asarray(q_ref, float) - np.asarray(q, float)
    e[..., 2] = wrap_angle(e[..., 2])
    return e


def window_start(n_steps: int, T: float) -> int:
    """First control step of the last-:data:`LAST_WINDOW_S` window of a run of ``n_steps`` periods: the rows
    with ``t >= t_end - 10 s``."""
    t = np.arange(n_steps + 1) * T
    return int(np.searchsorted(t, t[-1] - LAST_WINDOW_S, side="left"))


def chatter_filter(T: float):
    """The chattering index's high-pass: 2nd-order Butterworth at :data:`CHATTER_CUTOFF_HZ` (second-order
    sections), causal, so it runs chunk by chunk with its state carried over."""
    return butter(2, CHATTER_CUTOFF_HZ, btype="highpass", fs=1.0 / T, output="sos")


def chattering_index(U, dt: float) -> float:
    """RMS [V] of the voltages ``U`` (n, 4) through :func:`chatter_filter`, started at rest at ``U[0]``:
    the high-frequency content of the control. The same filter as the streamed metric."""
    U = np.asarray(U, float)
    if len(U) < 2 or not dt > 0:
        return 0.0
    sos = chatter_filter(dt)
    zi = sosfilt_zi(sos)[:, :, None] * U[0][None, None, :]
    hf, _ = sosfilt(sos, U, axis=0, zi=zi)
    return float(np.sqrt(np.mean(hf**2)))


def _prefix_sums(x: np.ndarray, m: np.ndarray, flat: bool = False) -> np.ndarray:
    """Per run i, the sum of ``x[i]`` over its first ``m[i]`` rows (last axis; ``flat``: the last two axes
    flattened, as ``x[i, :, :m].reshape(-1)``). ``x`` is zero past ``m``; a run that stopped mid-chunk is summed
    over its own rows only, because numpy's pairwise summation groups terms by their count: zero padding would
    change the last bits, and the run must give the numbers it gives alone."""
    B, K = len(x), x.shape[-1]
    out = (x.reshape(B, -1) if flat else x).sum(-1)
    for i in np.nonzero(m < K)[0]:
        xi = x[i, ..., :m[i]]
        out[i] = (xi.reshape(-1) if flat else xi).sum(-1)
    return out


class RunningMetrics:
    """The ``metrics.json`` figures of B runs, accumulated chunk by chunk.

    ``update(k0, chunk, valid)`` takes rows ``k0 .. k0+K-1`` of every run as (B, axes, K) arrays (``e``
    tracking error, ``U``, ``tau``, ``v_err`` = q_v - q_v_hat) and ``valid`` (B, K), False for rows after a
    run stopped. The last window is that of the scheduled run (``t >= duration - 10 s``); a run that stops
    earlier reports its window figures over the part of that window it reached (NaN if none).
    """

    def __init__(self, B: int, n_steps: int, T: float):
        self.T, self.k_window = T, window_start(n_steps, T)
        z3, z = np.zeros((B, 3)), np.zeros(B)
        self.sq_e, self.sq_v, self.n = z3.copy(), z3.copy(), z.copy()
        self.win_max, self.win_sq_pos, self.win_n = np.full((B, 3), -np.inf), z.copy(), z.copy()
        self.peak_U, self.peak_tau, self.effort = np.zeros(B), z3.copy(), z.copy()
        self.pos0 = np.full(B, np.nan)
        self.last_out, self.first_in = np.full(B, -1), np.full(B, -1)
        self.sos = chatter_filter(T)
        self.zi = None
        self.hf_sq = z.copy()

    def update(self, k0: int, e, U, tau, v_err, valid) -> None:
        K = e.shape[-1]
        B = len(e)
        ks = k0 + np.arange(K)
        pos = np.hypot(e[:, 0], e[:, 1])                     # (B, K)
        if k0 == 0:
            self.pos0 = pos[:, 0].copy()
            self.zi = sosfilt_zi(self.sos)[:, None, None, :] * U[None, :, :, 0, None]
        everywhere = bool(valid.all())
        m = valid.sum(-1)                                     # valid rows are a prefix of each run's chunk
        def masked(x, fill=0.0):                              # rows after a run stopped do not count
            return x if everywhere else np.where(valid[:, None, :] if x.ndim == 3 else valid, x, fill)
        def sums(x, flat=False):                              # x masked; see _prefix_sums
            return _prefix_sums(x, m, flat) if not everywhere else (x.reshape(B, -1) if flat else x).sum(-1)
        self.sq_e += sums(masked(e * e))
        self.sq_v += sums(masked(v_err * v_err))
        self.n += valid.sum(-1)
        if ks[-1] >= self.k_window:
            in_win = valid & (ks >= self.k_window)
            self.win_max = np.maximum(self.win_max, np.where(in_win[:, None, :], np.abs(e), -np.inf).max(-1))
            self.win_sq_pos += sums(np.where(in_win, pos * pos, 0.0))
            self.win_n += in_win.sum(-1)
        absU = masked(np.abs(U))
        self.peak_U = np.maximum(self.peak_U, absU.reshape(B, -1).max(-1))
        self.peak_tau = np.maximum(self.peak_tau, masked(np.abs(tau)).max(-1))
        self.effort += sums(absU, flat=True)
        band = np.maximum(SETTLING_FRACTION[0] * self.pos0, SETTLING_FRACTION[1])
        out = masked(pos > band[:, None], False)
        has = out.any(-1)
        self.last_out = np.where(has, k0 + K - 1 - np.argmax(out[:, ::-1], -1), self.last_out)
        waiting = self.first_in < 0
        if waiting.any():
            inside = masked(pos <= RESPONSE_FRACTION * self.pos0[:, None], False)
            new = waiting & inside.any(-1)
            self.first_in = np.where(new, k0 + np.argmax(inside, -1), self.first_in)
        hf, self.zi = sosfilt(self.sos, U, axis=-1, zi=self.zi)
        self.hf_sq += sums(masked(hf * hf), flat=True)

    def result(self, i: int, k_last: int, complete: bool, wall: float, method: str, plant: str) -> dict:
        """Run i's figures, its last row being ``k_last``."""
        n, T = self.n[i], self.T
        if n == 0:
            return {}
        t_end = k_last * T
        settle = (0.0 if self.last_out[i] < 0 else
                  (self.last_out[i] + 1) * T if self.last_out[i] < k_last else math.nan)
        has_win = self.win_n[i] > 0
        return {
            "rms_error": np.sqrt(self.sq_e[i] / n).tolist(),
            "max_error_last_10s": (self.win_max[i] if has_win else np.full(3, np.nan)).tolist(),
            "rms_position_error_last_10s": float(np.sqrt(self.win_sq_pos[i] / self.win_n[i])) if has_win else math.nan,
            "settling_time_s": float(settle),
            "response_time_s": float(self.first_in[i] * T) if self.first_in[i] >= 0 else math.nan,
            "peak_voltage_V": float(self.peak_U[i]),
            "peak_tau": self.peak_tau[i].tolist(),
            "control_effort_Vs": float(self.effort[i] * T),
            "chattering_index_V": float(np.sqrt(self.hf_sq[i] / (4 * n))) if n > 1 else 0.0,
            "velocity_estimation_rms": np.sqrt(self.sq_v[i] / n).tolist(),
            "sim_time_s": float(t_end),
            "wall_time_s": wall,
            "realtime_factor": float(t_end / wall) if wall > 0 else float("inf"),
            "complete": complete,
            "method": method,
            "plant": plant,
        }
