"""Trajectory-tracking controllers (Fig. 2's controller block): PID (24), STSM (ref. [20]) and RSTSM
(20)-(22). One interface, :class:`Controller`: ``compute(q, est, ref, dt) -> tau`` (world frame, (B, 3)).

Conventions (docs/equations.md): ``eps_p = q_d - q`` (measured pose), ``epshat_v = qdot_d - qhat_v``
(observer velocity). All gains act inside the ``1/g`` bracket, in acceleration units. Sign slips of the
paper are corrected so that each law is stabilizing for ``eps = q_d - q``.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence

import numpy as np

from .blocks import Option, as_batch, check_options, stacked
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


def double_power_surface(c, eps_p, epshat_v, beta_1, beta_2):
    """Eq. (20): ``shat = c [eps_p]^beta_1 + [epshat_v]^beta_2``."""
    return c * power_sign(eps_p, beta_1) + power_sign(epshat_v, beta_2)


def adaptive_law_rate(c_hat, eps_p, eta_delta, gamma, Delta):
    """Eq. (21), the rate of ``chat`` per axis (the dot is lost in the paper):
    ``chat' = eta_delta (eps_p^2 / (|eps_p| + Delta) - gamma |eps_p| chat)``."""
    a = np.abs(eps_p)
    return eta_delta * (eps_p**2 / (a + Delta) - gamma * a * c_hat)


def equivalent_control(model: ModelCoeffs, c, epshat_v, q_a_ref, q_v_hat, v):
    """Eqs. (17)-(19)/(22) bracket with the stabilizing sign:
    ``tau = (1/g)(c epshat_v + qddot_d - f(qhat_v) + v)``, ``v`` the robust (super-twisting) part."""
    return (c * epshat_v + q_a_ref - model.f(q_v_hat) + v) / model.g


class Controller(ABC):
    """Computes the generalized force ``tau`` (B, 3) from the measured pose (B, 3), the observer estimate and
    the reference (each field (B, 3)). Holds its own integral states; ``internals`` exposes them for logging
    (each (B, 3)).

    A controller class declares its options (``OPTIONS``, checked by :func:`~mecanum_twin.blocks.check_options`
    and by the scenario validator) and the :class:`~mecanum_twin.params.Params` gains it reads (``GAINS``:
    what a tune of it may change)."""

    name = "controller"
    OPTIONS: dict[str, Option] = {}
    GAINS: tuple[str, ...] = ()

    def __init__(self, params: Params | Sequence[Params]):
        self.runs = as_batch(params)
        self.model = ModelCoeffs.of(self.runs)
        self.internals: dict[str, np.ndarray] = {}

    @property
    def batch_size(self) -> int:
        return len(self.runs)

    def reset(self) -> None:
        """Clear integral states (called before a run)."""

    @abstractmethod
    def compute(self, q: np.ndarray, est: Estimate, ref: RefSample, dt: float) -> np.ndarray: ...


class PID(Controller):
    """Eq. (24): ``v = k_p eps_p + k_d epshat_v + k_I int_0^t eps_p`` (paper's minus signs dropped: they are
    destabilizing for ``eps = q_d - q``).

    ``mode="computed_torque"`` (default): ``tau = (1/g)(qddot_d - f(qhat_v) + v)``.
    ``mode="direct"``: ``tau = v`` in newtons, the literal reading; it cannot move this robot (D ~ 7 kN s/m).
    """

    name = "pid"
    OPTIONS = {"mode": Option("choice", "computed_torque", "computed torque on the nominal model, or tau = v",
                              choices=("computed_torque", "direct"))}
    GAINS = ("k_p", "k_d", "k_I")

    def __init__(self, params, mode: str = "computed_torque"):
        super().__init__(params)
        self.mode = check_options(self, {"mode": mode})["mode"]
        self.kp, self.kd, self.ki = (stacked(self.runs, k) for k in ("k_p", "k_d", "k_I"))
        self.reset()

    def reset(self):
        self.integral = np.zeros((self.batch_size, 3))

    def compute(self, q, est, ref, dt):
        eps_p = ref.q - q
        epshat_v = ref.q_v - est.q_v
        self.integral = self.integral + eps_p * dt
        v = self.kp * eps_p + self.kd * epshat_v + self.ki * self.integral
        if self.mode == "direct":
            return v
        return equivalent_control(self.model, 0.0, epshat_v, ref.q_a, est.q_v, v)


_SWITCHING = Option("choice", "integral", "super-twisting in integral form, or the literal sign form of (19)/(22)",
                    choices=SWITCHING)


class SuperTwisting(Controller):
    """STSM, the design of ref. [20]: super-twisting on the linear surface (14).

    ``tau = (1/g)(c epshat_v + qddot_d - f(qhat_v) + k_1 [s]^(1/2) + w)`` with
    ``switching="integral"``: ``w' = k_2 sgn(s)`` (the super-twisting algorithm the gain rule belongs to), or
    ``switching="sign"``: ``w = k_2 sgn(s)`` (eqs. 19/22 read literally, with the stabilizing sign).
    """

    name = "stsm"
    OPTIONS = {"switching": _SWITCHING}
    GAINS = ("c", "k_1", "k_2")

    def __init__(self, params, switching: str = "integral"):
        super().__init__(params)
        self.switching = check_options(self, {"switching": switching})["switching"]
        self.c = stacked(self.runs, "c")
        self.k1, self.k2 = stacked(self.runs, "k_1"), stacked(self.runs, "k_2")
        self.reset()

    def reset(self):
        self.w = np.zeros((self.batch_size, 3))

    def surface(self, eps_p, epshat_v):
        return linear_surface(self.c, eps_p, epshat_v)

    def robust_term(self, s, dt):
        """Super-twisting part ``k_1 [s]^(1/2) + w`` (Euler on the integral state)."""
        if self.switching == "sign":
            return self.k1 * signed_sqrt(s) + self.k2 * np.sign(s)
        v = self.k1 * signed_sqrt(s) + self.w
        self.w = self.w + dt * self.k2 * np.sign(s)
        return v

    def compute(self, q, est, ref, dt):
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
    GAINS = SuperTwisting.GAINS + ("beta_1", "beta_2", "eta_delta", "gamma", "Delta")

    def __init__(self, params, switching: str = "integral"):
        super().__init__(params, switching)
        self.beta_1, self.beta_2 = stacked(self.runs, "beta_1"), stacked(self.runs, "beta_2")
        self.eta_delta, self.gamma, self.Delta = (stacked(self.runs, k) for k in ("eta_delta", "gamma", "Delta"))

    def reset(self):
        super().reset()
        self.c_hat = self.c.copy()

    def compute(self, q, est, ref, dt):
        eps_p = ref.q - q
        epshat_v = ref.q_v - est.q_v
        s = double_power_surface(self.c_hat, eps_p, epshat_v, self.beta_1, self.beta_2)
        v = self.robust_term(s, dt)
        tau = equivalent_control(self.model, self.c_hat, epshat_v, ref.q_a, est.q_v, v)
        self.internals = {"s": s, "c_hat": self.c_hat}   # c_hat is rebound, never mutated
        self.c_hat = self.c_hat + dt * adaptive_law_rate(self.c_hat, eps_p, self.eta_delta, self.gamma, self.Delta)
        return tau


from .logs.playback import VoltageProgram  # noqa: E402  (here, below Controller, which it subclasses)

CONTROLLERS = {"pid": PID, "stsm": SuperTwisting, "rstsm": RobustSuperTwisting, "program": VoltageProgram}


def make_controller(name: str, params, **options) -> Controller:
    try:
        cls = CONTROLLERS[name]
    except KeyError:
        raise ValueError(f"unknown controller {name!r}; allowed: {', '.join(CONTROLLERS)}") from None
    return cls(params, **options)
