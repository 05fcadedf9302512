"""The MuJoCo twin: the 40 s circle with RSTSM-HGO in closed loop, against the bare engine and the plant alone.

Pinned to one core, the three alternated, best of ``repeats``:

* closed loop: ``simulate()``'s own loop wall time (model build and settling excluded);
* bare engine: the same model and start state, ``mj_step`` for the same simulated time in one call, at the
  voltages of cruising on the circle (so the contacts work as hard);
* plant path: the twin plant alone (a batch of one), open loop at the same voltages with the scenario's
  disturbance: ``step`` + ``measure`` + ``info`` once per control period; its CPU time over the bare engine's,
  less one, is the plant's own Python per physics step.

Targets: closed loop >= 15x real time; closed loop / bare <= 1.5; the plant's own Python <= 25 % of the engine.
``breakdown``: one more closed-loop run with each block's calls timed.
"""
from __future__ import annotations

import os
import time

import mujoco
import numpy as np

from benchmarks.timer import rounds
from mecanum_twin.model.kinematics import world_to_robot
from mecanum_twin.model.params import E_matrix
from mecanum_twin.plants import make_plant
from mecanum_twin.sim.scenario import load_scenario
from mecanum_twin.sim.scenario import physics_step as plant_step
from mecanum_twin.sim.simulate import build_blocks, simulate

TARGET_RT, TARGET_RATIO, TARGET_OWN = 15.0, 1.5, 0.25
QUICK = {"repeats": 1, "duration": 4.0}


def cruise_voltages(sc) -> np.ndarray:
    """The voltages of cruising at the scenario's initial reference velocity, (4,)."""
    ref = sc.reference(0.0)
    p = sc.plant_params
    return p.motor_damping / p.motor_gain * (E_matrix(p) @ world_to_robot(ref.q[2], ref.q_v))


def _cruise(sc):
    plant = make_plant("mujoco", [sc.plant_params], [sc.disturbance], integration_step=plant_step(sc),
                       **sc.plant_options)
    plant.reset(sc.q0[None], sc.q_v0[None])
    return plant, cruise_voltages(sc)[None]


def closed_loop(sc) -> tuple[float, float]:
    """The loop's own wall time (``Result.wall_time_s``: model build and settling excluded); no CPU time."""
    res = simulate(sc)
    if not res.complete:
        raise SystemExit(f"closed loop did not complete: {res.message}")
    return res.wall_time_s, float("nan")


def bare_engine(sc) -> tuple[float, float]:
    """The same model and start state, ``mj_step`` for the whole simulated time in one call: (wall, CPU)."""
    plant, U = _cruise(sc)
    m, d = plant.models[0], plant.data(0)
    d.ctrl[:] = U[0]
    t0, c0 = time.perf_counter(), time.process_time()
    mujoco.mj_step(m, d, round(sc.duration / plant.h))
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    if not np.all(np.isfinite(d.qpos)):
        raise SystemExit("bare engine run diverged")
    return wall, cpu


def plant_path(sc) -> tuple[float, float]:
    """The plant alone, open loop: step + measure + info per control period at the cruising voltages."""
    plant, U = _cruise(sc)
    T = sc.control_period
    t0, c0 = time.perf_counter(), time.process_time()
    for k in range(round(sc.duration / T)):
        plant.step(U, k * T, T)
        plant.measure()
        plant.info()
    return time.perf_counter() - t0, time.process_time() - c0


def least(samples: list[tuple[float, float]]) -> tuple[float, float]:
    """The least wall time and the least CPU time of the repeats (each its own minimum)."""
    return min(s[0] for s in samples), min(s[1] for s in samples)


def block_times(sc) -> dict[str, float]:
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
    batch = plant.batch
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


def run(rep, scenario: str = "circle", method: str = "rstsm-hgo", repeats: int = 3, control_period: float = 0.0,
        fidelity: str = "", duration: float = 0.0, breakdown: bool = False) -> int:
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    over = {"plant": "mujoco", "method": method}
    over.update({k: v for k, v in (("control_period", control_period), ("duration", duration),
                                   ("plant_options.mujoco.fidelity", fidelity)) if v})
    sc = load_scenario(scenario, overrides=over)
    h = plant_step(sc)
    rep.setting(f"{scenario} ({method}, twin, fidelity {sc.plant_options.get('fidelity', 'default')}): "
                f"{sc.duration:g} s simulated, physics step {h * 1e3:g} ms, control period "
                f"{sc.control_period * 1e3:g} ms; one core, best of {repeats}")
    got = rounds({"loop": lambda: closed_loop(sc), "bare": lambda: bare_engine(sc), "plant": lambda: plant_path(sc)},
                 repeats, time_of=lambda v: v[0])
    (loop, _), (bare, bare_cpu), (_, own_cpu) = (least(got[k].values) for k in ("loop", "bare", "plant"))
    rep.figure("closed loop rt", "closed loop, real-time factor", sc.duration / loop, "x", (">=", TARGET_RT),
               ".1f", f"{loop:.3f} s wall")
    rep.figure("bare rt", "bare engine, real-time factor", sc.duration / bare, "x", None, ".1f",
               f"{bare / round(sc.duration / h) * 1e6:.1f} us per mj_step")
    rep.figure("ratio", "closed loop / bare engine", loop / bare, "x", ("<=", TARGET_RATIO), ".2f")
    rep.figure("plant own", "the plant's own Python / the engine (CPU time, one run)", 100 * (own_cpu / bare_cpu - 1),
               "%", ("<=", 100 * TARGET_OWN), ".0f", "numpy's per-call cost is not spread over a batch: speed batch")
    rep.data["closed_loop_walls_s"] = got["loop"].samples
    if breakdown:
        n = round(sc.duration / sc.control_period)
        rep.table("breakdown", ["part", "us per control step"],
                  [[k, f"{v / n * 1e6:.1f}"] for k, v in block_times(sc).items()],
                  f"breakdown (one instrumented run, timer overhead included), per control step of "
                  f"{sc.control_period * 1e3:g} ms:")
    return 0
