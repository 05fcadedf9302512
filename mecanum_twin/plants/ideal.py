"""The ideal model, eq. (2)/(5), driven by motor voltages through the inverse of eq. (23).

Integration: the model is stiff (``M/D`` about 2 ms) but its stiff part, ``-D q_v``, is linear with
constant diagonal coefficients. Exponential time differencing (Cox-Matthews ETD2RK by default, ETDRK4 as an
option) integrates that part exactly (the phi-functions come from ``scipy.linalg.expm`` of an augmented
matrix) and treats the slow remainder (rotation of the motor forces with theta, the C term, delta(t)) to
second (fourth) order. Fixed steps
keep the loop cheap; a test checks the result against ``scipy.integrate.solve_ivp`` (DOP853, rtol 1e-12).
A ``solve_ivp`` call per control period would cost more than the whole loop budget.

The effects beyond the paper that ``Params`` may switch on (per-wheel motors, dry friction ``F_c``, a motor
delay: docs/twin.md, "Effects"; docs/equations.md) are handled by :class:`_Effects` and the delay line; at
their defaults neither exists and the arithmetic is the paper's model's.
"""
from __future__ import annotations

import math

import numpy as np

from collections.abc import Sequence

from ..blocks import Option, as_batch, check_options
from ..disturbances import DisturbanceTable
from .. import expint
from ..kinematics import VoltageMap
from ..params import E_matrix, M_matrix, ModelCoeffs, Params, coriolis_xy
from .base import Plant, PlantInfo, payload_rows, per_run


def ideal_rhs(model: ModelCoeffs, vmap: VoltageMap, U, delta_fn, t: float, x: np.ndarray) -> np.ndarray:
    """Eq. (5) for one run: ``d/dt [q_p, q_v] = [q_v, f(q_v) + G (tau(U, theta) + delta(t))]`` (reference form;
    ``model`` and ``vmap`` of a batch of one, ``x`` (6,))."""
    q_v = x[None, 3:]
    tau = vmap.tau(x[None, 2], np.asarray(U, float)[None])
    return np.concatenate([x[3:], (model.f(q_v) + model.g * (tau + delta_fn(t)))[0]])


_Z = np.array([0.0, 0.0, 1.0])[:, None]


class IdealPlant(Plant):
    """Eq. (2) with ``tau`` from the voltages, for B runs; ``include_C`` keeps the paper's C term (default on).

    The state and every coefficient are kept axis-major, (3, B): each hot-loop operation is then one
    contiguous row op over the batch (numpy runs (B, 3) column ops and (B, 1) broadcasts several times slower).
    The interface stays batch-major, (B, 3)."""

    OPTIONS = {
        "include_C": Option("bool", True, "keep the C term of eq. (3)"),
        "scheme": Option("choice", "etd2", "exponential integrator: ETD2RK or ETDRK4", choices=("etd2", "etdrk4")),
    }

    def __init__(self, params: Params | Sequence[Params], disturbances, *, max_step: float = 5e-3, **options):
        """``max_step`` [s]: the longest sub-step; each control period ``dt`` is cut into the fewest equal
        sub-steps no longer than it (``ceil(dt / max_step)``, within 1e-9). ``options``: :attr:`OPTIONS`."""
        opts = check_options(type(self), options)
        self.scheme, self.include_C = opts["scheme"], opts["include_C"]
        self._advance = {"etd2": self._step_etd2, "etdrk4": self._step_etdrk4}[self.scheme]
        self.params = as_batch(params)
        self.delta = DisturbanceTable(per_run(disturbances, len(self.params)))
        self.max_step = float(max_step)
        self._history: list[tuple[float, np.ndarray]] = []   # motor_delay: the commands still to come out
        self._build()
        self._p = self._v = np.zeros((3, len(self.params)))

    def _build(self) -> None:
        self.model = ModelCoeffs.of(self.params)
        self.vmap = VoltageMap(self.params)
        self._effects = _Effects.of(self.params, self.model)   # None: the paper's model (every default)
        if self._effects is not None:
            self.model = self._effects.model
        self._g = np.ascontiguousarray(self.model.g.T)       # (3, B)
        self._kc = self.model.kc[:, 0].copy()                # (B,)
        self._cache: dict[float, tuple] = {}
        self._delays = np.array([p.motor_delay for p in self.params])
        self._delayed = bool(np.any(self._delays > 0.0))

    @property
    def x(self) -> np.ndarray:
        """The state ``[q_p, q_v]`` of each run, (B, 6)."""
        return np.concatenate([self._p, self._v]).T.copy()

    def _substeps(self, dt: float):
        """Substeps of a control period ``dt``: their number, length, the ETD coefficients (a tuple of (3, B)
        arrays, in closed form: element-wise, so a run's do not depend on the batch) and the stage offsets
        where delta is needed (ETD2RK t + i h, ETDRK4 also the midpoints)."""
        f = self._cache.get(dt)
        if f is None:
            n = max(1, math.ceil(dt / self.max_step - 1e-9))
            h = dt / n
            lam = np.ascontiguousarray(self.model.lam.T)
            if self.scheme == "etd2":
                coef, offsets = _etd2_coefficients(lam, h), h * np.arange(n + 1)
            else:
                coef, offsets = _etd_coefficients(lam, h), h * np.arange(2 * n + 1) / 2
            f = self._cache[dt] = (n, h, coef, offsets)
        return f

    def reset(self, q, q_v) -> None:
        B = len(self.params)
        self._p = np.array(np.broadcast_to(np.asarray(q, float), (B, 3)).T, order="C")
        self._v = np.array(np.broadcast_to(np.asarray(q_v, float), (B, 3)).T, order="C")
        self._history = []

    def _accel(self, theta, q_v, Fa, Fb, W):
        """The non-stiff part of q_v': ``G (R(theta) F + delta) - G C(q_v) q_v`` (``-lam q_v`` is exact), (3, B).

        ``R(theta) F = (s fx + c fy, s fy - c fx, f_theta)`` (eq. 1) is ``s Fa + c Fb`` in x, y with
        ``Fa = (fx, fy)``, ``Fb = (fy, -fx)`` (2, B); ``W`` (3, B) holds f_theta plus delta(t) at the stage time;
        ``theta`` is (B,)."""
        s, c = np.sin(theta), np.cos(theta)
        n = np.empty_like(W)
        xy = n[:2]
        np.multiply(s, Fa, out=xy)
        xy += c * Fb
        xy += W[:2]
        n[2] = W[2]
        if self.include_C:
            cx, cy = coriolis_xy(self._kc, q_v[0], q_v[1], q_v[2])
            n[0] -= cx
            n[1] -= cy                 # (C q_v)_theta = 0
        if self._effects is not None:
            self._effects.add_forces(n, s, c, q_v)
        n *= self._g
        return n

    def step(self, U, t: float, dt: float, active=None) -> None:
        if self._delayed:
            U = self._delay_line(np.asarray(U, float), t)
        if self._effects is not None:
            U = self._effects.drive(np.asarray(U, float))
        F = self.vmap.robot_force_rows(U)      # motor force in robot frame, (3, B), constant over the step (ZOH)
        n, h, coef, offsets = self._substeps(dt)
        W = self.delta(t, dt, offsets) + F * _Z   # delta + (0, 0, f_theta) at every stage time, (stages, 3, B)
        Fb = np.empty_like(F[:2])
        Fb[0] = F[1]
        np.negative(F[0], out=Fb[1])
        self._advance(F[:2], Fb, W, coef, n)

    def _step_etd2(self, Fa, Fb, W, coef, n):
        """Cox-Matthews ETD2RK: exact for the linear part, second order in the slow remainder."""
        Ep, Ev, f1p, f1v, f2p, f2v = coef
        p, v = self._p, self._v
        for i in range(n):
            nu = self._accel(p[2], v, Fa, Fb, W[i])
            pa, va = p + Ep * v + f1p * nu, Ev * v + f1v * nu
            d = self._accel(pa[2], va, Fa, Fb, W[i + 1]) - nu
            p, v = pa + f2p * d, va + f2v * d
        self._p, self._v = p, v

    def _step_etdrk4(self, Fa, Fb, W, coef, n):
        """Cox-Matthews ETDRK4: exact for the linear part, fourth order in the slow remainder."""
        (E2p, E2v, Ep, Ev, q2p, q2v, f1p, f1v, f2p, f2v, f3p, f3v) = coef
        p, v = self._p, self._v

        def acc(p, v, W):
            return self._accel(p[2], v, Fa, Fb, W)
        for i in range(n):   # delta at t_i, t_i + h/2 and t_i + h for every substep
            W0, Wm, W1 = W[2 * i], W[2 * i + 1], W[2 * i + 2]
            # e^{A s} (p, v) = (p + Ep v, Ev v); the q*, f* columns are phi-functions acting on (0, n)
            pu, vu = p + E2p * v, E2v * v
            nu = acc(p, v, W0)
            pa, va = pu + q2p * nu, vu + q2v * nu
            na = acc(pa, va, Wm)
            pb, vb = pu + q2p * na, vu + q2v * na
            nb = acc(pb, vb, Wm)
            m = 2 * nb - nu
            pc, vc = pa + E2p * va + q2p * m, E2v * va + q2v * m
            nc = acc(pc, vc, W1)
            s2 = na + nb
            p = p + Ep * v + f1p * nu + f2p * s2 + f3p * nc
            v = Ev * v + f1v * nu + f2v * s2 + f3v * nc
        self._p, self._v = p, v

    def _delay_line(self, U: np.ndarray, t: float) -> np.ndarray:
        """``motor_delay``: the voltage each run's motors get over ``[t, t + dt)``, the command of the latest step
        that started at or before ``t - delay`` (zero before the first): the delay on the step grid, exact for a
        whole number of control periods (docs/twin.md, "Effects")."""
        hist = self._history
        hist.append((t, np.array(U, float)))
        out = np.zeros_like(hist[-1][1])
        times = np.array([h[0] for h in hist])
        for i, d in enumerate(self._delays):
            k = int(np.searchsorted(times, t - d + 1e-9 * max(1.0, abs(t)), side="right")) - 1
            if k >= 0:
                out[i] = hist[k][1][i]
        keep = int(np.searchsorted(times, t - float(np.max(self._delays)) + 1e-9 * max(1.0, abs(t)), side="right")) - 1
        if keep > 0:
            del hist[:keep]
        return out

    def measure(self) -> np.ndarray:
        return self._p.T.copy()

    def info(self) -> PlantInfo:
        # wheel speeds are pure kinematics here (no slip): the loop derives them for kept runs, per chunk
        return PlantInfo(q_v=self._v.T.copy(), wheel_speed=None)

    def set_payload(self, mass, which) -> None:
        mass, which = payload_rows(mass, which, len(self.params))
        self.params = tuple(p.replace(payload_mass=float(m)) if w else p for p, m, w in zip(self.params, mass, which))
        self._build()


class _Effects:
    """The ideal plant's share of the effects the paper leaves out (docs/twin.md, "Effects"; docs/equations.md):

    * per-wheel motors (``R_a_scale`` .. ``k_v_scale``): eq. (3)'s ``D`` becomes ``r_e^2 E^T diag(d_i) E`` with
      ``d_i = k_a,i k_b,i / R_a,i + k_v,i``, and the input gain per wheel ``r_e k_a,i / R_a,i``. Its x, y diagonal
      is still isotropic (``sum d_i / r^2``), so the diagonal stays in the exactly integrated linear part (``lam``)
      and the off-diagonal rest (``D - diag D``, a few percent of it for a few-percent spread) joins the forcing
      in the robot frame;
    * Coulomb friction ``F_c`` at each wheel (Karnopp's stick-slip model): ``-F_c sign(omega_i)`` while the wheel
      turns faster than ``F_c / (r_e^2 d_i)`` (the speed at which the motor's own damping equals F_c); below that,
      the wheel sticks: friction cancels the motor torque up to F_c. A forcing term, evaluated at every stage.

    Built only for a batch with some effect (else the plant's arithmetic is the paper's, untouched)."""

    def __init__(self, model, gain_ratio, rest, E, F_c, tau_gain, w_stick):
        self.model, self.gain_ratio, self.rest, self.E = model, gain_ratio, rest, E
        self.F_c, self.tau_gain, self.w_stick = F_c, tau_gain, w_stick
        self.friction = bool(np.any(F_c > 0.0))
        self.coupled = bool(np.any(rest != 0.0))
        self.tau_m = None

    @staticmethod
    def of(ps: tuple[Params, ...], model: ModelCoeffs) -> "_Effects | None":
        if not any(p.per_wheel or p.F_c > 0.0 for p in ps):
            return None
        B = len(ps)
        lam = model.lam.copy()
        gain_ratio = np.ones((4, B))
        rest = np.zeros((3, 3, B))
        E = np.ascontiguousarray(np.array([E_matrix(p) for p in ps]).transpose(1, 2, 0))   # (4, 3, B)
        tau_gain = np.empty((4, B))     # wheel torque per volt r_e k_a,i / R_a,i
        w_stick = np.empty((4, B))
        for i, p in enumerate(ps):
            g, d = p.wheel_motor()
            tau_gain[:, i] = p.r_e * g
            w_stick[:, i] = p.F_c / (p.r_e**2 * d)
            if p.per_wheel:
                gain_ratio[:, i] = g / (p.k_a / p.R_a)
                Ei = E[:, :, i]
                D = p.r_e**2 * (Ei.T * d) @ Ei
                lam[i] = np.diag(D) / np.diag(M_matrix(p))
                rest[:, :, i] = D - np.diag(np.diag(D))
        coeffs = ModelCoeffs(g=model.g, lam=lam, kc=model.kc)
        return _Effects(coeffs, gain_ratio, rest, E, np.array([p.F_c for p in ps]), tau_gain, w_stick)

    def drive(self, U: np.ndarray) -> np.ndarray:
        """The voltages scaled to the nominal gain per wheel (the voltage map's ``r_e k_a/R_a``), (B, 4); keeps
        each wheel's motor torque ``r_e k_a,i U_i / R_a,i`` for the friction's sticking test."""
        self.tau_m = self.tau_gain * U.T
        return U * self.gain_ratio.T

    def add_forces(self, n, s, c, q_v) -> None:
        """Add the damping's off-diagonal rest and the wheels' friction, world frame, to ``n`` (3, B)."""
        vr = np.stack([s * q_v[0] - c * q_v[1], c * q_v[0] + s * q_v[1], q_v[2]])   # robot-frame velocity
        f = np.zeros_like(vr)
        if self.coupled:
            f -= np.einsum("ijb,jb->ib", self.rest, vr)
        if self.friction:
            w = np.einsum("ijb,jb->ib", self.E, vr)                                # wheel speeds (4, B)
            stick = np.abs(w) <= self.w_stick
            tau_f = np.where(stick, -np.clip(self.tau_m, -self.F_c, self.F_c), -self.F_c * np.sign(w))
            f += np.einsum("ijb,ib->jb", self.E, tau_f)                            # E^T tau_f
        n[0] += s * f[0] + c * f[1]
        n[1] += s * f[1] - c * f[0]
        n[2] += f[2]


def _phi_columns(lam: np.ndarray, h: float, kmax: int) -> tuple[list, list]:
    """Phi-functions of the per-axis linear part ``A = [[0, 1], [0, -lam]]`` (p' = v, v' = -lam v), for
    every run and axis at once: ``phi_k(hA)`` acting on a velocity is ``(h phi_{k+1}(-z), phi_k(-z))`` with
    ``z = lam h`` (A's powers are ``[[0, (-lam)^(j-1)], [0, (-lam)^j]]``). Returns the p and v entries for
    k = 0..kmax, each like ``lam``."""
    phi = expint.phi_scalar(-np.asarray(lam, float) * h, kmax + 1)
    return [h * phi[k + 1] for k in range(kmax + 1)], [phi[k] for k in range(kmax + 1)]


def _etd2_coefficients(lam: np.ndarray, h: float) -> tuple:
    """ETD2RK coefficients: e^{Ah} (p<-v, v<-v entries), h phi_1(Ah) and h phi_2(Ah) as (p, v) columns."""
    P, V = _phi_columns(lam, h, 2)
    return (P[0], V[0], h * P[1], h * V[1], h * P[2], h * V[2])


def _etd_coefficients(lam: np.ndarray, h: float) -> tuple:
    """Cox-Matthews ETDRK4 coefficients: e^{A h/2}, e^{A h} (their p<-v and v<-v entries),
    (h/2) phi_1(A h/2) and the three weights h(phi1 - 3phi2 + 4phi3), h(2phi2 - 4phi3) [shared by a and b],
    h(4phi3 - phi2), each as its (p, v) column acting on a velocity-only forcing."""
    Ph, Vh = _phi_columns(lam, h / 2, 1)
    P, V = _phi_columns(lam, h, 3)
    out = [Ph[0], Vh[0], P[0], V[0], (h / 2) * Ph[1], (h / 2) * Vh[1]]
    f1 = [h * (X[1] - 3 * X[2] + 4 * X[3]) for X in (P, V)]
    f2 = [h * 2 * (X[2] - 2 * X[3]) for X in (P, V)]
    f3 = [h * (4 * X[3] - X[2]) for X in (P, V)]
    return (*out, f1[0], f1[1], f2[0], f2[1], f3[0], f3[1])
