"""Disturbances: eq. (26) and the payload step (Section 5). Applied by the plant, unknown to the
observer and controller."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mecanum_twin.compiled import jit
from mecanum_twin.io.tomlfile import Option


def sinusoid(A, w, phase, b, t):
    """Eq. (26): ``delta_i = A_i sin(w t + phase_i) + b_i``; numpy arrays (Sinusoidal.__call__) or scalars
    (compiled below)."""
    return A * np.sin(w * t + phase) + b


_sinusoid = jit(sinusoid)


# ------------------------------------------------------------------ the disturbances, eq. (26)
@jit
def disturbance_stages(dist, t, offsets, out):
    """Each group's delta at the stage times ``t + offsets``: ``out`` (S, 3, G). ``dist`` = ``(amp (G, 3),
    omega (G,), phase (G, 3), bias (G, 3), on (G,) int64, index (B,))``; a group with ``on`` 0 is no
    disturbance (zeros)."""
    amp, omega, phase, bias, on = dist[0], dist[1], dist[2], dist[3], dist[4]
    for g in range(amp.shape[0]):
        for s in range(offsets.shape[0]):
            ts = t + offsets[s]
            for a in range(3):
                out[s, a, g] = _sinusoid(amp[g, a], omega[g], phase[g, a], bias[g, a], ts) if on[g] else 0.0


@dataclass(frozen=True)
class Sinusoidal:
    """Eq. (26), generalized force in world frame (N, N, N m): ``delta_i = A_i sin(w t + phase_i) + b_i``.

    The paper's values are the defaults: ``5 sin(pi t/10) + 0.1``, ``-5 cos(pi t/10) + 0.1``,
    ``5 cos(pi t/10) + 0.1`` (``-cos x = sin(x - pi/2)``, ``cos x = sin(x + pi/2)``). ``OPTIONS`` declares the
    fields (a scenario's ``[disturbance]`` keys).
    """

    OPTIONS = {
        "amplitude": Option("vector", (5.0, 5.0, 5.0), "A_i", unit="N, N, N m"),
        "omega": Option("number", np.pi / 10, "w", lo=-1e3, hi=1e3, unit="rad/s"),
        "phase": Option("vector", (0.0, -np.pi / 2, np.pi / 2), "phase_i", unit="rad"),
        "bias": Option("vector", (0.1, 0.1, 0.1), "b_i", unit="N, N, N m"),
    }

    amplitude: tuple = (5.0, 5.0, 5.0)
    omega: float = np.pi / 10
    phase: tuple = (0.0, -np.pi / 2, np.pi / 2)
    bias: tuple = (0.1, 0.1, 0.1)

    def __post_init__(self):
        for k in ("amplitude", "phase", "bias"):
            object.__setattr__(self, "_" + k, np.asarray(getattr(self, k), float))

    def __call__(self, t):
        return sinusoid(self._amplitude, self.omega, self._phase, self._bias, np.asarray(t, float)[..., None])


@dataclass(frozen=True)
class NoDisturbance:
    """``delta = 0``."""

    OPTIONS = {}   # takes no keys

    def __call__(self, t):
        t = np.asarray(t, float)
        return np.zeros(t.shape + (3,))


@dataclass(frozen=True)
class PayloadStep:
    """At ``time`` the carried mass becomes ``mass`` (the paper adds 50 kg at 20 s). ``OPTIONS``: an
    ``[[events]]`` row of kind ``payload`` (``time`` is also at most the run's duration)."""

    OPTIONS = {
        "time": Option("number", None, "when", lo=0.0, unit="s", required=True),
        "mass": Option("number", None, "the mass carried from then on (not added to earlier events)", lo=0.0,
                       unit="kg", required=True),
    }

    time: float = 20.0
    mass: float = 50.0


DISTURBANCES = {"sinusoidal": Sinusoidal, "none": NoDisturbance}   # a scenario's disturbance.kind
EVENTS = {"payload": PayloadStep}                                   # a scenario's events[i].kind


class DisturbanceTable:
    """delta(t) of B runs at the plant's stage times, one evaluation per distinct disturbance (group).

    ``table(t, dt, offsets)`` is delta at the times ``t + offsets`` (the plant's stage times within the
    control step starting at ``t``), axis-major as the ideal plant keeps its state: shape (len(offsets), 3, B),
    or (..., 1) when every run has the same disturbance; :meth:`group_values` gives it per group, (S, 3, G).

    When every disturbance is a built-in one (:class:`Sinusoidal`, :class:`NoDisturbance`: :attr:`builtin`),
    the compiled :func:`~mecanum_twin.plants.ideal_kernels.disturbance_stages` evaluates them from
    :meth:`kernel_args` (the ideal plant's kernel calls it itself). Otherwise (a user's own callable, numpy) they
    are evaluated ahead for :data:`BLOCK` control steps at a time, one vectorized call per group per block.
    Step times are ``k dt`` exactly as the loop computes them, so a run's values do not depend on the block or
    the batch it falls in (and equal ``t + offsets``).
    """

    BLOCK = 500
    BUILTIN = (Sinusoidal, NoDisturbance)   # the kinds the kernel evaluates

    def __init__(self, disturbances):
        self.disturbances = list(disturbances)
        uniq: list = []
        index = []
        for d in self.disturbances:
            for g, u in enumerate(uniq):
                if u is d or (type(u) is type(d) and _same(u, d)):
                    break
            else:
                g = len(uniq)
                uniq.append(d)
            index.append(g)
        self.groups, self.index = uniq, np.array(index, np.int64)
        self.builtin = all(type(g) in self.BUILTIN for g in uniq)
        self._dist = _kernel_args(uniq if self.builtin else [], len(uniq), self.index)
        self._key = None

    @property
    def batch_size(self) -> int:
        return len(self.disturbances)

    def kernel_args(self) -> tuple:
        """``(amp (G, 3), omega (G,), phase (G, 3), bias (G, 3), on (G,), index (B,))``: the kernel's ``dist``
        (zeros, ``on`` 0, for a table that is not :attr:`builtin`)."""
        return self._dist

    def __call__(self, t: float, dt: float, offsets: np.ndarray) -> np.ndarray:
        vals = self.group_values(t, dt, offsets)
        return vals if len(self.groups) == 1 else vals[..., self.index]

    def group_values(self, t: float, dt: float, offsets: np.ndarray) -> np.ndarray:
        """delta at ``t + offsets`` per group, (S, 3, G)."""
        if self.builtin:
            offsets = np.ascontiguousarray(offsets, float)
            out = np.empty((len(offsets), 3, len(self.groups)))
            disturbance_stages(self._dist, float(t), offsets, out)
            return out
        k = round(t / dt)
        if k * dt != t:                      # off the control grid: evaluate this step alone
            return np.stack([g(t + offsets) for g in self.groups], -1)
        key = (dt, offsets.tobytes())
        if self._key != key or not 0 <= k - self._k0 < self.BLOCK:
            times = (np.arange(k, k + self.BLOCK) * dt)[:, None] + offsets
            self._vals = np.stack([g(times) for g in self.groups], -1)   # (BLOCK, S, 3, G)
            self._key, self._k0 = key, k
        return self._vals[k - self._k0]


def _kernel_args(groups, G: int, index: np.ndarray) -> tuple:
    """The kernel's ``dist`` for the built-in ``groups`` (the module docstring of mecanum_twin/plants/ideal_kernels.py)."""
    amp, phase, bias = np.zeros((G, 3)), np.zeros((G, 3)), np.zeros((G, 3))
    omega, on = np.zeros(G), np.zeros(G, np.int64)
    for g, d in enumerate(groups):
        if isinstance(d, Sinusoidal):
            amp[g], omega[g], phase[g], bias[g], on[g] = d._amplitude, d.omega, d._phase, d._bias, 1
    return amp, omega, phase, bias, on, index


def _same(a, b) -> bool:
    try:
        return bool(a == b)
    except Exception:  # noqa: BLE001 - an object without a usable == is only equal to itself
        return False
