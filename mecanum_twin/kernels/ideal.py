"""Compiled per-step arithmetic of the ideal plant (eq. (2)/(5), mecanum_twin/plants/ideal.py) and of the
built-in disturbances (eq. (26), mecanum_twin/disturbances.py): the one copy, which
:class:`~mecanum_twin.plants.ideal.IdealPlant` and :class:`~mecanum_twin.disturbances.DisturbanceTable` call on
the Python loop and a compiled chunk loop calls from inside its own loop.

Each function evaluates numpy's former element-wise operations in the same order per element (fastmath off,
the C library's sin/cos), so the bits are those of the numpy code it replaced (tests/test_kernels_plant.py
keeps that code as the reference).

Contract
--------
``ideal_step(args, U, t, active)``: one control period of B runs, ``args = plant.kernel_args(dt)``;
``U`` (B, 4) float64 C-contiguous voltages held over ``[t, t + dt)``; ``active`` (B,) bool (False: the run has
stopped; its state is left as it was). Writes the state arrays of ``args`` in place; returns nothing.
``args = (model, coef, state, dist)``, tuples of arrays (:meth:`IdealPlant.kernel_args` builds them; the
plant keeps them, and updates them in place on ``set_payload``/``reset``):

* ``model``: ``flags`` (int64, indices ``F_*``), ``g`` (3, B) 1/M_ii, ``run`` (3, B) rows kc, F_c,
  motor_delay, ``Eg`` (4, 3, B) ``E^T r_e k_a / R_a`` by voltage column, ``wheel`` (3, 4, B) rows gain ratio,
  torque per volt, sticking speed, ``rest`` (3, 3, B) the damping's off-diagonal rest, ``E`` (4, 3, B) eq. (4);
* ``coef`` (one per control period dt): ``C`` (K, 3, B) the ETD coefficients (K = 6 for ETD2RK, 12 for
  ETDRK4, in the order of ``_etd2_coefficients``/``_etd_coefficients``), ``offsets`` (S,) the stage times
  within the period, ``dvals`` (S, 3, G) delta at the stages per disturbance group (filled by the kernel when
  ``flags[F_DIST]``, else by the caller: a user's own numpy disturbance);
* ``state``: ``X`` (6, B) rows ``q_p``, ``q_v``; ``tau_m`` (4, B) the wheels' motor torque (friction);
  ``ring`` (2,) int64 start and length of the motor-delay line ``hist_t`` (cap,), ``hist_U`` (cap, B, 4);
  ``Ud`` (B, 4) scratch for the delayed voltages; ``work`` (13, 4) scratch;
* ``dist``: the disturbance table's :func:`disturbance_stages` arguments plus ``index`` (B,) int64, each
  run's group.

``disturbance_stages(dist, t, offsets, out)``: delta at ``t + offsets`` of every group, (S, 3, G).
"""
from __future__ import annotations

import math

import numpy as np

from . import jit
from ..params import coriolis_xy

# model flags (an int64 array, so one compiled kernel serves every configuration)
F_INCLUDE_C, F_EFFECTS, F_COUPLED, F_FRICTION, F_DELAYED, F_SCHEME, F_DIST = range(7)
N_FLAGS = 7
SCHEMES = ("etd2", "etdrk4")          # flags[F_SCHEME] is the index
RUN_KC, RUN_FC, RUN_DELAY = range(3)  # rows of model's ``run``
WH_GAIN_RATIO, WH_TAU_GAIN, WH_STICK = range(3)   # rows of model's ``wheel``


def sinusoid(A, w, phase, b, t):
    """Eq. (26): ``delta_i = A_i sin(w t + phase_i) + b_i``; numpy arrays (Sinusoidal.__call__) or scalars
    (compiled below)."""
    return A * np.sin(w * t + phase) + b


_coriolis = jit(coriolis_xy)    # eq. (3)'s C q_v: params.coriolis_xy, the one source, compiled for scalars
_sinusoid = jit(sinusoid)


# ------------------------------------------------------------------ the disturbances, eq. (26)
@jit
def disturbance_stages(dist, t, offsets, out):
    """Each group's delta at the stage times ``t + offsets``: ``out`` (S, 3, G). ``dist`` = ``(amp (G, 3),
    omega (G,), phase (G, 3), bias (G, 3), on (G,) int64, index (B,))``; a group with ``on`` 0 is no
    disturbance (zeros)."""
    amp, omega, phase, bias, on = dist[0], dist[1], dist[2], dist[3], dist[4]
    for g in range(amp.shape[0]):
        for s in range(offsets.shape[0]):
            ts = t + offsets[s]
            for a in range(3):
                out[s, a, g] = _sinusoid(amp[g, a], omega[g], phase[g, a], bias[g, a], ts) if on[g] else 0.0


# ------------------------------------------------------------------ eq. (2)'s right-hand side
@jit
def robot_force(Eg, U, b):
    """``E^T (r_e k_a/R_a) U`` (eqs. (3)/(23)): run b's motor force in the robot frame, summed over the voltage
    columns j = 0..3 in order (VoltageMap.robot_force_rows's order)."""
    f0 = Eg[0, 0, b] * U[0] + Eg[1, 0, b] * U[1] + Eg[2, 0, b] * U[2] + Eg[3, 0, b] * U[3]
    f1 = Eg[0, 1, b] * U[0] + Eg[1, 1, b] * U[1] + Eg[2, 1, b] * U[2] + Eg[3, 1, b] * U[3]
    f2 = Eg[0, 2, b] * U[0] + Eg[1, 2, b] * U[1] + Eg[2, 2, b] * U[2] + Eg[3, 2, b] * U[3]
    return f0, f1, f2


@jit
def _sign(x):
    """numpy's sign: 0 for +-0, nan for nan."""
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return 0.0 if x == 0.0 else x


@jit
def _clip(x, lo, hi):
    """numpy's clip (max then min, nan kept)."""
    if not math.isnan(x):
        x = x if x > lo else lo
    if not math.isnan(x):
        x = x if x < hi else hi
    return x


@jit
def effect_forces(model, tau_m, s, c, v0, v1, v2, b):
    """The effects' forcing on run b in the world frame (docs/twin.md, "Effects"): the damping's off-diagonal
    rest ``-rest v_r`` and the wheels' Karnopp friction mapped back by ``E^T``, rotated by eq. (1)'s ``R``;
    ``v_r = R^T q_v`` is the robot-frame velocity. Returns the three components to add.

    The sums run in index order from 0.0, as numpy's einsum did for B > 1 (for B = 1 its SIMD reduction added
    the wheel speed's three terms in another order; only the sticking test reads them, and the rest's rows each
    have a zero on the diagonal, so their order does not matter)."""
    flags, run, wheel, rest, E = model[0], model[2], model[4], model[5], model[6]
    vr0, vr1, vr2 = s * v0 - c * v1, c * v0 + s * v1, v2
    f0 = f1 = f2 = 0.0
    if flags[F_COUPLED]:
        f0 = f0 - ((0.0 + rest[0, 0, b] * vr0) + rest[0, 1, b] * vr1 + rest[0, 2, b] * vr2)
        f1 = f1 - ((0.0 + rest[1, 0, b] * vr0) + rest[1, 1, b] * vr1 + rest[1, 2, b] * vr2)
        f2 = f2 - ((0.0 + rest[2, 0, b] * vr0) + rest[2, 1, b] * vr1 + rest[2, 2, b] * vr2)
    if flags[F_FRICTION]:
        Fc = run[RUN_FC, b]
        t0 = t1 = t2 = 0.0        # E^T tau_f, summed over the wheels in order
        for i in range(4):
            w = (0.0 + E[i, 0, b] * vr0) + E[i, 1, b] * vr1 + E[i, 2, b] * vr2        # wheel speed, eq. (4)
            if abs(w) <= wheel[WH_STICK, i, b]:    # sticking: friction cancels the motor torque up to F_c
                tf = -_clip(tau_m[i, b], -Fc, Fc)
            else:
                tf = -Fc * _sign(w)
            t0 += E[i, 0, b] * tf
            t1 += E[i, 1, b] * tf
            t2 += E[i, 2, b] * tf
        f0 += t0
        f1 += t1
        f2 += t2
    return s * f0 + c * f1, s * f1 - c * f0, f2


@jit
def accel(model, tau_m, out, theta, v, fx, fy, w0, w1, w2, b):
    """The non-stiff part of q_v' for run b (eqs. (2)/(5)): ``G (R(theta) F + delta) - G C(q_v) q_v`` plus the
    effects' forcing (``-lam q_v`` is integrated exactly). ``R(theta) F = (s fx + c fy, s fy - c fx, f_theta)``
    (eq. (1)); ``w`` = delta at the stage plus ``(0, 0, f_theta)``. Writes ``out`` (3,)."""
    flags, g, run = model[0], model[1], model[2]
    s, c = math.sin(theta), math.cos(theta)
    n0 = s * fx + c * fy + w0
    n1 = s * fy + c * (-fx) + w1
    n2 = w2
    if flags[F_INCLUDE_C]:
        cx, cy = _coriolis(run[RUN_KC, b], v[0], v[1], v[2])
        n0 -= cx
        n1 -= cy                  # (C q_v)_theta = 0
    if flags[F_EFFECTS]:
        e0, e1, e2 = effect_forces(model, tau_m, s, c, v[0], v[1], v[2], b)
        n0 += e0
        n1 += e1
        n2 += e2
    out[0] = n0 * g[0, b]
    out[1] = n1 * g[1, b]
    out[2] = n2 * g[2, b]


# ------------------------------------------------------------------ the exponential integrators
@jit
def _stage(dvals, s, gi, fx, fy, fth, wk):
    """delta at stage s plus the motor forcing ``(0, 0, f_theta)`` (``delta + F * (0, 0, 1)``), into ``wk``."""
    wk[0] = dvals[s, 0, gi] + fx * 0.0
    wk[1] = dvals[s, 1, gi] + fy * 0.0
    wk[2] = dvals[s, 2, gi] + fth * 1.0


@jit
def etd2_run(model, C, dvals, tau_m, X, work, n, b, gi, fx, fy, fth):
    """Cox-Matthews ETD2RK over n sub-steps for run b: exact for the linear part ``-lam q_v``, second order in
    the slow remainder. ``C`` = (e^{Ah} p<-v, v<-v, h phi_1 (p, v), h phi_2 (p, v)) columns."""
    p, v, nu, pa, va, d, wk = work[0], work[1], work[2], work[3], work[4], work[5], work[6]
    for k in range(3):
        p[k], v[k] = X[k, b], X[3 + k, b]
    for i in range(n):
        _stage(dvals, i, gi, fx, fy, fth, wk)
        accel(model, tau_m, nu, p[2], v, fx, fy, wk[0], wk[1], wk[2], b)
        for k in range(3):
            pa[k] = p[k] + C[0, k, b] * v[k] + C[2, k, b] * nu[k]
            va[k] = C[1, k, b] * v[k] + C[3, k, b] * nu[k]
        _stage(dvals, i + 1, gi, fx, fy, fth, wk)
        accel(model, tau_m, d, pa[2], va, fx, fy, wk[0], wk[1], wk[2], b)
        for k in range(3):
            dk = d[k] - nu[k]
            p[k] = pa[k] + C[4, k, b] * dk
            v[k] = va[k] + C[5, k, b] * dk
    for k in range(3):
        X[k, b], X[3 + k, b] = p[k], v[k]


@jit
def etdrk4_run(model, C, dvals, tau_m, X, work, n, b, gi, fx, fy, fth):
    """Cox-Matthews ETDRK4 over n sub-steps for run b: exact for the linear part, fourth order in the slow
    remainder; delta at t_i, t_i + h/2 and t_i + h. ``C`` = (e^{Ah/2}, e^{Ah}, (h/2) phi_1(Ah/2), and the
    weights of nu, (na + nb), nc), each as its (p, v) column acting on a velocity-only forcing."""
    p, v, pu, vu, nu, pa, va, na, nb, nc, m, wk = (work[0], work[1], work[2], work[3], work[4], work[5],
                                                   work[6], work[7], work[8], work[9], work[10], work[11])
    for k in range(3):
        p[k], v[k] = X[k, b], X[3 + k, b]
    for i in range(n):
        for k in range(3):            # e^{A h/2} (p, v) = (p + E2p v, E2v v)
            pu[k], vu[k] = p[k] + C[0, k, b] * v[k], C[1, k, b] * v[k]
        _stage(dvals, 2 * i, gi, fx, fy, fth, wk)
        accel(model, tau_m, nu, p[2], v, fx, fy, wk[0], wk[1], wk[2], b)
        for k in range(3):
            pa[k], va[k] = pu[k] + C[4, k, b] * nu[k], vu[k] + C[5, k, b] * nu[k]
        _stage(dvals, 2 * i + 1, gi, fx, fy, fth, wk)
        accel(model, tau_m, na, pa[2], va, fx, fy, wk[0], wk[1], wk[2], b)
        for k in range(3):            # (pb, vb) kept in (pu, vu): pu, vu are not read again this sub-step
            pu[k], vu[k] = pu[k] + C[4, k, b] * na[k], vu[k] + C[5, k, b] * na[k]
        accel(model, tau_m, nb, pu[2], vu, fx, fy, wk[0], wk[1], wk[2], b)
        for k in range(3):            # (pc, vc) kept in (pu, vu)
            m[k] = 2.0 * nb[k] - nu[k]
            pu[k] = pa[k] + C[0, k, b] * va[k] + C[4, k, b] * m[k]
            vu[k] = C[1, k, b] * va[k] + C[5, k, b] * m[k]
        _stage(dvals, 2 * i + 2, gi, fx, fy, fth, wk)
        accel(model, tau_m, nc, pu[2], vu, fx, fy, wk[0], wk[1], wk[2], b)
        for k in range(3):
            s2 = na[k] + nb[k]
            pk = p[k] + C[2, k, b] * v[k] + C[6, k, b] * nu[k] + C[8, k, b] * s2 + C[10, k, b] * nc[k]
            v[k] = C[3, k, b] * v[k] + C[7, k, b] * nu[k] + C[9, k, b] * s2 + C[11, k, b] * nc[k]
            p[k] = pk
    for k in range(3):
        X[k, b], X[3 + k, b] = p[k], v[k]


# ------------------------------------------------------------------ the motor delay line
@jit
def delay_line(run, ring, hist_t, hist_U, U, t, out):
    """``motor_delay``: record the command ``U`` (B, 4) of the step starting at ``t``; each run's motors get the
    command of the latest step that started at or before ``t - delay`` (zero before the first), into ``out``;
    then drop the entries no run needs any more. ``hist_t``/``hist_U`` are a ring of ``ring[1]`` entries from
    ``ring[0]`` (the caller keeps room for one more)."""
    cap, B = hist_t.shape[0], U.shape[0]
    start, count = ring[0], ring[1]
    if count == cap:
        raise ValueError("motor delay line full: IdealPlant reserves room before each step")
    j = (start + count) % cap
    hist_t[j] = t
    for b in range(B):
        for i in range(4):
            hist_U[j, b, i] = U[b, i]
    count += 1
    tol = 1e-9 * max(1.0, abs(t))
    dmax = run[RUN_DELAY, 0]
    for b in range(B):
        dmax = max(dmax, run[RUN_DELAY, b])
        x = t - run[RUN_DELAY, b] + tol
        k = count - 1                        # the latest entry at or before x (times ascend)
        while k >= 0 and hist_t[(start + k) % cap] > x:
            k -= 1
        for i in range(4):
            out[b, i] = hist_U[(start + k) % cap, b, i] if k >= 0 else 0.0
    x = t - dmax + tol
    keep = count - 1
    while keep >= 0 and hist_t[(start + keep) % cap] > x:
        keep -= 1
    if keep > 0:
        start, count = (start + keep) % cap, count - keep
    ring[0], ring[1] = start, count


# ------------------------------------------------------------------ one control period
@jit
def ideal_step(args, U, t, active):
    """One control period of the ideal plant for every active run (module docstring: the contract)."""
    model, coef, state, dist = args
    flags, Eg, wheel = model[0], model[3], model[4]
    C, offsets, dvals = coef
    X, tau_m, ring, hist_t, hist_U, Ud, work = state
    if flags[F_DELAYED]:
        delay_line(model[2], ring, hist_t, hist_U, U, t, Ud)
        U = Ud
    if flags[F_DIST]:
        disturbance_stages(dist, t, offsets, dvals)
    index = dist[5]
    S = offsets.shape[0]
    rk4 = flags[F_SCHEME] == 1
    n = (S - 1) // 2 if rk4 else S - 1
    u = work[12]
    for b in range(X.shape[1]):
        if not active[b]:
            continue
        for i in range(4):
            u[i] = U[b, i]
        if flags[F_EFFECTS]:          # per-wheel motors: the voltages scaled to the nominal gain per wheel
            for i in range(4):
                tau_m[i, b] = wheel[WH_TAU_GAIN, i, b] * u[i]
                u[i] = u[i] * wheel[WH_GAIN_RATIO, i, b]
        fx, fy, fth = robot_force(Eg, u, b)      # constant over the period (zero-order hold)
        if rk4:
            etdrk4_run(model, C, dvals, tau_m, X, work, n, b, index[b], fx, fy, fth)
        else:
            etd2_run(model, C, dvals, tau_m, X, work, n, b, index[b], fx, fy, fth)
