"""Running many things: the one place that spreads work over processes (this process, a pool of local processes,
or Ray tasks), used by ``compare``, ``reproduce``, ``sweep``, ``tune`` and ``identify``.

The words, as the package uses them:

* a *run*: one closed loop of one scenario, start to end (one :class:`~mecanum_twin.sim.results.Result`);
* a *chunk*: :data:`~mecanum_twin.sim.loop.CHUNK_STEPS` control steps of a run's loop (one compiled call);
* a *batch*: the runs of one :func:`~mecanum_twin.sim.simulate.simulate_batch` call, computed together (they
  share its :func:`~mecanum_twin.sim.simulate.batch_key`);
* a *part*: a contiguous slice of a batch's runs on a thread of its own, in one process
  (:mod:`mecanum_twin.sim.threads`);
* a *case*: what to run: scenario x method x plant x overrides (:class:`Case`); :func:`run_cases` plans cases
  into batches (:func:`plan_batches`) and runs them;
* a *task*: what one worker executes: ``fn(*args)`` for a module-level ``fn`` (it is pickled); a batch is the
  task :func:`run_batch` (a :class:`Recipe` and the batch's items), identify's is one log's pieces in a
  contiguous group (its value the residual vectors);
* a *worker*: where a task executes: this process, a process of the local pool, or a Ray task; ``jobs``: how
  many (the commands' ``--jobs``).

What runs each, from the smallest: ``ClosedLoop.run_chunks`` (a run's chunks, :mod:`mecanum_twin.sim.loop`),
``run_parts`` (a batch's parts, :mod:`mecanum_twin.sim.threads`), ``simulate_batch`` (a batch,
:mod:`mecanum_twin.sim.simulate`), :func:`run_batch` (a batch as a task), :meth:`Runner.run` and
:meth:`Runner.run_all` (tasks on the workers), :func:`run_cases` (cases).

:meth:`Runner.run` yields ``(key, value)`` for every ``(key, args)`` task as it finishes, in any order (a
:class:`TaskLost` for one that did not come back: a worker that died, a Ray task given up after its retries);
:meth:`Runner.run_all` gives the values in the order given. A task's value does not depend on its worker, and
batched runs give the numbers the runs give alone, so where a task runs changes the speed, never the results.

Ctrl-C (:meth:`Runner.run`): the tasks running stop where they are and their values still come (a batch's runs
marked ``interrupted``, with what they computed; a task that raises on Ctrl-C gives none; on Ray, running tasks
are cancelled and their values lost), tasks not started never run, then ``KeyboardInterrupt`` is raised. A value that comes back ``interrupted``
(Ctrl-C reached a batch's loop) stops the runner the same way. (A Ctrl-C that lands in the caller's own code,
between two values, closes the generator instead: the workers are stopped and the tasks still running are lost.)
"""
from __future__ import annotations

import math
import multiprocessing
import os
import signal
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, as_completed, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import closing, nullcontext
from dataclasses import dataclass
from functools import partial
from operator import itemgetter
from typing import Callable, Iterator, Sequence


BACKENDS = ("local", "ray")
RAY_MAX_RETRIES = 3     # a task whose worker died is run again (Ray's own retry), up to this many times
STOP_WAIT_S = 60        # Ctrl-C: how long the tasks still running get to hand back what they computed


class BackendError(RuntimeError):
    """The backend cannot start (Ray missing, no cluster at --address); one line for the user."""


class TaskLost:
    """A task that did not come back (its worker died, Ray gave up after its retries): its value is missing."""

    def __init__(self, why: str):
        self.why = why


class LostError(RuntimeError):
    """A caller that needs every value got a :class:`TaskLost`."""


def contiguous(items: Sequence, n: int) -> list:
    """``items`` cut into at most ``n`` contiguous slices, as even as can be (none empty)."""
    from mecanum_twin.sim.threads import part_bounds

    return [items[a:b] for a, b in part_bounds(len(items), max(1, min(n, len(items)))) if b > a]


# ------------------------------------------------------------------ a batch as a task
@dataclass(frozen=True)
class Recipe:
    """How the items of every batch of one call become scenarios and rows (pickled to the workers with each
    batch: the functions must be module level)."""

    load: Callable                        # item -> Scenario (in the worker)
    row: Callable                         # row(item, scenario, result) -> the caller's row
    failed: Callable | None = None        # failed(item, exception) -> row; None: an exception propagates
    keep: tuple | None = None             # runs whose series are kept: None every run, () metrics only
    quiet_fp: bool = False                # numpy's overflow warnings off (diverging candidates are expected)


@dataclass
class BatchOut:
    """A batch task's value."""

    rows: list                            # one per item, in the items' order
    interrupted: bool = False             # Ctrl-C reached the loop: some runs ended early (status interrupted)


_IN_WORKER = False   # this process is a pool's worker or runs a Ray task (set there, before its tasks)


def run_batch(recipe: Recipe, items: Sequence, progress=None) -> BatchOut:
    """The batch task: ``recipe.load`` every item, simulate them as one batch, ``recipe.row`` each. The batch
    gets one thread in a worker (the processes already share the cores), the CPUs here. With
    ``recipe.failed``, a scenario that cannot be built or a run that raises is ``recipe.failed(item, exc)`` (the
    batch is then run again run by run, so one bad run does not take the others with it); without, the
    exception propagates."""
    from mecanum_twin.sim import simulate   # looked up when called: tests put their own simulate_batch there

    threads = 1 if _IN_WORKER else None

    def batch(scs, bar):
        return simulate.simulate_batch(scs, keep=recipe.keep, progress=bar, threads=threads)

    with _fp(recipe):
        if recipe.failed is None:
            scs = [recipe.load(it) for it in items]
            return _out(recipe, list(zip(items, scs, batch(scs, progress))))
        rows, built = {}, []
        for i, it in enumerate(items):
            try:
                built.append((i, recipe.load(it)))
            except Exception as exc:   # noqa: BLE001 - recorded as the run's reason
                rows[i] = recipe.failed(it, exc)
        try:
            done = list(zip(built, batch([sc for _, sc in built], progress)))
        except Exception:   # noqa: BLE001 - one run raised and took the batch with it: one by one, to say which
            done = []
            for i, sc in built:
                try:
                    done.append(((i, sc), batch([sc], None)[0]))
                except Exception as exc:   # noqa: BLE001
                    rows[i] = recipe.failed(items[i], exc)
        interrupted = False
        for (i, sc), res in done:
            rows[i] = recipe.row(items[i], sc, res)
            interrupted |= res.status == "interrupted"
        return BatchOut([rows[i] for i in range(len(items))], interrupted)


def _out(recipe: Recipe, triples) -> BatchOut:
    return BatchOut([recipe.row(it, sc, res) for it, sc, res in triples],
                    any(res.status == "interrupted" for _, _, res in triples))


def _fp(recipe: Recipe):
    if not recipe.quiet_fp:
        return nullcontext()
    import numpy as np

    return np.errstate(all="ignore")


# ------------------------------------------------------------------ the local pool
_BLAS_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def _limit_blas_threads() -> dict:
    """One BLAS/OpenMP thread in the processes started from now on (threads inside numpy would only fight the
    pool's processes for the cores), unless the user set them; returns what :func:`_restore_blas_threads` takes."""
    saved = {k: os.environ.get(k) for k in _BLAS_THREAD_VARS}
    for k in _BLAS_THREAD_VARS:
        os.environ.setdefault(k, "1")
    return saved


def _restore_blas_threads(saved: dict) -> None:
    for k, v in saved.items():
        if v is None:
            os.environ.pop(k, None)


_STOP = None   # in a pool worker: the pool's event "Ctrl-C happened, start no more tasks"


class _NotRun:
    """A pool task's value where it was not run (stopped before it began; the pool queues a task ahead, past the
    reach of ``Future.cancel``)."""


def _raise_once(signum, frame):
    signal.signal(signal.SIGINT, signal.SIG_IGN)      # a second Ctrl-C (or the forwarded one) is not a second stop
    raise KeyboardInterrupt


def _worker_init(stop) -> None:
    global _STOP, _IN_WORKER
    _STOP, _IN_WORKER = stop, True
    signal.signal(signal.SIGINT, signal.SIG_IGN)      # an idle worker ignores Ctrl-C; a running task stops


def _pool_task(fn, args):
    """``fn(*args)`` in a pool worker: Ctrl-C stops it where it is (a batch's loop returns what it computed,
    the runs marked interrupted) instead of the worker dying with it."""
    if _STOP is not None and _STOP.is_set():
        return _NotRun()
    signal.signal(signal.SIGINT, _raise_once)
    try:
        return fn(*args)
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def _ray_task(fn, args):
    global _IN_WORKER
    _IN_WORKER = True
    return fn(*args)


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
        finish; a task that failed after Ray's retries (a worker that kept dying) is a :class:`TaskLost`."""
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
                        out = TaskLost(f"Ray task failed: {' '.join(str(exc).split())[:300]}")
                    yield refs[ref], out
        finally:
            for ref in pending:
                ray.cancel(ref, force=True)


# ------------------------------------------------------------------ the runner
class Runner:
    """Runs tasks here (``jobs`` 1, or a single task), on a pool of ``jobs`` local processes (kept between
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
        """How many tasks run at once: the Ray cluster's CPUs, else ``jobs``."""
        return self._ray.cpus() if self._ray is not None else self.jobs

    def run(self, fn: Callable, tasks: Sequence[tuple], bar: Callable | None = None) -> Iterator[tuple]:
        """``(key, fn(*args))`` for every ``(key, args)`` of ``tasks``, as they finish (a :class:`TaskLost` for
        one that did not come back). ``bar(key)``: a progress bar (or None) for a task run in this process,
        given to it as ``progress=`` and closed when it ends."""
        tasks = list(tasks)
        if self._ray is not None:
            return _stopping(self._ray.map(_ray_task, [(k, (fn, args)) for k, args in tasks], self.ray_retries))
        if min(self.jobs, len(tasks)) <= 1:
            return _stopping(_here(fn, tasks, bar))
        return self._pooled(fn, tasks)

    def run_all(self, fn: Callable, tasks: Sequence[tuple], bar: Callable | None = None) -> list:
        """Every task's value, in the order given; a lost task raises :class:`LostError`."""
        tasks = list(tasks)
        got = {}
        for k, out in self.run(fn, tasks, bar):
            if isinstance(out, TaskLost):
                raise LostError(f"a task was lost: {out.why}")
            got[k] = out
        return [got[k] for k, _ in tasks]

    # ---------------------------------------------------------------- the pool
    def _open_pool(self):
        if self._pool is None:
            self._saved = _limit_blas_threads()
            ctx = multiprocessing.get_context()
            self._stop = ctx.Event()
            self._pool = ProcessPoolExecutor(max_workers=self.jobs, mp_context=ctx, initializer=_worker_init,
                                             initargs=(self._stop,))
        return self._pool

    def _pooled(self, fn, tasks):
        pool = self._open_pool()
        futures = {pool.submit(_pool_task, fn, args): key for key, args in tasks}
        pending = set(futures)
        clean = False
        try:
            try:
                # values as tasks finish (not in submission order), so the progress never stalls behind a long one
                while pending:
                    done, pending = wait(pending, return_when=FIRST_COMPLETED)
                    stopped = False
                    for f in done:
                        out = _result(f)
                        if not isinstance(out, _NotRun):
                            yield futures[f], out
                            stopped |= getattr(out, "interrupted", False)
                    if stopped:
                        raise KeyboardInterrupt
                clean = True
            except KeyboardInterrupt:
                yield from self._stop_running(futures, pending)
                raise
        finally:
            if not clean:   # interrupted, a task raised, or the caller stopped reading: do not wait for tasks
                self._kill_pool()

    def _stop_running(self, futures, pending):
        """Ctrl-C: start no other task, stop the running ones where they are, and yield what they computed."""
        self._stop.set()
        running = [f for f in pending if not f.cancel()]
        for proc in self._processes():
            try:                          # the terminal's Ctrl-C reached them already; a kill of this one did not
                os.kill(proc.pid, signal.SIGINT)
            except OSError:
                pass
        try:
            for f in as_completed(running, timeout=STOP_WAIT_S):
                try:
                    out = f.result()
                except BaseException:  # noqa: BLE001 - stopped before it computed anything to keep
                    continue
                if not isinstance(out, _NotRun):
                    yield futures[f], out
        except TimeoutError:      # a task that does not stop in time is given up (the pool is terminated)
            pass

    def _processes(self) -> list:
        return list((getattr(self._pool, "_processes", None) or {}).values())

    def _kill_pool(self) -> None:
        """Shut the pool down without waiting: tasks not started are cancelled, running workers terminated."""
        if self._pool is not None:
            procs = self._processes()
            self._pool.shutdown(wait=False, cancel_futures=True)
            for proc in procs:
                proc.terminate()
            self._pool = None
            _restore_blas_threads(self._saved)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
            _restore_blas_threads(self._saved)
        if self._ray is not None:
            self._ray.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def _here(fn, tasks, bar):
    for key, args in tasks:
        b = bar(key) if bar is not None else None
        try:
            out = fn(*args) if b is None else fn(*args, progress=b)
        finally:
            if b is not None:
                b.close()
        yield key, out


def _stopping(stream):
    """``stream``, stopped (KeyboardInterrupt) after a value that came back interrupted (the loop caught Ctrl-C:
    the batch ended early)."""
    with closing(stream):
        for key, out in stream:
            yield key, out
            if getattr(out, "interrupted", False):
                raise KeyboardInterrupt


def _result(f):
    """A finished pool future's value; a worker that died is a :class:`TaskLost`."""
    try:
        return f.result()
    except BrokenProcessPool as exc:
        return TaskLost(f"a worker process died ({exc})")


# ------------------------------------------------------------------ cases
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
    from mecanum_twin.sim.scenario import load_scenario

    return load_scenario(case.scenario, [f"method={_q(case.method)}", f"plant={_q(case.plant)}", *case.overrides])


def case_row(case: Case, sc, res) -> Row:
    """The default row of a finished case."""
    return Row(case, sc.name, res.complete, res.message, res.metrics)


def result_row(case, sc, res):
    """The whole :class:`~mecanum_twin.sim.results.Result` as the row (series included): for callers that write
    each run's files themselves (``compare``)."""
    return res


def _q(v: str) -> str:
    return '"' + v + '"'


def plan_batches(scs: Sequence, jobs: int = 1) -> list[list[int]]:
    """Indices of the scenarios ``scs`` in batches of the same :func:`~mecanum_twin.sim.simulate.batch_key`.
    Groups stay whole (a larger batch costs less per run) unless there are fewer groups than ``jobs``: then each
    is cut into ``jobs`` pieces, so every worker gets a share."""
    from mecanum_twin.sim.simulate import group_batches

    groups = group_batches(scs)
    if len(groups) >= jobs:
        return groups
    out = []
    for group in groups:
        size = max(1, math.ceil(len(group) / max(1, jobs)))
        out += [group[j:j + size] for j in range(0, len(group), size)]
    return out


def _pair_row(row: Callable, item, sc, res):
    return row(item[0], sc, res)       # item: (case, its scenario, loaded once in the caller)


def run_cases(cases: Sequence, jobs: int | None = None, *, load: Callable | None = load_case,
              row: Callable = case_row, keep_series: bool = True, order: Sequence[int] | None = None,
              on_row: Callable | None = None, progress: Callable | None = None, bar: Callable | None = None) -> list:
    """``row(case, scenario, result)`` for every case, in the order given, on ``jobs`` processes (default: all
    cores; 1: here, one batch after another).

    The scenarios (``load(case)``; ``load=None``: the cases are scenarios already) are made here, once, and
    planned into batches (:func:`plan_batches`), each one task :func:`run_batch`; batched runs give the numbers
    the runs give alone, so the plan changes speed, not results. ``row`` must be module level (it is pickled to
    the workers with the scenarios). ``keep_series=False`` keeps metrics only (a row that reads series needs
    them). ``order``: the indices in the order to plan them (e.g. the most expensive first, so the pool's last
    batch is short). As each batch finishes (any order): ``on_row(index, row)`` for its cases, then
    ``progress(done, total)``. ``bar(indices)``: a progress bar (or None) for a batch run in this process.

    Ctrl-C: the batches running stop where they are and their rows still reach ``on_row`` (runs marked
    interrupted, with what they computed); batches not started never run; then ``KeyboardInterrupt`` is raised
    (:class:`Runner`'s rule). A batch lost with its worker raises :class:`LostError`."""
    order = list(range(len(cases))) if order is None else list(order)
    items = [(cases[i], cases[i] if load is None else load(cases[i])) for i in order]
    recipe = Recipe(load=itemgetter(1), row=partial(_pair_row, row), keep=None if keep_series else ())
    rows: list = [None] * len(cases)
    done = 0
    with Runner(jobs) as runner:
        tasks = [(tuple(idx), (recipe, [items[p] for p in idx]))
                 for idx in plan_batches([sc for _, sc in items], runner.jobs)]
        for idx, out in runner.run(run_batch, tasks, bar and (lambda idx: bar([order[p] for p in idx]))):
            if isinstance(out, TaskLost):
                raise LostError(f"a batch was lost: {out.why}")
            for p, r in zip(idx, out.rows):
                rows[order[p]] = r
                if on_row is not None:
                    on_row(order[p], r)
            done += len(idx)
            if progress is not None:
                progress(done, len(cases))
    return rows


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
