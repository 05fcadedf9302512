"""Run many cases (scenario x method x plant x overrides) on local cores, one row each.

Shared by the README table script (``benchmarks/ideal_table.py``, the default :class:`Row`) and
``mecanum-twin reproduce`` (its own loader and row, :mod:`mecanum_twin.reproduction.cases`).
:func:`iter_cases` is the one place that decides how cases are spread over processes (:func:`run_cases`: the
rows in the order given); cases that can share a batch run as one ``simulate_batch``.
"""
from __future__ import annotations

import math
import multiprocessing
import os
import signal
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, as_completed, wait
from dataclasses import dataclass
from typing import Callable, Iterator, Sequence, TypeVar

from .pools import limit_blas_threads, restore_blas_threads, stop_pool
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


def result_row(case, sc, res):
    """The whole :class:`~mecanum_twin.simulate.Result` as the row (series included): for callers that write
    each run's files themselves (``compare``)."""
    return res


def _raise_once(signum, frame):
    signal.signal(signal.SIGINT, signal.SIG_IGN)      # a second Ctrl-C (or the forwarded one) is not a second stop
    raise KeyboardInterrupt


_STOP = None   # in a pool worker: the pool's event "Ctrl-C happened, start no more batches"


def _worker_init(stop) -> None:
    global _STOP
    _STOP = stop
    signal.signal(signal.SIGINT, signal.SIG_IGN)      # an idle worker ignores Ctrl-C; a running batch stops


def _worker_batch(cases, scs, row, keep):
    """:func:`run_batch` in a pool worker: Ctrl-C stops the batch where it is, and the loop returns what it
    computed (the runs marked interrupted) instead of the worker dying with it. None: not run (stopped before
    it began; the pool queues a batch ahead, past the reach of ``Future.cancel``)."""
    if _STOP is not None and _STOP.is_set():
        return None
    signal.signal(signal.SIGINT, _raise_once)
    try:
        return run_batch(cases, scs, row, keep, True)
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def _interrupted(rows) -> bool:
    return any(getattr(r, "message", "").startswith("interrupted") for r in rows)


def iter_cases(cases: Sequence[C], jobs: int | None = None, load: Callable = load_case, row: Callable = case_row,
               keep_series: bool = True) -> Iterator[tuple[int, R]]:
    """``(index, row(case, scenario, result))`` for every case, as its batch finishes (any order), on ``jobs``
    processes (default: all cores; 1: here, one batch after another).

    Cases are grouped into batches (:func:`plan_batches`) and each batch is one ``simulate_batch`` in a
    worker; batched runs give the numbers the runs give alone, so the grouping changes speed, not results.
    ``row`` must be a module-level function (it is pickled to the workers, with the scenarios ``load`` made).
    ``keep_series=False`` keeps metrics only (a row function that reads series needs them).

    Ctrl-C: the batches running stop where they are and their rows still come (runs marked interrupted, with
    what they computed); batches not started never run; then ``KeyboardInterrupt`` is raised. (A Ctrl-C that
    lands in the caller's own code, between two rows, closes the generator instead: the workers are stopped and
    the batches still running are lost.)"""
    jobs = jobs or os.cpu_count() or 1
    scs = [load(c) for c in cases]            # once, here: the workers get the scenarios themselves
    plan = plan_batches(scs, jobs)
    keep = None if keep_series else ()
    if jobs == 1:
        for idx in plan:
            rows = run_batch([cases[i] for i in idx], [scs[i] for i in idx], row, keep)
            yield from zip(idx, rows)
            if _interrupted(rows):            # the loop caught Ctrl-C: the batch ended early; stop here
                raise KeyboardInterrupt
        return
    saved_threads = limit_blas_threads()
    ctx = multiprocessing.get_context()
    stop = ctx.Event()
    pool = ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=_worker_init, initargs=(stop,))
    clean = False
    try:
        futures = {pool.submit(_worker_batch, [cases[i] for i in idx], [scs[i] for i in idx], row, keep): idx
                   for idx in plan}
        pending = set(futures)
        try:
            # rows as batches finish (not in submission order), so the progress never stalls behind a long one
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for f in done:
                    yield from zip(futures[f], f.result())
            clean = True
        except KeyboardInterrupt:
            stop.set()
            running = [f for f in pending if not f.cancel()]
            for proc in list((getattr(pool, "_processes", None) or {}).values()):
                try:                          # the terminal's Ctrl-C reached them already; a kill of this one did not
                    os.kill(proc.pid, signal.SIGINT)
                except OSError:
                    pass
            try:
                for f in as_completed(running, timeout=60):
                    try:
                        rows = f.result()
                    except BaseException:  # noqa: BLE001 - stopped before its loop began: nothing to keep
                        rows = None
                    if rows is not None:
                        yield from zip(futures[f], rows)
            except TimeoutError:      # a batch that does not stop within a minute is given up (finally: terminated)
                pass
            raise
    finally:
        if clean:
            pool.shutdown(wait=True)
        else:   # interrupted, a batch raised, or the caller stopped reading: do not wait for running batches
            stop_pool(pool)
        restore_blas_threads(saved_threads)


def run_cases(cases: Sequence[C], jobs: int | None = None, progress=None, load: Callable = load_case,
              row: Callable = case_row, keep_series: bool = True) -> list[R]:
    """``row(case, scenario, result)`` for every case, in the order given (:func:`iter_cases`);
    ``progress(done, total)`` as batches finish."""
    results: list = [None] * len(cases)
    done = 0
    for i, r in iter_cases(cases, jobs, load, row, keep_series):
        results[i] = r
        done += 1
        if progress:
            progress(done, len(cases))
    return results
