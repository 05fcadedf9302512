"""Open-loop playback of a voltage program (docs/logs.md, "Experiment design"): :class:`VoltageProgram`, a
controller that reads a log's ``t``, ``U`` columns and returns the ``tau`` whose voltage map (eq. 23) gives
them back, so the loop of Fig. 2 applies the program's voltages on either plant.

The loop maps ``tau`` to voltages with eq. (23), ``U = R_a/(k_a r_e) (E^T)^+ R(theta)^{-1} tau``; the
controller returns the inverse, ``tau = R(theta) E^T (r_e k_a/R_a) U`` (:meth:`VoltageMap.tau`), at the same
measured heading. The round trip is the projection ``E (E^T E)^{-1} E^T`` onto ``E``'s column space and a
rotation there and back: a program in that column space (the shaped programs of :mod:`.excite`) comes back
to rounding (about 1e-15 V), not to the bit; a program's component in ``E``'s left null space (wheels that
fight) is removed by eq. (23), so the loop cannot play it (drive the plant's ``step`` directly for that, as
``python -m benchmarks study excite_slip`` does).
"""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from mecanum_twin.blocks.base import Option
from mecanum_twin.blocks.controllers import Controller
from mecanum_twin.model.kinematics import VoltageMap
from mecanum_twin.model.params import Params
from mecanum_twin.io.logfile import Log, read_log


class VoltageProgram(Controller):
    """Plays ``program`` (a :class:`~mecanum_twin.io.logfile.Log`, or the path of a CSV log) open loop: at
    loop time ``t`` the voltages of the last row with ``t_k <= t`` (row ``k`` held over ``[t_k, t_{k+1})``;
    zero before the first row, the last row held after it), returned as the ``tau`` that eq. (23) maps to
    them. Every run of a batch plays the same program. The loop's time is counted from the calls
    (``k dt`` at the ``k``-th call after :meth:`reset`, as the loop's own time grid)."""

    name = "program"
    OPTIONS = {"file": Option("path", None, "the voltage program: a CSV log (docs/logs.md) whose t and U1..U4 "
                                            "are played open loop; relative to the scenario's file")}

    def __init__(self, params: Params | Sequence[Params], file: str | Path | Log | None = None):
        super().__init__(params)
        src = file          # a scenario names a file; Python code may pass a Log itself
        if src is None:
            raise ValueError("VoltageProgram needs a program: a Log or the path of a CSV log (controller.file)")
        self.program = src if isinstance(src, Log) else read_log(src)
        self.program.require_voltage(str(src) if not isinstance(src, Log) else "log", "a voltage program")
        self.vmap = VoltageMap(self.runs)      # the loop's own map: the same nominal parameters
        self.reset()

    def reset(self) -> None:
        self._k = 0

    def voltage_at(self, t: float) -> np.ndarray:
        """The program's ``U`` (4,) held at time ``t`` [s]; a loop time within 1e-9 s of a row's time is that
        row (the loop's ``k T`` and the log's ``k dt`` agree to rounding)."""
        k = int(np.searchsorted(self.program.t, t + 1e-9, side="right")) - 1
        return np.zeros(4) if k < 0 else self.program.U[k]

    def compute(self, q, est, ref, dt):
        t = self._k * dt
        self._k += 1
        U = np.broadcast_to(self.voltage_at(t), (self.batch_size, 4))
        return self.vmap.tau(np.asarray(q)[:, 2], U)
