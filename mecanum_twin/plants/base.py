"""The plant interface: motor voltages in, measured pose out (Fig. 2's "robot" block), for a batch of runs.

Every array has a leading batch axis: ``B`` runs advance together (a single run is ``B = 1``). Run ``i`` has
its own parameters, disturbance and payload; all share the physics step and the control period.
"""
from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from ..params import Params


class PlantInfo:
    """Diagnostics a plant reports after each step (world frame, paper's convention), batched.

    ``q_v`` (B, 3): true generalized velocity (xdot, ydot, thetadot). ``wheel_speed`` (B, 4) [rad/s], or None:
    kinematic, derived by the loop. ``slip`` (B, 4) [m/s]: contact slip speed where the plant has contacts.
    ``diagnostics``: plant-specific figures, name -> (B, n), logged for kept runs (``Result.diagnostics``).
    ``slip`` and ``diagnostics`` may be given as zero-argument functions: they are then computed when first
    read (the loop reads them only when it keeps some run's series), from the plant's state at that time, so
    read them before the next step."""

    __slots__ = ("q_v", "wheel_speed", "_slip", "_diagnostics")

    def __init__(self, q_v: np.ndarray, wheel_speed: np.ndarray | None, slip=None, diagnostics=None):
        self.q_v, self.wheel_speed, self._slip, self._diagnostics = q_v, wheel_speed, slip, diagnostics

    @property
    def slip(self) -> np.ndarray | None:
        if callable(self._slip):
            self._slip = self._slip()
        return self._slip

    @property
    def diagnostics(self) -> dict | None:
        if callable(self._diagnostics):
            self._diagnostics = self._diagnostics()
        return self._diagnostics


class Plant(ABC):
    """B robots driven by motor voltages.

    ``params[i]`` and ``disturbances[i]`` are run i's truth: ``disturbance(t) -> (..., 3)`` is the
    generalized force delta of eq. (2)/(26) in world frame, vectorized over an array of times.
    Blocks own their state; the loop owns time. ``active`` (B,) bool masks runs that have stopped
    (diverged): the plant may skip them, and their state is then left as it was.
    """

    params: tuple[Params, ...]
    engine_time_s: float = 0.0   # wall time spent inside a physics engine so far (0: the plant has none)

    @property
    def batch_size(self) -> int:
        return len(self.params)

    @abstractmethod
    def reset(self, q: np.ndarray, q_v: np.ndarray) -> None:
        """Place robot i at pose ``q[i]`` with velocity ``q_v[i]`` (world frame); both (B, 3)."""

    @abstractmethod
    def step(self, U: np.ndarray, t: float, dt: float, active: np.ndarray | None = None) -> None:
        """Hold voltages ``U`` (B, 4) for ``dt`` seconds starting at time ``t``."""

    @abstractmethod
    def measure(self) -> np.ndarray:
        """True pose ``(x, y, theta)``, (B, 3), theta continuous (unwrapped). The loop's sensor adds noise."""

    @abstractmethod
    def info(self) -> PlantInfo:
        """True velocities and wheel diagnostics (not available to the controller)."""

    @abstractmethod
    def set_payload(self, mass: np.ndarray, which: np.ndarray) -> None:
        """Set the payload of the runs selected by ``which`` (B,) bool to ``mass[which]`` [kg] (the paper's
        50 kg load step)."""

    def close(self) -> None:  # noqa: B027 - optional hook
        """Release resources (viewer, threads)."""
