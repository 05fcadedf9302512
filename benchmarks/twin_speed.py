"""Speed of the MuJoCo twin: the 40 s circle with RSTSM-HGO in closed loop, against the bare engine.

    python benchmarks/twin_speed.py [--repeats 3] [--scenario circle]

Both are measured in the same run, pinned to one core, alternating, best of ``--repeats`` (other load on a
shared machine only ever slows a run down, so the minimum is the least disturbed figure):

* closed loop: ``simulate()``'s own loop wall time (plant.measure -> observer -> controller -> eq. 23 ->
  plant.step, with logging), model build and settling excluded;
* bare engine: the same model and start state, ``mj_step`` for the same simulated time in one call,
  with constant voltages (those of cruising on the circle, so the contacts work as hard).

* plant path: the twin plant alone (a batch of one), open loop at the same voltages with the scenario's
  disturbance: ``step`` + ``measure`` + ``info`` once per control period; (plant - bare) / bare is the plant's own
  Python per physics step.

Targets: closed loop >= 15x real time; closed loop / bare <= 1.5; the plant's own Python <= 25 % of the
engine (issue 9). For batches, ``benchmarks/batch_twin.py``.
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")   # one core: no BLAS threads (numpy is imported below)
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from mecanum_twin.model.kinematics import world_to_robot  # noqa: E402
from mecanum_twin.io.machine import cpu_name  # noqa: E402
from mecanum_twin.model.params import E_matrix  # noqa: E402
from mecanum_twin.plants import make_plant  # noqa: E402
from mecanum_twin.sim.scenario import load_scenario  # noqa: E402
from mecanum_twin.sim.scenario import physics_step as plant_step  # noqa: E402
from mecanum_twin.sim.simulate import build_blocks, simulate  # noqa: E402

TARGET_RT, TARGET_RATIO, TARGET_OWN = 15.0, 1.5, 0.25


def closed_loop(sc) -> tuple[float, dict]:
    res = simulate(sc)
    if not res.complete:
        raise SystemExit(f"closed loop did not complete: {res.message}")
    return res.wall_time_s, res.metrics


def breakdown(sc) -> dict[str, float]:
    """One more closed-loop run with each block's calls timed: where the loop's time goes [s]."""
    plant, observer, controller = build_blocks(sc)
    acc = {"plant.step": 0.0, "plant.info+measure": 0.0, "observer.update": 0.0, "controller.compute": 0.0}

    def timed(obj, name, key):
        f = getattr(obj, name)

        def wrapper(*a, **k):
            t0 = time.perf_counter()
            try:
                return f(*a, **k)
            finally:
                acc[key] += time.perf_counter() - t0
        setattr(obj, name, wrapper)

    timed(plant, "step", "plant.step")
    timed(plant, "info", "plant.info+measure")
    timed(plant, "measure", "plant.info+measure")
    timed(observer, "update", "observer.update")
    timed(controller, "compute", "controller.compute")
    eng = [0.0]
    batch = plant.batch                  # the MuJoCo batch inside the plant
    step = batch.step

    def step_timed(*a, **k):
        t0 = time.perf_counter()
        step(*a, **k)
        eng[0] += time.perf_counter() - t0
    batch.step = step_timed
    try:
        res = simulate(sc, plant=plant, observer=observer, controller=controller)
    finally:
        del batch.step
    acc["  of which the engine (Batch.step)"] = eng[0]
    acc["loop total"] = res.wall_time_s
    acc["rest of the loop (logging, eq. 23, ...)"] = res.wall_time_s - sum(
        v for k, v in acc.items() if not k.startswith(" ") and k != "loop total")
    return acc


def _cruise(sc):
    plant = make_plant("mujoco", [sc.plant_params], [sc.disturbance], integration_step=plant_step(sc),
                       **sc.plant_options)
    plant.reset(sc.q0[None], sc.q_v0[None])
    ref = sc.reference(0.0)
    p = sc.plant_params
    return plant, (p.motor_damping / p.motor_gain * (E_matrix(p) @ world_to_robot(ref.q[2], ref.q_v)))[None]


def bare_engine(sc) -> float:
    """The same model and start state, ``mj_step`` for the whole simulated time in one call."""
    plant, U = _cruise(sc)
    m, d = plant.models[0], plant.data(0)
    d.ctrl[:] = U[0]
    n = round(sc.duration / plant.h)
    t0, c0 = time.perf_counter(), time.process_time()
    mujoco.mj_step(m, d, n)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    if not np.all(np.isfinite(d.qpos)):
        raise SystemExit("bare engine run diverged")
    return wall, cpu


def plant_path(sc) -> float:
    """The plant alone, open loop: step + measure + info per control period at the cruising voltages, with the
    scenario's disturbance (a batch of one)."""
    plant, U = _cruise(sc)
    T = sc.control_period
    t0, c0 = time.perf_counter(), time.process_time()
    for k in range(round(sc.duration / T)):
        plant.step(U, k * T, T)
        plant.measure()
        plant.info()
    return time.perf_counter() - t0, time.process_time() - c0


def machine() -> str:
    cpu = cpu_name()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return f"{cpu}, {os.cpu_count()} cores, load avg {load:.2f}, Python {platform.python_version()}, MuJoCo {mujoco.__version__}"


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="circle", help="a scenario file or a shipped name (default: circle)")
    ap.add_argument("--method", default="rstsm-hgo")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--control-period", type=float, default=None,
                    help="override the scenario's control period [s] (the physics step stays min(1 ms, period))")
    ap.add_argument("--breakdown", action="store_true", help="also time each block of the loop")
    ap.add_argument("--fidelity", default=None, choices=("default", "fast"), help="plant_options.mujoco.fidelity")
    ap.add_argument("--duration", type=float, default=None, help="override the scenario's duration [s]")
    args = ap.parse_args(argv)
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    over = {"plant": "mujoco", "method": args.method}
    if args.control_period is not None:
        over["control_period"] = args.control_period
    if args.fidelity is not None:
        over["plant_options.mujoco.fidelity"] = args.fidelity
    if args.duration is not None:
        over["duration"] = args.duration
    sc = load_scenario(args.scenario, overrides=over)
    loops, bares, plants = [], [], []
    for _ in range(args.repeats):
        wall, metrics = closed_loop(sc)
        loops.append(wall)
        bares.append(bare_engine(sc))
        plants.append(plant_path(sc))
    loop, bare, bare_cpu = min(loops), min(b[0] for b in bares), min(b[1] for b in bares)
    own, own_cpu = min(q[0] for q in plants), min(q[1] for q in plants)
    out = {"sim_time_s": sc.duration, "physics_step_s": plant_step(sc), "control_period_s": sc.control_period,
           "closed_loop_wall_s": loop, "bare_wall_s": bare, "closed_loop_rt": sc.duration / loop,
           "bare_rt": sc.duration / bare, "ratio": loop / bare, "machine": machine()}
    print(f"scenario {args.scenario} ({args.method}, plant mujoco, fidelity "
          f"{sc.plant_options.get('fidelity', 'default')}): {sc.duration:g} s simulated, "
          f"physics step {out['physics_step_s'] * 1e3:g} ms, control period {sc.control_period * 1e3:g} ms")
    print(f"machine: {out['machine']} (pinned to one core; best of {args.repeats})")
    print(f"closed loop : {loop:7.3f} s wall  -> {out['closed_loop_rt']:6.1f}x real time "
          f"(target >= {TARGET_RT:g}x: {'ok' if out['closed_loop_rt'] >= TARGET_RT else 'MISSED'})")
    print(f"bare engine : {bare:7.3f} s wall  -> {out['bare_rt']:6.1f}x real time "
          f"({bare / round(sc.duration / out['physics_step_s']) * 1e6:.1f} us per mj_step)")
    print(f"ratio closed/bare: {out['ratio']:.2f} (target <= {TARGET_RATIO:g}: "
          f"{'ok' if out['ratio'] <= TARGET_RATIO else 'MISSED'})")
    out["plant_own"] = own_cpu / bare_cpu - 1
    print(f"plant path  : {own:7.3f} s wall, {own_cpu:.3f} s CPU against the bare engine's {bare_cpu:.3f} s CPU "
          f"-> plant's own Python {out['plant_own']:.0%} of the engine "
          f"(target <= {TARGET_OWN:.0%}: {'ok' if out['plant_own'] <= TARGET_OWN else 'MISSED'}; one run: numpy's per-call "
          "cost is not spread over a batch, see benchmarks/batch_twin.py)")
    print(f"all closed-loop walls {np.round(loops, 3).tolist()}, bare {[round(b[0], 3) for b in bares]}")
    if args.breakdown:
        n = round(sc.duration / sc.control_period)
        print(f"breakdown (one instrumented run; timer overhead included), per control step of {sc.control_period * 1e3:g} ms:")
        for k, v in breakdown(sc).items():
            print(f"  {k:42s} {v / n * 1e6:8.1f} us")
    return out


if __name__ == "__main__":
    main()
