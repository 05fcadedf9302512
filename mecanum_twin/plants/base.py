"""The plant interface: motor voltages in, measured pose out (Fig. 2's "robot" block), for a batch of runs.

The batch convention, followed by both plants (and by the observers and controllers, through
:func:`~mecanum_twin.model.params.as_batch`):

* ``B`` runs advance together; a single run is a batch of one. ``params`` is a sequence of B :class:`Params`
  or one ``Params`` (then B = 1), never anything else (:func:`~mecanum_twin.model.params.as_batch`).
* ``disturbances`` is a sequence of B callables ``delta(t)``, or one callable shared by all B runs
  (:func:`per_run`).
* Every array in or out has the batch as its leading axis: pose and velocities (B, 3), voltages (B, 4), a
  figure with one value per run (B,) (``chassis_height()``); a per-step diagnostic series is (B, n), n = 1 for
  a scalar figure. ``reset`` also takes one (3,) pose or velocity for every run.
* A payload is per run: ``set_payload(mass, which)`` with ``mass`` (B,) or one number, ``which`` (B,) bool
  or one bool (:func:`payload_rows`).
* Runs share the control period ``dt`` of ``step`` and the plant's step: the ideal plant's ``max_step`` is a
  maximum (each period is cut into the fewest equal sub-steps no longer than it); the twin's
  ``physics_step`` is MuJoCo's exact time step (each period must be a whole number of them).
  :func:`~mecanum_twin.plants.make_plant` takes the scenario's ``integration_step`` and gives it to each
  plant as that.
"""
from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from mecanum_twin.model.params import Params


def per_run(disturbances, batch_size: int) -> tuple:
    """The disturbance of each of ``batch_size`` runs: one callable is shared by all, a sequence must have one
    per run (a ValueError otherwise)."""
    ds = (disturbances,) * batch_size if callable(disturbances) else tuple(disturbances)
    if len(ds) != batch_size:
        raise ValueError(f"need one disturbance per run: {batch_size} parameter sets, {len(ds)} disturbances")
    return ds


def payload_rows(mass, which, batch_size: int) -> tuple[np.ndarray, np.ndarray]:
    """``set_payload``'s arguments as (B,) arrays: the mass of each run [kg] and whether it changes."""
    return (np.broadcast_to(np.asarray(mass, float), (batch_size,)),
            np.broadcast_to(np.asarray(which, bool), (batch_size,)))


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
    # a batch on several threads (mecanum_twin.sim.threads): the fewest runs worth a thread of their own on the
    # compiled path (0: never split, as for a plant of the user's own), and whether the plant takes a
    # ``threads`` option for a pool of its own
    RUNS_PER_THREAD: int = 0
    POOL_THREADS: bool = False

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
        50 kg load step); :func:`payload_rows` reads the arguments."""

    def close(self) -> None:  # noqa: B027 - optional hook
        """Release resources (viewer, threads)."""
