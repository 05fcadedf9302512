"""The streamed run metrics of :class:`mecanum_twin.sim.metrics.RunningMetrics`, one compiled call per chunk for the
whole batch, reading the loop's chunk buffers in their (K, B, width) layout (no transposes).

The figures must be the bits numpy gave them (every published number stays), so the arithmetic is numpy's
and scipy's, in their order:

* a sum is numpy's pairwise summation of a contiguous row (:func:`pairwise_sum`), started from 0.0 (numpy's
  ``add.reduce`` starts from the identity); each run's terms are gathered into a contiguous row first, in the
  order numpy summed them: per axis the run's rows ``0 .. m-1`` (``m`` its valid rows in the chunk); a flat
  sum over the four voltages the rows of voltage 0, then 1, 2, 3 (``x[i, :, :m].reshape(-1)``);
* the chattering filter is scipy's ``sosfilt`` (direct form II transposed, section by section:
  :func:`sosfilt4`), its state carried from chunk to chunk;
* maxima propagate NaN, as ``np.maximum`` and ``max`` do.
"""
from __future__ import annotations

import numpy as np

from mecanum_twin.compiled import jit, jitable

_BLOCK = 128    # numpy's PW_BLOCKSIZE: below it, eight accumulators; above, split in two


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


@jit(inline="always")
def _block_sum(a, lo, n):
    """numpy's pairwise sum of a run of ``n <= 128`` terms ``a[lo:lo+n]``: ``n < 8`` a plain loop from 0.0;
    else eight accumulators over the blocks of eight, combined ``((r0+r1)+(r2+r3))+((r4+r5)+(r6+r7))``, then
    the rest added in order. (Over a view with range indices: numba then drops its negative-index checks, twice
    as fast as offsets into ``a``.)"""
    x = a[lo:lo + n]
    if n < 8:
        res = 0.0
        for i in range(n):
            res += x[i]
        return res
    r0, r1, r2, r3, r4, r5, r6, r7 = x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7]
    n8 = n - n % 8
    for i in range(8, n8, 8):
        r0 += x[i]
        r1 += x[i + 1]
        r2 += x[i + 2]
        r3 += x[i + 3]
        r4 += x[i + 4]
        r5 += x[i + 5]
        r6 += x[i + 6]
        r7 += x[i + 7]
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    for i in range(n8, n):
        res += x[i]
    return res


@jit
def pairwise_stacks():
    """The work arrays of :func:`pairwise_sum` (its walk's stacks: 64 levels of halving, any length), allocated
    by the caller once for many sums."""
    return np.empty((3 * 64, 2), np.int64), np.empty(64)


@jit(inline="always")
def pairwise_sum(a, lo, n, tasks, sums):
    """numpy's pairwise sum of ``a[lo:lo+n]`` (numpy/_core/src/umath/loops_utils.h.src, ``pairwise_sum``): a
    run of at most 128 terms is :func:`_block_sum`; a longer one is split at ``n/2`` rounded down to a multiple
    of 8, the halves summed so and added. Walked with explicit stacks (``tasks``, ``sums``:
    :func:`pairwise_stacks`): numba's cache loads a recursive function broken (a segmentation fault in the next
    process)."""
    if n <= _BLOCK:
        return _block_sum(a, lo, n)
    tasks[0, 0], tasks[0, 1] = lo, n            # (first, count); count -1: add the last two sums
    t, v = 1, 0
    while t > 0:
        t -= 1
        lo_, n_ = tasks[t, 0], tasks[t, 1]
        if n_ < 0:
            v -= 1
            sums[v - 1] = sums[v - 1] + sums[v]
        elif n_ <= _BLOCK:
            sums[v] = _block_sum(a, lo_, n_)
            v += 1
        else:
            n2 = n_ // 2
            n2 -= n2 % 8
            tasks[t, 1] = -1                                      # after both halves: left + right
            tasks[t + 1, 0], tasks[t + 1, 1] = lo_ + n2, n_ - n2  # then the right half
            tasks[t + 2, 0], tasks[t + 2, 1] = lo_, n2            # the left half first
            t += 3
    return sums[0]


@jit(inline="always")
def numpy_sum(a, lo, n, tasks, sums):
    """``a[lo:lo+n].sum()`` as numpy computes it for a contiguous row: 0.0 (add's identity) plus the pairwise
    sum."""
    return 0.0 + pairwise_sum(a, lo, n, tasks, sums)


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
    # each run's terms, in numpy's order: axis a's rows at a*n .. a*n+m-1; the voltages flat, a*m .. a*m+m-1
    e2, v2, u1, h2, w2 = np.empty(3 * n), np.empty(3 * n), np.empty(4 * n), np.empty(4 * n), np.empty(n)
    tasks, sums = pairwise_stacks()
    in_reach = k0 + n - 1 >= k_window             # the chunk reaches the last window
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
        for j in range(m):
            e0, e1 = ref_q[j, g, 0] - q[j, b, 0], ref_q[j, g, 1] - q[j, b, 1]
            e_t = wrap_angle(ref_q[j, g, 2] - q[j, b, 2])
            pos = xy_error(e0, e1)
            e2[j], e2[n + j], e2[2 * n + j] = e0 * e0, e1 * e1, e_t * e_t
            for a in range(3):
                d = q_v[j, b, a] - q_v_hat[j, b, a]
                v2[a * n + j] = d * d
            pt0, pt1, pt2 = _max(pt0, abs(tau[j, b, 0])), _max(pt1, abs(tau[j, b, 1])), _max(pt2, abs(tau[j, b, 2]))
            k = k0 + j
            if k >= k_window:
                n_win += 1
                w2[j] = pos * pos
                wm0, wm1, wm2 = _max(wm0, abs(e0)), _max(wm1, abs(e1)), _max(wm2, abs(e_t))
            else:
                w2[j] = 0.0
            for a in range(4):
                u = U[j, b, a]
                u1[a * m + j] = abs(u)
                pU = _max(pU, abs(u))
                h2[a * m + j] = u
            if pos > band:
                out_last = k
            if waiting and pos <= near:
                in_first = k
                waiting = False
        last_out[b], first_in[b] = out_last, in_first
        peak_U[b], peak_tau[b, 0], peak_tau[b, 1], peak_tau[b, 2] = pU, pt0, pt1, pt2
        win_max[b, 0], win_max[b, 1], win_max[b, 2] = wm0, wm1, wm2
        sosfilt4(sos, zi, b, h2, m)                   # the voltages' high-frequency part, then squared
        for t in range(4 * m):
            h2[t] *= h2[t]
        for a in range(3):
            sq_e[b, a] += numpy_sum(e2, a * n, m, tasks, sums)
            sq_v[b, a] += numpy_sum(v2, a * n, m, tasks, sums)
        count[b] += m
        if in_reach:
            win_sq_pos[b] += numpy_sum(w2, 0, m, tasks, sums)
            win_n[b] += n_win
        effort[b] += numpy_sum(u1, 0, 4 * m, tasks, sums)
        hf_sq[b] += numpy_sum(h2, 0, 4 * m, tasks, sums)

