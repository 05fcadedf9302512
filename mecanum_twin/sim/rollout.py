"""Open-loop rollouts: a batch of B runs of a plant, each restarted from a given state (pose and velocity)
and driven by held inputs over a grid of the plant's step, recording pose, velocity and (where the plant
measures them) wheel speeds at every grid point. Replay (:mod:`mecanum_twin.logs.replay`) and identification
drive their plants through :func:`rollout`; so can a live twin (restart from a measured state, drive a
horizon ahead).

The grid: integer points ``grid`` (J,), increasing, in units of the step ``h``; step ``j`` runs from
``grid[j] h`` for ``(grid[j + 1] - grid[j]) h`` (every product taken as ``float(grid[j] * h)`` and
``np.diff(grid) * h``, the closed loop's own ``k h``). ``running`` (J, B): whether run ``b`` steps from
point ``j`` (a run that stopped keeps its state, as ``plant.step(..., active=...)``); ``payload`` (J, B): the
payload each run carries from point ``j`` (set on the plant where it changes).

Inputs: an input kind gives the voltages each step applies. :class:`HeldVoltages` holds given voltages;
:class:`DrivenSetpoints` holds wheel-speed setpoints that the motor drivers turn into voltages inside the
step. A kind has ``voltages(j, plant)``, the (B, 4) voltages of step ``j`` (it may read the plant's state),
and ``table``, the (J, B, 4) voltages of every step where they do not depend on the state (the compiled drive
takes them at once), else None (the Python loop then asks for each step's). A kind that steps the plant
itself (several voltages within a step) has ``start(plant)`` (after the plant's reset) and ``advance(plant,
j, t, dt, active)`` (the step from grid point ``j``), which the Python loop calls instead of ``plant.step``.

On the ideal plant the steps run in compiled calls of its own kernel (:mod:`mecanum_twin.sim.drive`): the
same numbers, and ``MECANUM_TWIN_COMPILED=0`` keeps the Python loop.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from mecanum_twin import compiled as kernels
from mecanum_twin.compiled import REPLAY_COMPILE_S, announce_compile
from mecanum_twin.model.kinematics import E_pinv_T, robot_to_world
from mecanum_twin.model.params import Params
from mecanum_twin.plants.driven import driver_voltages
from mecanum_twin.sim import drive as _kd

STRETCH = 1000    # grid steps per compiled call at most (about 30 ms at 210 runs: Ctrl-C waits no longer)


@dataclass(frozen=True)
class HeldVoltages:
    """Motor voltages ``U`` (J, B, 4) [V], row ``j`` held from grid point ``j`` to ``j + 1``."""

    U: np.ndarray
    kind: ClassVar[str] = "voltage"

    @property
    def table(self) -> np.ndarray:
        return self.U

    def voltages(self, j: int, plant) -> np.ndarray:
        return self.U[j]


@dataclass
class DrivenSetpoints:
    """Wheel-speed setpoints ``W`` (J, B, 4) [rad/s], row ``j`` held from grid point ``j`` to ``j + 1``, turned
    into voltages by ``driver`` (:class:`~mecanum_twin.blocks.drivers.Driver` of the plant's runs) at each of
    its ticks inside the step (:func:`~mecanum_twin.plants.driven.driver_voltages`: the closed loop's own
    ticks); ``integral`` (B, 4): the drivers' integrals at the start (None: zero). ``U`` (J, B, 4): the
    voltages of the tick at each grid point, filled as the rollout runs (NaN where not reached)."""

    W: np.ndarray
    driver: object
    integral: np.ndarray | None = None
    kind: ClassVar[str] = "wheel_speed"
    table: ClassVar[None] = None

    def __post_init__(self) -> None:
        self.U = np.full(np.shape(self.W), np.nan)

    def start(self, plant) -> None:
        """The drivers reset (encoders read) at the plant's reset state, ``t = 0``, their integrals zero or
        ``integral`` (B, 4) where given."""
        self.driver.reset(plant)
        if self.integral is not None:
            self.driver.args.integral[...] = self.integral

    def advance(self, plant, j: int, t: float, dt: float, active) -> None:
        """The step from grid point ``j``: ``dt / drive_period`` ticks, each's voltages held for one period."""
        self.U[j] = driver_voltages(plant, self.driver, self.W[j], t, dt, active)[0]

    def voltages(self, j: int, plant) -> np.ndarray:
        raise TypeError("DrivenSetpoints steps the plant itself (advance): several voltages within a step")


@dataclass
class Rollout:
    """What :func:`rollout` records at every grid point (J, B, ...): ``pose``, ``q_v`` (world velocity) and
    ``w``, the plant's own wheel speeds (the twin's hubs; None where not asked: the ideal model's are eq. (4)'s
    of pose and velocity, :func:`mecanum_twin.model.kinematics.wheel_speeds`). NaN after an interrupt.
    ``steps`` taken; ``interrupted``: Ctrl-C stopped it."""

    pose: np.ndarray
    q_v: np.ndarray
    w: np.ndarray | None
    steps: int = 0
    interrupted: bool = False


def velocity_from_wheels(p: Params, theta: float, w: np.ndarray) -> np.ndarray:
    """The world velocity ``q_v = R(theta) E^+ w`` of wheel speeds ``w`` (4,) [rad/s]: the no-slip inverse of
    eq. (4) (``E^+ = ((E^T)^+)^T``, :func:`~mecanum_twin.model.kinematics.E_pinv_T`), exact for wheel
    speeds in ``E``'s column space: the state a run restarts from, given a measured pose and wheel speeds."""
    return robot_to_world(theta, w @ E_pinv_T(p))


def rollout(plant, q0: np.ndarray, qv0: np.ndarray, grid: np.ndarray, h: float, inputs, *,
            running: np.ndarray | None = None, payload: np.ndarray | None = None, carried=None,
            wheels: bool = False, progress=None) -> Rollout:
    """Reset ``plant`` (B runs, made by :func:`mecanum_twin.plants.make_plant`) to ``q0``, ``qv0`` (B, 3) and
    drive it open loop by ``inputs`` over ``grid`` (the module's docstring), recording every point; ``carried``
    (B,): the payload the plant carries at reset (needed with ``payload``); ``wheels``: record the plant's own
    wheel speeds. ``progress(j, J - 1)`` now and then. Ctrl-C returns what was recorded, ``interrupted``
    set. The caller closes the plant."""
    J, B = len(grid), len(q0)
    ro = Rollout(np.full((J, B, 3), np.nan), np.full((J, B, 3), np.nan),
                 np.full((J, B, 4), np.nan) if wheels else None)
    run = _Run(grid, h, np.ones((J, B), bool) if running is None else running, inputs, payload, ro)
    try:
        plant.reset(q0, qv0)
        if hasattr(inputs, "start"):
            inputs.start(plant)
        carried = None if carried is None else np.array(carried)
        if kernels.enabled() and _kd.accepts(plant) and inputs.table is not None and not wheels:
            run.compiled(plant, carried, progress)
        else:
            run.python(plant, carried, progress)
    except KeyboardInterrupt:
        ro.interrupted = True
    return ro


class _Run:
    """One rollout's loop over the grid: the Python reference and the compiled stretches (the same bits)."""

    def __init__(self, grid, h, running, inputs, payload, ro: Rollout):
        self.grid, self.h, self.running, self.inputs, self.pay, self.ro = grid, h, running, inputs, payload, ro
        self.all_running = running.all(1)

    def _payload(self, pl, j: int, carried):
        """The payload carried from grid point ``j`` on (set on the plant where it changes there)."""
        if self.pay is not None and (self.pay[j] != carried).any():
            pl.set_payload(self.pay[j], self.pay[j] != carried)
            carried = self.pay[j].copy()
        return carried

    def python(self, pl, carried, progress) -> None:
        """The reference: per grid point, record, apply the payload, one ``pl.step`` to the next point."""
        grid, ro = self.grid, self.ro
        dts = np.diff(grid) * self.h
        advance = getattr(self.inputs, "advance", None)
        for j in range(len(grid)):
            ro.pose[j] = pl.measure()
            info = pl.info()
            ro.q_v[j] = info.q_v
            if ro.w is not None:
                ro.w[j] = info.wheel_speed
            carried = self._payload(pl, j, carried)
            if j + 1 == len(grid):
                break
            active = None if self.all_running[j] else self.running[j]
            if advance is not None:
                advance(pl, j, float(grid[j] * self.h), float(dts[j]), active)
            else:
                pl.step(self.inputs.voltages(j, pl), float(grid[j] * self.h), float(dts[j]), active=active)
            ro.steps += 1
            if progress is not None and j % 1000 == 0:
                progress(j, len(grid) - 1)

    def compiled(self, pl, carried, progress) -> None:
        """:meth:`python`'s steps in calls of :func:`mecanum_twin.sim.drive.drive`, one per stretch of equal
        step, without a payload change inside and at most :data:`STRETCH` steps (Ctrl-C lands between calls):
        the same kernel with the same arguments, so the same bits. A disturbance the plant does not evaluate
        itself (numpy: a later piece's shifted one) is evaluated ahead per step, as ``pl.step`` does."""
        announce_compile(_kd.drive, "the replay's steps", REPLAY_COMPILE_S)
        grid, ro, U = self.grid, self.ro, self.inputs.table
        J = len(grid)
        t = grid * self.h                      # float(grid[j] * h) of each step, as the Python loop has them
        dts = np.diff(grid) * self.h
        cuts = np.flatnonzero(np.diff(dts) != 0) + 1            # where the step changes
        if self.pay is not None:
            cuts = np.union1d(cuts, np.flatnonzero((self.pay[1:] != self.pay[:-1]).any(1)) + 1)
        ends = iter(np.append(cuts[cuts < J - 1], J - 1).tolist())
        ro.pose[0] = pl.measure()
        ro.q_v[0] = pl.info().q_v
        ja, end = 0, next(ends)
        while ja < J - 1:
            carried = self._payload(pl, ja, carried)
            if ja == end:
                end = next(ends)
            jb = min(end, ja + STRETCH)
            dt = float(dts[ja])
            args = pl.kernel_args(dt)
            fill = not pl.compiled
            dvals = (np.stack([pl.delta.group_values(float(t[j]), dt, args[1][1]) for j in range(ja, jb)]) if fill
                     else np.zeros((0, 0, 0, 0)))
            _kd.drive(args, U, t, self.running, dvals, fill, ro.pose, ro.q_v, ja, jb)
            ro.steps += jb - ja
            if progress is not None:
                for j in range(-(-ja // 1000) * 1000, jb, 1000):
                    progress(j, J - 1)
            ja = jb
        self._payload(pl, J - 1, carried)


__all__ = ["DrivenSetpoints", "HeldVoltages", "Rollout", "rollout", "velocity_from_wheels", "STRETCH"]
