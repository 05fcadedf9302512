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

from mecanum_twin.blocks.base import Option, check_options
from mecanum_twin.blocks import controller_kernels as _k
from mecanum_twin.compiled import rows
from mecanum_twin.blocks.controller_kernels import (adaptive_law_rate, bracket, double_power_surface, linear_surface,
    pid_law, power_sign, signed_sqrt, super_twisting)
from mecanum_twin.blocks.observers import Estimate
from mecanum_twin.model.params import ModelCoeffs, Params, as_batch, stacked
from mecanum_twin.model.references import RefSample

SWITCHING = ("integral", "sign")


def equivalent_control(model: ModelCoeffs, c, epshat_v, q_a_ref, q_v_hat, v):
    """Eqs. (17)-(19)/(22) bracket (:func:`~mecanum_twin.blocks.controller_kernels.bracket`) on arrays:
    ``tau = (1/g)(c epshat_v + qddot_d - f(qhat_v) + v)``, ``v`` the robust (super-twisting) part."""
    return bracket(c, epshat_v, q_a_ref, model.f(q_v_hat), v, model.g)


class Controller(ABC):
    """Computes the generalized force ``tau`` (B, 3) from the measured pose (B, 3), the observer estimate and
    the reference (each field (B, 3)). Holds its own integral states; ``internals`` exposes them for logging
    (each (B, 3)).

    A speed-level controller (``DRIVE = "speed"``) returns instead the body twist in the robot frame (m/s, m/s,
    rad/s), which the loop maps to wheel-speed setpoints by eq. (4) for the plant's drivers.

    A controller class declares its options (``OPTIONS``, checked by :func:`~mecanum_twin.blocks.base.check_options`
    and by the scenario validator) and the :class:`~mecanum_twin.model.params.Params` gains it reads (``GAINS``:
    what a tune of it may change). A built-in one also has a compiled ``kernel`` and ``kernel_args`` (the
    convention: :mod:`mecanum_twin.blocks.kernels`); a controller without them runs on the Python loop."""

    name = "controller"
    OPTIONS: dict[str, Option] = {}
    GAINS: tuple[str, ...] = ()
    kernel = None                        # the compiled compute, where there is one
    INTERNALS: tuple[str, ...] = ()      # the kernel's internals_out rows, by name
    DRIVE = "voltage"                    # the drive its output needs: "voltage" (tau, eq. 23) or "speed" (a twist)
    READS_ESTIMATE = True                # whether its output depends on the observer's estimate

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

    def kernel_args(self, dt: float) -> tuple:
        """The kernel's parameter and state arrays (see :mod:`mecanum_twin.blocks.kernels`)."""
        raise NotImplementedError(f"{type(self).__name__} has no kernel")

    def _model_arrays(self) -> dict:
        m = self.model
        return dict(g=m.g, lam=m.lam, kc=m.kc)


class _Compiled(Controller):
    """A controller whose ``compute`` is its kernel's: one call per control step, outputs in new arrays."""

    def compute(self, q, est, ref, dt):
        shape = (self.batch_size, 3)
        tau = np.empty(shape)
        internals = np.empty((len(self.INTERNALS),) + shape)
        self.kernel(self.kernel_args(dt), rows(q, shape), rows(est.q_v, shape), rows(ref.q, shape),
                    rows(ref.q_v, shape), rows(ref.q_a, shape), float(dt), tau, internals)
        if self.INTERNALS:
            self.internals = dict(zip(self.INTERNALS, internals))
        return tau


class PID(_Compiled):
    """Eq. (24): ``v = k_p eps_p + k_d epshat_v + k_I int_0^t eps_p`` (paper's minus signs dropped: they are
    destabilizing for ``eps = q_d - q``).

    ``mode="computed_torque"`` (default): ``tau = (1/g)(qddot_d - f(qhat_v) + v)``.
    ``mode="direct"``: ``tau = v`` in newtons, the literal reading; it cannot move this robot (D ~ 7 kN s/m).
    """

    name = "pid"
    OPTIONS = {"mode": Option("choice", "computed_torque", "computed torque on the nominal model, or tau = v",
                              choices=("computed_torque", "direct"))}
    GAINS = ("k_p", "k_d", "k_I")
    kernel = staticmethod(_k.pid_step)

    def __init__(self, params, mode: str = "computed_torque"):
        super().__init__(params)
        self.mode = check_options(self, {"mode": mode})["mode"]
        self.kp, self.kd, self.ki = (stacked(self.runs, k) for k in ("k_p", "k_d", "k_I"))
        self.reset()

    def reset(self):
        self.integral = np.zeros((self.batch_size, 3))

    def kernel_args(self, dt):
        return _k.PidArgs(k_p=self.kp, k_d=self.kd, k_I=self.ki, integral=self.integral,
                          direct=self.mode == "direct", **self._model_arrays())


_SWITCHING = Option("choice", "integral", "super-twisting in integral form, or the literal sign form of (19)/(22)",
                    choices=SWITCHING)


class SuperTwisting(_Compiled):
    """STSM, the design of ref. [20]: super-twisting on the linear surface (14).

    ``tau = (1/g)(c epshat_v + qddot_d - f(qhat_v) + k_1 [s]^(1/2) + w)`` with
    ``switching="integral"``: ``w' = k_2 sgn(s)`` (the super-twisting algorithm the gain rule belongs to,
    Euler on the integral state), or ``switching="sign"``: ``w = k_2 sgn(s)`` (eqs. 19/22 read literally, with
    the stabilizing sign).
    """

    name = "stsm"
    OPTIONS = {"switching": _SWITCHING}
    GAINS = ("c", "k_1", "k_2")
    kernel = staticmethod(_k.stsm_step)
    INTERNALS = ("s",)

    def __init__(self, params, switching: str = "integral"):
        super().__init__(params)
        self.switching = check_options(self, {"switching": switching})["switching"]
        self.c = stacked(self.runs, "c")
        self.k1, self.k2 = stacked(self.runs, "k_1"), stacked(self.runs, "k_2")
        self.reset()

    def reset(self):
        self.w = np.zeros((self.batch_size, 3))

    def kernel_args(self, dt):
        return _k.StsmArgs(c=self.c, k_1=self.k1, k_2=self.k2, sign_form=self.switching == "sign", w=self.w,
                           **self._model_arrays())


class RobustSuperTwisting(SuperTwisting):
    """RSTSM: double-power surface (20), robust adaptive law (21), control law (22).

    ``chat`` starts at ``c`` and follows (21) (Euler); it replaces ``c`` in the surface (20) and in the bracket
    of (22), where ``epshat_v`` stands for the paper's ``eps_v`` (output feedback). ``internals["c_hat"]`` is
    the ``chat`` a step used.
    """

    name = "rstsm"
    GAINS = SuperTwisting.GAINS + ("beta_1", "beta_2", "eta_delta", "gamma", "Delta")
    kernel = staticmethod(_k.rstsm_step)
    INTERNALS = ("s", "c_hat")

    def __init__(self, params, switching: str = "integral"):
        super().__init__(params, switching)
        self.beta_1, self.beta_2 = stacked(self.runs, "beta_1"), stacked(self.runs, "beta_2")
        self.eta_delta, self.gamma, self.Delta = (stacked(self.runs, k) for k in ("eta_delta", "gamma", "Delta"))

    def reset(self):
        super().reset()
        self.c_hat = self.c.copy()

    def kernel_args(self, dt):
        return _k.RstsmArgs(k_1=self.k1, k_2=self.k2, sign_form=self.switching == "sign", w=self.w,
                            c_hat=self.c_hat, beta_1=self.beta_1, beta_2=self.beta_2, eta_delta=self.eta_delta,
                            gamma=self.gamma, Delta=self.Delta, **self._model_arrays())


class Kinematic(_Compiled):
    """The kinematic tracking law a lab runs above ros2_control's ``mecanum_drive_controller``, on a speed drive:
    the body twist ``R(theta)^{-1} (qdot_d + K (q_d - q))`` in the robot frame (the reference velocity fed forward,
    ``K = kin_k`` the pose-error gain per world axis, ``q`` the measured pose), which the loop maps to the wheels'
    setpoints ``E twist`` (eq. 4) for the motor drivers (:mod:`mecanum_twin.blocks.drivers`). It reads no
    velocity estimate and no model of the dynamics."""

    name = "kinematic"
    GAINS = ("kin_k",)
    DRIVE = "speed"
    READS_ESTIMATE = False
    kernel = staticmethod(_k.kinematic_step)

    def __init__(self, params):
        super().__init__(params)
        self.K = stacked(self.runs, "kin_k")

    def kernel_args(self, dt):
        return _k.KinematicArgs(K=self.K)
