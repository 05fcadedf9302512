"""The plant interface: motor voltages in, measured pose out (Fig. 2's "robot" block), for a batch of runs.

Every array has a leading batch axis: ``B`` runs advance together (a single run is ``B = 1``). Run ``i`` has
its own parameters, disturbance and payload; all share the physics step and the control period.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from ..params import Params


@dataclass
class PlantInfo:
    """Diagnostics a plant reports after each step (world frame, paper's convention), batched."""

    q_v: np.ndarray                    # (B, 3) true generalized velocity (xdot, ydot, thetadot)
    wheel_speed: np.ndarray | None     # (B, 4) wheel speeds [rad/s]; None: kinematic, derived by the loop
    slip: np.ndarray | None = None     # (B, 4) contact slip speed [m/s] where the plant has contacts
    extra: dict | None = None          # plant-specific diagnostics, name -> (B, n), logged for kept runs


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
