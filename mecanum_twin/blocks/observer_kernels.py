"""The observers' discrete updates, the HGO (8) and the HOSMO of ref. [20], the exact pass-through, and their
kernels (observer convention of :mod:`mecanum_twin.blocks.kernels`). The discretizations themselves are
described in :mod:`mecanum_twin.blocks.observers`; the coefficients that depend on the period come from there.
numba's cache follows this file only: after a change to ``params.coriolis_xy`` clear the cache
(:mod:`mecanum_twin.blocks.kernels`).
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from mecanum_twin.blocks.kernels import observer_kernel
from mecanum_twin.compiled import jit, jitable
from mecanum_twin.model.params import coriolis_xy


@jitable
def nominal_accel(g, tau, C_q_v):
    """``phi_0 + lam qhat_v = g (tau - C(qhat_v) qhat_v)``: the non-stiff part of the nominal acceleration
    ``f(qhat_v) + g tau`` (eqs. 6-8), per axis (``C_q_v`` the axis's component of the C term)."""
    return g * (tau - C_q_v)


@jit
def hgo_update(c, b, a, zp, zv, q0, u, dq):
    """Eq. (8) over one period, exact for its linear part: ``z_new = P z + Gq q0 + Gu u + G1 (q1 - q0)`` for
    ``z = (qhat_p, qhat_v)`` of run ``b``, axis ``a``; ``c[:, b, a]`` = (P00, P01, P10, P11, Gq0, Gq1, Gu0,
    Gu1, G10, G11), ``u`` the nominal input and ``dq`` the measurement's change over the period."""
    zp_new = c[0, b, a] * zp + c[1, b, a] * zv + c[4, b, a] * q0 + c[6, b, a] * u + c[8, b, a] * dq
    zv_new = c[2, b, a] * zp + c[3, b, a] * zv + c[5, b, a] * q0 + c[7, b, a] * u + c[9, b, a] * dq
    return zp_new, zv_new


@jit
def hosmo_substep(z0, z1, z2, e, u, k0h, k1, k2h, decay, gain, gain2):
    """One HOSMO substep of length h per axis (ref. [20], notes item 10): with ``r = [e]^(1/3)``,
    ``z0 += gain z1 + gain2 drive + h k0 [e]^(2/3)``, ``z1 = decay z1 + gain drive``, ``z2 += h k2 sgn(e)``,
    ``drive = z2 + u + k1 r`` (``u`` the nominal input); the stiff ``-lam z1`` exact (``decay``, ``gain``,
    ``gain2``: :meth:`mecanum_twin.blocks.observers.HOSMO._factors`), ``z0`` integrating ``z1``'s exact path."""
    r = np.cbrt(e)                                   # [e]^(1/3); [e]^(2/3) = r |r|
    drive = z2 + u + k1 * r
    return (z0 + gain * z1 + gain2 * drive + k0h * (r * np.abs(r)),
            decay * z1 + gain * drive,
            z2 + k2h * np.sign(e))


class ExactArgs(NamedTuple):
    """:func:`exact_step`'s arguments: none."""


class HgoArgs(NamedTuple):
    """:func:`hgo_step`'s arguments: ``coef`` (10, B, 3) the period's coefficients (:func:`hgo_update`), the
    state ``zp, zv`` and the last measurement ``q_prev`` (updated in place), the nominal model's ``g``, ``kc``."""
    coef: np.ndarray
    zp: np.ndarray
    zv: np.ndarray
    q_prev: np.ndarray
    g: np.ndarray
    kc: np.ndarray


class HosmoArgs(NamedTuple):
    """:func:`hosmo_step`'s arguments: ``n`` substeps of ``h`` with their factors (:func:`hosmo_substep`), the
    gains, the state ``z0, z1, z2`` and the last measurement ``q_prev`` (updated in place), the nominal model's
    ``g``, ``kc``."""
    n: int
    h: float
    decay: np.ndarray
    gain: np.ndarray
    gain2: np.ndarray
    k0: np.ndarray
    k1: np.ndarray
    k2: np.ndarray
    z0: np.ndarray
    z1: np.ndarray
    z2: np.ndarray
    q_prev: np.ndarray
    g: np.ndarray
    kc: np.ndarray


@observer_kernel(ExactArgs)
@jit
def exact_step(args, y, tau_applied, q_v_true, dt, q_hat_out, q_v_hat_out):
    """The exact observer: the measured pose and the plant's true velocity, passed through (``args`` an empty
    :class:`ExactArgs`)."""
    for b in range(y.shape[0]):
        for a in range(3):
            q_hat_out[b, a] = y[b, a]
            q_v_hat_out[b, a] = q_v_true[b, a]


@observer_kernel(HgoArgs)
@jit
def hgo_step(args, y, tau_applied, q_v_true, dt, q_hat_out, q_v_hat_out):
    """HGO (8), ``args`` a :class:`HgoArgs`; the state ``zp, zv`` and ``q_prev`` are updated in place."""
    coef, zp, zv, q_prev, g, kc = args.coef, args.zp, args.zv, args.q_prev, args.g, args.kc
    for b in range(y.shape[0]):
        if dt > 0:
            cx, cy = coriolis_xy(kc[b, 0], zv[b, 0], zv[b, 1], zv[b, 2])
            C = (cx, cy, 0.0)
            for a in range(3):
                u = nominal_accel(g[b, a], tau_applied[b, a], C[a])
                q0 = q_prev[b, a]
                zp[b, a], zv[b, a] = hgo_update(coef, b, a, zp[b, a], zv[b, a], q0, u, y[b, a] - q0)
        for a in range(3):
            q_prev[b, a] = y[b, a]
            q_hat_out[b, a] = zp[b, a]
            q_v_hat_out[b, a] = zv[b, a]


@observer_kernel(HosmoArgs)
@jit
def hosmo_step(args, y, tau_applied, q_v_true, dt, q_hat_out, q_v_hat_out):
    """HOSMO, ``args`` a :class:`HosmoArgs` (the state and ``q_prev`` updated in place). The measurement at
    substep ``i`` is interpolated linearly (first-order hold): ``q_prev + (q - q_prev) i / n``."""
    n, h, decay, gain, gain2 = args.n, args.h, args.decay, args.gain, args.gain2
    k0, k1, k2, z0, z1, z2 = args.k0, args.k1, args.k2, args.z0, args.z1, args.z2
    q_prev, g, kc = args.q_prev, args.g, args.kc
    for b in range(y.shape[0]):
        if dt > 0:
            for i in range(n):
                cx, cy = coriolis_xy(kc[b, 0], z1[b, 0], z1[b, 1], z1[b, 2])
                C = (cx, cy, 0.0)
                for a in range(3):
                    q0 = q_prev[b, a]
                    e = q0 + (y[b, a] - q0) * (i / n) - z0[b, a]
                    u = nominal_accel(g[b, a], tau_applied[b, a], C[a])
                    z0[b, a], z1[b, a], z2[b, a] = hosmo_substep(
                        z0[b, a], z1[b, a], z2[b, a], e, u, h * k0[b, a], k1[b, a], h * k2[b, a],
                        decay[b, a], gain[b, a], gain2[b, a])
        for a in range(3):
            q_prev[b, a] = y[b, a]
            q_hat_out[b, a] = z0[b, a]
            q_v_hat_out[b, a] = z1[b, a]
