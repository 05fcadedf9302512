"""The motor drivers' law (docs/equations.md, "The motor driver") and its kernel: per wheel, every
``drive_period`` ``h``, the speed measured by the encoder, a PI on the speed error with the setpoint's
feed-forward, the supply limit with conditional integration, the voltage held until the next tick.

Each equation is one numpy-generic function (:func:`~mecanum_twin.compiled.jitable`); :func:`drive_tick` runs
them per run and wheel over a batch. The wheel readings the encoder takes (the angle ``phi`` and the true speed
``w``) come from the plant's own ``wheels`` kernel, which writes them into :class:`DriverArgs`' arrays
(:func:`~mecanum_twin.plants.ideal_kernels.ideal_wheels`, :func:`~mecanum_twin.plants.mujoco.kernels.twin_wheels`).

``args`` (:class:`DriverArgs`, every array C-contiguous float64, B runs): the gains ``kp``, ``ki``, ``kff``
(B, 4) (per-wheel factors applied), ``counts`` (B,) encoder counts per wheel turn (0: the true speed),
``U_max`` (B,) the supply limit (inf: none), ``h`` (1,) the driver period; the state ``integral`` (B, 4) the
integral of the speed error, ``count`` (B, 4) the encoder count at the last tick, ``phi``, ``w`` (B, 4) the
wheels' angle and true speed at the last reading, ``t_last`` (1,) its time, ``w_meas`` (B, 4) the speed the
last tick measured; ``E`` (4, 3, B) the plant's eq. (4), for a plant that has no wheel joints (the ideal one).
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from mecanum_twin.compiled import jit, jitable

TWO_PI = 2.0 * math.pi


@jitable
def encoder_count(phi, counts):
    """The encoder's count of a wheel at angle ``phi`` [rad]: ``floor(phi counts / 2 pi)`` (a quadrature encoder
    of ``counts`` counts per wheel turn)."""
    return np.floor(phi * counts / TWO_PI)


@jitable
def encoder_speed(count, count_before, counts, h):
    """The driver's speed measurement: the count difference over one period, ``(n_k - n_{k-1}) 2 pi / (counts h)``
    [rad/s]."""
    return (count - count_before) * TWO_PI / (counts * h)


@jitable
def pi_feedforward(kp, ki, kff, w_set, w_meas, integral):
    """The driver's voltage before the supply limit: ``u = kff w_set + kp (w_set - w_meas) + ki I``."""
    return kff * w_set + kp * (w_set - w_meas) + ki * integral


@jitable
def saturate(u, U_max):
    """The supply limit: ``U = min(max(u, -U_max), U_max)``."""
    return np.minimum(np.maximum(u, -U_max), U_max)


@jitable
def conditional_integration(integral, e, u, U, h):
    """Anti-windup by conditional integration: ``I + e h`` unless the output is clipped (``U != u``) and the error
    ``e`` would drive it further into the limit (``e u > 0``); then ``I`` is held. Per element (scalars)."""
    return integral if (U != u and e * u > 0.0) else integral + e * h


class DriverArgs(NamedTuple):
    """:func:`drive_tick`'s arguments (the module docstring)."""
    kp: np.ndarray
    ki: np.ndarray
    kff: np.ndarray
    counts: np.ndarray
    U_max: np.ndarray
    h: np.ndarray
    integral: np.ndarray
    count: np.ndarray
    phi: np.ndarray
    w: np.ndarray
    t_last: np.ndarray
    w_meas: np.ndarray
    E: np.ndarray


@jit
def drive_tick(args, w_set, U_out):
    """One tick of every run's four drivers: the speed measured from the last wheel reading (``args.phi``,
    ``args.w``), the PI with feed-forward on the setpoints ``w_set`` (B, 4), the supply limit, into ``U_out``
    (B, 4); the integral (conditional integration) and the encoder count updated in place."""
    kp, ki, kff, counts, U_max, h = args.kp, args.ki, args.kff, args.counts, args.U_max, args.h[0]
    integral, count, phi, w, w_meas = args.integral, args.count, args.phi, args.w, args.w_meas
    for b in range(w_set.shape[0]):
        n = counts[b]
        for i in range(4):
            if n > 0.0:
                c = encoder_count(phi[b, i], n)
                wm = encoder_speed(c, count[b, i], n, h)
                count[b, i] = c
            else:
                wm = w[b, i]
            ws = w_set[b, i]
            u = pi_feedforward(kp[b, i], ki[b, i], kff[b, i], ws, wm, integral[b, i])
            U = saturate(u, U_max[b])
            integral[b, i] = conditional_integration(integral[b, i], ws - wm, u, U, h)
            w_meas[b, i] = wm
            U_out[b, i] = U


@jit
def encoder_reset(args):
    """The encoder counts at the current reading (after a reset: the first tick then measures 0 rad/s change)."""
    counts, count, phi = args.counts, args.count, args.phi
    for b in range(phi.shape[0]):
        for i in range(4):
            count[b, i] = encoder_count(phi[b, i], counts[b]) if counts[b] > 0.0 else 0.0
