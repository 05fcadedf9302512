"""Run many cases (scenario x method x plant x overrides) through the batch runner, one row each.

Shared by the README table's study (``python -m benchmarks study ideal_table``, the default :class:`Row`),
``mecanum-twin reproduce`` (its own loader and row, :mod:`mecanum_twin.studies.reproduction.cases`) and
``compare`` (:func:`run_scenarios`). :func:`iter_cases` plans the batches (cases that can share one run as one
``simulate_batch``); :mod:`mecanum_twin.sim.runner` runs them (here, or on local processes) and is the one place
that decides how batches are spread; :func:`run_cases` gives the rows in the order given.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass
from functools import partial
from operator import itemgetter
from typing import Callable, Iterator, Sequence, TypeVar

from mecanum_twin.sim.runner import BatchLost, Job, LostError, Runner
from mecanum_twin.sim.scenario import load_scenario
from mecanum_twin.sim.simulate import group_batches

C = TypeVar("C")
R = TypeVar("R")


@dataclass(frozen=True)
class Case:
    scenario: str                      # path of a TOML scenario
    method: str
    plant: str = "ideal"
    overrides: tuple[str, ...] = ()    # ("key=value", ...) as for --set
    label: str = ""                    # the caller's name for the case


@dataclass
class Row:
    """One finished case: what it was, how it ended, its metrics (:mod:`mecanum_twin.sim.metrics`)."""

    case: Case
    scenario: str                      # the scenario's name
    complete: bool
    message: str
    metrics: dict


def load_case(case: Case):
    """The case's scenario: the file, ``method`` and ``plant`` set, then the case's overrides."""
    return load_scenario(case.scenario, [f"method={_q(case.method)}", f"plant={_q(case.plant)}", *case.overrides])


def case_row(case: Case, sc, res) -> Row:
    """The default row of a finished case."""
    return Row(case, sc.name, res.complete, res.message, res.metrics)


def _q(v: str) -> str:
    return '"' + v + '"'


def plan_batches(scs: Sequence, jobs: int = 1) -> list[list[int]]:
    """Indices of the scenarios ``scs`` in batches of the same :func:`~mecanum_twin.sim.simulate.batch_key`. Groups
    stay whole (a larger batch costs less per run) unless there are fewer groups than ``jobs``: then each is cut
    into ``jobs`` pieces, so every worker gets a share."""
    groups = group_batches(scs)
    if len(groups) >= jobs:
        return groups
    out = []
    for group in groups:
        size = max(1, math.ceil(len(group) / max(1, jobs)))
        out += [group[j:j + size] for j in range(0, len(group), size)]
    return out


def result_row(case, sc, res):
    """The whole :class:`~mecanum_twin.sim.simulate.Result` as the row (series included): for callers that write
    each run's files themselves (``compare``)."""
    return res


def _pair_row(row: Callable, item, sc, res):
    return row(item[0], sc, res)       # item: (case, its scenario, loaded here once)


def iter_cases(cases: Sequence[C], jobs: int | None = None, load: Callable = load_case, row: Callable = case_row,
               keep_series: bool = True, progress: Callable | None = None) -> Iterator[tuple[int, R]]:
    """``(index, row(case, scenario, result))`` for every case, as its batch finishes (any order), on ``jobs``
    processes (default: all cores; 1: here, one batch after another) (:class:`mecanum_twin.sim.runner.Runner`).

    Cases are grouped into batches (:func:`plan_batches`) and each batch is one ``simulate_batch``; batched
    runs give the numbers the runs give alone, so the grouping changes speed, not results. ``row`` must be a
    module-level function (it is pickled to the workers, with the scenarios ``load`` made). ``keep_series=False``
    keeps metrics only (a row function that reads series needs them). ``progress(indices)``: a progress bar
    (or None) for a batch run in this process.

    Ctrl-C: the batches running stop where they are and their rows still come (runs marked interrupted, with
    what they computed); batches not started never run; then ``KeyboardInterrupt`` is raised (the runner's
    rule). A batch lost with its worker raises :class:`~mecanum_twin.sim.runner.LostError`."""
    jobs = jobs or os.cpu_count() or 1
    items = [(c, load(c)) for c in cases]     # once, here: the workers get the scenarios themselves
    plan = plan_batches([sc for _, sc in items], jobs)
    job = Job(load=itemgetter(1), row=partial(_pair_row, row), keep=None if keep_series else ())
    with Runner(jobs) as runner:
        for idx, out in runner.run(job, [(tuple(idx), [items[i] for i in idx]) for idx in plan], progress):
            if isinstance(out, BatchLost):
                raise LostError(f"a batch was lost: {out.why}")
            yield from zip(idx, out.rows)


def run_cases(cases: Sequence[C], jobs: int | None = None, progress=None, load: Callable = load_case,
              row: Callable = case_row, keep_series: bool = True, order: Sequence[int] | None = None) -> list[R]:
    """``row(case, scenario, result)`` for every case, in the order given (:func:`iter_cases`);
    ``progress(done, total)`` as batches finish. ``order``: the indices in the order to plan them (e.g. the
    most expensive first, so the pool's last batch is short); the rows still come in the order given."""
    order = list(range(len(cases))) if order is None else list(order)
    results: list = [None] * len(cases)
    done = 0
    for i, r in iter_cases([cases[j] for j in order], jobs, load, row, keep_series):
        results[order[i]] = r
        done += 1
        if progress:
            progress(done, len(cases))
    return results


def run_scenarios(scs: Sequence, jobs: int, on_result: Callable | None = None, progress: Callable | None = None
                  ) -> tuple[dict[int, object], bool]:
    """Each scenario's whole :class:`~mecanum_twin.sim.simulate.Result` (series kept), as batches finish
    (``compare``): ``on_result(index, result)`` as each comes, ``progress(index)`` a progress bar (or None) for
    a run in this process. Returns ``({index: result}, interrupted)``: Ctrl-C stops the running runs where they
    are (their results come, marked interrupted) and starts no other; nothing finished is lost."""
    done: dict[int, object] = {}
    try:
        for i, res in iter_cases(scs, jobs, load=_same, row=result_row,
                                 progress=(lambda idx: progress(idx[0])) if progress else None):
            if on_result is not None:
                on_result(i, res)
            done[i] = res
    except KeyboardInterrupt:
        return done, True
    return done, False


def _same(x):
    return x
