"""Sweep wall times: the payload-mass sweep on local cores against one batch, the Monte Carlo sweep on the local
pool against Ray, and the local pool's scaling from 1 to 2 workers.

1. ``payload_mass`` with its mass grid widened to ``runs`` runs (4 methods x runs/4 masses, ideal model), on
   ``jobs`` local workers, against the same runs as one ``simulate_batch`` call per method in this process.
   Target: the sweep takes at most the batch's time plus process start (5 s).
2. ``mass_mc`` (``mc_runs`` runs) on the local pool and on a local Ray with the same number of CPUs (``ray``):
   Ray's overhead; the two runs.csv must be identical (timing columns aside).
3. ``mass_mc`` on 1 and on 2 local workers: the speed-up. Target: >= 1.8 with 2 free cores.

``duration`` shortens every run (the payload step stays at half the run); the setting line says so.
"""
from __future__ import annotations

import csv
import io
import os
import tempfile
from pathlib import Path

import numpy as np

from benchmarks.timer import best_of
from mecanum_twin import simulate_batch
from mecanum_twin.sim.outputs import TIMING_KEYS
from mecanum_twin.sim.scenario import build_scenario
from mecanum_twin.sim.simulate import group_batches
from mecanum_twin.studies.sweep import expand, load_sweep, run_sweep

START_S = 5.0            # allowance for starting the worker processes (target 1)
SCALING_TARGET = 1.8     # 2 workers against 1 (target 3)
QUICK = {"runs": 40, "mc_runs": 40, "duration": 2.0, "ray": False}


def _shorten(sweep, duration: float):
    if not duration:
        return sweep
    sweep.fix("duration", duration, "--duration")
    if sweep.base_raw.get("events"):
        sweep.fix("events[0].time", duration / 2, "--duration")
    return sweep


def _table(path: Path) -> list[list[str]]:
    rows = list(csv.reader(io.StringIO(path.read_text())))
    keep = [i for i, h in enumerate(rows[0]) if h not in TIMING_KEYS]
    return [[r[i] for i in keep] for r in rows]


def _sweep(sweep, out: Path, **kw):
    b = best_of(lambda: run_sweep(sweep, out, **kw), 1)
    return b.s, b.value


def run(rep, runs: int = 1000, mc_runs: int = 200, duration: float = 0.0, jobs: int = os.cpu_count() or 1,
        ray: bool = True, baseline: bool = True) -> int:
    note = f"{duration:g} s runs (not the shipped 40 s)" if duration else "40 s runs"
    rep.setting(f"payload_mass {runs} runs, mass_mc {mc_runs} runs, {note}, {jobs} workers")
    tmp = Path(tempfile.mkdtemp(prefix="sweep_speed-"))
    sw = _shorten(load_sweep("payload_mass"), duration)
    sw.axes[0]["events[0].mass"] = [float(x) for x in np.linspace(0.0, 80.0, max(runs // len(sw.methods), 1))]
    plan = expand(sw)
    n = len(plan.runs)
    wall, res = _sweep(sw, tmp / "payload", jobs=jobs)
    rep.line(f"\n1. payload_mass, {n} runs, local pool, {jobs} workers, {len(plan.batches)} batches "
             f"({len(res.failed)} runs did not complete)")
    rep.figure("payload wall", "payload_mass sweep, wall time", wall, "s", None, ".1f", f"{n / wall:.3g} runs/s")
    if baseline:
        scs = [build_scenario(r.raw, plan.source) for r in plan.runs]
        base = best_of(lambda: [simulate_batch([scs[i] for i in g], keep=()) for g in group_batches(scs)], 1).s
        rep.figure("payload extra", "sweep - the same runs as one simulate_batch per method in this process",
                   wall - base, "s", ("<=", START_S), ".1f", f"batch {base:.1f} s, sweep / batch {wall / base:.2f}")
    mc = _shorten(load_sweep("mass_mc"), duration)
    mc.mc_count = max(mc_runs // len(mc.methods), 1)
    nm = len(expand(mc).runs)
    rep.line(f"\n2. mass_mc, {nm} runs")
    w_local, _ = _sweep(mc, tmp / "mc_local", jobs=jobs)
    rep.figure("mc local", f"mass_mc, local pool, {jobs} workers", w_local, "s", None, ".1f",
               f"{nm / w_local:.3g} runs/s")
    if ray:
        try:
            w_ray, _ = _sweep(mc, tmp / "mc_ray", backend="ray", jobs=jobs)
        except Exception as exc:          # Ray missing or failing: say so, keep the other figures
            rep.line(f"   Ray: not measured ({' '.join(str(exc).split())[:200]})")
        else:
            same = _table(tmp / "mc_local" / "runs.csv") == _table(tmp / "mc_ray" / "runs.csv")
            rep.figure("mc ray", f"mass_mc, Ray, {jobs} CPUs / local pool", w_ray / w_local, "x", None, ".2f",
                       f"{w_ray:.1f} s, its start and stop included; runs.csv identical: {same}")
    w1, _ = _sweep(mc, tmp / "mc_1", jobs=1)
    w2, _ = _sweep(mc, tmp / "mc_2", jobs=2)
    same = _table(tmp / "mc_1" / "runs.csv") == _table(tmp / "mc_2" / "runs.csv")
    rep.line(f"\n3. mass_mc, {nm} runs on 1 and 2 workers")
    rep.figure("scaling", "speed-up 1 -> 2 workers", w1 / w2, "x", (">=", SCALING_TARGET), ".2f",
               f"1 worker {w1:.1f} s, 2 workers {w2:.1f} s; runs.csv identical: {same}")
    rep.line(f"files: {tmp}")
    return 0
