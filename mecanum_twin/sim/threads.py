"""A batch on several threads: its runs cut into contiguous parts, each part a batch of its own (its own
blocks and :class:`~mecanum_twin.sim.loop.ClosedLoop`) on a thread of its own, all at once (the words *run*,
*batch*, *part*, *chunk*: :mod:`mecanum_twin.sim.runner`, which spreads batches over processes).

Only where every part runs compiled (:attr:`ClosedLoop.runs_compiled`): the compiled calls release the GIL,
so the parts use the cores side by side; on the Python loop they would only wait for each other's GIL. A run's
numbers do not depend on the other runs of its batch, so the parts give the bits of the whole batch on one
thread (tests/test_batch_threads.py). Per chunk a part's Python work (reference, metrics call, kept series)
still holds the GIL: a part needs enough runs for its compiled calls to outweigh it (the plant's
``RUNS_PER_THREAD``).

The main thread waits, reports progress (the slowest part's) and takes Ctrl-C: every part then stops after
its current chunk and keeps its rows, as a batch on one thread does. An exception in one part stops the others
the same way and is raised once they have stopped.
"""
from __future__ import annotations

import contextvars
import threading
import time

import numpy as np

from mecanum_twin.io.machine import usable_cpus
from mecanum_twin.sim.results import BatchResult

POLL_S = 0.05    # how often the waiting main thread reports progress and can take Ctrl-C


def thread_count(threads: int | None, runs: int, runs_per_thread: int) -> int:
    """The threads a batch of ``runs`` gets: ``threads`` (default: the CPUs this process may use), fewer where
    a part would have under ``runs_per_thread`` runs (0: one thread)."""
    if runs_per_thread <= 0:
        return 1
    want = usable_cpus() if threads is None else int(threads)
    return max(1, min(want, runs // runs_per_thread))


def part_bounds(runs: int, parts: int) -> list[tuple[int, int]]:
    """``parts`` contiguous ``(lo, hi)`` ranges of run indices, as even as can be."""
    edges = np.linspace(0, runs, parts + 1).round().astype(int)
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:])]


def run_parts(loops, progress, method: str) -> BatchResult:
    """Each of ``loops`` (started: :meth:`ClosedLoop.start`) computed on a thread of its own; their results in
    order, every run's wall time the batch's. ``progress(k, N)``: in this thread, the slowest part's step."""
    n, N = len(loops), loops[0].N
    cancel = threading.Event()
    steps, errors = [0] * n, [None] * n

    def work(i: int) -> None:
        def seen(k, _N):
            steps[i] = k
        try:
            loops[i].compute(seen, cancel)
        except BaseException as exc:   # noqa: BLE001 - raised in the caller's thread once every part stopped
            errors[i] = exc
            cancel.set()

    # each thread in a copy of this context: numpy's error state (a caller's np.errstate) and the like
    threads = [threading.Thread(target=contextvars.copy_context().run, args=(work, i), daemon=True,
                                name=f"mecanum-twin batch part {i}") for i in range(n)]
    shown = -1

    def report() -> None:
        nonlocal shown
        if progress is not None and min(steps) != shown:
            shown = min(steps)
            progress(shown, N)

    wall0 = time.perf_counter()
    for t in threads:
        t.start()
    try:
        for t in threads:
            while t.is_alive():
                t.join(POLL_S)
                report()
        report()                       # a part that ended before its thread was looked at
    except KeyboardInterrupt:          # Ctrl-C (or the progress hook's): every part stops after its chunk
        cancel.set()
        for t in threads:
            t.join()
    wall = time.perf_counter() - wall0
    error = next((e for e in errors if e is not None), None)
    if error is not None:
        raise error
    out = BatchResult()
    out.wall_time_s = wall
    for lp in loops:
        out.extend(lp.results(wall, method))
    return out
