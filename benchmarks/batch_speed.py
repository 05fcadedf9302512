"""Many runs at once: the batched loop against runs one at a time (issue "One loop, many runs").

    python benchmarks/batch_speed.py [--runs 1000] [--duration 40] [--alone 20] [--jobs 2] [--no-twin]

Ideal model: ``--runs`` circles (RSTSM-HGO, disturbance 26), each with its own plant ``m_1`` drawn uniformly
within +/-20 % (seeded; the controller keeps the nominal 7 kg), through ``mecanum_twin.sim.runner.run_cases``
(batches on ``--jobs`` processes, metrics only). Printed: wall time (target < 20 s for 1000 x 40 s on 2 cores),
runs per second, the ratio to ``--alone`` of the same runs each simulated alone, one at a time, on one core (the
pre-batch path), scaling from 1 to 2 workers, and the peak RSS of a worker (target < 2 GB).
Twin: ``benchmarks/batch_twin.py --closed-loop`` (64 runs of the 10 s circle, closed loop against the bare
engine stepping the same MjData on the same threads; target >= 75 %), run in this same command.
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")   # the processes are the parallelism; no BLAS threads
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import platform  # noqa: E402
import resource  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from mecanum_twin.data import SCENARIO_DIR  # noqa: E402
from mecanum_twin.sim.runner import Case, load_case, run_cases  # noqa: E402
from mecanum_twin.io.machine import cpu_name  # noqa: E402
from mecanum_twin.sim.simulate import simulate  # noqa: E402

TARGET_WALL_S, TARGET_RSS_GB = 20.0, 2.0


def cases(n: int, duration: float, seed: int = 0) -> list[Case]:
    m = 7.0 * np.random.default_rng(seed).uniform(0.8, 1.2, n)
    return [Case(str(SCENARIO_DIR / "circle.toml"), "rstsm-hgo", "ideal",
                 (f"duration={duration}", f"plant_params.m_1={float(mi)!r}"), label=f"m_1={mi:.3f}") for mi in m]


def batched(cs, jobs) -> float:
    t0 = time.perf_counter()
    rows = run_cases(cs, jobs, keep_series=False)
    wall = time.perf_counter() - t0
    bad = [r for r in rows if not r.complete]
    if bad:
        print(f"  {len(bad)} runs incomplete, e.g. {bad[0].message}")
    return wall


def alone(cs) -> float:
    t0 = time.perf_counter()
    for c in cs:
        simulate(load_case(c))
    return time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--duration", type=float, default=40.0)
    ap.add_argument("--alone", type=int, default=20, help="runs simulated one at a time for the ratio")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--no-twin", action="store_true")
    args = ap.parse_args(argv)
    load = os.getloadavg()[0]
    print(f"machine: {cpu_name()}, {os.cpu_count()} cores, 1-min load {load:.2f}, Python {platform.python_version()}")
    cs = cases(args.runs, args.duration)
    print(f"ideal: {args.runs} runs of the {args.duration:g} s circle, RSTSM-HGO, plant m_1 within +/-20 %")
    walls = {}
    for jobs in sorted({1, args.jobs}, reverse=True):
        walls[jobs] = batched(cs, jobs)
        print(f"  {jobs} worker(s): {walls[jobs]:7.1f} s wall, {args.runs / walls[jobs]:7.1f} runs/s")
    rss_gb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 2**20    # KiB -> GiB (Linux)
    w = walls[args.jobs]
    print(f"  target: {args.runs} x {args.duration:g} s under {TARGET_WALL_S:g} s on {args.jobs} workers: "
          f"{'met' if w < TARGET_WALL_S else 'NOT met'} ({w:.1f} s)")
    if len(walls) > 1:
        print(f"  scaling 1 -> {args.jobs} workers: x{walls[1] / w:.2f}")
    print(f"  peak RSS of a worker: {rss_gb:.2f} GiB (target < {TARGET_RSS_GB:g}): "
          f"{'met' if rss_gb < TARGET_RSS_GB else 'NOT met'}")
    n_alone = min(args.alone, args.runs)
    if n_alone:
        a = alone(cs[:n_alone])
        per_alone, per_batch = a / n_alone, walls[1] / args.runs
        print(f"  {n_alone} runs one at a time (one core): {a:.1f} s, {per_alone:.2f} s per run; batched on one "
              f"worker {per_batch * 1e3:.1f} ms per run: x{per_alone / per_batch:.0f} per core")
        print(f"  the {args.runs} runs one at a time would take ~{per_alone * args.runs / 60:.0f} min on one core")
    if not args.no_twin:
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        import batch_twin  # noqa: PLC0415

        print()
        batch_twin.main(["--closed-loop", "--seconds", "10", "--runs", "64", "--repeats", "1"])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
