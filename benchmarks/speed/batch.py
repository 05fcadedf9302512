"""Many runs at once: the batched loop against runs one at a time, and the twin's batch against its bare engine.

Ideal model: ``runs`` circles (RSTSM-HGO, disturbance 26), each with its own plant ``m_1`` drawn uniformly
within +/-20 % (seeded; the controller keeps the nominal 7 kg), through ``mecanum_twin.sim.runner.run_cases``
(batches on ``jobs`` processes, metrics only): wall time (target < 20 s for 1000 x 40 s on 2 cores), runs per
second, scaling from 1 to ``jobs`` workers, the peak RSS of a worker (target < 2 GB), and the ratio to ``alone``
of the same runs each simulated alone, one at a time (the pre-batch path).

Twin (``twin``): ``twin_runs`` runs of the circle stepped together on a thread pool in this process, at 1 and 2
threads, best of ``repeats``, alternated: the bare engine (the plant's ``mujoco.batch.Batch`` stepping at the
circle's cruising voltages), the plant path (``MujocoPlant.step`` + ``measure`` + ``info`` per 1 ms control
period with the circle's disturbance: target >= 80 % of bare, the plant's own CPU time <= 25 % of the engine
step) and the closed loop (``simulate_batch`` of the circles, ``twin_seconds`` long: target >= 75 % of bare).
"""
from __future__ import annotations

import os
import resource
import time

import numpy as np

from benchmarks.speed.twin import cruise_voltages, least
from benchmarks.timer import best_of, rounds
from mecanum_twin.data import SCENARIO_DIR
from mecanum_twin.plants.mujoco.plant import MujocoPlant
from mecanum_twin.sim.runner import Case, load_case, run_cases
from mecanum_twin.sim.scenario import load_scenario
from mecanum_twin.sim.simulate import simulate, simulate_batch

TARGET_WALL_S, TARGET_RSS_GB, TARGET_PLANT, TARGET_LOOP = 20.0, 2.0, 0.80, 0.75
QUICK = {"runs": 40, "duration": 4.0, "alone": 4, "twin_runs": 8, "twin_seconds": 0.5, "repeats": 1}


def cases(n: int, duration: float, seed: int = 0) -> list[Case]:
    m = 7.0 * np.random.default_rng(seed).uniform(0.8, 1.2, n)
    return [Case(str(SCENARIO_DIR / "circle.toml"), "rstsm-hgo", "ideal",
                 (f"duration={duration}", f"plant_params.m_1={float(mi)!r}"), label=f"m_1={mi:.3f}") for mi in m]


def batched(rep, cs, jobs: int) -> None:
    rows = run_cases(cs, jobs, keep_series=False)
    bad = [r for r in rows if not r.complete]
    if bad:
        rep.line(f"  {len(bad)} runs incomplete, e.g. {bad[0].message}")


def ideal(rep, runs: int, duration: float, alone: int, jobs: int) -> None:
    cs = cases(runs, duration)
    rep.line(f"ideal: {runs} runs of the {duration:g} s circle, RSTSM-HGO, plant m_1 within +/-20 %")
    walls = {}
    for j in sorted({1, jobs}, reverse=True):
        walls[j] = best_of(lambda j=j: batched(rep, cs, j), 1).s
        rep.figure(f"wall {j}", f"{j} worker(s), wall time", walls[j], "s",
                   ("<", TARGET_WALL_S) if j == jobs and runs == 1000 and duration == 40 else None, ".1f",
                   f"{runs / walls[j]:.1f} runs/s")
    rss_gb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 2**20    # KiB -> GiB (Linux)
    if len(walls) > 1:
        rep.figure("scaling", f"scaling 1 -> {jobs} workers", walls[1] / walls[jobs], "x", None, ".2f")
    rep.figure("rss", "peak RSS of a worker", rss_gb, "GiB", ("<", TARGET_RSS_GB), ".2f")
    n_alone = min(alone, runs)
    if n_alone:
        a = best_of(lambda: [simulate(load_case(c)) for c in cs[:n_alone]], 1).s
        per_alone, per_batch = a / n_alone, walls[1] / runs
        rep.figure("alone", f"{n_alone} runs one at a time (one core), per run", per_alone, "s", None, ".2f",
                   f"batched on one worker {per_batch * 1e3:.1f} ms per run: x{per_alone / per_batch:.0f} per core; "
                   f"the {runs} one at a time ~{per_alone * runs / 60:.0f} min")


def _plant(sc, B: int, threads: int) -> MujocoPlant:
    pl = MujocoPlant([sc.plant_params] * B, [sc.disturbance] * B, physics_step=1e-3, threads=threads)
    q0 = np.tile(sc.q0, (B, 1))
    q0[:, 0] += 1e-3 * np.arange(B)      # distinct start states: the runs are not copies of each other
    pl.reset(q0, np.tile(sc.q_v0, (B, 1)))
    return pl


def _bare(pl, U, n) -> tuple[float, float]:
    """(wall, process CPU time) of n batch steps."""
    pl._ctrl[:] = U
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(n):
        pl.batch.step()
    return time.perf_counter() - t0, time.process_time() - c0


def _plant_path(pl, U, n, dt=1e-3) -> tuple[float, float]:
    t0, c0 = time.perf_counter(), time.process_time()
    for k in range(n):
        pl.step(U, k * dt, dt)
        pl.measure()
        pl.info()
    return time.perf_counter() - t0, time.process_time() - c0


def _closed_loop(B: int, seconds: float) -> None:
    scs = [load_scenario("circle", overrides={"plant": "mujoco", "method": "rstsm-hgo", "duration": seconds})
           for _ in range(B)]
    if not all(r.complete for r in simulate_batch(scs, keep=[])):
        raise SystemExit("closed loop did not complete")


def twin(rep, B: int, seconds: float, repeats: int) -> None:
    sc = load_scenario("circle", overrides={"plant": "mujoco"})
    n = round(seconds / 1e-3)
    U = np.tile(cruise_voltages(sc), (B, 1))
    rep.line(f"\ntwin: {B} runs of the circle, 1 ms physics step and control period, {seconds:g} s simulated per "
             f"figure, best of {repeats}; run-steps per second")
    threads = (1, 2) if (os.cpu_count() or 1) >= 2 else (1,)
    bare = {}
    for th in threads:
        pl = _plant(sc, B, th)
        got = rounds({"bare": lambda: _bare(pl, U, n), "plant": lambda: _plant_path(pl, U, n)}, repeats,
                     time_of=lambda v: v[0])
        (tb, cb), (tp, cp) = least(got["bare"].values), least(got["plant"].values)
        bare[th] = B * n / tb
        rep.figure(f"bare {th}", f"threads {th}: bare engine", B * n / tb, "run-steps/s", None, ".0f",
                   f"{1e6 * tb / (B * n):.1f} us per run-step")
        rep.figure(f"plant {th}", f"threads {th}: plant path / bare", 100 * tb / tp, "%", (">=", 100 * TARGET_PLANT),
                   ".1f")
        rep.figure(f"plant own {th}", f"threads {th}: the plant's own CPU time / the engine step's",
                   100 * (cp / cb - 1), "%", ("<=", 100 * (1 / TARGET_PLANT - 1)), ".1f",
                   f"bare {cb * 1e6 / (B * n):.1f} us, plant path {cp * 1e6 / (B * n):.1f} us per run-step")
    th = threads[-1]
    wall = best_of(lambda: _closed_loop(B, seconds), 1).s
    rep.figure(f"loop {th}", f"threads {th}: closed loop / bare", 100 * B * n / wall / bare[th], "%",
               (">=", 100 * TARGET_LOOP), ".1f", f"{B * n / wall:.0f} run-steps/s")
    if len(threads) == 2:
        rep.figure("twin scaling", "twin bare engine, scaling 1 -> 2 threads", bare[2] / bare[1], "x", None, ".2f")


def run(rep, runs: int = 1000, duration: float = 40.0, alone: int = 20, jobs: int = 2, twin_run: bool = True,
        twin_runs: int = 64, twin_seconds: float = 10.0, repeats: int = 1) -> int:
    rep.setting(f"ideal: {runs} runs of {duration:g} s on {jobs} workers, {alone} alone; twin: {twin_runs} runs of "
                f"{twin_seconds:g} s, best of {repeats}")
    ideal(rep, runs, duration, alone, jobs)
    if twin_run:
        twin(rep, twin_runs, twin_seconds, repeats)
    return 0
