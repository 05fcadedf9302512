"""Running scenarios: :func:`simulate` (one), :func:`simulate_batch` (B at once), and how runs are batched.

The closed loop of Fig. 2 itself is :class:`mecanum_twin.sim.loop.ClosedLoop`; what it logs is declared in
:mod:`mecanum_twin.sim.series`; a run's :class:`Result` is :mod:`mecanum_twin.sim.results`. Every block carries a
leading batch axis (B runs; a single run is a batch of one), so :func:`simulate` and :func:`simulate_batch` are
the same code. Observer and controller are built from each scenario's nominal parameters, the plant from its
(possibly different) true ones. Runs of one batch share the timing (duration, control period, plant and
physics step) and the block kinds and options (:func:`batch_key`); everything else may differ.
"""
from __future__ import annotations

from mecanum_twin.blocks.controllers import Controller
from mecanum_twin.blocks import make_controller
from mecanum_twin.sim.loop import BLOWUP_LIMIT, CHUNK_STEPS, ClosedLoop
from mecanum_twin.blocks.observers import Observer
from mecanum_twin.blocks import make_observer
from mecanum_twin.plants import Plant, make_plant, plant_class
from mecanum_twin.sim.results import STATUSES, BatchResult, Result
from mecanum_twin.blocks import methods
from mecanum_twin.sim.scenario import Scenario, physics_step
from mecanum_twin.sim.series import estimated_bytes
from mecanum_twin.sim.threads import part_bounds, run_parts, thread_count

KEEP_ALL_MAX_BYTES = 2**30   # simulate_batch's default keep: all runs' series only while they fit in this

__all__ = ["BLOWUP_LIMIT", "CHUNK_STEPS", "KEEP_ALL_MAX_BYTES", "STATUSES", "BatchResult", "Result", "batch_key",
           "build_blocks", "group_batches", "method_label", "simulate", "simulate_batch"]


def batch_key(sc: Scenario) -> tuple:
    """What the runs of one batch must share: timing, plant kind and options, block kinds and options."""
    def frozen(d):
        return tuple(sorted((k, repr(v)) for k, v in d.items()))
    return (sc.plant, sc.duration, sc.control_period, physics_step(sc), frozen(sc.plant_options),
            sc.controller, frozen(sc.controller_options), sc.observer, frozen(sc.observer_options)) + (
        # a speed drive's runs also share it and their drivers' period
        (sc.drive, sc.plant_params.drive_period) if getattr(sc, "drive", "voltage") != "voltage" else ())


def group_batches(scenarios, max_size: int | None = None) -> list[list[int]]:
    """Indices of ``scenarios`` grouped into batches (same :func:`batch_key`), in first-seen order, each at
    most ``max_size`` runs."""
    groups: dict[tuple, list[int]] = {}
    for i, sc in enumerate(scenarios):
        groups.setdefault(batch_key(sc), []).append(i)
    out = []
    for idx in groups.values():
        step = max_size or len(idx)
        out += [idx[j:j + step] for j in range(0, len(idx), step)]
    return out


def build_blocks(scenarios, plant: Plant | None = None, observer: Observer | None = None,
                 controller: Controller | None = None, **plant_options):
    """The plant, observer and controller of a batch of scenarios (any of them may be the caller's own)."""
    scs = [scenarios] if isinstance(scenarios, Scenario) else list(scenarios)
    base = scs[0]
    if plant is None:
        opts = {**base.plant_options, **plant_options}
        plant = make_plant(base.plant, [s.plant_params for s in scs], [s.disturbance for s in scs],
                           integration_step=physics_step(base), **opts)
    if observer is None:
        observer = make_observer(base.observer, [s.params for s in scs], **base.observer_options)
    if controller is None:
        controller = make_controller(base.controller, [s.params for s in scs], **base.controller_options)
    return plant, observer, controller


def simulate(sc: Scenario, *, plant: Plant | None = None, observer: Observer | None = None,
             controller: Controller | None = None, progress=None, monitors=(), **plant_options) -> Result:
    """Run one scenario (a batch of one); any block can be replaced by the caller's own.

    ``progress(k, N)`` is called after each chunk of control steps; each of ``monitors`` gets
    ``on_chunk(log, k0, k1)`` every :data:`CHUNK_STEPS` steps and at the end, with ``log`` a dict of the
    run's preallocated arrays (rows ``k0:k1`` are new), for live streaming.
    """
    return simulate_batch([sc], plant=plant, observer=observer, controller=controller, progress=progress,
                          monitors=monitors, **plant_options)[0]


def simulate_batch(scenarios, *, keep=None, plant: Plant | None = None, observer: Observer | None = None,
                   controller: Controller | None = None, progress=None, monitors=(), threads: int | None = None,
                   **plant_options) -> BatchResult:
    """Run B scenarios together; ``batch[i]`` has the numbers ``simulate(scenarios[i])`` gives.

    ``keep``: indices of the runs whose full time series are kept, ``()`` for metrics only, or ``"all"``.
    The others carry their metrics only, so a large batch needs memory for its state, not for B time series.
    The default (None) keeps all while their series' estimate (:func:`keep_all_bytes`) is at most
    :data:`KEEP_ALL_MAX_BYTES` (1 GiB: about 90 runs of 40 s at 1 ms); above it, a ValueError naming ``keep=``
    and the estimate, before anything runs. The scenarios must share :func:`batch_key` (use
    :func:`group_batches` to split a mixed list). ``monitors`` see run ``keep[0]``.

    ``threads``: the threads the batch may use (default: the CPUs this process may use; 1 in a pool's worker).
    A batch that runs compiled is cut into that many parts, one thread each (:mod:`mecanum_twin.sim.threads`: the
    same numbers), where each part keeps the plant's ``RUNS_PER_THREAD`` runs; not with blocks or monitors of
    the caller's own. Where the batch stays whole, the twin's MuJoCo pool gets them.
    """
    scs = list(scenarios)
    if not scs:
        return BatchResult()
    key = batch_key(scs[0])
    for i, sc in enumerate(scs[1:], 1):
        if batch_key(sc) != key:
            raise ValueError(f"scenario {i} ({sc.name}) differs from scenario 0 ({scs[0].name}) in timing, plant "
                             "or block kinds; split the list with mecanum_twin.sim.simulate.group_batches")
    keep = _kept(scs, keep)
    own = plant is not None or observer is not None or controller is not None or bool(monitors)
    parts = None if own else _on_threads(scs, keep, progress, threads, plant_options)
    if parts is not None:
        out, plants = parts
    else:
        if plant is None:
            plant_options = _with_pool(plant_options, scs[0].plant, threads)
        plant, observer, controller = build_blocks(scs, plant, observer, controller, **plant_options)
        for block in (plant, observer, controller):
            n = getattr(block, "batch_size", None)
            if n != len(scs):
                raise ValueError(f"{type(block).__name__} was built for {n} run(s) but the batch has {len(scs)}: "
                                 "build it from the list of the runs' parameters")
        try:
            loop = ClosedLoop(scs, plant, observer, controller, keep, monitors)
            out = loop.run(progress, method_label(controller, observer))
        finally:
            plant.close()
        plants = [plant]
    # the time inside the engine: the batch's summed over its parts' plants (side by side, it may exceed the
    # wall time), a run's its share of its part's
    engine = [float(getattr(p, "engine_time_s", 0.0)) for p in plants]
    out.engine_time_s = sum(engine)
    for res, share in zip(out, [e / p.batch_size for e, p in zip(engine, plants) for _ in range(p.batch_size)]):
        res.engine_time_s = share
    return out


def _with_pool(plant_options: dict, kind: str, threads: int | None) -> dict:
    """``plant_options`` with ``threads`` for the plant's own pool where it has one (the twin's MuJoCo pool)."""
    if threads is None or not plant_class(kind).POOL_THREADS:
        return plant_options
    return {**plant_options, "threads": threads}


def _on_threads(scs, keep, progress, threads, plant_options):
    """The batch cut into parts on threads of their own (:mod:`mecanum_twin.sim.threads`): its results and the
    parts' plants; or None where it runs on one thread: too few runs per part, or blocks that do not run
    compiled (the first part built tells)."""
    n = thread_count(threads, len(scs), plant_class(scs[0].plant).RUNS_PER_THREAD)
    if n == 1:
        return None
    plant_options = _with_pool(plant_options, scs[0].plant, 1)    # the parts are the threads
    loops = []
    try:
        for lo, hi in part_bounds(len(scs), n):
            part = scs[lo:hi]
            lp = ClosedLoop(part, *build_blocks(part, **plant_options), [i - lo for i in keep if lo <= i < hi], ())
            loops.append(lp)
            if not lp.runs_compiled:
                return None
        for lp in loops:
            lp.start()
        out = run_parts(loops, progress, method_label(loops[0].controller, loops[0].observer))
        # the parts compile (or load) side by side, each waiting for numba's one compile at a time: the batch's
        # compile time is theirs, not its loop's
        out.compile_s = max(lp.compile_s for lp in loops)
        out.wall_time_s = max(out.wall_time_s - out.compile_s, 0.0)
    finally:
        for lp in loops:
            lp.plant.close()
    return out, [lp.plant for lp in loops]


def keep_all_bytes(scs) -> int:
    """Estimated memory [bytes] of the series of every run of ``scs`` (one batch: a shared duration and period;
    the declared array series, float64, controller internals not counted)."""
    sc = scs[0]
    return estimated_bytes(len(scs), int(round(sc.duration / sc.control_period)) + 1, getattr(sc, "drive", "voltage"))


def _kept(scs, keep) -> list[int]:
    """The indices of the runs to keep (``keep`` as :func:`simulate_batch` takes it)."""
    if isinstance(keep, str):
        if keep != "all":
            raise ValueError(f'simulate_batch: keep={keep!r}; give indices, () or "all"')
        return list(range(len(scs)))
    if keep is None:
        size = keep_all_bytes(scs)
        if size > KEEP_ALL_MAX_BYTES:
            raise ValueError(f"simulate_batch: keeping all {len(scs)} runs' series would take about "
                             f"{size / 2**30:.1f} GiB (more than {KEEP_ALL_MAX_BYTES / 2**30:g} GiB): pass keep= "
                             '(the runs to keep, () for metrics only, or "all")')
        return list(range(len(scs)))
    return sorted({int(i) for i in keep})


def method_label(controller: Controller, observer: Observer) -> str:
    """The run's method label from its blocks' names (:func:`mecanum_twin.blocks.methods.method_label`, the one rule)."""
    return methods.method_label(controller.name, observer.name)