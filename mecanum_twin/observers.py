"""State observers (Fig. 2's observer block): the high-gain observer (8), the HOSMO of ref. [20], and an
exact pass-through for diagnosis. One interface, :class:`Observer`.

Each observer runs on the *nominal* model ``phi_0 = f(qhat_v) + g tau`` (eqs. 6-7 with the controller's
parameters): it does not know the disturbance delta, the payload, or the plant's true parameters.
Shapes: a batch of B runs, poses and velocities (B, 3); a single run is B = 1.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .blocks import Option, as_batch, check_options, stacked
from .expint import phi_functions
from .params import ModelCoeffs, Params


@dataclass
class Estimate:
    """What the controller sees: estimated pose and velocity (B, 3)."""

    q: np.ndarray
    q_v: np.ndarray


def power_sign(x, p):
    """Remark 1: ``[x]^p = |x|^p sgn(x)``."""
    return np.copysign(np.abs(x) ** p, x)   # p > 0, so 0 maps to 0


def nominal_input(model: ModelCoeffs, q_v_hat: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """``phi_0 + lam qhat_v``: the non-stiff part of the nominal acceleration ``f(qhat_v) + g tau`` (eqs. 6-8)."""
    return model.g * (tau - model.coriolis_force(q_v_hat))


class Observer(ABC):
    """``update(q, tau, dt)`` takes the pose measured now (B, 3) and the generalized force applied over the
    last ``dt`` seconds (B, 3), and returns the estimate for now. ``q_v_true`` (B, 3) is the plant's true
    velocity: only the exact observer reads it.

    An observer class declares its options (``OPTIONS``, checked by :func:`~mecanum_twin.blocks.check_options`
    and by the scenario validator) and the :class:`~mecanum_twin.params.Params` gains it reads (``GAINS``)."""

    name = "observer"
    OPTIONS: dict[str, Option] = {}
    GAINS: tuple[str, ...] = ()

    def __init__(self, params: Params | Sequence[Params]):
        self.runs = as_batch(params)
        self.model = ModelCoeffs.of(self.runs)

    @property
    def batch_size(self) -> int:
        return len(self.runs)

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
    GAINS = ("alpha_1", "alpha_2", "eps")

    def __init__(self, params):
        super().__init__(params)
        self.h1 = stacked(self.runs, "alpha_1") / stacked(self.runs, "eps")
        self.h2 = stacked(self.runs, "alpha_2") / stacked(self.runs, "eps") ** 2
        self._cache: dict[float, tuple] = {}

    def _coefficients(self, dt: float):
        """Per run and axis, the exact discretization over ``dt``:
        ``z_new = P z + Gq q0 + Gu u + G1 (q1 - q0)`` for ``z = (qhat_p, qhat_v)``, with ``Gq = G0 bq`` and
        ``G1`` already applied to ``bq = (h1, h2)``; ten (B, 3) arrays. Runs with equal gains share one expm."""
        c = self._cache.get(dt)
        if c is None:
            out = np.empty((10,) + self.h1.shape)
            memo: dict[tuple, np.ndarray] = {}
            for b in range(self.batch_size):
                for a in range(3):
                    key = (self.h1[b, a], self.h2[b, a], self.model.lam[b, a])
                    if key not in memo:
                        h1, h2, lam = key
                        e, p1, p2, _ = phi_functions(np.array([[-h1, 1.0], [-h2, -lam]]), dt)
                        G0, G1 = dt * p1, dt * p2
                        memo[key] = np.array([
                            e[0, 0], e[0, 1], e[1, 0], e[1, 1],
                            G0[0, 0] * h1 + G0[0, 1] * h2, G0[1, 0] * h1 + G0[1, 1] * h2,   # Gq (q0 enters via bq)
                            G0[0, 1], G0[1, 1],                                             # Gu (bu = (0, 1))
                            G1[0, 0] * h1 + G1[0, 1] * h2, G1[1, 0] * h1 + G1[1, 1] * h2])  # G1 bq
                    out[:, b, a] = memo[key]
            c = self._cache[dt] = tuple(out)
        return c

    def reset(self, q, q_v):
        self.zp, self.zv = np.array(q, float), np.array(q_v, float)
        self.q_prev = self.zp.copy()
        return Estimate(self.zp, self.zv)

    def update(self, q, tau, dt, q_v_true=None):
        q = np.array(q, float)
        if dt > 0:
            P00, P01, P10, P11, Gq0, Gq1, Gu0, Gu1, G10, G11 = self._coefficients(dt)
            u = nominal_input(self.model, self.zv, np.asarray(tau, float))
            zp, zv, q0 = self.zp, self.zv, self.q_prev
            dq = q - q0
            self.zp = P00 * zp + P01 * zv + Gq0 * q0 + Gu0 * u + G10 * dq
            self.zv = P10 * zp + P11 * zv + Gq1 * q0 + Gu1 * u + G11 * dq
        self.q_prev = q
        return Estimate(self.zp, self.zv)   # rebound each step, never mutated: the Estimate may keep them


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
    OPTIONS = {"max_step": Option("number", 1e-3, "longest explicit substep", lo=0.0, lo_open=True, unit="s")}
    GAINS = ("hosmo_L", "hosmo_lambda")

    def __init__(self, params, max_step: float = 1e-3):
        super().__init__(params)
        L = stacked(self.runs, "hosmo_L")
        lam = stacked(self.runs, "hosmo_lambda")
        self.k0, self.k1, self.k2 = lam[:, 0:1] * L ** (1 / 3), lam[:, 1:2] * L ** (2 / 3), lam[:, 2:3] * L
        self.max_step = check_options(self, {"max_step": max_step})["max_step"]
        self._cache: dict[float, tuple] = {}

    def reset(self, q, q_v):
        self.z0, self.z1 = np.array(q, float), np.array(q_v, float)
        self.z2 = np.zeros_like(self.z0)
        self.q_prev = self.z0.copy()
        return Estimate(self.z0, self.z1)

    def update(self, q, tau, dt, q_v_true=None):
        q = np.array(q, float)
        tau = np.asarray(tau, float)
        if dt > 0:
            n = max(1, int(np.ceil(dt / self.max_step - 1e-9)))
            h = dt / n
            decay, gain, gain2 = self._factors(h)
            k0h, k2h = h * self.k0, h * self.k2
            z0, z1, z2 = self.z0, self.z1, self.z2
            for i in range(n):
                qi = self.q_prev + (q - self.q_prev) * (i / n)   # measurement at the substep's start (FOH)
                e = qi - z0
                r = np.cbrt(e)                                   # [e]^(1/3); [e]^(2/3) = r |r|
                drive = z2 + nominal_input(self.model, z1, tau) + self.k1 * r
                # z0 integrates z1's exact (exponential) path over the substep, not its start value
                z0 = z0 + gain * z1 + gain2 * drive + k0h * (r * np.abs(r))
                z1 = decay * z1 + gain * drive
                z2 = z2 + k2h * np.sign(e)
            self.z0, self.z1, self.z2 = z0, z1, z2   # rebound, never mutated: the Estimate may keep views
        self.q_prev = q
        return Estimate(self.z0, self.z1)

    def _factors(self, h: float):
        """``e^{-lam h}``, ``int_0^h e^{-lam s} ds`` and ``int_0^h (1 - e^{-lam s})/lam ds`` per run and axis."""
        f = self._cache.get(h)
        if f is None:
            lam = self.model.lam
            decay = np.exp(-lam * h)
            gain = (1 - decay) / lam
            f = self._cache[h] = (decay, gain, (h - gain) / lam)
        return f


OBSERVERS = {"hgo": HighGainObserver, "hosmo": HOSMO, "exact": ExactObserver}


def make_observer(name: str, params, **options) -> Observer:
    try:
        cls = OBSERVERS[name]
    except KeyError:
        raise ValueError(f"unknown observer {name!r}; allowed: {', '.join(OBSERVERS)}") from None
    return cls(params, **options)
