"""Speed of the closed loop on the ideal plant, the compiled chunk loop beside the Python loop (issue 19).

    python benchmarks/loop_speed.py [--repeats 3] [--seconds 40] [--batch 500] [--batch-seconds 4] [--twin]
                                    [--kernels] [--threads]

RSTSM-HGO on the circle (the shipped scenario, its disturbance on), in this process, alternating the paths
(the Python loop with ``MECANUM_TWIN_COMPILED=0``), best of ``--repeats`` (load on a shared machine only slows a
run down). Figures: the loop's own wall time (``Result.wall_time_s``: blocks built and the first compile
excluded) per control step for one run (B = 1), and per run-step for a batch of ``--batch`` runs (metrics only,
``keep=()``), each beside its target (issue 19: <= 5 us, <= 0.3 us); the process CPU time beside the wall time,
and, for the compiled path on one thread, the share of the time in the compiled calls (the rest is the
per-chunk numpy work: reference sampling, metrics, kept series). The batch runs compiled as it does by default
(its parts on this process's CPUs, :mod:`mecanum_twin.sim.threads`), compiled on one thread (``threads=1``, as in
a pool's worker) and on the Python loop. Every path's numbers are checked equal before timing.

``--threads``: batches of two parts of n runs on two threads against one thread, for several n: where a part
pays for its thread (the ideal plant's ``RUNS_PER_THREAD``).

``--twin``: the MuJoCo twin, one run of ``--batch-seconds``: the closed loop's wall time, compiled and on the
Python loop, each against the bare engine: the time inside MuJoCo's ``mj_step`` calls of the compiled run
(``Result.engine_time_s``; the Python loop's own figure also counts MuJoCo's Batch wrapper, shown beside it),
target <= 1.5x.

``--kernels``: each kernel of the B = ``--batch`` chunk loop timed alone, called from Python on the batch's own
arguments (its per-call overhead, about 3 us, included: a few ns per run), in ns per run: where the compiled
calls' time goes.
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")   # one core: no BLAS threads (numpy is imported below)
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from mecanum_twin.sim import loop as L  # noqa: E402
from mecanum_twin.io.machine import cpu_name  # noqa: E402
from mecanum_twin.sim.scenario import load_scenario  # noqa: E402
from mecanum_twin.plants.ideal import IdealPlant  # noqa: E402
from mecanum_twin.sim.simulate import simulate_batch  # noqa: E402
from mecanum_twin.sim.threads import thread_count  # noqa: E402

TARGET_ONE, TARGET_BATCH, TARGET_TWIN = 5.0, 0.3, 1.5   # us per control step, us per run-step, closed/bare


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


def _same(a, b) -> bool:
    return all(x.metrics.keys() == y.metrics.keys() and all(
        x.metrics[k] == y.metrics[k] for k in x.metrics if k not in ("wall_time_s", "realtime_factor"))
        for x, y in zip(a, b))


# the paths timed: name -> (compiled, threads): on the default threads, on one, or the Python loop
PATHS = {"compiled": (True, None), "compiled, 1 thread": (True, 1), "Python loop": (False, None)}
ONE_RUN = {p: PATHS[p] for p in ("compiled", "Python loop")}


def measure(scs, repeats: int, keep, calls: _CallTime, paths: dict) -> dict:
    """Best of ``repeats`` per path of ``paths`` (as :data:`PATHS`): (wall, cpu, compiled-call share) in
    seconds."""
    first = {p: _run(scs, c, calls, keep, n)[0] for p, (c, n) in paths.items()}   # compiles or loads
    if not all(_same(next(iter(first.values())), out) for out in first.values()):
        raise SystemExit(f"the paths disagree: {', '.join(paths)}")
    best = {p: (np.inf, np.inf, 0.0) for p in paths}
    for _ in range(repeats):
        for p, (compiled, threads) in paths.items():
            _, wall, cpu, inside = _run(scs, compiled, calls, keep, threads)
            if wall < best[p][0]:
                best[p] = (wall, cpu, inside)
    return best


def show(best: dict, paths: dict, steps: int, digits: int, target: float, threads: int = 1) -> None:
    """Each path's figures per step (``steps``: control steps, or run-steps of a batch), the target beside the
    first; ``threads``: the default path's thread count (the compiled calls' share is shown on one thread)."""
    for i, (p, (wall, cpu, inside)) in enumerate(best.items()):
        name = f"compiled, {threads} threads" if p == "compiled" and threads > 1 else p
        compiled, n = paths[p]
        extra = f", {100 * inside / wall:4.1f} % in the compiled calls" if compiled and (threads == 1 or n == 1) else ""
        print(f"  {name:20s} {1e6 * wall / steps:8.{digits}f} us (cpu {1e6 * cpu / steps:8.{digits}f}){extra}"
              + (f"   target <= {target:g} us" if i == 0 else ""))


def kernel_times(sc, B: int, repeats: int = 200) -> None:
    """Each block kernel of ``B`` runs of ``sc`` alone, ns per run (the loop started, one step's arguments)."""
    from mecanum_twin.blocks import sensing_kernels as ks, vmap as kv  # noqa: PLC0415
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
    print(f"\nkernels alone, B = {B}, ns per run (best of 3 x {repeats} calls)")
    for name, f in calls.items():
        f()
        best = np.inf
        for _ in range(3):
            t0 = time.perf_counter()
            for _ in range(repeats):
                f()
            best = min(best, (time.perf_counter() - t0) / repeats / B * 1e9)
        print(f"  {name:18s} {best:7.1f}")


def part_sizes(sc, repeats: int, calls: _CallTime) -> None:
    """A batch of ``2 n`` runs on two threads (parts of ``n``) against one thread, per run-step: what the ideal
    plant's ``RUNS_PER_THREAD`` is read from."""
    N = round(sc.duration / sc.control_period)
    print(f"\nideal, two parts of n runs on two threads against one thread, {sc.duration:g} s: us per run-step "
          f"(RUNS_PER_THREAD = {IdealPlant.RUNS_PER_THREAD})")
    saved, IdealPlant.RUNS_PER_THREAD = IdealPlant.RUNS_PER_THREAD, 1
    try:
        for n in (4, 16, 32, 64, 250):
            scs = [dataclasses.replace(sc, seed=i) for i in range(2 * n)]
            best = measure(scs, repeats, (), calls, {"two": (True, 2), "one": (True, 1)})
            two, one = (best[p][0] / (N * 2 * n) * 1e6 for p in ("two", "one"))
            print(f"  n = {n:4d}: two threads {two:6.3f} us, one {one:6.3f} us: {one / two:4.2f}x")
    finally:
        IdealPlant.RUNS_PER_THREAD = saved


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=40.0, help="one run's duration [s]")
    ap.add_argument("--batch", type=int, default=500)
    ap.add_argument("--batch-seconds", type=float, default=4.0, help="the batch's duration [s]")
    ap.add_argument("--twin", action="store_true")
    ap.add_argument("--kernels", action="store_true")
    ap.add_argument("--threads", action="store_true")
    args = ap.parse_args()
    print(f"{cpu_name()}, {os.cpu_count()} CPUs, Python {platform.python_version()}, numpy {np.__version__}; "
          f"load average {os.getloadavg()[0]:.1f}")
    calls = _CallTime()
    one = load_scenario("circle", [f"duration={args.seconds:g}"])
    N = round(one.duration / one.control_period)
    best = measure([one], args.repeats, [0], calls, ONE_RUN)          # one run: one thread
    print(f"\nideal, one run (B = 1), RSTSM-HGO circle {args.seconds:g} s, {N} steps: us per control step")
    show(best, ONE_RUN, N, 2, TARGET_ONE)
    sc = load_scenario("circle", [f"duration={args.batch_seconds:g}"])
    scs = [dataclasses.replace(sc, seed=i) for i in range(args.batch)]
    N = round(sc.duration / sc.control_period)
    best = measure(scs, args.repeats, (), calls, PATHS)
    n = thread_count(None, len(scs), IdealPlant.RUNS_PER_THREAD)
    print(f"\nideal, B = {args.batch} (metrics only), {args.batch_seconds:g} s, {N} steps: us per run-step")
    show(best, PATHS, N * len(scs), 3, TARGET_BATCH, n)
    if args.threads:
        part_sizes(sc, args.repeats, calls)
    if args.kernels:
        kernel_times(sc, args.batch)
    if args.twin:
        tw = load_scenario("circle", [f"duration={args.batch_seconds:g}", "plant=mujoco"])
        best = {}
        for _ in range(args.repeats):
            for compiled in (True, False):
                os.environ[L.COMPILED_ENV] = "1" if compiled else "0"
                res = simulate_batch([tw])[0]
                if compiled not in best or res.wall_time_s < best[compiled].wall_time_s:
                    best[compiled] = res
        if not _same([best[True]], [best[False]]):
            raise SystemExit("the compiled and the Python loop disagree on the twin")
        bare = best[True].engine_time_s
        print(f"\ntwin, one run, {args.batch_seconds:g} s: closed loop against the bare engine (mj_step calls "
              f"{bare:.3f} s)")
        for compiled, name in ((True, "compiled chunk loop"), (False, "Python loop")):
            r = best[compiled]
            extra = f"   target <= {TARGET_TWIN:g}x" if compiled else f" (its Batch calls {r.engine_time_s:.3f} s)"
            print(f"  {name:20s} {r.wall_time_s:7.3f} s  {r.wall_time_s / bare:5.2f}x{extra}")

if __name__ == "__main__":
    main()
