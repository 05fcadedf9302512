"""The streamed metrics' kernel (mecanum_twin/sim/metrics_kernel.py) against numpy and scipy: scipy's sosfilt bit
for bit, a chunk's metrics, with runs stopping mid-chunk, equal to running sums and numpy's maxima over each
run's own rows, and the figures the same wherever the chunks end."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import sosfilt, sosfilt_zi

from mecanum_twin.sim import metrics_kernel as km
from mecanum_twin.sim.metrics import RESPONSE_FRACTION, SETTLING_FRACTION, RunningMetrics, chatter_filter, tracking_error

RNG = np.random.default_rng(19)


def _terms(n):
    """Terms of mixed signs and magnitudes (2**-40 .. 2**40): any other grouping of their sum changes its bits."""
    return RNG.standard_normal(n) * np.exp2(RNG.integers(-40, 40, n))


def _bits(x):
    return np.asarray(x, float).view(np.int64)


def _running(start, terms):
    """``start + terms[0] + terms[1] + ...`` added in that order (numpy's accumulate adds one term at a time)."""
    return np.add.accumulate(np.concatenate([np.atleast_1d(start), np.ravel(terms)]))[-1]


def test_a_running_sum_is_not_numpys_pairwise_sum():
    """The sums below are told apart from numpy's own: the tests of the kernel's sums can fail."""
    rows = [_terms(1000) for _ in range(20)]
    assert not np.array_equal(_bits([_running(0.0, r) for r in rows]), _bits([r.sum() for r in rows]))


def test_the_kernels_filter_is_scipys_sosfilt():
    sos = chatter_filter(1e-3)
    U = RNG.standard_normal((3, 4, 257)) * 10.0
    zi = sosfilt_zi(sos)[None, None] * U[:, :, :1, None]              # (runs, voltages, sections, 2)
    want, zf = sosfilt(sos, U, axis=-1, zi=np.moveaxis(zi, 2, 0).copy())
    for b in range(3):
        x = U[b].reshape(-1).copy()
        km.sosfilt4(sos, zi, b, x, 257)
        assert np.array_equal(_bits(x.reshape(4, 257)), _bits(want[b]))
    assert np.array_equal(_bits(np.moveaxis(zi, 2, 0)), _bits(zf))


def _chunks(B, K, n_chunks):
    """Chunk buffers (K, B, width) of B runs on one reference path (its (K, 1, 3) column)."""
    def buf(w, scale, runs=B):
        return [RNG.standard_normal((K, runs, w)) * scale for _ in range(n_chunks)]
    ref, q = buf(3, 0.05, 1), buf(3, 0.05)
    for c in q:
        c[..., 2] *= 100.0                                   # headings that wrap
    return ref, q, buf(3, 1.0), buf(3, 1.0), buf(4, 12.0), buf(3, 40.0)


def _expected(chunks, K, k_last, k_window, T):
    """Run by run, running sums over the run's own rows in step order (the voltages of a row in turn), numpy's
    maxima, and scipy's sosfilt with its state carried: the metrics' definitions written plainly."""
    ref, q, q_v, q_v_hat, U, tau = chunks
    sos = chatter_filter(T)
    out = []
    for b in range(len(k_last)):
        f = dict(sq_e=np.zeros(3), sq_v=np.zeros(3), n=0.0, win_max=np.full(3, -np.inf), win_sq_pos=0.0, win_n=0.0,
                 peak_U=0.0, peak_tau=np.zeros(3), effort=0.0, hf_sq=0.0, last_out=-1, first_in=-1)
        zi = None
        for c in range(len(q)):
            k0 = c * K
            m = int(np.clip(k_last[b] + 1 - k0, 0, K))
            e = np.ascontiguousarray(tracking_error(ref[c][:, 0], q[c][:, b]).T)      # (3, K)
            pos = np.hypot(e[0], e[1])
            u = np.ascontiguousarray(U[c][:, b].T)
            if c == 0:
                f["pos0"] = pos[0]
                zi = sosfilt_zi(sos)[:, None, :] * u[None, :, 0, None]
            hf, zi = sosfilt(sos, u, axis=-1, zi=zi)
            v = np.ascontiguousarray((q_v[c][:, b] - q_v_hat[c][:, b]).T)
            e, pos, u, hf, v = e[:, :m], pos[:m], u[:, :m], hf[:, :m], v[:, :m]
            ks = k0 + np.arange(m)
            f["sq_e"] = np.array([_running(f["sq_e"][a], e[a] * e[a]) for a in range(3)])
            f["sq_v"] = np.array([_running(f["sq_v"][a], v[a] * v[a]) for a in range(3)])
            f["n"] += m
            if k0 + K - 1 >= k_window:
                win = ks >= k_window
                if win.any():
                    f["win_max"] = np.maximum(f["win_max"], np.abs(e[:, win]).max(-1))
                f["win_sq_pos"] = _running(f["win_sq_pos"], (pos * pos)[win])
                f["win_n"] += win.sum()
            if m:
                f["peak_U"] = max(f["peak_U"], np.abs(u).max())
                f["peak_tau"] = np.maximum(f["peak_tau"], np.abs(np.ascontiguousarray(tau[c][:m, b].T)).max(-1))
            f["effort"] = _running(f["effort"], np.abs(u).T)                  # row by row, voltages 0..3
            f["hf_sq"] = _running(f["hf_sq"], (hf * hf).T)
            band = max(SETTLING_FRACTION[0] * f["pos0"], SETTLING_FRACTION[1])
            out_k = ks[pos > band]
            f["last_out"] = int(out_k[-1]) if len(out_k) else f["last_out"]
            in_k = ks[pos <= RESPONSE_FRACTION * f["pos0"]]
            if f["first_in"] < 0 and len(in_k):
                f["first_in"] = int(in_k[0])
        out.append(f)
    return out


def test_a_chunks_metrics_are_running_sums_over_each_runs_own_rows():
    """Five runs over three 100-row chunks, the last window starting in the second: one complete, one stopping
    mid-chunk (row 37 of the second), one at the first row of a chunk, one at the last row of the first, one
    stopping in the first row of all."""
    B, K, T = 5, 100, 1e-3
    k_last = np.array([299, 137, 200, 99, 0], np.int64)
    chunks = _chunks(B, K, 3)
    ref, q, q_v, q_v_hat, U, tau = chunks
    for c in range(3):           # run 1 near the path after its first row: a response and a settling time
        q[c][:, 1, :2] = ref[c][:, 0, :2] + 1e-4 * RNG.standard_normal((K, 2))
    q[0][0, 1, :2] += 0.05
    met = RunningMetrics(B, 3 * K - 1, T)
    met.k_window = 150
    for c in range(3):
        met.update(c * K, K, ref[c], np.zeros(B, np.int64), q[c], q_v[c], q_v_hat[c], U[c], tau[c], k_last)
    want = _expected(chunks, K, k_last, met.k_window, T)
    assert want[1]["first_in"] == 1 and want[1]["last_out"] == 0 and want[0]["win_n"] == 150
    assert want[1]["win_n"] == 0 and want[4]["n"] == 1
    for b, f in enumerate(want):
        for key, v in f.items():
            got = getattr(met, key)[b]
            assert np.array_equal(np.asarray(got, float).view(np.int64), np.asarray(v, float).view(np.int64)), \
                (b, key, got, v)


def test_a_run_stopped_mid_chunk_gives_the_numbers_it_gives_alone():
    """A run stopping at row 37 of a chunk, in a batch, and alone with only its rows: the same bits."""
    B, K, T = 3, 100, 1e-3
    chunks = _chunks(B, K, 2)
    k_last = np.array([199, 137, 199], np.int64)
    batch, alone = RunningMetrics(B, 199, T), RunningMetrics(1, 199, T)
    for c in range(2):
        ref, q, q_v, q_v_hat, U, tau = (x[c] for x in chunks)
        batch.update(c * K, K, ref, np.zeros(B, np.int64), q, q_v, q_v_hat, U, tau, k_last)
        n = 100 if c == 0 else 38
        own = (np.ascontiguousarray(x[:, 1:2]) for x in (q, q_v, q_v_hat, U, tau))
        alone.update(c * K, n, ref, np.zeros(1, np.int64), *own, np.array([10**6]))
    for a, b in zip(batch.state, alone.state):
        assert np.array_equal(np.asarray(a[1], float).view(np.int64), np.asarray(b[0], float).view(np.int64))
    assert batch.result(1, 137, False, 1.0, "m", "ideal") == alone.result(0, 137, False, 1.0, "m", "ideal")


def test_the_figures_do_not_depend_on_where_the_chunks_end():
    """Three runs' 300 rows as three chunks of 100 and as chunks of 1, 7, 129 and 163 rows: the same bits (a sum
    per chunk, numpy's or a plain one, added to the total would give others)."""
    B, K, T = 3, 100, 1e-3
    chunks = [np.concatenate(x, 0) for x in _chunks(B, K, 3)]             # (300, B, width) each
    k_last = np.array([299, 137, 250], np.int64)
    figures = []
    for cuts in ([0, 100, 200, 300], [0, 1, 8, 137, 300]):
        met = RunningMetrics(B, 299, T)
        met.k_window = 150
        for k0, k1 in zip(cuts, cuts[1:]):
            ref, q, q_v, q_v_hat, U, tau = (np.ascontiguousarray(x[k0:k1]) for x in chunks)
            met.update(k0, k1 - k0, ref, np.zeros(B, np.int64), q, q_v, q_v_hat, U, tau, k_last)
        figures.append([np.asarray(x, float).copy() for x in met.state])
    for a, b in zip(*figures):
        assert np.array_equal(a.view(np.int64), b.view(np.int64))


def test_the_chatter_filter_is_scipys_design_and_kept_in_the_user_cache(tmp_path):
    """The high-pass sections and their rest state are scipy's bits, made once and then read from the user's cache
    by a later process, which then never imports scipy.signal (a short run would spend most of its time there)."""
    import json
    import os
    import subprocess
    import sys

    from scipy.signal import butter

    from mecanum_twin.sim.metrics import CHATTER_CUTOFF_HZ

    probe = ("import sys, json\nfrom mecanum_twin.sim.metrics import chatter_design\n"
             "sos, zi = chatter_design(0.002)\n"
             "print(json.dumps([sos.tolist(), zi.tolist(), 'scipy.signal' in sys.modules]))")
    env = {**os.environ, "XDG_CACHE_HOME": str(tmp_path)}
    runs = [json.loads(subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True,
                                      check=True).stdout) for _ in range(2)]
    sos = butter(2, CHATTER_CUTOFF_HZ, btype="highpass", fs=1.0 / 0.002, output="sos")
    assert np.array_equal(np.array(runs[0][0]), sos) and runs[0][:2] == runs[1][:2]
    np.testing.assert_array_equal(np.array(runs[0][1]), sosfilt_zi(sos))
    assert runs[0][2] and not runs[1][2]                 # made with scipy once; read back without it
    assert len(list((tmp_path / "mecanum-twin" / "filters").glob("*.json"))) == 1
