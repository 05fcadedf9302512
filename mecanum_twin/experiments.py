"""Run many cases (scenario x method x plant x overrides) on local cores, one row of figures each.

Shared by the README table script and ``mecanum-twin reproduce``. Each case runs in its own process
(``concurrent.futures.ProcessPoolExecutor``); results come back as plain dicts, in the order given.
"""
from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field

import numpy as np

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


def run_case(case: Case) -> dict:
    sc = load_scenario(case.scenario, [f"method={_q(case.method)}", f"plant={_q(case.plant)}", *case.overrides])
    res = simulate(sc)
    row = {"scenario": sc.name, "label": case.label, "method": case.method, "plant": case.plant,
           "overrides": list(case.overrides), "message": res.message, **res.metrics}
    if case.keep_series:
        row["series"] = {"t": res.t, "q": res.q, "q_d": res.q_d, "q_hat": res.q_hat, "qv_hat": res.qv_hat,
                         "q_v": res.q_v, "tau": res.tau, "U": res.U, "error": res.error,
                         **{k: v for k, v in res.internals.items()},
                         **({"slip": res.slip} if res.slip is not None else {})}
    return row


def _q(v: str) -> str:
    return '"' + v + '"'


def run_cases(cases: list[Case], jobs: int | None = None, progress=None) -> list[dict]:
    """Run ``cases`` on ``jobs`` processes (default: all cores); ``progress(done, total)`` after each."""
    jobs = jobs or os.cpu_count() or 1
    if jobs == 1:
        out = []
        for i, c in enumerate(cases):
            out.append(run_case(c))
            if progress:
                progress(i + 1, len(cases))
        return out
    # threads inside numpy would only fight the processes for the cores
    env_threads = {k: os.environ.get(k) for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}
    for k in env_threads:
        os.environ.setdefault(k, "1")
    try:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futures = [pool.submit(run_case, c) for c in cases]
            done = 0
            results = []
            for f in futures:
                results.append(f.result())
                done += 1
                if progress:
                    progress(done, len(cases))
            return results
    finally:
        for k, v in env_threads.items():
            if v is None:
                os.environ.pop(k, None)


def max_position_error_last_10s(row: dict) -> float:
    """The largest of the x and y entries of ``max_error_last_10s`` [m]."""
    return float(np.max(row["max_error_last_10s"][:2]))
