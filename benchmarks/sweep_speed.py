"""Sweep wall times: the 1000-run payload-mass sweep on local cores, the 200-run Monte Carlo on the local pool
against Ray, and the local pool's scaling from 1 to 2 workers.

    python benchmarks/sweep_speed.py [--runs 1000] [--mc-runs 200] [--duration S] [--jobs N] [--no-ray]
    python benchmarks/sweep_speed.py --runs 40 --mc-runs 40 --duration 2      # a quick look

1. ``payload_mass`` with its mass grid widened to ``--runs`` runs (4 methods x runs/4 masses, ideal model),
   ``--backend local`` on ``--jobs`` workers, against the same runs as one ``simulate_batch`` call in this
   process (the batch benchmark). Target: the sweep takes at most the batch's time plus process start (5 s).
2. ``mass_mc`` (``--mc-runs`` runs) on the local pool and on a local Ray with the same number of CPUs: Ray's
   overhead is the ratio of the two wall times; the two runs.csv must be identical (timing columns aside).
3. ``mass_mc`` on 1 and on 2 local workers: the speed-up. Target: >= 1.8 with 2 free cores.

``--duration`` shortens every run (the payload step stays at half the run); the figures then say so.
Every figure is a wall time measured here, in one run of this script, on the machine printed first.
"""
from __future__ import annotations

import argparse
import csv
import io
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from mecanum_twin import simulate_batch
from mecanum_twin.sim.simulate import group_batches
from mecanum_twin.sim.outputs import TIMING_KEYS
from mecanum_twin.sim.scenario import build_scenario
from mecanum_twin.studies.sweep import expand, load_sweep, run_sweep
from mecanum_twin.studies.sweep.outputs import machine, versions

START_S = 5.0            # allowance for starting the worker processes (target 1)
SCALING_TARGET = 1.8     # 2 workers against 1 (target 3)


def _shorten(sweep, duration: float | None):
    if duration is None:
        return sweep
    sweep.fix("duration", duration, "--duration")
    if sweep.base_raw.get("events"):
        sweep.fix("events[0].time", duration / 2, "--duration")
    return sweep


def _table(path: Path) -> list[list[str]]:
    rows = list(csv.reader(io.StringIO(path.read_text())))
    keep = [i for i, h in enumerate(rows[0]) if h not in TIMING_KEYS]
    return [[r[i] for i in keep] for r in rows]


def _timed_sweep(sweep, out: Path, **kw) -> tuple[float, object]:
    t0 = time.perf_counter()
    res = run_sweep(sweep, out, **kw)
    return time.perf_counter() - t0, res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1000, help="payload-mass sweep size (a multiple of 4)")
    ap.add_argument("--mc-runs", type=int, default=200, help="Monte Carlo sweep size (a multiple of 4)")
    ap.add_argument("--duration", type=float, help="seconds per run (default: the scenarios' 40 s)")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="workers (default: the core count)")
    ap.add_argument("--no-ray", action="store_true", help="skip the Ray comparison")
    ap.add_argument("--no-baseline", action="store_true", help="skip the one-batch baseline of part 1")
    args = ap.parse_args(argv)
    m, v = machine(), versions()
    print(f"machine: {m['cpu']}, {m['cores']} cores, {m['system']}; Python {v['python']}, numpy {v['numpy']}, "
          f"ray {v['ray'] or 'not installed'}; 1-min load average {os.getloadavg()[0]:.2f}")
    note = f"{args.duration:g} s runs (not the shipped 40 s)" if args.duration else "40 s runs"
    tmp = Path(tempfile.mkdtemp(prefix="sweep_speed-"))

    # 1. payload mass, local
    sw = _shorten(load_sweep("payload_mass"), args.duration)
    sw.axes[0]["events[0].mass"] = [float(x) for x in np.linspace(0.0, 80.0, max(args.runs // len(sw.methods), 1))]
    plan = expand(sw)
    n = len(plan.runs)
    wall, res = _timed_sweep(sw, tmp / "payload", jobs=args.jobs)
    print(f"\n1. payload_mass, {n} runs ({note}), local pool, {args.jobs} workers, {len(plan.batches)} batches: "
          f"{wall:.1f} s, {n / wall:.3g} runs/s ({len(res.failed)} runs did not complete)")
    if not args.no_baseline:
        scs = [build_scenario(r.raw, plan.source) for r in plan.runs]
        t0 = time.perf_counter()
        for group in group_batches(scs):         # one batch per method: they cannot share one
            simulate_batch([scs[i] for i in group], keep=())
        base = time.perf_counter() - t0
        print(f"   the same {n} runs as one simulate_batch call per method in this process: {base:.1f} s; sweep / batch = "
              f"{wall / base:.2f} (target: sweep <= batch + {START_S:g} s: "
              f"{'met' if wall <= base + START_S else 'NOT met'})")

    # 2. Monte Carlo, local pool vs Ray
    mc = _shorten(load_sweep("mass_mc"), args.duration)
    mc.mc_count = max(args.mc_runs // len(mc.methods), 1)
    nm = len(expand(mc).runs)
    w_local, _ = _timed_sweep(mc, tmp / "mc_local", jobs=args.jobs)
    print(f"\n2. mass_mc, {nm} runs ({note}): local pool, {args.jobs} workers: {w_local:.1f} s, {nm / w_local:.3g} runs/s")
    if not args.no_ray:
        try:
            w_ray, _ = _timed_sweep(mc, tmp / "mc_ray", backend="ray", jobs=args.jobs)
        except Exception as exc:          # Ray missing or failing: say so, keep the other figures
            print(f"   Ray: not measured ({' '.join(str(exc).split())[:200]})")
        else:
            same = _table(tmp / "mc_local" / "runs.csv") == _table(tmp / "mc_ray" / "runs.csv")
            print(f"   Ray, local, {args.jobs} CPUs (its start and stop included): {w_ray:.1f} s; Ray / local = "
                  f"{w_ray / w_local:.2f}, overhead {w_ray - w_local:+.1f} s; runs.csv identical: {same}")

    # 3. scaling 1 -> 2 workers (on the Monte Carlo sweep)
    w1, _ = _timed_sweep(mc, tmp / "mc_1", jobs=1)
    w2, _ = _timed_sweep(mc, tmp / "mc_2", jobs=2)
    same = _table(tmp / "mc_1" / "runs.csv") == _table(tmp / "mc_2" / "runs.csv")
    print(f"\n3. mass_mc, {nm} runs: 1 worker {w1:.1f} s, 2 workers {w2:.1f} s: speed-up {w1 / w2:.2f} "
          f"(target >= {SCALING_TARGET:g} with 2 free cores; load average now {os.getloadavg()[0]:.2f}); "
          f"runs.csv identical: {same}")
    print(f"\nfiles: {tmp}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
