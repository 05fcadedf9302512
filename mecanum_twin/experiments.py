"""Run many cases (scenario x method x plant x overrides) on local cores, one row each.

Shared by the README table script (``benchmarks/ideal_table.py``, the default :class:`Row`) and
``mecanum-twin reproduce`` (its own loader and row, :mod:`mecanum_twin.reproduction.cases`).
:func:`run_cases` is the one place that decides how cases are spread over processes: cases in, rows out, in
the order given; cases that can share a batch run as one ``simulate_batch``.
"""
from __future__ import annotations

import math
import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from typing import Callable, Sequence, TypeVar

from .scenario import load_scenario
from .simulate import group_batches, simulate_batch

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
    """One finished case: what it was, how it ended, its metrics (:func:`mecanum_twin.metrics.compute_metrics`)."""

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


def run_batch(cases: Sequence[C], scs: Sequence, row: Callable = case_row, keep=None,
              one_thread: bool = False) -> list[R]:
    """Cases that share a batch key and their scenarios, run as one
    :func:`~mecanum_twin.simulate.simulate_batch`: ``[row(case, scenario, result)]``. Module level, so a process
    pool can run it. ``one_thread``: the twin steps its MjData on one thread (the pool's processes already use
    the cores)."""
    extra = {"threads": 1} if one_thread and scs and scs[0].plant == "mujoco" else {}
    batch = simulate_batch(scs, keep=keep, **extra)
    return [row(c, sc, res) for c, sc, res in zip(cases, scs, batch)]


def plan_batches(scs: Sequence, jobs: int = 1) -> list[list[int]]:
    """Indices of the scenarios ``scs`` in batches of the same :func:`~mecanum_twin.simulate.batch_key`. Groups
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


def run_cases(cases: Sequence[C], jobs: int | None = None, progress=None, load: Callable = load_case,
              row: Callable = case_row, keep_series: bool = True) -> list[R]:
    """``row(case, scenario, result)`` for every case, in the order given, on ``jobs`` processes (default:
    all cores); ``progress(done, total)`` as cases finish.

    Cases are grouped into batches (:func:`plan_batches`) and each batch is one ``simulate_batch`` in a
    worker; batched runs give the numbers the runs give alone, so the grouping changes speed, not results.
    ``row`` must be a module-level function (it is pickled to the workers, with the scenarios ``load`` made).
    ``keep_series=False`` keeps metrics only (a row function that reads series needs them)."""
    jobs = jobs or os.cpu_count() or 1
    scs = [load(c) for c in cases]            # once, here: the workers get the scenarios themselves
    plan = plan_batches(scs, jobs)
    results: list = [None] * len(cases)
    keep = None if keep_series else ()
    done = 0
    if jobs == 1:
        for idx in plan:
            for i, r in zip(idx, run_batch([cases[i] for i in idx], [scs[i] for i in idx], row, keep)):
                results[i] = r
            done += len(idx)
            if progress:
                progress(done, len(cases))
        return results
    # threads inside numpy would only fight the processes for the cores
    env_threads = {k: os.environ.get(k) for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}
    for k in env_threads:
        os.environ.setdefault(k, "1")
    try:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futures = {pool.submit(run_batch, [cases[i] for i in idx], [scs[i] for i in idx], row, keep, True): idx
                       for idx in plan}
            # count cases as they finish (not in submission order), so the progress never stalls behind a long one
            for f in as_completed(futures):
                idx = futures[f]
                for i, r in zip(idx, f.result()):
                    results[i] = r
                done += len(idx)
                if progress:
                    progress(done, len(cases))
            return results
    finally:
        for k, v in env_threads.items():
            if v is None:
                os.environ.pop(k, None)
