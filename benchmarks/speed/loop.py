"""Closed loop on the ideal plant: the compiled chunk loop beside the Python loop, one run and a batch.

RSTSM-HGO on the circle (the shipped scenario, its disturbance on), in this process, the paths alternated
(the Python loop with ``MECANUM_TWIN_COMPILED=0``), best of ``repeats``. Figures: the loop's own wall time
(``Result.wall_time_s``: blocks built and the first compile excluded) per control step for one run (B = 1), and
per run-step for a batch of ``batch`` runs (metrics only), each beside its target; the process CPU time beside
the wall time, and, for the compiled path on one thread, the share of the time in the compiled calls (the rest
is the per-chunk numpy work). The batch runs compiled on this process's CPUs (:mod:`mecanum_twin.sim.threads`),
compiled on one thread (``threads=1``, as in a pool's worker) and on the Python loop. Every path's numbers are
checked equal before timing (on the twin, each metric in which they differ
is named).

``threads``: batches of two parts of n runs on two threads against one thread: where a part pays for its
thread (the ideal plant's ``RUNS_PER_THREAD``). ``twin``: the MuJoCo twin, one run of ``batch_seconds``, the
closed loop against the bare engine (``Result.engine_time_s``). ``kernels``: each kernel of the batch's chunk
loop alone, ns per run.
"""
from __future__ import annotations

import dataclasses
import os
import time

import numpy as np

from benchmarks.timer import best_of, rounds
from mecanum_twin.plants.ideal import IdealPlant
from mecanum_twin.sim import loop as L
from mecanum_twin.sim.scenario import load_scenario
from mecanum_twin.sim.simulate import simulate_batch
from mecanum_twin.sim.threads import thread_count

TARGET_ONE, TARGET_BATCH, TARGET_TWIN = 5.0, 0.3, 1.5   # us per control step, us per run-step, closed/bare
QUICK = {"repeats": 1, "seconds": 4.0, "batch": 100, "batch_seconds": 1.0}
# the paths timed: name -> (compiled, threads): on the default threads, on one, or the Python loop
PATHS = {"compiled": (True, None), "compiled, 1 thread": (True, 1), "Python loop": (False, None)}
ONE_RUN = {p: PATHS[p] for p in ("compiled", "Python loop")}


class _CallTime:
    """Wall time inside the compiled calls (the driver's entry point wrapped)."""

    def __init__(self):
        self.s = 0.0
        real = L._CompiledChunks.__init__

        def init(drv, loop, fn):
            real(drv, loop, fn)

            def timed(*a):
                t0 = time.perf_counter()
                out = fn(*a)
                self.s += time.perf_counter() - t0
                return out
            drv.fn = timed
        L._CompiledChunks.__init__ = init


def _run(scs, compiled: bool, calls: _CallTime, keep, threads=None):
    os.environ[L.COMPILED_ENV] = "1" if compiled else "0"
    calls.s = 0.0
    c0 = time.process_time()
    out = simulate_batch(scs, keep=keep, threads=threads)
    cpu = time.process_time() - c0
    if not all(r.complete for r in out):
        raise SystemExit(f"a run did not complete: {out[0].message}")
    return out, out.wall_time_s, cpu, calls.s


def _equal(a, b) -> bool:
    try:
        return bool(np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True))
    except TypeError:          # not numbers
        return a == b


def differences(a, b) -> list[str]:
    """The metrics (timing left out; NaN equals NaN) in which two lists of results differ, with the largest
    relative difference of each."""
    out = {}
    for x, y in zip(a, b):
        for k in sorted(set(x.metrics) | set(y.metrics)):
            if k in ("wall_time_s", "realtime_factor") or _equal(x.metrics.get(k), y.metrics.get(k)):
                continue
            try:
                u, v = np.asarray(x.metrics[k], float), np.asarray(y.metrics[k], float)
                d = float(np.nanmax(np.abs(u - v) / np.maximum(np.abs(u), np.abs(v))))
            except (KeyError, TypeError, ValueError):
                d = float("inf")
            out[k] = max(out.get(k, 0.0), d)
    return [f"{k} (relative {d:.1g})" for k, d in out.items()]


def same(a, b) -> bool:
    return not differences(a, b)


def measure(scs, repeats: int, keep, calls: _CallTime, paths: dict) -> dict:
    """Best of ``repeats`` per path of ``paths`` (as :data:`PATHS`), alternated: (wall, cpu, compiled-call
    time) in seconds."""
    first = {p: _run(scs, c, calls, keep, n)[0] for p, (c, n) in paths.items()}   # compiles or loads
    if not all(same(next(iter(first.values())), out) for out in first.values()):
        raise SystemExit(f"the paths disagree: {', '.join(paths)}")
    fns = {p: (lambda c=c, n=n: _run(scs, c, calls, keep, n)[1:]) for p, (c, n) in paths.items()}
    return {p: b.value for p, b in rounds(fns, repeats, time_of=lambda v: v[0]).items()}


def show(rep, key: str, label: str, best: dict, paths: dict, steps: int, digits: int, target: float,
         threads: int = 1) -> None:
    """Each path's figure per step (``steps``: control steps, or run-steps of a batch), the target beside the
    first; ``threads``: the default path's thread count (the compiled calls' share is shown on one thread)."""
    for i, (p, (wall, cpu, inside)) in enumerate(best.items()):
        name = f"compiled, {threads} threads" if p == "compiled" and threads > 1 else p
        compiled, n = paths[p]
        note = f"cpu {1e6 * cpu / steps:.{digits}f} us" + (
            f", {100 * inside / wall:4.1f} % in the compiled calls" if compiled and (threads == 1 or n == 1) else "")
        rep.figure(f"{key} {p}", f"{label}, {name}", 1e6 * wall / steps, "us", ("<=", target) if i == 0 else None,
                   f".{digits}f", note)


def kernel_times(rep, sc, B: int, repeats: int = 200) -> None:
    """Each block kernel of ``B`` runs of ``sc`` alone, ns per run (the loop started, one step's arguments)."""
    from mecanum_twin.blocks import sensing_kernels as ks  # noqa: PLC0415
    from mecanum_twin.model import vmap as kv  # noqa: PLC0415
    from mecanum_twin.sim.simulate import build_blocks  # noqa: PLC0415
    scs = [dataclasses.replace(sc, seed=i) for i in range(B)]
    plant, obs, ctrl = build_blocks(scs)
    lp = L.ClosedLoop(scs, plant, obs, ctrl, (), ())
    lp.start()
    T, z = lp.T, (lambda w: np.zeros((B, w)))
    y, q, qv, qh, qvh, tau, tau_app, U, Ua = (np.array(lp.y), np.array(lp.y), z(3), z(3), z(3), z(3), z(3),
                                              z(4), z(4))
    ref = np.ascontiguousarray(np.broadcast_to(lp.refs.sample(lp.t_grid[:1]).q[0], (B, 3)))
    th, ints, alive = np.ascontiguousarray(y[:, 2]), np.zeros((len(ctrl.INTERNALS), B, 3)), np.ones(B, bool)
    ca, oa, pa, sa = ctrl.kernel_args(T), obs.kernel_args(T), plant.kernel_args(T), lp.sensor.kernel_args()
    lp.sensor.ready(repeats + 1)
    calls = {"controller": lambda: ctrl.kernel(ca, y, qvh, ref, z(3), z(3), T, tau, ints),
             "observer": lambda: obs.kernel(oa, y, tau_app, qv, T, qh, qvh),
             "voltage map (23)": lambda: kv.voltage(lp.vmap.EpT_cols, th, tau, Ua),
             "supply limit": lambda: kv.supply_limit(lp.vmap.Eg_cols, lp.supply.limited, lp.supply.U_max, th, tau,
                                                     Ua, U, tau_app),
             "ideal plant": lambda: plant.kernel(pa, U, 0.0, alive),
             "pose sensor": lambda: ks.pose_measure(sa, q, 1, y)}
    rep.line(f"\nkernels alone, B = {B}, ns per run (best of 3 x {repeats} calls)")
    for name, f in calls.items():
        f()

        def many(f=f):
            for _ in range(repeats):
                f()
        rep.figure(f"kernel {name}", f"kernel {name}", best_of(many, 3).s / repeats / B * 1e9, "ns", digits=".1f")


def part_sizes(rep, sc, repeats: int, calls: _CallTime) -> None:
    """A batch of ``2 n`` runs on two threads (parts of ``n``) against one thread, per run-step: what the ideal
    plant's ``RUNS_PER_THREAD`` is read from."""
    N = round(sc.duration / sc.control_period)
    rows = []
    saved, IdealPlant.RUNS_PER_THREAD = IdealPlant.RUNS_PER_THREAD, 1
    try:
        for n in (4, 16, 32, 64, 250):
            scs = [dataclasses.replace(sc, seed=i) for i in range(2 * n)]
            best = measure(scs, repeats, (), calls, {"two": (True, 2), "one": (True, 1)})
            two, one = (best[p][0] / (N * 2 * n) * 1e6 for p in ("two", "one"))
            rows.append([n, f"{two:.3f}", f"{one:.3f}", f"{one / two:.2f}x"])
    finally:
        IdealPlant.RUNS_PER_THREAD = saved
    rep.table("threads", ["n runs per part", "two threads [us per run-step]", "one thread", "one / two"], rows,
              f"\nideal, two parts of n runs on two threads against one thread, {sc.duration:g} s "
              f"(RUNS_PER_THREAD = {IdealPlant.RUNS_PER_THREAD})")


def twin_run(rep, seconds: float, repeats: int) -> None:
    """One twin run: the compiled and the Python loop against the bare engine's ``mj_step`` calls."""
    tw = load_scenario("circle", [f"duration={seconds:g}", "plant=mujoco"])

    def path(compiled):
        os.environ[L.COMPILED_ENV] = "1" if compiled else "0"
        return simulate_batch([tw])[0]
    best = rounds({True: lambda: path(True), False: lambda: path(False)}, repeats,
                  time_of=lambda r: r.wall_time_s)
    r_c, r_p = best[True].value, best[False].value
    bare = r_c.engine_time_s
    moved = rep.data["twin differences"] = differences([r_c], [r_p])
    rep.line(f"\ntwin, one run, {seconds:g} s: closed loop against the bare engine (mj_step calls {bare:.3f} s)")
    if moved:
        rep.line(f"  the compiled and the Python loop differ in {', '.join(moved)}")
    rep.figure("twin compiled", "twin, compiled chunk loop / bare engine", r_c.wall_time_s / bare, "x",
               ("<=", TARGET_TWIN), ".2f", f"{r_c.wall_time_s:.3f} s")
    rep.figure("twin python", "twin, Python loop / bare engine", r_p.wall_time_s / bare, "x", None, ".2f",
               f"{r_p.wall_time_s:.3f} s, its Batch calls {r_p.engine_time_s:.3f} s")


def run(rep, repeats: int = 3, seconds: float = 40.0, batch: int = 500, batch_seconds: float = 4.0,
        twin: bool = False, kernels: bool = False, threads: bool = False) -> int:
    rep.setting(f"RSTSM-HGO circle: one run of {seconds:g} s, a batch of {batch} runs of {batch_seconds:g} s, "
                f"best of {repeats}")
    saved = os.environ.get(L.COMPILED_ENV)
    calls = _CallTime()
    try:
        one = load_scenario("circle", [f"duration={seconds:g}"])
        N = round(one.duration / one.control_period)
        best = measure([one], repeats, [0], calls, ONE_RUN)          # one run: one thread
        rep.line(f"\nideal, one run (B = 1), {N} steps: us per control step")
        show(rep, "one run", "ideal, one run", best, ONE_RUN, N, 2, TARGET_ONE)
        sc = load_scenario("circle", [f"duration={batch_seconds:g}"])
        scs = [dataclasses.replace(sc, seed=i) for i in range(batch)]
        N = round(sc.duration / sc.control_period)
        best = measure(scs, repeats, (), calls, PATHS)
        n = thread_count(None, len(scs), IdealPlant.RUNS_PER_THREAD)
        rep.line(f"\nideal, B = {batch} (metrics only), {N} steps: us per run-step")
        show(rep, "batch", f"ideal, B = {batch}", best, PATHS, N * len(scs), 3, TARGET_BATCH, n)
        if threads:
            part_sizes(rep, sc, repeats, calls)
        if kernels:
            kernel_times(rep, sc, batch)
        if twin:
            twin_run(rep, batch_seconds, repeats)
    finally:
        if saved is None:
            os.environ.pop(L.COMPILED_ENV, None)
        else:
            os.environ[L.COMPILED_ENV] = saved
    return 0
