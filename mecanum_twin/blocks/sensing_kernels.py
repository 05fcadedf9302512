"""Compiled per-step arithmetic of the pose sensor (mecanum_twin/blocks/sensing.py, :class:`PoseSensor`): the one copy,
which ``PoseSensor.measure`` calls on the Python loop and a compiled chunk loop calls from inside its own loop.

The Gaussian noise comes from each run's numpy generator, drawn ahead in numpy (``PoseSensor.ready``): numba's
own generator does not give numpy's bits.

Contract
--------
``pose_measure(args, q, k, y)``: the measurement at control step ``k`` (int) of the true poses ``q`` (B, 3)
float64 C-contiguous, written into ``y`` (B, 3); ``args = sensor.kernel_args()``, updated in place:
``(flags (3,) int64 [ideal, noisy, delayed], noise (B, 3), quant (B, 3), every (B,) int64, delay (B,) int64,
z (B, cap, 3) the noise drawn ahead, cnt (3,) int64 [next sample of z, samples in z, a sample is held],
held (B, 3), hist (depth, B, 3))``. With ``noisy``, the caller keeps ``cnt[1] - cnt[0]`` at least the number of
steps it measures (``PoseSensor.ready(n)`` before a chunk of n steps).
"""
from __future__ import annotations

import numpy as np

from mecanum_twin.compiled import jit

S_IDEAL, S_NOISY, S_DELAYED = range(3)   # flags


@jit
def quantize(x, step):
    """Round ``x`` to the nearest multiple of ``step`` (half to even, numpy's ``round``); ``step`` 0: unchanged."""
    return np.rint(x / step) * step if step > 0.0 else x


@jit
def pose_measure(args, q, k, y):
    """Per run: a sample (noise, quantization) every ``every`` steps, held between samples (zero-order hold),
    seen ``delay`` steps later (the first sample before that); the module docstring of mecanum_twin/blocks/sensing.py."""
    flags, noise, quant, every, delay, z, cnt, held, hist = args
    B = q.shape[0]
    if flags[S_IDEAL]:
        for b in range(B):
            for a in range(3):
                y[b, a] = q[b, a]
        return
    j, first = cnt[0], cnt[2] == 0
    for b in range(B):
        take = first or k % every[b] == 0
        for a in range(3):
            x = q[b, a]
            if flags[S_NOISY]:
                x = x + noise[b, a] * z[b, j, a]
            x = quantize(x, quant[b, a])
            if take:
                held[b, a] = x
    if flags[S_NOISY]:        # one draw per run and step, sampled or not
        cnt[0] = j + 1
    cnt[2] = 1
    if not flags[S_DELAYED]:
        for b in range(B):
            for a in range(3):
                y[b, a] = held[b, a]
        return
    depth = hist.shape[0]
    for b in range(B):
        for a in range(3):
            hist[k % depth, b, a] = held[b, a]
    for b in range(B):
        back = min(delay[b], k)             # before delay samples exist, the first one
        for a in range(3):
            y[b, a] = hist[(k - back) % depth, b, a]
