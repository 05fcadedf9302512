"""A plant driven by speed: the motor drivers (:class:`~mecanum_twin.blocks.drivers.Driver`) tick inside the
plant's step, every ``drive_period`` ``h``, each tick's voltage held for ``h`` (``plant.step(U, t + i h, h)``).

The closed loop computes the tick at the control instant itself (its voltages are the row's ``U``) and hands
it to :func:`driven_step` with the rest of the period; :func:`driver_voltages` does the whole period, the form
a replay of logged setpoints uses. The compiled chunk loop (:mod:`mecanum_twin.sim.chunk`) runs the same ticks
with the same kernels in the same order.
"""
from __future__ import annotations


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

