"""What a sweep's batch is for the runner (:mod:`mecanum_twin.sim.runner`, which runs it as a task here, on a
local process pool or on Ray).

A batch's items are ``(run id, scenario table)``: plain data, so a Ray worker on another machine needs
the package installed, not the sweep's files. Each run's row is a record (:func:`.outputs.record`); a run
that raises, or whose scenario cannot be built, is recorded as ``error`` with its reason (the runner then
runs the batch again run by run, so one bad run does not take the others with it), as is a run that diverged.
"""
from __future__ import annotations

from functools import partial

from mecanum_twin.sim.runner import Recipe
from mecanum_twin.studies.sweep.outputs import record


def load_item(source: str, item):
    from mecanum_twin.sim.scenario import build_scenario

    return build_scenario(item[1], source)


def item_record(item, sc, res) -> dict:
    return record(item[0], res.status, "" if res.complete else res.message, res.metrics)


def item_error(item, exc: BaseException) -> dict:
    return record(item[0], "error", _reason(exc), {})


def _reason(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def sweep_recipe(source: str) -> Recipe:
    """The recipe of the batches of a sweep file ``source`` (metrics only cross the processes)."""
    return Recipe(load=partial(load_item, source), row=item_record, failed=item_error, keep=())
