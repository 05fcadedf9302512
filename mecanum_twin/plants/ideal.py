"""The ideal model, eq. (2)/(5), driven by motor voltages through the inverse of eq. (23).

Integration: the model is stiff (``M/D`` about 2 ms) but its stiff part, ``-D q_v``, is linear with
constant diagonal coefficients. Exponential time differencing (Cox-Matthews ETD2RK by default, ETDRK4 as an
option) integrates that part exactly (the phi-functions come from ``scipy.linalg.expm`` of an augmented
matrix) and treats the slow remainder (rotation of the motor forces with theta, the C term, delta(t)) to
second (fourth) order. Fixed steps
keep the loop cheap; a test checks the result against ``scipy.integrate.solve_ivp`` (DOP853, rtol 1e-12).
A ``solve_ivp`` call per control period would cost more than the whole loop budget.
"""
from __future__ import annotations

import math

import numpy as np

from ..expint import phi_functions
from ..kinematics import VoltageMap
from ..params import ModelCoeffs, Params
from .base import Plant, PlantInfo


def ideal_rhs(model: ModelCoeffs, vmap: VoltageMap, U, delta_fn, t: float, x: np.ndarray) -> np.ndarray:
    """Eq. (5): ``d/dt [q_p, q_v] = [q_v, f(q_v) + G (tau(U, theta) + delta(t))]`` (reference form)."""
    q_v = x[3:]
    tau = vmap.tau(x[2], U)
    return np.concatenate([q_v, model.f(q_v) + model.g * (tau + delta_fn(t))])


class IdealPlant(Plant):
    """Eq. (2) with ``tau`` from the voltages; ``include_C`` keeps the paper's C term (default on)."""

    SCHEMES = ("etd2", "etdrk4")

    def __init__(self, params: Params, disturbance, *, integration_step: float = 5e-3, include_C: bool = True,
                 scheme: str = "etd2"):
        if scheme not in self.SCHEMES:
            raise ValueError(f"unknown integration scheme {scheme!r}; allowed: {', '.join(self.SCHEMES)}")
        self.scheme = scheme
        self.params = params
        self.disturbance = disturbance
        self.h_max = float(integration_step)
        self.include_C = include_C
        self._build(params)
        self.x = np.zeros(6)

    def _build(self, params: Params) -> None:
        self.params = params
        self.model = ModelCoeffs.of(params)
        self.vmap = VoltageMap(params)
        self._cache: dict[float, tuple] = {}

    def _factors(self, h: float):
        """ETD coefficients for step h, per axis, for the linear part ``p' = v, v' = -lam v``."""
        f = self._cache.get(h)
        if f is None:
            make = _etd2_coefficients if self.scheme == "etd2" else _etd_coefficients
            f = self._cache[h] = make(self.model.lam, h)
        return f

    def reset(self, q, q_v) -> None:
        self.x = np.concatenate([np.asarray(q, float), np.asarray(q_v, float)])

    def _accel(self, theta, q_v, A, B, W):
        """The non-stiff part of q_v': ``G (R(theta) F + delta) - G C(q_v) q_v`` (``-lam q_v`` is exact).

        The robot-frame motor force F is split so that ``R(theta) F = sin A + cos B``; ``W`` holds its
        theta component plus delta(t) at the stage time.
        """
        n = np.sin(theta) * A + np.cos(theta) * B + W
        if self.include_C:
            n = n - self.model.coriolis_force(q_v)
        return self.model.g * n

    def step(self, U, t: float, dt: float) -> None:
        fx, fy, fw = np.asarray(U, float) @ self.vmap.Eg   # motor force in robot frame, constant (ZOH)
        A, B = np.array([fx, fy, 0.0]), np.array([fy, -fx, 0.0])
        n = max(1, math.ceil(dt / self.h_max - 1e-9))
        h = dt / n
        if self.scheme == "etd2":
            self._step_etd2(A, B, fw, t, h, n)
        else:
            self._step_etdrk4(A, B, fw, t, h, n)

    def _step_etd2(self, A, B, fw, t, h, n):
        """Cox-Matthews ETD2RK: exact for the linear part, second order in the slow remainder."""
        Ep, Ev, f1p, f1v, f2p, f2v = self._factors(h)
        p, v = self.x[:3], self.x[3:]
        W = self.disturbance(t + h * np.arange(n + 1))
        W[:, 2] += fw
        for i in range(n):
            nu = self._accel(p[2], v, A, B, W[i])
            pa, va = p + Ep * v + f1p * nu, Ev * v + f1v * nu
            d = self._accel(pa[2], va, A, B, W[i + 1]) - nu
            p, v = pa + f2p * d, va + f2v * d
        self.x = np.concatenate([p, v])

    def _step_etdrk4(self, A, B, fw, t, h, n):
        """Cox-Matthews ETDRK4: exact for the linear part, fourth order in the slow remainder."""
        (E2p, E2v, Ep, Ev, q2p, q2v, f1p, f1v, f2p, f2v, f3p, f3v) = self._factors(h)
        p, v = self.x[:3], self.x[3:]
        acc = self._accel
        # delta at t_i, t_i + h/2, t_i + h for every substep, in one vectorized call
        W = self.disturbance(t + h * np.arange(2 * n + 1) / 2)
        W[:, 2] += fw
        for i in range(n):
            W0, Wm, W1 = W[2 * i], W[2 * i + 1], W[2 * i + 2]
            # e^{A s} (p, v) = (p + Ep v, Ev v); the q*, f* columns are phi-functions acting on (0, n)
            pu, vu = p + E2p * v, E2v * v
            nu = acc(p[2], v, A, B, W0)
            pa, va = pu + q2p * nu, vu + q2v * nu
            na = acc(pa[2], va, A, B, Wm)
            pb, vb = pu + q2p * na, vu + q2v * na
            nb = acc(pb[2], vb, A, B, Wm)
            m = 2 * nb - nu
            pc, vc = pa + E2p * va + q2p * m, E2v * va + q2v * m
            nc = acc(pc[2], vc, A, B, W1)
            s2 = na + nb
            p = p + Ep * v + f1p * nu + f2p * s2 + f3p * nc
            v = Ev * v + f1v * nu + f2v * s2 + f3v * nc
        self.x = np.concatenate([p, v])

    def measure(self) -> np.ndarray:
        return self.x[:3].copy()

    def info(self) -> PlantInfo:
        # wheel speeds are pure kinematics here (no slip): the loop derives them for the whole run at once
        return PlantInfo(q_v=self.x[3:].copy(), wheel_speed=None)

    def set_payload(self, mass: float) -> None:
        self._build(self.params.replace(payload_mass=float(mass)))


def _phi_columns(lam: float, h: float) -> np.ndarray:
    """Phi-functions of the per-axis linear part ``A = [[0, 1], [0, -lam]]`` (p' = v, v' = -lam v)."""
    return phi_functions(np.array([[0.0, 1.0], [0.0, -lam]]), h)


def _etd2_coefficients(lam: np.ndarray, h: float) -> tuple:
    """ETD2RK coefficients per axis: e^{Ah} (p<-v, v<-v entries), h phi_1(Ah) and h phi_2(Ah) as (p, v) columns."""
    full = np.stack([_phi_columns(l_, h) for l_ in lam])
    f1, f2 = h * full[:, 1, :, 1], h * full[:, 2, :, 1]
    return (full[:, 0, 0, 1], full[:, 0, 1, 1], f1[:, 0], f1[:, 1], f2[:, 0], f2[:, 1])


def _etd_coefficients(lam: np.ndarray, h: float) -> tuple:
    """Cox-Matthews ETDRK4 coefficients per axis: e^{A h/2}, e^{A h} (their p<-v and v<-v entries),
    (h/2) phi_1(A h/2) and the three weights h(phi1 - 3phi2 + 4phi3), h(2phi2 - 4phi3) [shared by a and b],
    h(4phi3 - phi2), each as its (p, v) column acting on a velocity-only forcing."""
    half = np.stack([_phi_columns(l_, h / 2) for l_ in lam])   # (3, 4, 2, 2)
    full = np.stack([_phi_columns(l_, h) for l_ in lam])
    E2p, E2v = half[:, 0, 0, 1], half[:, 0, 1, 1]
    Ep, Ev = full[:, 0, 0, 1], full[:, 0, 1, 1]
    q2 = (h / 2) * half[:, 1, :, 1]
    p1, p2, p3 = full[:, 1, :, 1], full[:, 2, :, 1], full[:, 3, :, 1]
    f1 = h * (p1 - 3 * p2 + 4 * p3)
    f2 = h * 2 * (p2 - 2 * p3)
    f3 = h * (4 * p3 - p2)
    return (E2p, E2v, Ep, Ev, q2[:, 0], q2[:, 1], f1[:, 0], f1[:, 1], f2[:, 0], f2[:, 1], f3[:, 0], f3[:, 1])
