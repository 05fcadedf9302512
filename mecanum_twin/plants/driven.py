"""A plant driven by speed: the motor drivers (:class:`~mecanum_twin.blocks.drivers.Driver`) tick inside the
plant's step, every ``drive_period`` ``h``, each tick's voltage held for ``h`` (``plant.step(U, t + i h, h)``).

The closed loop computes the tick at the control instant itself (its voltages are the row's ``U``) and hands
it to :func:`driven_step` with the rest of the period; :func:`driver_voltages` does the whole period, the form
a replay of logged setpoints uses. The compiled chunk loop (:mod:`mecanum_twin.sim.chunk`) runs the same ticks
with the same kernels in the same order.
"""
from __future__ import annotations

from typing import ClassVar

import numpy as np


def driven_step(plant, driver, w_set, U0, t: float, dt: float, active=None) -> np.ndarray:
    """Step ``plant`` over ``[t, t + dt)`` driven by ``driver`` towards the wheel-speed setpoints ``w_set``
    (B, 4, held over the step), ``U0`` (B, 4) the voltages of the tick at ``t`` (:meth:`Driver.tick`), the
    later ticks' computed from the plant's state at each. Returns every tick's voltages, (n, B, 4)."""
    n = driver.ticks(dt)
    h = driver.period
    out = np.empty((n,) + np.shape(U0))
    out[0] = U0
    plant.step(U0, t, h, active=active)
    for i in range(1, n):
        ti = t + i * h
        out[i] = driver.tick(plant, ti, w_set)
        plant.step(out[i], ti, h, active=active)
    return out


def driver_voltages(plant, driver, w_set, t: float, dt: float, active=None) -> np.ndarray:
    """A whole step of a speed drive: the driver's tick at ``t``, then :func:`driven_step`; the plant stepped
    over ``[t, t + dt)`` and every tick's voltages returned, (n, B, 4) (a replay of wheel-speed setpoints:
    ``driver.reset(plant)`` after the plant's reset, then one call per logged step)."""
    return driven_step(plant, driver, w_set, driver.tick(plant, t, w_set), t, dt, active)


class DriverSetpoints:
    """Wheel-speed setpoints ``w_set`` (J, B, 4) [rad/s], row ``j`` held from grid point ``j`` (time ``t[j]``,
    (J,)), tracked by the plant's motor drivers ``driver``: an input kind of :mod:`mecanum_twin.sim.rollout`
    (a log's commands replayed through the drivers). ``voltages(j, plant)``: the drivers' tick at ``t[j]``
    from the plant's state there (the drivers reset at ``j = 0``, after the rollout's reset), held over the
    step, so the grid's step must be ``drive_period``; ``step(plant, j, dt, active)``: a whole step of ``dt`` with
    every tick inside it (:func:`driver_voltages`), for a coarser grid. ``table`` is None: the voltages depend on
    the plant's state."""

    kind: ClassVar[str] = "wheel_speed"
    table = None

    def __init__(self, driver, w_set, t):
        self.driver, self.w_set, self.t = driver, np.asarray(w_set, float), np.asarray(t, float)

    def voltages(self, j: int, plant) -> np.ndarray:
        if j == 0:
            self.driver.reset(plant, self.t[0])
        return self.driver.tick(plant, self.t[j], self.w_set[j])

    def step(self, plant, j: int, dt: float, active=None) -> np.ndarray:
        """Step ``plant`` from ``t[j]`` for ``dt`` through the drivers; every tick's voltages, (n, B, 4)."""
        if j == 0:
            self.driver.reset(plant, self.t[0])
        return driver_voltages(plant, self.driver, self.w_set[j], float(self.t[j]), dt, active)
