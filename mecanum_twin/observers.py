"""State observers (Fig. 2's observer block): the high-gain observer (8), the HOSMO of ref. [20], and an
exact pass-through for diagnosis. One interface, :class:`Observer`.

Each observer runs on the *nominal* model ``phi_0 = f(qhat_v) + g tau`` (eqs. 6-7 with the controller's
parameters): it does not know the disturbance delta, the payload, or the plant's true parameters.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

from .expint import phi_functions
from .params import ModelCoeffs, Params



@dataclass
class Estimate:
    """What the controller sees: estimated pose and velocity, plus observer internals for logging."""

    q: np.ndarray
    q_v: np.ndarray
    extra: dict = field(default_factory=dict)


def power_sign(x, p: float):
    """Remark 1: ``[x]^p = |x|^p sgn(x)``."""
    return np.copysign(np.abs(x) ** p, x)   # p > 0, so 0 maps to 0


def nominal_input(model: ModelCoeffs, q_v_hat: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """``phi_0 + lam qhat_v``: the non-stiff part of the nominal acceleration ``f(qhat_v) + g tau`` (eqs. 6-8)."""
    return model.g * (tau - model.coriolis_force(q_v_hat))


class Observer(ABC):
    """``update(q, tau, dt)`` takes the pose measured now and the generalized force applied over the last
    ``dt`` seconds, and returns the estimate for now. ``q_v_true`` is only for the exact observer."""

    name = "observer"

    def __init__(self, params: Params):
        self.params = params
        self.model = ModelCoeffs.of(params)

    @abstractmethod
    def reset(self, q: np.ndarray, q_v: np.ndarray) -> Estimate: ...

    @abstractmethod
    def update(self, q: np.ndarray, tau: np.ndarray, dt: float, q_v_true=None) -> Estimate: ...


class ExactObserver(Observer):
    """Pass-through: the true pose and velocity (diagnosis: what the controllers do with perfect state)."""

    name = "exact"

    def reset(self, q, q_v):
        return Estimate(np.array(q, float), np.array(q_v, float))

    def update(self, q, tau, dt, q_v_true=None):
        if q_v_true is None:
            raise ValueError("the exact observer needs the plant's true velocity")
        return Estimate(np.array(q, float), np.array(q_v_true, float))


class HighGainObserver(Observer):
    """Eq. (8), per axis: ``qhat_p' = qhat_v + (alpha_1/eps) e_p``, ``qhat_v' = (alpha_2/eps^2) e_p + f(qhat_v) + g tau``.

    Discretized exactly for its linear part (the observer gains and the stiff ``-lam qhat_v`` of f): over a
    step the measurement is interpolated linearly between its two samples (first-order hold) and the input
    held (it is held by the plant too). Only the small C term of f is frozen over the step.
    """

    name = "hgo"

    def __init__(self, params: Params):
        super().__init__(params)
        self.h1 = params.alpha_1 / params.eps
        self.h2 = params.alpha_2 / params.eps**2
        self._cache: dict[float, tuple] = {}

    def _coefficients(self, dt: float):
        c = self._cache.get(dt)
        if c is None:
            Phi, G0, G1 = [], [], []
            for lam in self.model.lam:
                A = np.array([[-self.h1, 1.0], [-self.h2, -lam]])
                e, p1, p2, _ = phi_functions(A, dt)
                Phi.append(e)
                G0.append(dt * p1)
                G1.append(dt * p2)
            Phi, G0, G1 = np.array(Phi), np.array(G0), np.array(G1)   # (3, 2, 2)
            bq = np.array([self.h1, self.h2])
            # z_new = Phi z + G0 (bq q0 + bu u) + G1 bq (q1 - q0), with bu = (0, 1)
            c = (Phi.transpose(1, 2, 0), (G0 @ bq).T, G0[:, :, 1].T, (G1 @ bq).T)
            self._cache[dt] = c
        return c

    def reset(self, q, q_v):
        self.z = np.stack([np.asarray(q, float), np.asarray(q_v, float)])   # (2, 3): rows qhat_p, qhat_v
        self.q_prev = np.asarray(q, float).copy()
        return Estimate(self.z[0].copy(), self.z[1].copy())

    def update(self, q, tau, dt, q_v_true=None):
        q = np.array(q, float)
        if dt > 0:
            Phi, Gq, Gu, G1q = self._coefficients(dt)
            u = nominal_input(self.model, self.z[1], np.asarray(tau, float))
            z = self.z
            self.z = (Phi * z[None]).sum(1) + Gq * self.q_prev + Gu * u + G1q * (q - self.q_prev)
        self.q_prev = q
        return Estimate(self.z[0], self.z[1])   # views of a fresh array: z is rebuilt, never mutated


class HOSMO(Observer):
    """High-order sliding-mode observer of ref. [20]: per axis a second-order robust exact (Levant)
    differentiator with a perturbation state, on the nominal model (notes, item 10):

    ``z0' = z1 + l1 L^(1/3) [e]^(2/3)``, ``z1' = z2 + phi_0 + l2 L^(2/3) [e]^(1/3)``, ``z2' = l3 L sgn(e)``,
    ``e = q - z0``. ``z1`` is the velocity estimate and ``z2`` the lumped perturbation.

    Discretized with explicit-Euler steps of at most ``max_step`` (substeps of the control period), except
    the stiff ``-lam z1`` of ``phi_0``, which is integrated exactly (exponential Euler) so the step is not
    limited by the 2 ms motor pole. A discrete sign function chatters with the step: at 5 ms the theta axis
    (L = 46) loses accuracy, hence the 1 ms default.
    """

    name = "hosmo"

    def __init__(self, params: Params, max_step: float = 1e-3):
        super().__init__(params)
        L = np.asarray(params.hosmo_L, float)
        l1, l2, l3 = params.hosmo_lambda
        self.k0, self.k1, self.k2 = l1 * L ** (1 / 3), l2 * L ** (2 / 3), l3 * L
        if not max_step > 0:
            raise ValueError(f"HOSMO max_step must be positive, got {max_step!r}")
        self.max_step = float(max_step)
        self._cache: dict[float, tuple] = {}

    def reset(self, q, q_v):
        self.z0, self.z1, self.z2 = np.array(q, float), np.array(q_v, float), np.zeros(3)
        self.q_prev = self.z0.copy()
        return Estimate(self.z0, self.z1, {"perturbation": self.z2})

    def update(self, q, tau, dt, q_v_true=None):
        q = np.array(q, float)
        tau = np.asarray(tau, float)
        if dt > 0:
            n = max(1, int(np.ceil(dt / self.max_step - 1e-9)))
            h = dt / n
            decay, gain, gain2 = self._factors(h)
            z0, z1, z2 = self.z0, self.z1, self.z2
            for i in range(n):
                qi = self.q_prev + (q - self.q_prev) * (i / n)   # measurement at the substep's start (FOH)
                e = qi - z0
                r = np.cbrt(e)                                   # [e]^(1/3); [e]^(2/3) = r |r|
                drive = z2 + nominal_input(self.model, z1, tau) + self.k1 * r
                # z0 integrates z1's exact (exponential) path over the substep, not its start value
                z0 = z0 + gain * z1 + gain2 * drive + (h * self.k0) * (r * np.abs(r))
                z1 = decay * z1 + gain * drive
                z2 = z2 + (h * self.k2) * np.sign(e)
            self.z0, self.z1, self.z2 = z0, z1, z2   # rebound, never mutated: the Estimate may keep views
        self.q_prev = q
        return Estimate(self.z0, self.z1, {"perturbation": self.z2})

    def _factors(self, h: float):
        """``e^{-lam h}``, ``int_0^h e^{-lam s} ds`` and ``int_0^h (1 - e^{-lam s})/lam ds`` per axis."""
        f = self._cache.get(h)
        if f is None:
            lam = self.model.lam
            decay = np.exp(-lam * h)
            gain = (1 - decay) / lam
            f = self._cache[h] = (decay, gain, (h - gain) / lam)
        return f


OBSERVERS = {"hgo": HighGainObserver, "hosmo": HOSMO, "exact": ExactObserver}


def make_observer(name: str, params: Params, **options) -> Observer:
    try:
        cls = OBSERVERS[name]
    except KeyError:
        raise ValueError(f"unknown observer {name!r}; allowed: {', '.join(OBSERVERS)}") from None
    return cls(params, **options)
