"""Trajectory-tracking controllers (Fig. 2's controller block): PID (24), STSM (ref. [20]) and RSTSM
(20)-(22). One interface, :class:`Controller`: ``compute(t, q, est, ref, dt) -> tau`` (world frame).

Conventions (docs/equations.md): ``eps_p = q_d - q`` (measured pose), ``epshat_v = qdot_d - qhat_v``
(observer velocity). All gains act inside the ``1/g`` bracket, in acceleration units. Sign slips of the
paper are corrected so that each law is stabilizing for ``eps = q_d - q``.
"""
from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from .observers import Estimate, power_sign
from .params import ModelCoeffs, Params
from .references import RefSample

SWITCHING = ("integral", "sign")


def signed_sqrt(x):
    """``[x]^(1/2)`` (Remark 1), with sqrt rather than a general power: it runs every control step."""
    return np.copysign(np.sqrt(np.abs(x)), x)


def linear_surface(c, eps_p, epshat_v):
    """Eq. (14): ``shat = c eps_p + epshat_v``."""
    return c * eps_p + epshat_v


def double_power_surface(c, eps_p, epshat_v, beta_1: float, beta_2: float):
    """Eq. (20): ``shat = c [eps_p]^beta_1 + [epshat_v]^beta_2``."""
    return c * power_sign(eps_p, beta_1) + power_sign(epshat_v, beta_2)


def adaptive_law_rate(c_hat, eps_p, eta_delta: float, gamma: float, Delta: float):
    """Eq. (21), the rate of ``chat`` per axis (the dot is lost in the paper):
    ``chat' = eta_delta (eps_p^2 / (|eps_p| + Delta) - gamma |eps_p| chat)``."""
    a = np.abs(eps_p)
    return eta_delta * (eps_p**2 / (a + Delta) - gamma * a * c_hat)


def equivalent_control(model: ModelCoeffs, c, epshat_v, q_a_ref, q_v_hat, v):
    """Eqs. (17)-(19)/(22) bracket with the stabilizing sign:
    ``tau = (1/g)(c epshat_v + qddot_d - f(qhat_v) + v)``, ``v`` the robust (super-twisting) part."""
    return (c * epshat_v + q_a_ref - model.f(q_v_hat) + v) / model.g


class Controller(ABC):
    """Computes the generalized force ``tau`` from the measured pose, the observer estimate and the
    reference. Holds its own integral states; ``internals`` exposes them for logging."""

    name = "controller"

    def __init__(self, params: Params):
        self.params = params
        self.model = ModelCoeffs.of(params)
        self.internals: dict[str, np.ndarray] = {}

    def reset(self) -> None:
        """Clear integral states (called before a run)."""

    @abstractmethod
    def compute(self, t: float, q: np.ndarray, est: Estimate, ref: RefSample, dt: float) -> np.ndarray: ...


class PID(Controller):
    """Eq. (24): ``v = k_p eps_p + k_d epshat_v + k_I int_0^t eps_p`` (paper's minus signs dropped: they are
    destabilizing for ``eps = q_d - q``).

    ``mode="computed_torque"`` (default): ``tau = (1/g)(qddot_d - f(qhat_v) + v)``.
    ``mode="direct"``: ``tau = v`` in newtons, the literal reading; it cannot move this robot (D ~ 7 kN s/m).
    """

    name = "pid"
    MODES = ("computed_torque", "direct")

    def __init__(self, params: Params, mode: str = "computed_torque"):
        super().__init__(params)
        if mode not in self.MODES:
            raise ValueError(f"unknown PID mode {mode!r}; allowed: {', '.join(self.MODES)}")
        self.mode = mode
        self.kp, self.kd, self.ki = (np.asarray(x, float) for x in (params.k_p, params.k_d, params.k_I))
        self.reset()

    def reset(self):
        self.integral = np.zeros(3)

    def compute(self, t, q, est, ref, dt):
        eps_p = ref.q - q
        epshat_v = ref.q_v - est.q_v
        self.integral = self.integral + eps_p * dt
        v = self.kp * eps_p + self.kd * epshat_v + self.ki * self.integral
        if self.mode == "direct":
            return v
        return equivalent_control(self.model, 0.0, epshat_v, ref.q_a, est.q_v, v)


class SuperTwisting(Controller):
    """STSM, the design of ref. [20]: super-twisting on the linear surface (14).

    ``tau = (1/g)(c epshat_v + qddot_d - f(qhat_v) + k_1 [s]^(1/2) + w)`` with
    ``switching="integral"``: ``w' = k_2 sgn(s)`` (the super-twisting algorithm the gain rule belongs to), or
    ``switching="sign"``: ``w = k_2 sgn(s)`` (eqs. 19/22 read literally, with the stabilizing sign).
    """

    name = "stsm"

    def __init__(self, params: Params, switching: str = "integral"):
        super().__init__(params)
        if switching not in SWITCHING:
            raise ValueError(f"unknown switching {switching!r}; allowed: {', '.join(SWITCHING)}")
        self.switching = switching
        self.c = np.asarray(params.c, float)
        self.k1, self.k2 = np.asarray(params.k_1, float), np.asarray(params.k_2, float)
        self.reset()

    def reset(self):
        self.w = np.zeros(3)

    def surface(self, eps_p, epshat_v):
        return linear_surface(self.c, eps_p, epshat_v)

    def robust_term(self, s, dt):
        """Super-twisting part ``k_1 [s]^(1/2) + w`` (Euler on the integral state)."""
        if self.switching == "sign":
            return self.k1 * signed_sqrt(s) + self.k2 * np.sign(s)
        v = self.k1 * signed_sqrt(s) + self.w
        self.w = self.w + dt * self.k2 * np.sign(s)
        return v

    def compute(self, t, q, est, ref, dt):
        eps_p = ref.q - q
        epshat_v = ref.q_v - est.q_v
        s = self.surface(eps_p, epshat_v)
        v = self.robust_term(s, dt)
        self.internals = {"s": s}
        return equivalent_control(self.model, self.c, epshat_v, ref.q_a, est.q_v, v)


class RobustSuperTwisting(SuperTwisting):
    """RSTSM: double-power surface (20), robust adaptive law (21), control law (22).

    ``chat`` starts at ``c`` and follows (21) (Euler); it replaces ``c`` in the surface (20) and in the bracket
    of (22), where ``epshat_v`` stands for the paper's ``eps_v`` (output feedback).
    """

    name = "rstsm"

    def __init__(self, params: Params, switching: str = "integral"):
        super().__init__(params, switching)
        self.beta_1, self.beta_2 = params.beta_1, params.beta_2

    def reset(self):
        super().reset()
        self.c_hat = np.asarray(self.params.c, float).copy()

    def compute(self, t, q, est, ref, dt):
        p = self.params
        eps_p = ref.q - q
        epshat_v = ref.q_v - est.q_v
        s = double_power_surface(self.c_hat, eps_p, epshat_v, self.beta_1, self.beta_2)
        v = self.robust_term(s, dt)
        tau = equivalent_control(self.model, self.c_hat, epshat_v, ref.q_a, est.q_v, v)
        self.internals = {"s": s, "c_hat": self.c_hat}   # c_hat is rebound, never mutated
        self.c_hat = self.c_hat + dt * adaptive_law_rate(self.c_hat, eps_p, p.eta_delta, p.gamma, p.Delta)
        return tau


CONTROLLERS = {"pid": PID, "stsm": SuperTwisting, "rstsm": RobustSuperTwisting}


def make_controller(name: str, params: Params, **options) -> Controller:
    try:
        cls = CONTROLLERS[name]
    except KeyError:
        raise ValueError(f"unknown controller {name!r}; allowed: {', '.join(CONTROLLERS)}") from None
    return cls(params, **options)
