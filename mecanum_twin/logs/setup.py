"""A log's metadata read and checked once (docs/logs.md, "Replay"): :func:`log_setup` gives a
:class:`LogSetup` of typed fields, which replay (:func:`mecanum_twin.logs.replay.predict`) and identification
take instead of reading the metadata again for every piece they predict.

What a twin's log names (``run --log-out``, ``run_to_log``) is its scenario's: its ``params``, ``disturbance``,
``events``, ``sensing``, ``plant_options``, ``integration_step`` and ``control_period``; each is checked by
the scenario's own declarations (:mod:`mecanum_twin.sim.scenario`), a bad value one line. A robot's log names
none of them: every field is then empty (None, no events, no options).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from mecanum_twin.blocks.sensing import SENSING_OPTIONS
from mecanum_twin.io.logfile import Log
from mecanum_twin.io.tomlfile import check_declared
from mecanum_twin.model.params import Params
from mecanum_twin.plants import PLANT_OPTIONS
from mecanum_twin.sim.scenario import ScenarioError, parse_disturbance, parse_events, parse_params

SRC = "log metadata"


@dataclass(frozen=True)
class LogSetup:
    """The log's metadata as typed fields (read only: its tables are not to be changed). ``params``: the
    plant's parameters the log names (metadata ``params`` over Table 1's), None where it names none, and
    ``params_named`` the fields it names; ``disturbance``: its scenario's ``delta(t)`` (log time), None for
    none; ``events``: its payload and disturbance events, sorted by time; ``sensing``: its ``[sensing]``
    table, checked (replay does not apply it: the log holds what was sensed); ``plant_options``: ``{plant:
    options}``, checked against each plant's declarations; ``integration_step``, ``control_period`` [s] or
    None."""

    params: Params | None = None
    params_named: tuple[str, ...] = ()
    disturbance: object | None = None
    events: tuple = ()
    sensing: dict = field(default_factory=dict)
    plant_options: dict = field(default_factory=dict)
    integration_step: float | None = None
    control_period: float | None = None

    def options_for(self, plant: str) -> dict:
        """The options the log's scenario gave ``plant`` (a fresh dict)."""
        return dict(self.plant_options.get(plant, {}))

    def payload_schedule(self, log: Log, base: float) -> np.ndarray | None:
        """The payload mass [kg] to carry over each row's interval, (N,), or None when nothing changes it: the
        log's ``payload_mass`` column (held between samples), or the payload events (an event at ``time``
        acts from the first sample at or after it, as in the closed loop); ``base`` before any."""
        if log.payload_mass is not None:
            m = np.array(log.payload_mass, float)
            ok = np.isfinite(m)
            idx = np.maximum.accumulate(np.where(ok, np.arange(len(m)), -1))
            return np.where(idx >= 0, m[np.maximum(idx, 0)], base)
        if not self.events:
            return None
        m = np.full(len(log.t), base)
        for ev in self.events:
            m[log.t >= ev.time - 1e-12] = ev.mass
        return m


def log_setup(log: Log) -> LogSetup:
    """Read and check ``log``'s metadata once (the module's docstring); a bad value is one line
    (:class:`~mecanum_twin.sim.scenario.ScenarioError`, naming ``log metadata`` and the key)."""
    meta = log.metadata
    params = parse_params(SRC, "params", dict(meta["params"]), Params()) if "params" in meta else None
    disturbance = parse_disturbance(SRC, dict(meta["disturbance"])) if "disturbance" in meta else None
    events = tuple(parse_events(SRC, list(meta["events"]), math.inf)) if meta.get("events") else ()
    sensing = dict(meta.get("sensing") or {})      # the values as logged, checked (the plant gets them as given)
    check_declared(ScenarioError, SRC, "sensing", sensing, SENSING_OPTIONS, "[sensing]")
    options = {}
    for plant, table in (meta.get("plant_options") or {}).items():
        if plant not in PLANT_OPTIONS:
            raise ScenarioError(f"{SRC}: plant_options.{plant}: unknown plant; allowed: {', '.join(PLANT_OPTIONS)}")
        check_declared(ScenarioError, SRC, f"plant_options.{plant}", dict(table), PLANT_OPTIONS[plant],
                       f"plant_options.{plant}")
        options[plant] = dict(table)
    step, period = meta.get("integration_step"), meta.get("control_period")
    named = tuple(meta["params"]) if "params" in meta else ()
    return LogSetup(params, named, disturbance, events, sensing, options,
                    None if step is None else float(step), None if period is None else float(period))


__all__ = ["LogSetup", "log_setup"]
