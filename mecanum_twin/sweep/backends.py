"""Where batches run: in this process (one worker), a local process pool, or Ray tasks (one per batch).

A batch is ``(index, [(run id, scenario table), ...], source)``: plain data, so a Ray worker on another
machine needs the package installed, not the sweep's files. :func:`run_batch` runs it through
:func:`mecanum_twin.simulate_batch` and returns one record per run; a run that raises is recorded with its
reason (the batch is then retried run by run, so one bad run does not take the others with it), as is a
run that diverged. Every backend yields ``(index, records)`` as batches finish, in any order (``records`` a
:class:`BatchLost` for a batch that did not come back): the caller writes them to disk and sorts them by run id.
"""
from __future__ import annotations

import signal
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool

from ..pools import limit_blas_threads, restore_blas_threads, stop_pool
from .outputs import record

BACKENDS = ("local", "ray")
RAY_MAX_RETRIES = 3     # a task whose worker died is run again (Ray's own retry), up to this many times


class BackendError(RuntimeError):
    """The backend cannot start (Ray missing, no cluster at --address); one line for the user."""


class BatchLost:
    """A batch that did not come back (its worker died, Ray gave up after its retries): its runs stay missing,
    for ``--resume``."""

    def __init__(self, why: str):
        self.why = why


# ------------------------------------------------------------------ one batch (runs in a worker)
def _simulate_all(scenarios):
    from .. import simulate_batch

    return simulate_batch(scenarios, keep=())       # metrics only: no series cross the process boundary


def run_batch(batch) -> tuple[int, list[dict]]:
    """Run one batch; never raises for a run's own failure (it is recorded)."""
    from ..scenario import build_scenario

    index, items, source = batch
    scenarios, recs = [], {}
    for rid, raw in items:
        try:
            scenarios.append((rid, build_scenario(raw, source)))
        except Exception as exc:   # validated before the sweep started; recorded all the same
            recs[rid] = record(rid, "error", _reason(exc), {})
    try:
        results = list(_simulate_all([sc for _, sc in scenarios]))
        pairs = list(zip([rid for rid, _ in scenarios], results))
    except Exception:
        # one run raised and took the batch with it: run them one by one to record which, and why
        pairs = []
        for rid, sc in scenarios:
            try:
                pairs.append((rid, _simulate_all([sc])[0]))
            except Exception as exc:
                recs[rid] = record(rid, "error", _reason(exc), {})
    for rid, res in pairs:
        if res.status == "interrupted":      # Ctrl-C reached the loop: not a result, the run stays missing
            raise KeyboardInterrupt
        recs[rid] = record(rid, res.status, "" if res.complete else res.message, res.metrics)
    return index, [recs[rid] for rid, _ in items]


def _reason(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


# ------------------------------------------------------------------ backends
def serial(batches):
    """Run the batches here, one after another (``--jobs 1``)."""
    for b in batches:
        yield run_batch(b)


def _worker_init():
    # Ctrl-C is the main process's: it stops the pool; a worker that caught it would record an interrupted run
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def local_pool(batches, jobs: int):
    """A process pool over local cores; yields batches as they finish. A dead worker loses its batches
    (:class:`BatchLost`, after the others are collected); Ctrl-C stops the workers at once."""
    saved_threads = limit_blas_threads()
    pool = ProcessPoolExecutor(max_workers=jobs, initializer=_worker_init)
    futures = {pool.submit(run_batch, b): b[0] for b in batches}
    pending = set(futures)
    try:
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for f in done:
                try:
                    out = f.result()
                except BrokenProcessPool as exc:
                    out = futures[f], BatchLost(f"a worker process died ({exc})")
                yield out
        pool.shutdown(wait=True)
    finally:
        if pending:                 # interrupted (or the consumer stopped): do not wait for running batches
            stop_pool(pool)
        restore_blas_threads(saved_threads)


def import_ray():
    try:
        import ray  # noqa: PLC0415  (optional extra)
    except ImportError as exc:
        raise BackendError(f"--backend ray: Ray is not installed ({exc}); install the optional extra: "
                           "pip install 'mecanum-twin[ray]'") from None
    return ray


class RaySession:
    """Ray for one sweep: connect to ``address``, or start a local Ray with ``jobs`` CPUs (and stop it after);
    reuse one that this process already started (``ray.init`` by the caller)."""

    def __init__(self, jobs: int, address: str | None = None):
        self.ray = ray = import_ray()
        self.started = False
        if ray.is_initialized():
            return
        try:
            if address:
                ray.init(address=address, logging_level="warning", log_to_driver=False)
            else:
                ray.init(num_cpus=jobs, include_dashboard=False, logging_level="warning", log_to_driver=False)
        except Exception as exc:
            where = f"--address {address}" if address else "--backend ray"
            raise BackendError(f"{where}: cannot start or reach Ray: {' '.join(str(exc).split())[:300]}") from None
        self.started = True

    def cpus(self) -> int:
        return int(self.ray.cluster_resources().get("CPU", 1))

    def close(self) -> None:
        if self.started:
            self.ray.shutdown()
            self.started = False

    def run(self, batches, max_retries: int = RAY_MAX_RETRIES, fn=run_batch):
        """One task per batch; yields as tasks finish; a task that failed after Ray's retries (a worker that
        kept dying) is a :class:`BatchLost`."""
        ray = self.ray
        task = ray.remote(num_cpus=1, max_retries=max_retries)(fn)
        refs = {task.remote(b): b[0] for b in batches}
        pending = list(refs)
        try:
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                for ref in done:
                    try:
                        out = ray.get(ref)
                    except ray.exceptions.RayError as exc:
                        out = refs[ref], BatchLost(f"Ray task failed: {' '.join(str(exc).split())[:300]}")
                    yield out
        finally:
            for ref in pending:
                ray.cancel(ref, force=True)
