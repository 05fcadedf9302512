"""The controllers' laws, PID (24), STSM (14) + super-twisting, RSTSM (20)-(22) with Remark 1's powers, and
their kernels.

Each law is one numpy-generic function (numpy callers pass arrays; the kernels call it per run and axis);
each kernel follows the controller convention of :mod:`mecanum_twin.blocks.kernels`. Conventions of the
laws (signs, ``eps_p = q_d - q``, ``epshat_v = qdot_d - qhat_v``): :mod:`mecanum_twin.blocks.controllers`.

numba's cache follows this file only: after a change to ``params.drift`` or ``params.coriolis_xy`` clear the
cache (:mod:`mecanum_twin.blocks.kernels`).
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from mecanum_twin.blocks.kernels import controller_kernel
from mecanum_twin.compiled import jit, jitable
from mecanum_twin.model.params import coriolis_xy, drift
from mecanum_twin.model.vmap import to_robot


@jitable
def power_sign(x, p):
    """Remark 1: ``[x]^p = |x|^p sgn(x)``."""
    return np.copysign(np.abs(x) ** p, x)   # p > 0, so 0 maps to 0


@jitable
def signed_sqrt(x):
    """``[x]^(1/2)`` (Remark 1), with sqrt rather than a general power: it runs every control step."""
    return np.copysign(np.sqrt(np.abs(x)), x)


@jitable
def linear_surface(c, eps_p, epshat_v):
    """Eq. (14): ``shat = c eps_p + epshat_v``."""
    return c * eps_p + epshat_v


@jitable
def double_power_surface(c, eps_p, epshat_v, beta_1, beta_2):
    """Eq. (20): ``shat = c [eps_p]^beta_1 + [epshat_v]^beta_2``."""
    return c * power_sign(eps_p, beta_1) + power_sign(epshat_v, beta_2)


@jitable
def adaptive_law_rate(c_hat, eps_p, eta_delta, gamma, Delta):
    """Eq. (21), the rate of ``chat`` per axis (the dot is lost in the paper):
    ``chat' = eta_delta (eps_p^2 / (|eps_p| + Delta) - gamma |eps_p| chat)``."""
    a = np.abs(eps_p)
    return eta_delta * (eps_p**2 / (a + Delta) - gamma * a * c_hat)


@jitable
def pid_law(k_p, k_d, k_I, eps_p, epshat_v, integral):
    """Eq. (24) with the stabilizing signs: ``v = k_p eps_p + k_d epshat_v + k_I int_0^t eps_p``."""
    return k_p * eps_p + k_d * epshat_v + k_I * integral


@jitable
def super_twisting(k_1, s, w):
    """The super-twisting part of (19)/(22): ``k_1 [s]^(1/2) + w``, ``w`` its integral state (``w' = k_2
    sgn(s)``) or, in the literal sign form, ``k_2 sgn(s)`` itself."""
    return k_1 * signed_sqrt(s) + w


@jitable
def bracket(c, epshat_v, q_a_ref, f_hat, v, g):
    """Eqs. (17)-(19)/(22) with the stabilizing sign: ``tau = (1/g)(c epshat_v + qddot_d - f(qhat_v) + v)``,
    ``f_hat = f(qhat_v)`` (eq. 6) and ``v`` the robust part."""
    return (c * epshat_v + q_a_ref - f_hat + v) / g


@jitable
def kinematic_law(K, eps_p, q_v_ref):
    """The kinematic tracking law (world frame, per axis): ``v = qdot_d + K eps_p``, the reference velocity fed
    forward plus the pose error's gain; the body twist is ``R(theta)^{-1} v`` (:func:`~mecanum_twin.model.vmap.to_robot`)."""
    return q_v_ref + K * eps_p


@jit
def _coriolis_row(kc, q_v, b):
    """Run ``b``'s ``C(q_v) q_v`` (eq. 3) as a 3-tuple."""
    cx, cy = coriolis_xy(kc[b, 0], q_v[b, 0], q_v[b, 1], q_v[b, 2])
    return (cx, cy, 0.0)


@jit(inline="always")
def _twisting(k_1, k_2, sign_form, w, s, dt, b, a):
    """Run ``b``'s, axis ``a``'s super-twisting part ``v`` of STSM and RSTSM (:func:`super_twisting`): in the
    literal sign form ``k_2 sgn(s)`` itself, else the integral state ``w``, advanced by Euler after its use."""
    if sign_form:
        return super_twisting(k_1[b, a], s, k_2[b, a] * np.sign(s))
    v = super_twisting(k_1[b, a], s, w[b, a])
    w[b, a] = w[b, a] + dt * k_2[b, a] * np.sign(s)
    return v


class PidArgs(NamedTuple):
    """:func:`pid_step`'s arguments: the gains, the integral state (updated in place), ``direct`` (``tau = v``,
    else the computed-torque bracket with ``c = 0``), the nominal model (``g``, ``lam``, ``kc``)."""
    k_p: np.ndarray
    k_d: np.ndarray
    k_I: np.ndarray
    integral: np.ndarray
    direct: bool
    g: np.ndarray
    lam: np.ndarray
    kc: np.ndarray


class StsmArgs(NamedTuple):
    """:func:`stsm_step`'s arguments: the gains, ``sign_form`` (the literal sign form), the integral state ``w``
    (updated in place unless ``sign_form``), the nominal model."""
    c: np.ndarray
    k_1: np.ndarray
    k_2: np.ndarray
    sign_form: bool
    w: np.ndarray
    g: np.ndarray
    lam: np.ndarray
    kc: np.ndarray


class RstsmArgs(NamedTuple):
    """:func:`rstsm_step`'s arguments: the super-twisting gains and state as :class:`StsmArgs`, ``c_hat`` (updated
    in place), the surface's powers and the adaptive law's gains, the nominal model."""
    k_1: np.ndarray
    k_2: np.ndarray
    sign_form: bool
    w: np.ndarray
    c_hat: np.ndarray
    beta_1: np.ndarray
    beta_2: np.ndarray
    eta_delta: np.ndarray
    gamma: np.ndarray
    Delta: np.ndarray
    g: np.ndarray
    lam: np.ndarray
    kc: np.ndarray


class KinematicArgs(NamedTuple):
    """:func:`kinematic_step`'s arguments: the pose-error gain ``K`` (B, 3) [1/s]."""
    K: np.ndarray


@controller_kernel(KinematicArgs)
@jit
def kinematic_step(args, y, q_v_hat, ref_q, ref_q_v, ref_q_a, dt, tau_out, internals_out):
    """The kinematic law (:func:`kinematic_law`) at the measured pose ``y``; ``tau_out`` receives the body twist
    in the robot frame ``R(theta)^{-1} (qdot_d + K (q_d - y))`` (m/s, m/s, rad/s), ``theta`` the measured heading."""
    K = args.K
    for b in range(y.shape[0]):
        v0 = kinematic_law(K[b, 0], ref_q[b, 0] - y[b, 0], ref_q_v[b, 0])
        v1 = kinematic_law(K[b, 1], ref_q[b, 1] - y[b, 1], ref_q_v[b, 1])
        v2 = kinematic_law(K[b, 2], ref_q[b, 2] - y[b, 2], ref_q_v[b, 2])
        tau_out[b, 0], tau_out[b, 1] = to_robot(np.sin(y[b, 2]), np.cos(y[b, 2]), v0, v1)
        tau_out[b, 2] = v2


@controller_kernel(PidArgs)
@jit
def pid_step(args, y, q_v_hat, ref_q, ref_q_v, ref_q_a, dt, tau_out, internals_out):
    """PID (24), ``args`` a :class:`PidArgs`; ``integral`` (Euler) is updated in place."""
    k_p, k_d, k_I, integral, direct = args.k_p, args.k_d, args.k_I, args.integral, args.direct
    g, lam, kc = args.g, args.lam, args.kc
    for b in range(y.shape[0]):
        C = _coriolis_row(kc, q_v_hat, b)
        for a in range(3):
            eps_p = ref_q[b, a] - y[b, a]
            epshat_v = ref_q_v[b, a] - q_v_hat[b, a]
            integral[b, a] = integral[b, a] + eps_p * dt
            v = pid_law(k_p[b, a], k_d[b, a], k_I[b, a], eps_p, epshat_v, integral[b, a])
            if direct:
                tau_out[b, a] = v
            else:
                f_hat = drift(lam[b, a], g[b, a], q_v_hat[b, a], C[a])
                tau_out[b, a] = bracket(0.0, epshat_v, ref_q_a[b, a], f_hat, v, g[b, a])


@controller_kernel(StsmArgs)
@jit
def stsm_step(args, y, q_v_hat, ref_q, ref_q_v, ref_q_a, dt, tau_out, internals_out):
    """STSM: surface (14), super-twisting, bracket (22) with ``c``; ``args`` a :class:`StsmArgs`, ``w`` (Euler
    on ``w' = k_2 sgn(s)``) updated in place unless ``sign_form``. ``internals_out[0]``: ``s``."""
    c, k_1, k_2, sign_form, w = args.c, args.k_1, args.k_2, args.sign_form, args.w
    g, lam, kc = args.g, args.lam, args.kc
    for b in range(y.shape[0]):
        C = _coriolis_row(kc, q_v_hat, b)
        for a in range(3):
            eps_p = ref_q[b, a] - y[b, a]
            epshat_v = ref_q_v[b, a] - q_v_hat[b, a]
            s = linear_surface(c[b, a], eps_p, epshat_v)
            v = _twisting(k_1, k_2, sign_form, w, s, dt, b, a)
            f_hat = drift(lam[b, a], g[b, a], q_v_hat[b, a], C[a])
            tau_out[b, a] = bracket(c[b, a], epshat_v, ref_q_a[b, a], f_hat, v, g[b, a])
            internals_out[0, b, a] = s


@controller_kernel(RstsmArgs)
@jit
def rstsm_step(args, y, q_v_hat, ref_q, ref_q_v, ref_q_a, dt, tau_out, internals_out):
    """RSTSM: surface (20), super-twisting, bracket (22) with ``chat``, adaptive law (21); ``args`` a
    :class:`RstsmArgs`, ``w`` as for STSM and ``chat`` (Euler) updated in place. ``internals_out``: ``s`` and
    the ``chat`` this step used."""
    k_1, k_2, sign_form, w, c_hat = args.k_1, args.k_2, args.sign_form, args.w, args.c_hat
    beta_1, beta_2, eta_delta, gamma, Delta = args.beta_1, args.beta_2, args.eta_delta, args.gamma, args.Delta
    g, lam, kc = args.g, args.lam, args.kc
    for b in range(y.shape[0]):
        C = _coriolis_row(kc, q_v_hat, b)
        for a in range(3):
            eps_p = ref_q[b, a] - y[b, a]
            epshat_v = ref_q_v[b, a] - q_v_hat[b, a]
            ch = c_hat[b, a]
            s = double_power_surface(ch, eps_p, epshat_v, beta_1[b, a], beta_2[b, a])
            v = _twisting(k_1, k_2, sign_form, w, s, dt, b, a)
            f_hat = drift(lam[b, a], g[b, a], q_v_hat[b, a], C[a])
            tau_out[b, a] = bracket(ch, epshat_v, ref_q_a[b, a], f_hat, v, g[b, a])
            internals_out[0, b, a] = s
            internals_out[1, b, a] = ch
            c_hat[b, a] = ch + dt * adaptive_law_rate(ch, eps_p, eta_delta[b, a], gamma[b, a], Delta[b, a])
