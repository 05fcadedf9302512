"""Run many cases (scenario x method x plant x overrides) on local cores, one row each.

Shared by the README table script (``benchmarks/ideal_table.py``, :func:`run_case`'s :class:`Row`) and
``mecanum-twin reproduce`` (its own per-case function and row, :mod:`mecanum_twin.reproduction.cases`).
:func:`run_cases` is the one place that decides how cases are spread over processes: cases in, rows out, in
the order given, each row made by a per-case function.
"""
from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from typing import Callable, Sequence, TypeVar

from .scenario import load_scenario
from .simulate import simulate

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


def run_case(case: Case) -> Row:
    sc = load_case(case)
    res = simulate(sc)
    return Row(case, sc.name, res.complete, res.message, res.metrics)


def _q(v: str) -> str:
    return '"' + v + '"'


def run_cases(cases: Sequence[C], jobs: int | None = None, progress=None,
              fn: Callable[[C], R] = run_case) -> list[R]:
    """``[fn(c) for c in cases]``, on ``jobs`` processes (default: all cores); ``progress(done, total)`` after
    each case.

    ``fn(case) -> row`` runs one case (default :func:`run_case`); a caller that needs other figures from each
    run (``mecanum-twin reproduce``) passes its own module-level function, so it can be pickled."""
    jobs = jobs or os.cpu_count() or 1
    if jobs == 1:
        out = []
        for i, c in enumerate(cases):
            out.append(fn(c))
            if progress:
                progress(i + 1, len(cases))
        return out
    # threads inside numpy would only fight the processes for the cores
    env_threads = {k: os.environ.get(k) for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}
    for k in env_threads:
        os.environ.setdefault(k, "1")
    try:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futures = {pool.submit(fn, c): i for i, c in enumerate(cases)}
            results: list = [None] * len(cases)
            # count cases as they finish (not in submission order), so the progress never stalls behind a long one
            for done, f in enumerate(as_completed(futures), 1):
                results[futures[f]] = f.result()
                if progress:
                    progress(done, len(cases))
            return results
    finally:
        for k, v in env_threads.items():
            if v is None:
                os.environ.pop(k, None)
