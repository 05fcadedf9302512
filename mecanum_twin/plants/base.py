"""The plant interface: four motor voltages in, measured pose out (Fig. 2's "robot" block)."""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from ..params import Params


@dataclass
class PlantInfo:
    """Diagnostics a plant reports after each step (all in world frame, paper's convention)."""

    q_v: np.ndarray            # true generalized velocity (xdot, ydot, thetadot)
    wheel_speed: np.ndarray | None  # (4,) wheel speeds [rad/s]; None: kinematic, derived by the loop
    slip: np.ndarray | None = None  # (4,) contact slip speed [m/s] where the plant has contacts


class Plant(ABC):
    """A robot driven by motor voltages.

    ``disturbance(t) -> (3,)`` is the generalized force delta of eq. (2)/(26) in world frame.
    Blocks own their state; the loop owns time.
    """

    params: Params

    @abstractmethod
    def reset(self, q: np.ndarray, q_v: np.ndarray) -> None:
        """Place the robot at pose ``q`` with velocity ``q_v`` (world frame)."""

    @abstractmethod
    def step(self, U: np.ndarray, t: float, dt: float) -> None:
        """Hold voltages ``U`` (4,) for ``dt`` seconds starting at time ``t``."""

    @abstractmethod
    def measure(self) -> np.ndarray:
        """Measured pose ``(x, y, theta)``, theta continuous (unwrapped)."""

    @abstractmethod
    def info(self) -> PlantInfo:
        """True velocities and wheel diagnostics (not available to the controller)."""

    @abstractmethod
    def set_payload(self, mass: float) -> None:
        """Change the mass carried on the chassis (the paper's 50 kg load step)."""

    def close(self) -> None:  # noqa: B027 - optional hook
        """Release resources (viewer, files)."""
