"""The streamed run metrics of :class:`mecanum_twin.sim.metrics.RunningMetrics`, one compiled call per chunk for the
whole batch, reading the loop's chunk buffers in their (K, B, width) layout (no transposes).

The arithmetic of each figure, per run (a run alone and in a batch give the same bits):

* a sum is a plain running sum over the run's rows in step order, carried from chunk to chunk (so it does
  not depend on where the chunks end); over the four voltages, each row's voltages 0, 1, 2, 3 in turn;
* the chattering filter is scipy's ``sosfilt`` (direct form II transposed, section by section:
  :func:`sosfilt4`), its state carried from chunk to chunk;
* maxima propagate NaN, as ``np.maximum`` and ``max`` do.

The metrics feed nothing back into a run, so their sums need not be numpy's pairwise ones (their order moves
a figure's last bits only).
"""
from __future__ import annotations

import numpy as np

from mecanum_twin.compiled import jit, jitable


@jitable
def wrap_angle(a):
    """Angle error mapped to (-pi, pi] (numpy's and Python's float ``%``: the C library's fmod, then the sign
    of the divisor)."""
    return (a + np.pi) % (2 * np.pi) - np.pi


@jitable
def xy_error(e_x, e_y):
    """Position error magnitude ``|(e_x, e_y)|`` [m] (the C library's hypot, in numpy and compiled): the one
    definition behind every RMS, settling and response figure."""
    return np.hypot(e_x, e_y)


@jit
def sos_section(c, x, z0, z1):
    """One sample ``x`` through one second-order section ``c = (b0, b1, b2, a1, a2)`` with state ``(z0, z1)``:
    ``(y, z0, z1)`` after it. scipy's ``_sosfilt`` in its order of operations (direct form II transposed,
    ``a0 = 1``)."""
    y = c[0] * x + z0
    return y, c[1] * x - c[3] * y + z1, c[2] * x - c[4] * y


@jit
def sosfilt4(sos, zi, b, x, m):
    """scipy's ``sosfilt`` of run ``b``'s four voltages ``x[a*m : a*m+m]`` (a = 0..3), in place, with their
    states ``zi[b, a]`` (sections, 2) carried. Section by section over the whole chunk (a section's output at a
    sample depends only on its input and its own state: the numbers of scipy's sample-by-sample loop), the four
    voltages interleaved so their chains of dependent operations overlap."""
    for s in range(sos.shape[0]):
        c = (sos[s, 0], sos[s, 1], sos[s, 2], sos[s, 4], sos[s, 5])
        z00, z01, z10, z11 = zi[b, 0, s, 0], zi[b, 0, s, 1], zi[b, 1, s, 0], zi[b, 1, s, 1]
        z20, z21, z30, z31 = zi[b, 2, s, 0], zi[b, 2, s, 1], zi[b, 3, s, 0], zi[b, 3, s, 1]
        for j in range(m):
            x[j], z00, z01 = sos_section(c, x[j], z00, z01)
            x[m + j], z10, z11 = sos_section(c, x[m + j], z10, z11)
            x[2 * m + j], z20, z21 = sos_section(c, x[2 * m + j], z20, z21)
            x[3 * m + j], z30, z31 = sos_section(c, x[3 * m + j], z30, z31)
        zi[b, 0, s, 0], zi[b, 0, s, 1], zi[b, 1, s, 0], zi[b, 1, s, 1] = z00, z01, z10, z11
        zi[b, 2, s, 0], zi[b, 2, s, 1], zi[b, 3, s, 0], zi[b, 3, s, 1] = z20, z21, z30, z31


@jit
def _max(m, x):
    """``np.maximum(m, x)`` for the running maxima: NaN in either stays NaN."""
    return x if (x > m or x != x) else m


@jit
def update(state, sos, zi0, ref_q, ref_index, q, q_v, q_v_hat, U, tau, k0, n, k_last, k_window, fractions):
    """Rows ``0 .. n-1`` of the chunk starting at step ``k0`` into the metrics' ``state`` (updated in place).

    ``state = (sq_e, sq_v (B, 3), n (B,), win_max (B, 3), win_sq_pos, win_n, peak_U (B,), peak_tau (B, 3),
    effort, pos0 (B,), last_out, first_in (B,) int64, hf_sq (B,), zi (B, 4, sections, 2))`` (the attributes of
    :class:`~mecanum_twin.sim.metrics.RunningMetrics`); ``ref_q`` (K, G, 3) the reference's pose of the run groups
    and ``ref_index`` (B,) int64 each run's group; ``q``, ``q_v``, ``q_v_hat``, ``tau`` (K, B, 3), ``U``
    (K, B, 4) the chunk buffers; run ``b``'s valid rows are those with ``k0 + j <= k_last[b]``. ``zi0`` (sections,
    2): the filter's state at rest for a unit input (``sosfilt_zi``), scaled by a run's first voltages at
    ``k0 = 0``. ``k_window``: the last window's first step; ``fractions``: the settling band's fraction of the
    initial position error and its floor, the response time's fraction (the constants of
    :mod:`mecanum_twin.sim.metrics`)."""
    sq_e, sq_v, count, win_max, win_sq_pos, win_n, peak_U, peak_tau, effort, pos0, last_out, first_in, hf_sq, \
        zi = state
    B = q.shape[1]
    settle, settle_floor, response = fractions
    h = np.empty(4 * n)                           # a run's voltages, voltage a at a*m .. a*m+m-1, then filtered
    for b in range(B):
        g = ref_index[b]
        if k0 == 0:
            for a in range(4):
                for s in range(zi0.shape[0]):
                    for c in range(2):
                        zi[b, a, s, c] = zi0[s, c] * U[0, b, a]
            pos0[b] = xy_error(ref_q[0, g, 0] - q[0, b, 0], ref_q[0, g, 1] - q[0, b, 1])
        m = min(max(k_last[b] + 1 - k0, 0), n)
        band = _max(settle_floor, settle * pos0[b])   # np.maximum(fraction * pos0, floor)
        near = response * pos0[b]
        waiting = first_in[b] < 0
        # the running figures in locals over the rows (stores to the state arrays would chain the rows)
        n_win, out_last, in_first = 0, last_out[b], first_in[b]
        pU, pt0, pt1, pt2 = peak_U[b], peak_tau[b, 0], peak_tau[b, 1], peak_tau[b, 2]
        wm0, wm1, wm2 = win_max[b, 0], win_max[b, 1], win_max[b, 2]
        se0, se1, se2, sv0, sv1, sv2 = sq_e[b, 0], sq_e[b, 1], sq_e[b, 2], sq_v[b, 0], sq_v[b, 1], sq_v[b, 2]
        w_sq, eff = win_sq_pos[b], effort[b]
        for j in range(m):
            e0, e1 = ref_q[j, g, 0] - q[j, b, 0], ref_q[j, g, 1] - q[j, b, 1]
            e_t = wrap_angle(ref_q[j, g, 2] - q[j, b, 2])
            pos = xy_error(e0, e1)
            se0, se1, se2 = se0 + e0 * e0, se1 + e1 * e1, se2 + e_t * e_t
            d0, d1 = q_v[j, b, 0] - q_v_hat[j, b, 0], q_v[j, b, 1] - q_v_hat[j, b, 1]
            d2 = q_v[j, b, 2] - q_v_hat[j, b, 2]
            sv0, sv1, sv2 = sv0 + d0 * d0, sv1 + d1 * d1, sv2 + d2 * d2
            pt0, pt1, pt2 = _max(pt0, abs(tau[j, b, 0])), _max(pt1, abs(tau[j, b, 1])), _max(pt2, abs(tau[j, b, 2]))
            k = k0 + j
            if k >= k_window:
                n_win += 1
                w_sq += pos * pos
                wm0, wm1, wm2 = _max(wm0, abs(e0)), _max(wm1, abs(e1)), _max(wm2, abs(e_t))
            for a in range(4):
                u = U[j, b, a]
                eff += abs(u)
                pU = _max(pU, abs(u))
                h[a * m + j] = u
            if pos > band:
                out_last = k
            if waiting and pos <= near:
                in_first = k
                waiting = False
        last_out[b], first_in[b] = out_last, in_first
        peak_U[b], peak_tau[b, 0], peak_tau[b, 1], peak_tau[b, 2] = pU, pt0, pt1, pt2
        win_max[b, 0], win_max[b, 1], win_max[b, 2] = wm0, wm1, wm2
        sq_e[b, 0], sq_e[b, 1], sq_e[b, 2], sq_v[b, 0], sq_v[b, 1], sq_v[b, 2] = se0, se1, se2, sv0, sv1, sv2
        count[b] += m
        win_sq_pos[b], win_n[b], effort[b] = w_sq, win_n[b] + n_win, eff
        sosfilt4(sos, zi, b, h, m)                    # the voltages' high-frequency part
        hf = hf_sq[b]
        for j in range(m):
            for a in range(4):
                hf += h[a * m + j] * h[a * m + j]
        hf_sq[b] = hf
