"""What a run gives: :class:`Result` (its series, status and metrics) and :class:`BatchResult`."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mecanum_twin.sim.metrics import tracking_error
from mecanum_twin.sim.scenario import Scenario
from mecanum_twin.sim.series import ARRAYS, GROUPS, SERIES

STATUSES = ("complete", "diverged", "interrupted", "error")


@dataclass
class Result:
    """One run: its time series (row k is time t[k]; ``tau``/``U`` are the inputs held over [t_k, t_k+1)) and
    ``metrics``. Every series of :data:`mecanum_twin.sim.series.SERIES` is an attribute (``res.q``, ``res.U``,
    ``res.internals``, ``res.diagnostics``, ...; an optional one absent from the run, as ``slip`` on the
    ideal plant, is None). Runs a batch did not keep have empty (0-row) series and their metrics only.

    ``status``: ``complete``, ``diverged``, ``interrupted`` (Ctrl-C), or ``error`` (a runner's record of a
    run that raised); ``message`` says why in words."""

    series: dict            # name -> (n, width) array (``t``: (n,)); group name -> {member: (n, k)}
    status: str
    message: str            # "complete", or why not: "diverged at t = ...", "interrupted at t = ..."
    method: str
    plant: str
    wall_time_s: float
    scenario: Scenario | None = field(default=None, repr=False)
    metrics: dict = field(default_factory=dict)
    engine_time_s: float = 0.0   # this run's share (1/B) of the batch's time inside the physics engine
    compile_s: float = 0.0       # the batch's time compiling kernels or loading them from numba's cache, before
                                 # its first steps: not in wall_time_s nor in metrics["realtime_factor"]

    def __post_init__(self):
        if self.status not in STATUSES:
            raise ValueError(f"Result.status {self.status!r}: one of {', '.join(STATUSES)}")

    @property
    def complete(self) -> bool:
        return self.status == "complete"

    @property
    def error(self) -> np.ndarray:
        return tracking_error(self.q_ref, self.q)

    @classmethod
    def empty(cls, **kw) -> "Result":
        """A run whose series were not kept: 0-row arrays (absent optional ones None), empty groups."""
        series = {s.name: np.zeros((0,) if s.name == "t" else (0, s.width)) for s in ARRAYS if not s.optional}
        series.update({g.name: {} for g in GROUPS})
        return cls(series=series, **kw)


def _attribute(name: str, doc: str) -> property:
    return property(lambda self: self.series.get(name), doc=doc)


for _s in SERIES:                   # res.q, res.internals, ...: one attribute per declared series
    setattr(Result, _s.name, _attribute(_s.name, _s.about))


class BatchResult(list):
    """The results of :func:`~mecanum_twin.sim.simulate.simulate_batch`, one :class:`Result` per scenario, in
    order. ``engine_time_s``: the batch's wall time inside the plant's physics engine
    (:attr:`Plant.engine_time_s`; 0 on the ideal plant), the floor that the loop's own work is measured
    against; a batch on several threads (:mod:`mecanum_twin.sim.threads`) sums its parts' (it may then exceed
    the wall time)."""

    wall_time_s: float = 0.0
    engine_time_s: float = 0.0
    compile_s: float = 0.0       # of the batch's time, compiling or loading kernels (left out of wall_time_s)
