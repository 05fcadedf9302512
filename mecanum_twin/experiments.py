"""Run many cases (scenario x method x plant x overrides) on local cores, one row of figures each.

Shared by the README table script and ``mecanum-twin reproduce``. Each case runs in its own process
(``concurrent.futures.ProcessPoolExecutor``); results come back as plain dicts, in the order given.
"""
from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field

import numpy as np

from .metrics import max_xy_error
from .scenario import load_scenario
from .simulate import simulate


@dataclass(frozen=True)
class Case:
    scenario: str                      # path of a TOML scenario
    method: str
    plant: str = "ideal"
    overrides: tuple = ()              # ("key=value", ...) as for --set
    label: str = ""
    keep_series: bool = field(default=False, compare=False)   # also return the Result's arrays


def load_case(case: Case):
    """The case's scenario: the file, ``method`` and ``plant`` set, then the case's overrides."""
    return load_scenario(case.scenario, [f"method={_q(case.method)}", f"plant={_q(case.plant)}", *case.overrides])


def result_row(case: Case, sc, res) -> dict:
    """The plain-dict row of one finished case: what it was, its message and its metrics."""
    return {"scenario": sc.name, "label": case.label, "method": case.method, "plant": case.plant,
            "overrides": list(case.overrides), "message": res.message, **res.metrics}


def run_case(case: Case) -> dict:
    sc = load_case(case)
    res = simulate(sc)
    row = result_row(case, sc, res)
    if case.keep_series:
        row["series"] = {"t": res.t, "q": res.q, "q_ref": res.q_ref, "q_hat": res.q_hat, "q_v_hat": res.q_v_hat,
                         "q_v": res.q_v, "tau": res.tau, "U": res.U, "error": res.error,
                         **{k: v for k, v in res.internals.items()},
                         **({"slip": res.slip} if res.slip is not None else {})}
    return row


def _q(v: str) -> str:
    return '"' + v + '"'


def run_cases(cases: list[Case], jobs: int | None = None, progress=None, fn=run_case) -> list[dict]:
    """Run ``cases`` on ``jobs`` processes (default: all cores); ``progress(done, total)`` after each.

    ``fn(case) -> dict`` runs one case (default :func:`run_case`); a caller that needs other figures from
    each run (``mecanum-twin reproduce``) passes its own module-level function, so it can be pickled."""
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


def max_position_error_last_10s(row: dict) -> float:
    """The largest of the x and y entries of ``max_error_last_10s`` [m]."""
    return max_xy_error(row["max_error_last_10s"])
