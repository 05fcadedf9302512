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

from mecanum_twin.blocks.base import Option, check_options
from mecanum_twin.model.expint import phi_functions
from mecanum_twin.blocks import observer_kernels as _k
from mecanum_twin.compiled import rows
from mecanum_twin.blocks.controller_kernels import power_sign  # noqa: F401 (Remark 1, here for its callers)
from mecanum_twin.blocks.observer_kernels import nominal_accel
from mecanum_twin.model.params import ModelCoeffs, Params, as_batch, stacked


@dataclass
class Estimate:
    """What the controller sees: estimated pose and velocity (B, 3)."""

    q: np.ndarray
    q_v: np.ndarray


def nominal_input(model: ModelCoeffs, q_v_hat: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """``phi_0 + lam qhat_v``: the non-stiff part of the nominal acceleration ``f(qhat_v) + g tau`` (eqs. 6-8),
    on arrays (:func:`~mecanum_twin.blocks.observer_kernels.nominal_accel`)."""
    return nominal_accel(model.g, tau, model.coriolis_force(q_v_hat))


class Observer(ABC):
    """``update(q, tau, dt)`` takes the pose measured now (B, 3) and the generalized force applied over the
    last ``dt`` seconds (B, 3), and returns the estimate for now. ``q_v_true`` (B, 3) is the plant's true
    velocity: only the exact observer reads it.

    An observer class declares its options (``OPTIONS``, checked by :func:`~mecanum_twin.blocks.base.check_options`
    and by the scenario validator) and the :class:`~mecanum_twin.model.params.Params` gains it reads (``GAINS``).
    A built-in one also has a compiled ``kernel`` and ``kernel_args`` (the convention:
    :mod:`mecanum_twin.blocks.kernels`); an observer without them runs on the Python loop."""

    name = "observer"
    OPTIONS: dict[str, Option] = {}
    GAINS: tuple[str, ...] = ()
    kernel = None                        # the compiled update, where there is one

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

    def kernel_args(self, dt: float) -> tuple:
        """The kernel's parameter and state arrays (see :mod:`mecanum_twin.blocks.kernels`)."""
        raise NotImplementedError(f"{type(self).__name__} has no kernel")


class _Compiled(Observer):
    """An observer whose ``update`` is its kernel's; the estimate comes in new arrays (an :class:`Estimate`
    kept by the caller is never changed afterwards)."""

    def update(self, q, tau, dt, q_v_true=None):
        shape = (self.batch_size, 3)
        est = Estimate(np.empty(shape), np.empty(shape))
        true = self._true_velocity(q_v_true, shape)
        self.kernel(self.kernel_args(dt), rows(q, shape), rows(tau, shape), true, float(dt), est.q, est.q_v)
        return est

    def _true_velocity(self, q_v_true, shape):
        return _NO_VELOCITY

    def _state(self, x) -> np.ndarray:
        """An initial state (B, 3), a new array."""
        return np.array(rows(x, (self.batch_size, 3)))


_NO_VELOCITY = np.zeros((0, 3))      # what the observers that do not read it get for the true velocity


class ExactObserver(_Compiled):
    """Pass-through: the true pose and velocity (diagnosis: what the controllers do with perfect state)."""

    name = "exact"
    kernel = staticmethod(_k.exact_step)

    def reset(self, q, q_v):
        return Estimate(self._state(q), self._state(q_v))

    def _true_velocity(self, q_v_true, shape):
        if q_v_true is None:
            raise ValueError("the exact observer needs the plant's true velocity")
        return rows(q_v_true, shape)

    def kernel_args(self, dt):
        return _k.ExactArgs()


class HighGainObserver(_Compiled):
    """Eq. (8), per axis: ``qhat_p' = qhat_v + (alpha_1/eps) e_p``, ``qhat_v' = (alpha_2/eps^2) e_p + f(qhat_v) + g tau``.

    Discretized exactly for its linear part (the observer gains and the stiff ``-lam qhat_v`` of f): over a
    step the measurement is interpolated linearly between its two samples (first-order hold) and the input
    held (it is held by the plant too). Only the small C term of f is frozen over the step.
    """

    name = "hgo"
    GAINS = ("alpha_1", "alpha_2", "eps")
    kernel = staticmethod(_k.hgo_step)

    def __init__(self, params):
        super().__init__(params)
        self.h1 = stacked(self.runs, "alpha_1") / stacked(self.runs, "eps")
        self.h2 = stacked(self.runs, "alpha_2") / stacked(self.runs, "eps") ** 2
        self._cache: dict[float, np.ndarray] = {}

    def _coefficients(self, dt: float) -> np.ndarray:
        """Per run and axis, the exact discretization over ``dt``:
        ``z_new = P z + Gq q0 + Gu u + G1 (q1 - q0)`` for ``z = (qhat_p, qhat_v)``, with ``Gq = G0 bq`` and
        ``G1`` already applied to ``bq = (h1, h2)``; (10, B, 3), in :func:`~mecanum_twin.blocks.observer_kernels.
        hgo_update`'s order. Runs with equal gains share one expm."""
        c = self._cache.get(dt)
        if c is None:
            out = np.empty((10,) + self.h1.shape)
            if dt > 0:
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
                                G0[0, 0] * h1 + G0[0, 1] * h2, G0[1, 0] * h1 + G0[1, 1] * h2,   # Gq (q0 via bq)
                                G0[0, 1], G0[1, 1],                                             # Gu (bu = (0, 1))
                                G1[0, 0] * h1 + G1[0, 1] * h2, G1[1, 0] * h1 + G1[1, 1] * h2])  # G1 bq
                        out[:, b, a] = memo[key]
            else:                                   # no step: the kernel only takes the measurement
                out[:] = 0.0
            c = self._cache[dt] = out
        return c

    def reset(self, q, q_v):
        self.zp, self.zv = self._state(q), self._state(q_v)
        self.q_prev = self.zp.copy()
        return Estimate(self.zp.copy(), self.zv.copy())

    def kernel_args(self, dt):
        m = self.model
        return _k.HgoArgs(coef=self._coefficients(dt), zp=self.zp, zv=self.zv, q_prev=self.q_prev, g=m.g, kc=m.kc)


class HOSMO(_Compiled):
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
    kernel = staticmethod(_k.hosmo_step)

    def __init__(self, params, max_step: float = 1e-3):
        super().__init__(params)
        L = stacked(self.runs, "hosmo_L")
        lam = stacked(self.runs, "hosmo_lambda")
        self.k0, self.k1, self.k2 = lam[:, 0:1] * L ** (1 / 3), lam[:, 1:2] * L ** (2 / 3), lam[:, 2:3] * L
        self.max_step = check_options(self, {"max_step": max_step})["max_step"]
        self._cache: dict[float, tuple] = {}

    def reset(self, q, q_v):
        self.z0, self.z1 = self._state(q), self._state(q_v)
        self.z2 = np.zeros_like(self.z0)
        self.q_prev = self.z0.copy()
        return Estimate(self.z0.copy(), self.z1.copy())

    def kernel_args(self, dt):
        n = max(1, int(np.ceil(dt / self.max_step - 1e-9))) if dt > 0 else 0
        h = dt / n if n else 0.0
        decay, gain, gain2 = self._factors(h)
        m = self.model
        return _k.HosmoArgs(n=n, h=h, decay=decay, gain=gain, gain2=gain2, k0=self.k0, k1=self.k1, k2=self.k2,
                            z0=self.z0, z1=self.z1, z2=self.z2, q_prev=self.q_prev, g=m.g, kc=m.kc)

    def _factors(self, h: float):
        """``e^{-lam h}``, ``int_0^h e^{-lam s} ds`` and ``int_0^h (1 - e^{-lam s})/lam ds`` per run and axis."""
        f = self._cache.get(h)
        if f is None:
            lam = self.model.lam
            decay = np.exp(-lam * h)
            gain = (1 - decay) / lam
            f = self._cache[h] = (decay, gain, (h - gain) / lam)
        return f
