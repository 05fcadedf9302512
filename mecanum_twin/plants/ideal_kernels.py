"""Compiled per-step arithmetic of the ideal plant (eq. (2)/(5), mecanum_twin/plants/ideal.py) and of the
built-in disturbances (eq. (26), mecanum_twin/model/disturbances.py): the one copy, which
:class:`~mecanum_twin.plants.ideal.IdealPlant` and :class:`~mecanum_twin.model.disturbances.DisturbanceTable` call on
the Python loop and a compiled chunk loop calls from inside its own loop.

Each function evaluates numpy's former element-wise operations in the same order per element (fastmath off,
the C library's sin/cos), so the bits are those of the numpy code it replaced (tests/test_kernels_plant.py
keeps that code as the reference).

Contract
--------
``ideal_step(args, U, t, active)``: one control period of B runs, ``args = plant.kernel_args(dt)``;
``U`` (B, 4) float64 C-contiguous voltages held over ``[t, t + dt)``; ``active`` (B,) bool (False: the run has
stopped; its state is left as it was). Writes the state arrays of ``args`` in place; returns nothing.
``args`` an :class:`IdealArgs` ``(model, coef, state, dist)`` of named tuples of arrays
(:meth:`IdealPlant.kernel_args` builds them; the plant keeps them, and updates them in place on
``set_payload``/``reset``):

* ``model`` (:class:`IdealModel`): ``flags`` (int64, indices ``F_*``), ``g`` (3, B) 1/M_ii, ``run`` (3, B) rows kc, F_c,
  motor_delay, ``Eg`` (4, 3, B) ``E^T r_e k_a / R_a`` by voltage column, ``wheel`` (3, 4, B) rows gain ratio,
  torque per volt, sticking speed, ``rest`` (3, 3, B) the damping's off-diagonal rest, ``E`` (4, 3, B) eq. (4);
* ``coef`` (:class:`IdealCoef`, one per control period dt): ``C`` (K, 3, B) the ETD coefficients (K = 6 for ETD2RK, 12 for
  ETDRK4, in the order of ``_etd2_coefficients``/``_etd_coefficients``), ``offsets`` (S,) the stage times
  within the period, ``dvals`` (S, 3, G) delta at the stages per disturbance group (filled by the kernel when
  ``flags[F_DIST]``, else by the caller: a user's own numpy disturbance);
* ``state`` (:class:`IdealState`): ``X`` (6, B) rows ``q_p``, ``q_v``; ``tau_m`` (4, B) the wheels' motor torque (friction);
  ``ring`` (2,) int64 start and length of the motor-delay line ``hist_t`` (cap,), ``hist_U`` (cap, B, 4);
  ``Ud`` (B, 4) scratch for the delayed voltages;
* ``dist``: the disturbance table's :func:`disturbance_stages` arguments plus ``index`` (B,) int64, each
  run's group.

``disturbance_stages(dist, t, offsets, out)``: delta at ``t + offsets`` of every group, (S, 3, G).
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from mecanum_twin.compiled import jit
from mecanum_twin.model.params import coriolis_xy
from mecanum_twin.model.vmap import motor_force, to_robot
from mecanum_twin.model.disturbances import disturbance_stages

# model flags (an int64 array, so one compiled kernel serves every configuration)
F_INCLUDE_C, F_EFFECTS, F_COUPLED, F_FRICTION, F_DELAYED, F_SCHEME, F_DIST = range(7)
N_FLAGS = 7
SCHEMES = ("etd2", "etdrk4")          # flags[F_SCHEME] is the index
RUN_KC, RUN_FC, RUN_DELAY = range(3)  # rows of model's ``run``
WH_GAIN_RATIO, WH_TAU_GAIN, WH_STICK = range(3)   # rows of model's ``wheel``




class IdealModel(NamedTuple):
    """The plant's model arrays (the module docstring)."""
    flags: np.ndarray
    g: np.ndarray
    run: np.ndarray
    Eg: np.ndarray
    wheel: np.ndarray
    rest: np.ndarray
    E: np.ndarray


class IdealCoef(NamedTuple):
    """One control period's coefficients (the module docstring)."""
    C: np.ndarray
    offsets: np.ndarray
    dvals: np.ndarray


class IdealState(NamedTuple):
    """The plant's state arrays (the module docstring)."""
    X: np.ndarray
    tau_m: np.ndarray
    ring: np.ndarray
    hist_t: np.ndarray
    hist_U: np.ndarray
    Ud: np.ndarray


class IdealArgs(NamedTuple):
    """:func:`ideal_step`'s ``args`` (the module docstring)."""
    model: IdealModel
    coef: IdealCoef
    state: IdealState
    dist: tuple


_coriolis = jit(coriolis_xy)    # eq. (3)'s C q_v: params.coriolis_xy, the one source, compiled for scalars


# ------------------------------------------------------------------ eq. (2)'s right-hand side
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
def effect_forces(fl, par, s, c, v0, v1, v2):
    """The effects' forcing on a run in the world frame (docs/twin.md, "Effects"): the damping's off-diagonal
    rest ``-rest v_r`` and the wheels' Karnopp friction mapped back by ``E^T``, rotated by eq. (1)'s ``R``;
    ``v_r = R^T q_v`` is the robot-frame velocity. Returns the three components to add.

    The sums run in index order from 0.0, as numpy's einsum did for B > 1 (for B = 1 its SIMD reduction added
    the wheel speed's three terms in another order; only the sticking test reads them, and the rest's rows each
    have a zero on the diagonal, so their order does not matter)."""
    Fc, R, E, stick, tau_m = par[2], par[3], par[4], par[5], par[6]
    vr0, vr1, vr2 = s * v0 - c * v1, c * v0 + s * v1, v2
    f0 = f1 = f2 = 0.0
    if fl[2]:                     # coupled: the rest of D
        f0 = f0 - ((0.0 + R[0] * vr0) + R[1] * vr1 + R[2] * vr2)
        f1 = f1 - ((0.0 + R[3] * vr0) + R[4] * vr1 + R[5] * vr2)
        f2 = f2 - ((0.0 + R[6] * vr0) + R[7] * vr1 + R[8] * vr2)
    if fl[3]:                     # friction
        t0 = t1 = t2 = 0.0        # E^T tau_f, summed over the wheels in order
        for i in range(4):
            w = (0.0 + E[3 * i] * vr0) + E[3 * i + 1] * vr1 + E[3 * i + 2] * vr2        # wheel speed, eq. (4)
            if abs(w) <= stick[i]:     # sticking: friction cancels the motor torque up to F_c
                tf = -_clip(tau_m[i], -Fc, Fc)
            else:
                tf = -Fc * _sign(w)
            t0 += E[3 * i] * tf
            t1 += E[3 * i + 1] * tf
            t2 += E[3 * i + 2] * tf
        f0 += t0
        f1 += t1
        f2 += t2
    return s * f0 + c * f1, s * f1 - c * f0, f2


@jit
def accel(fl, par, theta, v, fx, fy, w):
    """The non-stiff part of q_v' (eqs. (2)/(5)): ``G (R(theta) F + delta) - G C(q_v) q_v`` plus the effects'
    forcing (``-lam q_v`` is integrated exactly). ``R(theta) F = (s fx + c fy, s fy - c fx, f_theta)`` (eq. (1));
    ``w`` = delta at the stage plus ``(0, 0, f_theta)``. ``fl``, ``par``: :func:`run_params`."""
    g, kc = par[0], par[1]
    s, c = math.sin(theta), math.cos(theta)
    n0 = s * fx + c * fy + w[0]
    n1 = s * fy + c * (-fx) + w[1]
    n2 = w[2]
    if fl[0]:
        cx, cy = _coriolis(kc, v[0], v[1], v[2])
        n0 -= cx
        n1 -= cy                  # (C q_v)_theta = 0
    if fl[1]:
        e0, e1, e2 = effect_forces(fl, par, s, c, v[0], v[1], v[2])
        n0 += e0
        n1 += e1
        n2 += e2
    return n0 * g[0], n1 * g[1], n2 * g[2]


# ------------------------------------------------------------------ the exponential integrators
# (3-vectors as tuples: element-wise, in the order numpy evaluated the (3, B) rows; arrays cross a function
# boundary once per run, as each crossing costs an atomic reference count)
@jit(inline="always")
def _mul(a, x):
    return a[0] * x[0], a[1] * x[1], a[2] * x[2]


@jit(inline="always")
def _add(x, y):
    return x[0] + y[0], x[1] + y[1], x[2] + y[2]


@jit(inline="always")
def _sub(x, y):
    return x[0] - y[0], x[1] - y[1], x[2] - y[2]


@jit(inline="always")
def _stage(dvals, s, gi, fx, fy, fth):
    """delta at stage s plus the motor forcing ``(0, 0, f_theta)`` (``delta + F * (0, 0, 1)``)."""
    return dvals[s, 0, gi] + fx * 0.0, dvals[s, 1, gi] + fy * 0.0, dvals[s, 2, gi] + fth * 1.0


@jit(inline="always")
def etd2_run(fl, par, C, dvals, n, gi, fx, fy, fth, p, v):
    """Cox-Matthews ETD2RK over n sub-steps for one run from ``(p, v)``: exact for the linear part
    ``-lam q_v``, second order in the slow remainder. ``C`` = the run's (e^{Ah} p<-v, v<-v, h phi_1 (p, v),
    h phi_2 (p, v)) columns, 3-tuples. Returns ``(p, v)``."""
    Ep, Ev, f1p, f1v, f2p, f2v = C
    for i in range(n):
        nu = accel(fl, par, p[2], v, fx, fy, _stage(dvals, i, gi, fx, fy, fth))
        pa = _add(_add(p, _mul(Ep, v)), _mul(f1p, nu))
        va = _add(_mul(Ev, v), _mul(f1v, nu))
        d = _sub(accel(fl, par, pa[2], va, fx, fy, _stage(dvals, i + 1, gi, fx, fy, fth)), nu)
        p, v = _add(pa, _mul(f2p, d)), _add(va, _mul(f2v, d))
    return p, v


@jit(inline="always")
def etdrk4_run(fl, par, C, dvals, n, gi, fx, fy, fth, p, v):
    """Cox-Matthews ETDRK4 over n sub-steps for one run: exact for the linear part, fourth order in the slow
    remainder; delta at t_i, t_i + h/2 and t_i + h. ``C`` = (e^{Ah/2}, e^{Ah}, (h/2) phi_1(Ah/2), and the
    weights of nu, (na + nb), nc), each as its (p, v) column acting on a velocity-only forcing."""
    E2p, E2v, Ep, Ev, q2p, q2v, f1p, f1v, f2p, f2v, f3p, f3v = C
    for i in range(n):
        W0, Wm, W1 = (_stage(dvals, 2 * i, gi, fx, fy, fth), _stage(dvals, 2 * i + 1, gi, fx, fy, fth),
                      _stage(dvals, 2 * i + 2, gi, fx, fy, fth))
        pu, vu = _add(p, _mul(E2p, v)), _mul(E2v, v)          # e^{A h/2} (p, v) = (p + E2p v, E2v v)
        nu = accel(fl, par, p[2], v, fx, fy, W0)
        pa, va = _add(pu, _mul(q2p, nu)), _add(vu, _mul(q2v, nu))
        na = accel(fl, par, pa[2], va, fx, fy, Wm)
        pb, vb = _add(pu, _mul(q2p, na)), _add(vu, _mul(q2v, na))
        nb = accel(fl, par, pb[2], vb, fx, fy, Wm)
        m = _sub(_mul((2.0, 2.0, 2.0), nb), nu)
        pc, vc = _add(_add(pa, _mul(E2p, va)), _mul(q2p, m)), _add(_mul(E2v, va), _mul(q2v, m))
        nc = accel(fl, par, pc[2], vc, fx, fy, W1)
        s2 = _add(na, nb)
        p = _add(_add(_add(_add(p, _mul(Ep, v)), _mul(f1p, nu)), _mul(f2p, s2)), _mul(f3p, nc))
        v = _add(_add(_add(_mul(Ev, v), _mul(f1v, nu)), _mul(f2v, s2)), _mul(f3v, nc))
    return p, v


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
    """One control period of the ideal plant for every active run (module docstring: the contract). A run's
    coefficients are read here into tuples (the scalar functions above take no arrays)."""
    model, coef, state, dist = args.model, args.coef, args.state, args.dist
    flags, g, run, Eg, wheel, rest, E = model.flags, model.g, model.run, model.Eg, model.wheel, model.rest, model.E
    C, offsets, dvals = coef.C, coef.offsets, coef.dvals
    X, tau_m, ring, hist_t, hist_U, Ud = state.X, state.tau_m, state.ring, state.hist_t, state.hist_U, state.Ud
    if flags[F_DELAYED]:
        delay_line(run, ring, hist_t, hist_U, U, t, Ud)
        U = Ud
    if flags[F_DIST]:
        disturbance_stages(dist, t, offsets, dvals)
    index = dist[5]
    S = offsets.shape[0]
    rk4 = flags[F_SCHEME] == 1
    n = (S - 1) // 2 if rk4 else S - 1
    eff = flags[F_EFFECTS] != 0
    fl = (flags[F_INCLUDE_C] != 0, eff, flags[F_COUPLED] != 0, flags[F_FRICTION] != 0)
    for b in range(X.shape[1]):
        if not active[b]:
            continue
        u = (U[b, 0], U[b, 1], U[b, 2], U[b, 3])
        R, Em, stick, tm = (0.0,) * 9, (0.0,) * 12, (0.0,) * 4, (0.0,) * 4
        if eff:                   # per-wheel motors: the voltages scaled to the nominal gain per wheel
            tm = (wheel[WH_TAU_GAIN, 0, b] * u[0], wheel[WH_TAU_GAIN, 1, b] * u[1],
                  wheel[WH_TAU_GAIN, 2, b] * u[2], wheel[WH_TAU_GAIN, 3, b] * u[3])
            for i in range(4):
                tau_m[i, b] = tm[i]
            u = (u[0] * wheel[WH_GAIN_RATIO, 0, b], u[1] * wheel[WH_GAIN_RATIO, 1, b],
                 u[2] * wheel[WH_GAIN_RATIO, 2, b], u[3] * wheel[WH_GAIN_RATIO, 3, b])
            R = (rest[0, 0, b], rest[0, 1, b], rest[0, 2, b], rest[1, 0, b], rest[1, 1, b], rest[1, 2, b],
                 rest[2, 0, b], rest[2, 1, b], rest[2, 2, b])
            Em = (E[0, 0, b], E[0, 1, b], E[0, 2, b], E[1, 0, b], E[1, 1, b], E[1, 2, b],
                  E[2, 0, b], E[2, 1, b], E[2, 2, b], E[3, 0, b], E[3, 1, b], E[3, 2, b])
            stick = (wheel[WH_STICK, 0, b], wheel[WH_STICK, 1, b], wheel[WH_STICK, 2, b], wheel[WH_STICK, 3, b])
        par = ((g[0, b], g[1, b], g[2, b]), run[RUN_KC, b], run[RUN_FC, b], R, Em, stick, tm)
        # the motor force in the robot frame (kernels.vmap.motor_force); constant over the period (zero-order hold)
        fx = motor_force(Eg[0, 0, b], Eg[1, 0, b], Eg[2, 0, b], Eg[3, 0, b], u[0], u[1], u[2], u[3])
        fy = motor_force(Eg[0, 1, b], Eg[1, 1, b], Eg[2, 1, b], Eg[3, 1, b], u[0], u[1], u[2], u[3])
        fth = motor_force(Eg[0, 2, b], Eg[1, 2, b], Eg[2, 2, b], Eg[3, 2, b], u[0], u[1], u[2], u[3])
        p, v = (X[0, b], X[1, b], X[2, b]), (X[3, b], X[4, b], X[5, b])
        if rk4:
            Ck = ((C[0, 0, b], C[0, 1, b], C[0, 2, b]), (C[1, 0, b], C[1, 1, b], C[1, 2, b]),
                  (C[2, 0, b], C[2, 1, b], C[2, 2, b]), (C[3, 0, b], C[3, 1, b], C[3, 2, b]),
                  (C[4, 0, b], C[4, 1, b], C[4, 2, b]), (C[5, 0, b], C[5, 1, b], C[5, 2, b]),
                  (C[6, 0, b], C[6, 1, b], C[6, 2, b]), (C[7, 0, b], C[7, 1, b], C[7, 2, b]),
                  (C[8, 0, b], C[8, 1, b], C[8, 2, b]), (C[9, 0, b], C[9, 1, b], C[9, 2, b]),
                  (C[10, 0, b], C[10, 1, b], C[10, 2, b]), (C[11, 0, b], C[11, 1, b], C[11, 2, b]))
            p, v = etdrk4_run(fl, par, Ck, dvals, n, index[b], fx, fy, fth, p, v)
        else:
            C2 = ((C[0, 0, b], C[0, 1, b], C[0, 2, b]), (C[1, 0, b], C[1, 1, b], C[1, 2, b]),
                  (C[2, 0, b], C[2, 1, b], C[2, 2, b]), (C[3, 0, b], C[3, 1, b], C[3, 2, b]),
                  (C[4, 0, b], C[4, 1, b], C[4, 2, b]), (C[5, 0, b], C[5, 1, b], C[5, 2, b]))
            p, v = etd2_run(fl, par, C2, dvals, n, index[b], fx, fy, fth, p, v)
        X[0, b], X[1, b], X[2, b], X[3, b], X[4, b], X[5, b] = p[0], p[1], p[2], v[0], v[1], v[2]


# ------------------------------------------------------------------ the chunk loop's plant kernels (chunk_body)
@jit
def ideal_info(pargs, q_v):
    """The ideal plant's ``PlantInfo.q_v``: the true velocity before the step (rows 3..5 of its state)."""
    X = pargs.state.X
    for b in range(q_v.shape[0]):
        for a in range(3):
            q_v[b, a] = X[3 + a, b]


@jit
def ideal_measure(pargs, q, alive):
    """The ideal plant's ``measure()``; stopped runs read 0."""
    X = pargs.state.X
    for b in range(q.shape[0]):
        for a in range(3):
            q[b, a] = X[a, b] if alive[b] else 0.0


@jit
def ideal_log(pargs, slots, j):
    """The ideal plant logs no series of its own (the loop derives the wheel speeds by eq. (4))."""


@jit
def wheels_of_state(X, dargs, t):
    """The wheels as a speed drive's encoders see them (:mod:`mecanum_twin.blocks.driver_kernels`) on a plant
    without wheel joints: each wheel's speed ``w = E R(theta)^{-1} q_v`` (eq. 4, no slip, ``dargs.E`` the plant's)
    and its angle advanced by the trapezoid over the time since the last reading,
    ``phi += (t - t_last) (w_last + w) / 2``, into ``dargs.phi``, ``dargs.w``; ``X`` (6, B) the plant's state."""
    E, phi, w = dargs.E, dargs.phi, dargs.w
    dt = t - dargs.t_last[0]
    for b in range(phi.shape[0]):
        vr0, vr1 = to_robot(math.sin(X[2, b]), math.cos(X[2, b]), X[3, b], X[4, b])
        vr2 = X[5, b]
        for i in range(4):
            wn = E[i, 0, b] * vr0 + E[i, 1, b] * vr1 + E[i, 2, b] * vr2
            phi[b, i] = phi[b, i] + 0.5 * dt * (w[b, i] + wn)
            w[b, i] = wn
    dargs.t_last[0] = t


@jit
def ideal_wheels(pargs, dargs, t):
    """The chunk loop's wheel reading of the ideal plant (:func:`wheels_of_state` of its state)."""
    wheels_of_state(pargs.state.X, dargs, t)
