"""Run metrics: tracking error, settling, effort, chattering (docs/outputs.md defines each).

They are computed as the run goes (:class:`RunningMetrics`, one compiled update per chunk of control steps for
the whole batch, :mod:`mecanum_twin.sim.metrics_kernel`), so a thousand runs never need a thousand full time series.
Each run's sums are plain running sums over its own rows in step order, the same for a run alone as for it in a
batch, and whatever the chunks.
"""
from __future__ import annotations

import functools
import importlib.metadata
import json
import math

import numpy as np

from mecanum_twin.io.files import atomic_write, user_cache
from mecanum_twin.sim import metrics_kernel as _kernel
from mecanum_twin.sim.metrics_kernel import wrap_angle, xy_error

LAST_WINDOW_S = 10.0    # [s] the paper's steady-state window: "over the last 10 s" in every table and claim
SETTLING_FRACTION = 0.02, 1e-6   # the 2 % band of the initial position error, and its floor [m]
RESPONSE_FRACTION = 0.1          # response time: error first below 10 % of its initial value
CHATTER_CUTOFF_HZ = 5.0          # chattering index: voltage content above this frequency


def position_error(e):
    """Position error magnitude ``|(e_x, e_y)|`` [m] of a tracking error (..., 3): the one definition behind
    every RMS, settling and response figure (:func:`~mecanum_twin.sim.metrics_kernel.xy_error`, which the streamed
    metrics call)."""
    e = np.asarray(e)
    return xy_error(e[..., 0], e[..., 1])


def max_xy_error(max_error_last_window) -> float:
    """The larger of the x and y entries of ``max_error_last_10s`` [m]: the accuracy figure of the README
    table and the paper's claims (the paper reads its error plots per axis)."""
    return float(max(max_error_last_window[0], max_error_last_window[1]))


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
    return chatter_design(T)[0]


@functools.cache
def chatter_design(T: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`chatter_filter`'s sections and their state at rest for a unit input: scipy's ``butter`` and
    ``sosfilt_zi``, kept in the user's cache per control period and scipy version (their bits exactly: JSON's
    floats round-trip), since importing scipy.signal takes longer than a short run. Made afresh where the cache
    cannot be read or written."""
    key = f"butter2-highpass-{CHATTER_CUTOFF_HZ!r}Hz-T{T!r}-scipy{importlib.metadata.version('scipy')}"
    path = user_cache() / "filters" / f"{key}.json"
    try:
        sos, zi = json.loads(path.read_text())
        return np.array(sos, float), np.array(zi, float)
    except (OSError, ValueError, TypeError):      # absent, unreadable or not two tables: made again below
        pass
    from scipy.signal import butter, sosfilt_zi   # noqa: PLC0415  (slow to import: only to make the cache)

    sos = np.ascontiguousarray(butter(2, CHATTER_CUTOFF_HZ, btype="highpass", fs=1.0 / T, output="sos"))
    zi = np.ascontiguousarray(sosfilt_zi(sos))
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(path, json.dumps([sos.tolist(), zi.tolist()]))
    except OSError:
        pass      # a read-only home: made again next time
    return sos, zi


def chattering_index(U, dt: float) -> float:
    """RMS [V] of the voltages ``U`` (n, 4) through :func:`chatter_filter`, started at rest at ``U[0]``:
    the high-frequency content of the control. The same filter as the streamed metric."""
    U = np.asarray(U, float)
    if len(U) < 2 or not dt > 0:
        return 0.0
    from scipy.signal import sosfilt   # noqa: PLC0415  (slow to import)

    sos, zi0 = chatter_design(dt)
    zi = zi0[:, :, None] * U[0][None, None, :]
    hf, _ = sosfilt(sos, U, axis=0, zi=zi)
    return float(np.sqrt(np.mean(hf**2)))


class RunningMetrics:
    """The ``metrics.json`` figures of B runs, accumulated chunk by chunk.

    ``update(k0, n, ref_q, ref_index, q, q_v, q_v_hat, U, tau, k_last)`` takes rows ``k0 .. k0+n-1`` of every
    run from the loop's chunk buffers, (K, B, width) each (``ref_q`` (K, G, 3) per reference group, run ``b``'s
    being group ``ref_index[b]``): the tracking error ``e`` (:func:`tracking_error` of the reference and ``q``),
    ``U``, ``tau`` and ``v_err = q_v - q_v_hat``; a run's rows after ``k_last[b]`` (it stopped) do not count.
    The last window is that of the scheduled run (``t >= duration - 10 s``); a run that stops earlier reports
    its window figures over the part of that window it reached (NaN if none). One compiled call per chunk
    (:func:`mecanum_twin.sim.metrics_kernel.update`: running sums, scipy's filter in its order), the same for
    the Python loop and the compiled loop, and for a run alone or in a batch.
    """

    def __init__(self, B: int, n_steps: int, T: float):
        self.T, self.k_window = T, window_start(n_steps, T)
        z3, z = np.zeros((B, 3)), np.zeros(B)
        self.sq_e, self.sq_v, self.n = z3.copy(), z3.copy(), z.copy()
        self.win_max, self.win_sq_pos, self.win_n = np.full((B, 3), -np.inf), z.copy(), z.copy()
        self.peak_U, self.peak_tau, self.effort = np.zeros(B), z3.copy(), z.copy()
        self.pos0 = np.full(B, np.nan)
        self.last_out, self.first_in = np.full(B, -1, np.int64), np.full(B, -1, np.int64)
        self.sos, self.zi0 = chatter_design(T)                     # zi0: the state at rest for a unit input
        self.zi = np.zeros((B, 4, len(self.sos), 2))                # per run and voltage, from k0 = 0's voltages
        self.hf_sq = z.copy()
        # the kernel's state: these arrays, updated in place
        self.state = (self.sq_e, self.sq_v, self.n, self.win_max, self.win_sq_pos, self.win_n, self.peak_U,
                      self.peak_tau, self.effort, self.pos0, self.last_out, self.first_in, self.hf_sq, self.zi)

    def update(self, k0: int, n: int, ref_q, ref_index, q, q_v, q_v_hat, U, tau, k_last) -> None:  # noqa: PLR0913
        _kernel.update(self.state, self.sos, self.zi0, ref_q, ref_index, q, q_v, q_v_hat, U, tau, k0, n,
                       k_last, self.k_window, (*SETTLING_FRACTION, RESPONSE_FRACTION))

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
