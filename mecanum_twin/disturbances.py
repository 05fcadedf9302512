"""Disturbances: eq. (26) and the payload step (Section 5). Applied by the plant, unknown to the
observer and controller."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Sinusoidal:
    """Eq. (26), generalized force in world frame (N, N, N m): ``delta_i = A_i sin(w t + phase_i) + b_i``.

    The paper's values are the defaults: ``5 sin(pi t/10) + 0.1``, ``-5 cos(pi t/10) + 0.1``,
    ``5 cos(pi t/10) + 0.1`` (``-cos x = sin(x - pi/2)``, ``cos x = sin(x + pi/2)``).
    """

    amplitude: tuple = (5.0, 5.0, 5.0)
    omega: float = np.pi / 10
    phase: tuple = (0.0, -np.pi / 2, np.pi / 2)
    bias: tuple = (0.1, 0.1, 0.1)

    def __post_init__(self):
        for k in ("amplitude", "phase", "bias"):
            object.__setattr__(self, "_" + k, np.asarray(getattr(self, k), float))

    def __call__(self, t):
        t = np.asarray(t, float)[..., None]
        return self._amplitude * np.sin(self.omega * t + self._phase) + self._bias


class NoDisturbance:
    """``delta = 0``."""

    _zero = np.zeros(3)

    def __call__(self, t):
        t = np.asarray(t, float)
        return np.zeros(t.shape + (3,)) if t.ndim else self._zero


@dataclass(frozen=True)
class PayloadStep:
    """At ``time`` the carried mass becomes ``mass`` (the paper adds 50 kg at 20 s)."""

    time: float = 20.0
    mass: float = 50.0
