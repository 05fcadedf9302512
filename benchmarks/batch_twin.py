"""Throughput of the batched twin: B runs of the circle stepped together on a thread pool, in one process.

    python benchmarks/batch_twin.py [--runs 64] [--seconds 2] [--repeats 3] [--closed-loop]

Measured in ONE run, alternating, best of ``--repeats`` (load from other processes only slows a figure down):

* bare engine: the plant's ``mujoco.batch.Batch`` stepping the B runs, one physics step per call, at the
  circle's cruising voltages, no controller and no plant bookkeeping;
* plant path: ``MujocoPlant.step(U, t, dt)`` + ``measure()`` + ``info()`` once per control period (1 ms, as
  the scenarios) with fixed voltages and the circle's disturbance delta(t): what the plant itself adds per
  physics step (disturbance, unwrapping, state reads, wheel speeds, slip);
* with ``--closed-loop``: ``mecanum_twin.simulate_batch`` of B circles of ``--seconds`` (needs the batched
  loop; a sequential ``simulate_batch`` runs them one after another and says so by its time).

Each at 1 and 2 threads, as wall-clock throughput and as CPU time per run-step of all the process's threads
(robust on a shared machine: waiting for a core does not count). Targets: plant path >= 80 % of bare (the
plant's own Python <= 25 % of the engine step, issue 9); closed loop >= 75 % of bare (issue 10).
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")   # the thread pool is MuJoCo's; no BLAS threads on top
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from mecanum_twin.model.kinematics import world_to_robot  # noqa: E402
from mecanum_twin.io.machine import cpu_name  # noqa: E402
from mecanum_twin.model.params import E_matrix  # noqa: E402
from mecanum_twin.plants.mujoco.plant import MujocoPlant  # noqa: E402
from mecanum_twin.sim.scenario import load_scenario  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TARGET_PLANT, TARGET_LOOP = 0.80, 0.75


def cruise_voltages(sc) -> np.ndarray:
    ref = sc.reference(0.0)
    p = sc.plant_params
    return p.motor_damping / p.motor_gain * (E_matrix(p) @ world_to_robot(ref.q[2], ref.q_v))


def make(sc, B, threads, **opts):
    pl = MujocoPlant([sc.plant_params] * B, [sc.disturbance] * B, physics_step=1e-3, threads=threads, **opts)
    q0 = np.tile(sc.q0, (B, 1))
    q0[:, 0] += 1e-3 * np.arange(B)      # distinct start states: the runs are not copies of each other
    pl.reset(q0, np.tile(sc.q_v0, (B, 1)))
    return pl


def bare(pl, U, n) -> tuple[float, float]:
    """(wall, process CPU time) of n batch steps."""
    pl._ctrl[:] = U
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(n):
        pl.batch.step()
    return time.perf_counter() - t0, time.process_time() - c0


def plant_path(pl, U, n, dt=1e-3) -> tuple[float, float]:
    t0, c0 = time.perf_counter(), time.process_time()
    for k in range(n):
        pl.step(U, k * dt, dt)
        pl.measure()
        pl.info()
    return time.perf_counter() - t0, time.process_time() - c0


def closed_loop(sc_path, B, seconds) -> float:
    from mecanum_twin import simulate_batch  # noqa: PLC0415

    scs = [load_scenario(sc_path, overrides={"plant": "mujoco", "method": "rstsm-hgo", "duration": seconds})
           for _ in range(B)]
    t0 = time.perf_counter()
    res = simulate_batch(scs, keep=[])
    wall = time.perf_counter() - t0
    if not all(r.complete for r in res):
        raise SystemExit("closed loop did not complete")
    return wall


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(ROOT / "scenarios" / "circle.toml"))
    ap.add_argument("--runs", type=int, default=64)
    ap.add_argument("--seconds", type=float, default=1.0, help="simulated seconds per figure")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--closed-loop", action="store_true", help="also simulate_batch (needs the batched loop)")
    ap.add_argument("--fidelity", default="default", choices=("default", "fast"))
    args = ap.parse_args(argv)
    sc = load_scenario(args.scenario, overrides={"plant": "mujoco"})
    B, n = args.runs, round(args.seconds / 1e-3)
    U = np.tile(cruise_voltages(sc), (B, 1))
    out = {}
    threads = (1, 2) if (os.cpu_count() or 1) >= 2 else (1,)
    for th in threads:
        pl = make(sc, B, th, fidelity=args.fidelity)
        tb, tp = [], []
        for _ in range(args.repeats):
            tb.append(bare(pl, U, n))
            tp.append(plant_path(pl, U, n))
        tb, tp = np.array(tb), np.array(tp)
        out[th] = {"bare": B * n / tb[:, 0].min(), "plant": B * n / tp[:, 0].min(),
                   "bare_cpu": tb[:, 1].min() / (B * n), "plant_cpu": tp[:, 1].min() / (B * n)}
        if args.closed_loop:
            out[th]["loop"] = B * n / closed_loop(args.scenario, B, args.seconds) if th == threads[-1] else None
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"{B} runs of {Path(args.scenario).stem}, 1 ms physics step and control period, fidelity {args.fidelity}, "
          f"{args.seconds:g} s simulated per figure, best of {args.repeats}")
    print(f"machine: {cpu_name()}, {os.cpu_count()} cores, load avg {load:.2f}, Python {platform.python_version()}, "
          f"MuJoCo {mujoco.__version__}")
    for th, f in out.items():
        r = f["plant"] / f["bare"]
        print(f"threads {th}: bare engine {f['bare']:9.0f} run-steps/s ({1e6 / f['bare']:.1f} us per run-step)")
        print(f"threads {th}: plant path  {f['plant']:9.0f} run-steps/s ({1e6 / f['plant']:.1f} us)  "
              f"= {r:.1%} of bare (target >= {TARGET_PLANT:.0%}: {'ok' if r >= TARGET_PLANT else 'MISSED'})")
        own = f["plant_cpu"] / f["bare_cpu"] - 1
        print(f"threads {th}: CPU time per run-step, all threads: bare {f['bare_cpu'] * 1e6:.1f} us, plant path "
              f"{f['plant_cpu'] * 1e6:.1f} us: the plant's own {own:.1%} of the engine step "
              f"(target <= {1 / TARGET_PLANT - 1:.0%}: {'ok' if own <= 1 / TARGET_PLANT - 1 else 'MISSED'})")
        if f.get("loop"):
            rl = f["loop"] / f["bare"]
            print(f"threads {th}: closed loop {f['loop']:9.0f} run-steps/s = {rl:.1%} of bare "
                  f"(target >= {TARGET_LOOP:.0%}: {'ok' if rl >= TARGET_LOOP else 'MISSED'})")
    if len(out) == 2:
        print(f"scaling 1 -> 2 threads: bare x{out[2]['bare'] / out[1]['bare']:.2f}, "
              f"plant path x{out[2]['plant'] / out[1]['plant']:.2f}")
    if not args.closed_loop:
        print("closed loop: not measured (--closed-loop; needs mecanum_twin.simulate_batch batched over the plant)")
    return out


if __name__ == "__main__":
    main()
