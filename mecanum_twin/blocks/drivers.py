"""The motor drivers of a speed-driven robot (``[drive] kind = "speed"``), a block of the plant side: between the
four wheel-speed setpoints and the motor voltages that drive eq. (2)'s motors. Each wheel's driver runs a speed
loop every ``drive_period``: encoder speed, PI with feed-forward, supply limit with conditional integration,
the voltage held until the next tick (the law: :mod:`mecanum_twin.blocks.driver_kernels`; docs/equations.md).

The driver is built from the plant's parameters (a robot's own drivers: ``[plant_params]``), reads the wheels
through the plant (``plant.read_wheels(args, t)``, the plant's ``wheels`` kernel) and ticks inside the plant's
step: :func:`mecanum_twin.plants.driven.driven_step` runs the ticks of a control period.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mecanum_twin.blocks import driver_kernels as _k
from mecanum_twin.compiled import rows
from mecanum_twin.model.params import E_matrix, M_matrix, Params, as_batch, stacked

GAINS = ("drive_kp", "drive_ki", "drive_kff")   # what a tune of a speed-driven method may change (the per-wheel
                                                # factors are the robot's, for identify)


def wheel_motor_model(p: Params) -> tuple[float, float, float]:
    """One wheel's speed dynamics of eq. (2) when the four wheels drive the chassis along x together:
    ``J_w w' = b U - d w`` with ``J_w = M_11 r^2 / 4`` [kg m^2] (the chassis' share seen by one wheel, eq. (3)'s
    M), ``b = r_e k_a / R_a`` [N m/V] and ``d = r_e^2 (k_a k_b / R_a + k_v)`` [N m s/rad]. Returns
    ``(J_w, b, d)``."""
    return float(M_matrix(p)[0, 0] * p.r**2 / 4.0), p.motor_gain, p.motor_damping


def pi_design(p: Params, bandwidth: float) -> dict[str, float]:
    """A driver's PI for the wheel model :func:`wheel_motor_model`: the integral zero cancels the motor pole
    (``ki / kp = d / J_w``), so the speed loop is first order with the time constant ``1 / bandwidth``
    (``kp = bandwidth J_w / b``, ``ki = bandwidth d / b``), and the feed-forward is the motor's steady state
    (``kff = d / b``, volts per rad/s). ``bandwidth`` [rad/s]."""
    J, b, d = wheel_motor_model(p)
    return {"drive_kp": bandwidth * J / b, "drive_ki": bandwidth * d / b, "drive_kff": d / b}


class Driver:
    """The four drivers of each of B runs (``params``: the plants' parameter sets); ``U_max`` (B,) the supply
    limit (None or inf: none). :attr:`args` is the kernel's :class:`~mecanum_twin.blocks.driver_kernels.DriverArgs`
    (the block's own arrays, updated in place)."""

    GAINS = GAINS

    def __init__(self, params: Params | Sequence[Params], U_max=None):
        ps = self.runs = as_batch(params)
        B = len(ps)
        periods = {p.drive_period for p in ps}
        if len(periods) != 1:
            raise ValueError(f"the runs of a batch share drive_period; got {sorted(periods)}")
        self.period = periods.pop()
        U_max = np.broadcast_to(np.array([np.inf] * B if U_max is None else
                                         [np.inf if u is None else u for u in np.atleast_1d(U_max)], float), (B,))
        gain = lambda name: np.ascontiguousarray(stacked(ps, name, 4) * stacked(ps, f"{name}_scale", 4))  # noqa: E731
        z = lambda: np.zeros((B, 4))  # noqa: E731
        E = np.ascontiguousarray(np.array([E_matrix(p) for p in ps]).transpose(1, 2, 0))   # (4, 3, B)
        self.args = _k.DriverArgs(kp=gain("drive_kp"), ki=gain("drive_ki"), kff=gain("drive_kff"),
                                  counts=np.array([p.drive_counts for p in ps], float),
                                  U_max=np.ascontiguousarray(U_max), h=np.array([self.period]), integral=z(),
                                  count=z(), phi=z(), w=z(), t_last=np.zeros(1), w_meas=z(), E=E)

    @property
    def batch_size(self) -> int:
        return len(self.runs)

    def ticks(self, dt: float) -> int:
        """The driver's ticks in a step of ``dt`` (``dt / drive_period``, a whole number: else a ValueError)."""
        n = round(dt / self.period)
        if n < 1 or abs(n * self.period - dt) > 1e-9 * dt:
            raise ValueError(f"drive_period {self.period:g} s does not divide the step {dt:g} s")
        return n

    def reset(self, plant, t: float = 0.0) -> None:
        """Integrals to zero, the wheels read at ``t`` (the plant's state there) and the encoders' counts taken
        there."""
        a = self.args
        for x in (a.integral, a.count, a.phi, a.w, a.w_meas):
            x[...] = 0.0
        a.t_last[0] = float(t)
        plant.read_wheels(a, float(t))
        _k.encoder_reset(a)

    def tick(self, plant, t: float, w_set) -> np.ndarray:
        """The tick at time ``t``: the wheels read (the plant's state at ``t``), the voltages (B, 4) for the
        setpoints ``w_set`` (B, 4)."""
        plant.read_wheels(self.args, float(t))
        U = np.empty((self.batch_size, 4))
        _k.drive_tick(self.args, rows(w_set, (self.batch_size, 4)), U)
        return U
