"""The one batch runner of ``compare``, ``reproduce``, ``sweep`` and ``tune``: batches of runs, each one
:func:`mecanum_twin.simulate_batch` call, run in this process, on a pool of local processes, or as Ray tasks.

A batch is ``(key, items)``: ``key`` the caller's name for it, ``items`` what a :class:`Job` turns into
scenarios (``job.load``) and rows (``job.row``). :meth:`Runner.run` yields ``(key, BatchOut)`` as batches
finish, in any order (a :class:`BatchLost` for one that did not come back: a worker that died, a Ray task
given up after its retries); batched runs give the numbers the runs give alone, so where a batch runs changes
the speed, never the results.

Ctrl-C (:meth:`Runner.run`): the batches running stop where they are and their rows still come (runs marked
``interrupted``, with what they computed; on Ray, running tasks are cancelled and their rows lost), batches
not started never run, then ``KeyboardInterrupt`` is raised. A batch that comes back interrupted (Ctrl-C
reached its loop) stops the runner the same way. (A Ctrl-C that lands in the caller's own code, between two
rows, closes the generator instead: the workers are stopped and the batches still running are lost.)
"""
from __future__ import annotations

import multiprocessing
import os
import signal
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, as_completed, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import closing, nullcontext
from dataclasses import dataclass
from typing import Callable, Iterator, Sequence


BACKENDS = ("local", "ray")
RAY_MAX_RETRIES = 3     # a task whose worker died is run again (Ray's own retry), up to this many times
STOP_WAIT_S = 60        # Ctrl-C: how long the batches still running get to hand back what they computed


class BackendError(RuntimeError):
    """The backend cannot start (Ray missing, no cluster at --address); one line for the user."""


class BatchLost:
    """A batch that did not come back (its worker died, Ray gave up after its retries): its rows are missing."""

    def __init__(self, why: str):
        self.why = why


class LostError(RuntimeError):
    """A caller that needs every row got a :class:`BatchLost`."""


# ------------------------------------------------------------------ one batch
@dataclass(frozen=True)
class Job:
    """What every batch of one call does with its items (pickled to the workers with each batch: the
    functions must be module level)."""

    load: Callable                        # item -> Scenario (in the worker)
    row: Callable                         # row(item, scenario, result) -> the caller's row
    failed: Callable | None = None        # failed(item, exception) -> row; None: an exception propagates
    keep: tuple | None = None             # runs whose series are kept: None every run, () metrics only
    quiet_fp: bool = False                # numpy's overflow warnings off (diverging candidates are expected)


@dataclass
class BatchOut:
    rows: list                            # one per item, in the items' order
    interrupted: bool = False             # Ctrl-C reached the loop: some runs ended early (status interrupted)


def simulate_scenarios(scs, keep=None, progress=None, threads: int | None = None):
    """The one call of :func:`~mecanum_twin.sim.simulate.simulate_batch` behind every batch. ``threads``: the
    batch's threads (1 in a pool worker: the processes already share the cores; None: the CPUs)."""
    from mecanum_twin.sim.simulate import simulate_batch

    return simulate_batch(scs, keep=keep, progress=progress, threads=threads)


def run_batch(job: Job, items: Sequence, progress=None, threads: int | None = None) -> BatchOut:
    """Run one batch: ``job.load`` every item, simulate them together, ``job.row`` each. With ``job.failed``,
    a scenario that cannot be built or a run that raises is ``job.failed(item, exc)`` (the batch is then run
    again run by run, so one bad run does not take the others with it); without, the exception propagates."""
    with _fp(job):
        if job.failed is None:
            scs = [job.load(it) for it in items]
            results = simulate_scenarios(scs, job.keep, progress, threads)
            return _out(job, list(zip(items, scs, results)))
        rows, built = {}, []
        for i, it in enumerate(items):
            try:
                built.append((i, job.load(it)))
            except Exception as exc:   # noqa: BLE001 - recorded as the run's reason
                rows[i] = job.failed(it, exc)
        try:
            done = list(zip(built, simulate_scenarios([sc for _, sc in built], job.keep, progress, threads)))
        except Exception:   # noqa: BLE001 - one run raised and took the batch with it: one by one, to say which
            done = []
            for i, sc in built:
                try:
                    done.append(((i, sc), simulate_scenarios([sc], job.keep, None, threads)[0]))
                except Exception as exc:   # noqa: BLE001
                    rows[i] = job.failed(items[i], exc)
        interrupted = False
        for (i, sc), res in done:
            rows[i] = job.row(items[i], sc, res)
            interrupted |= res.status == "interrupted"
        return BatchOut([rows[i] for i in range(len(items))], interrupted)


def _out(job: Job, triples) -> BatchOut:
    return BatchOut([job.row(it, sc, res) for it, sc, res in triples],
                    any(res.status == "interrupted" for _, _, res in triples))


def _fp(job: Job):
    if not job.quiet_fp:
        return nullcontext()
    import numpy as np

    return np.errstate(all="ignore")


# ------------------------------------------------------------------ the local pool
BLAS_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def limit_blas_threads() -> dict:
    """One BLAS/OpenMP thread in the processes started from now on (threads inside numpy would only fight the
    pool's processes for the cores), unless the user set them; returns what to give :func:`restore_blas_threads`."""
    saved = {k: os.environ.get(k) for k in BLAS_THREAD_VARS}
    for k in BLAS_THREAD_VARS:
        os.environ.setdefault(k, "1")
    return saved


def restore_blas_threads(saved: dict) -> None:
    for k, v in saved.items():
        if v is None:
            os.environ.pop(k, None)


def stop_pool(pool) -> None:
    """Shut ``pool`` down without waiting: batches not started are cancelled, running workers terminated."""
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in list((getattr(pool, "_processes", None) or {}).values()):
        proc.terminate()


_STOP = None   # in a pool worker: the pool's event "Ctrl-C happened, start no more batches"


def _raise_once(signum, frame):
    signal.signal(signal.SIGINT, signal.SIG_IGN)      # a second Ctrl-C (or the forwarded one) is not a second stop
    raise KeyboardInterrupt


def _worker_init(stop) -> None:
    global _STOP
    _STOP = stop
    signal.signal(signal.SIGINT, signal.SIG_IGN)      # an idle worker ignores Ctrl-C; a running batch stops


def _pool_batch(job: Job, items):
    """:func:`run_batch` in a pool worker: Ctrl-C stops the batch where it is, and the loop returns what it
    computed (the runs marked interrupted) instead of the worker dying with it. None: not run (stopped before
    it began; the pool queues a batch ahead, past the reach of ``Future.cancel``)."""
    if _STOP is not None and _STOP.is_set():
        return None
    signal.signal(signal.SIGINT, _raise_once)
    try:
        return run_batch(job, items, threads=1)
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def _ray_batch(job: Job, items):
    return run_batch(job, items, threads=1)


# ------------------------------------------------------------------ Ray
def import_ray():
    try:
        import ray  # noqa: PLC0415  (optional extra)
    except ImportError as exc:
        raise BackendError(f"--backend ray: Ray is not installed ({exc}); install the optional extra: "
                           "pip install 'mecanum-twin[ray]'") from None
    return ray


class RaySession:
    """Ray for one command: connect to ``address``, or start a local Ray with ``jobs`` CPUs (and stop it after);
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

    def map(self, fn, tasks, max_retries: int = RAY_MAX_RETRIES):
        """``fn(*args)`` as one Ray task per ``(key, args)`` of ``tasks``; yields ``(key, value)`` as tasks
        finish; a task that failed after Ray's retries (a worker that kept dying) is a :class:`BatchLost`."""
        ray = self.ray
        task = ray.remote(num_cpus=1, max_retries=max_retries)(fn)
        refs = {task.remote(*args): key for key, args in tasks}
        pending = list(refs)
        try:
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                for ref in done:
                    try:
                        out = ray.get(ref)
                    except ray.exceptions.RayError as exc:
                        out = BatchLost(f"Ray task failed: {' '.join(str(exc).split())[:300]}")
                    yield refs[ref], out
        finally:
            for ref in pending:
                ray.cancel(ref, force=True)


# ------------------------------------------------------------------ the runner
class Runner:
    """Runs batches here (``jobs`` 1, or a single batch), on a pool of ``jobs`` local processes (kept between
    :meth:`run` calls until :meth:`close`), or as Ray tasks (``backend="ray"``: a local Ray of ``jobs`` CPUs,
    or the cluster at ``address``). A context manager."""

    def __init__(self, jobs: int | None = None, backend: str = "local", address: str | None = None,
                 ray_retries: int = RAY_MAX_RETRIES):
        from mecanum_twin.io.errors import check_count

        check_backend(backend, address)
        if jobs is not None:
            check_count("--jobs", jobs)
        self.jobs = jobs or os.cpu_count() or 1
        self.backend, self.ray_retries = backend, ray_retries
        self._ray = RaySession(self.jobs, address) if backend == "ray" else None   # fails here if Ray is missing
        self._pool = self._stop = self._saved = None

    @property
    def workers(self) -> int:
        """How many batches run at once: the Ray cluster's CPUs, else ``jobs``."""
        return self._ray.cpus() if self._ray is not None else self.jobs

    def run(self, job: Job, batches: Sequence[tuple], progress: Callable | None = None
            ) -> Iterator[tuple[object, BatchOut | BatchLost]]:
        """``(key, BatchOut)`` for every ``(key, items)`` of ``batches``, as they finish. ``progress(key)``:
        a progress bar (or None) for a batch run in this process, closed when it ends."""
        batches = list(batches)
        if self._ray is not None:
            return self._stopping(self._ray.map(_ray_batch, [(k, (job, items)) for k, items in batches],
                                                self.ray_retries))
        if min(self.jobs, len(batches)) <= 1:
            return self._here(job, batches, progress)
        return self._pooled(job, batches)

    def run_all(self, job: Job, batches: Sequence[tuple], progress: Callable | None = None) -> list[BatchOut]:
        """Every batch's :class:`BatchOut`, in the order given; a lost batch raises :class:`LostError`."""
        batches = list(batches)
        keys = [k for k, _ in batches]
        got = {}
        for k, out in self.run(job, batches, progress):
            if isinstance(out, BatchLost):
                raise LostError(f"a batch was lost: {out.why}")
            got[k] = out
        return [got[k] for k in keys]

    # ---------------------------------------------------------------- where batches run
    @staticmethod
    def _here(job, batches, progress):
        for key, items in batches:
            bar = progress(key) if progress is not None else None
            try:
                out = run_batch(job, items, bar)
            finally:
                if bar is not None:
                    bar.close()
            yield key, out
            if out.interrupted:              # the loop caught Ctrl-C: the batch ended early; stop here
                raise KeyboardInterrupt

    @staticmethod
    def _stopping(stream):
        """Ray's stream, stopped (KeyboardInterrupt) after a batch that came back interrupted."""
        with closing(stream):
            for key, out in stream:
                yield key, out
                if getattr(out, "interrupted", False):
                    raise KeyboardInterrupt

    def _open_pool(self):
        if self._pool is None:
            self._saved = limit_blas_threads()
            ctx = multiprocessing.get_context()
            self._stop = ctx.Event()
            self._pool = ProcessPoolExecutor(max_workers=self.jobs, mp_context=ctx, initializer=_worker_init,
                                             initargs=(self._stop,))
        return self._pool

    def _pooled(self, job, batches):
        pool = self._open_pool()
        futures = {pool.submit(_pool_batch, job, items): key for key, items in batches}
        pending = set(futures)
        clean = False
        try:
            try:
                # rows as batches finish (not in submission order), so the progress never stalls behind a long one
                while pending:
                    done, pending = wait(pending, return_when=FIRST_COMPLETED)
                    stopped = False
                    for f in done:
                        out = _result(f)
                        if out is not None:
                            yield futures[f], out
                            stopped |= getattr(out, "interrupted", False)
                    if stopped:
                        raise KeyboardInterrupt
                clean = True
            except KeyboardInterrupt:
                yield from self._stop_running(futures, pending)
                raise
        finally:
            if not clean:   # interrupted, a batch raised, or the caller stopped reading: do not wait for batches
                self._kill_pool()

    def _stop_running(self, futures, pending):
        """Ctrl-C: start no other batch, stop the running ones where they are, and yield what they computed."""
        self._stop.set()
        running = [f for f in pending if not f.cancel()]
        for proc in list((getattr(self._pool, "_processes", None) or {}).values()):
            try:                          # the terminal's Ctrl-C reached them already; a kill of this one did not
                os.kill(proc.pid, signal.SIGINT)
            except OSError:
                pass
        try:
            for f in as_completed(running, timeout=STOP_WAIT_S):
                try:
                    out = f.result()
                except BaseException:  # noqa: BLE001 - stopped before its loop began: nothing to keep
                    out = None
                if out is not None:
                    yield futures[f], out
        except TimeoutError:      # a batch that does not stop in time is given up (the pool is terminated)
            pass

    def _kill_pool(self) -> None:
        if self._pool is not None:
            stop_pool(self._pool)
            self._pool = None
            restore_blas_threads(self._saved)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
            restore_blas_threads(self._saved)
        if self._ray is not None:
            self._ray.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def _result(f):
    """A finished pool future's value; a worker that died is a :class:`BatchLost`."""
    try:
        return f.result()
    except BrokenProcessPool as exc:
        return BatchLost(f"a worker process died ({exc})")


# ------------------------------------------------------------------ the backend options of sweep and tune
def check_backend(backend: str, address: str | None) -> None:
    """``--backend`` one of :data:`BACKENDS`; ``--address`` only with Ray (a :class:`~.errors.UsageError`)."""
    from mecanum_twin.io.errors import UsageError, check_choice

    check_choice("--backend", backend, BACKENDS)
    if address is not None and backend != "ray":
        raise UsageError("--address: only with --backend ray")


def add_backend_options(p, what: str) -> None:
    """``--backend`` and ``--address``, as ``sweep`` and ``tune`` take them (``what``: the command's noun)."""
    from mecanum_twin.io.errors import choice_arg

    p.add_argument("--backend", default="local", type=choice_arg(BACKENDS),
                   help=f"{' or '.join(BACKENDS)} (default: local, a process pool)")
    p.add_argument("--address", metavar="ADDR",
                   help="with --backend ray: an existing Ray cluster (e.g. ray://head:10001 or auto); default: "
                        f"start a local Ray for the {what}")


def add_max_runs_option(p) -> None:
    """``--max-runs``: the plan-size limit of ``sweep`` and ``tune`` (a plan counted larger is refused before
    anything is built), raised for a real cluster."""
    from mecanum_twin.io.errors import count_arg

    p.add_argument("--max-runs", type=count_arg, metavar="N",
                   help="refuse a plan of more than N runs, before anything is built (default: the package's "
                        "limit, mecanum_twin.io.tomlfile.MAX_RUNS; raise it for a cluster)")


def max_runs_kwargs(args) -> dict:
    """``max_runs=`` for ``load_sweep`` / ``load_tune`` when ``--max-runs`` was given (else their default)."""
    return {} if getattr(args, "max_runs", None) is None else {"max_runs": args.max_runs}
