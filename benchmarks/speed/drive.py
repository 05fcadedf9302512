"""A speed-driven closed loop beside voltage-driven ones: the loop's time per control step, on both plants.

The circle (its disturbance on), one run, in this process, the paths alternated round by round, best of
``repeats``, each path run once untimed first (its kernels compiled or loaded). Voltage drives: RSTSM-HGO and
PID; speed drive: the kinematic method with the motor drivers ticking once per control period
(``drive_period = control_period``, the same number of plant steps as a voltage drive) and four times per
period (four plant steps per control step: what a driver faster than the loop costs). Figures: ``Result.wall_time_s``
(the first compile excluded) per control step, and the speed drive's ratio to RSTSM-HGO's, target at most 1.2.
"""
from __future__ import annotations

from benchmarks.timer import rounds
from mecanum_twin.sim.scenario import load_scenario
from mecanum_twin.sim.simulate import simulate

TARGET_RATIO = 1.2     # a speed-driven step at most this many times a voltage-driven one (same plant steps)
QUICK = {"repeats": 1, "seconds": 2.0, "twin_seconds": 1.0}
SPEED = ['method="kinematic"', 'drive.kind="speed"']


def _paths(plant: str, seconds: float) -> dict[str, list[str]]:
    base = [f'plant="{plant}"', f"duration={seconds:g}"]
    return {"rstsm-hgo (voltage)": base + ['method="rstsm-hgo"'],
            "pid (voltage)": base + ['method="pid"'],
            "kinematic (speed, 1 tick)": base + SPEED,
            "kinematic (speed, 4 ticks)": base + SPEED + ["params.drive_period=0.00025"]
            + (["integration_step=0.00025"] if plant == "mujoco" else [])}


def run(rep, repeats: int = 5, seconds: float = 10.0, twin_seconds: float = 4.0) -> int:
    rep.setting(f"circle, control period 1 ms, one run, best of {repeats}; ideal {seconds:g} s, twin "
                f"{twin_seconds:g} s (the 4-tick twin path at a 0.25 ms physics step)")
    rows = []
    for plant, secs in (("ideal", seconds), ("mujoco", twin_seconds)):
        scs = {name: load_scenario("circle", over) for name, over in _paths(plant, secs).items()}
        for sc in scs.values():
            simulate(sc)                                      # compiled or loaded, untimed
        best = rounds({name: (lambda sc=sc: simulate(sc)) for name, sc in scs.items()}, repeats,
                      time_of=lambda r: r.wall_time_s)
        steps = {name: round(sc.duration / sc.control_period) for name, sc in scs.items()}
        us = {name: best[name].s / steps[name] * 1e6 for name in scs}
        ref = us["rstsm-hgo (voltage)"]
        for name in scs:
            rows.append([plant, name, f"{us[name]:.2f}", f"{us[name] / ref:.2f}"])
        rep.figure(f"{plant} speed/voltage", f"{plant}: kinematic on a speed drive (1 tick) / RSTSM-HGO, per step",
                   us["kinematic (speed, 1 tick)"] / ref, "x", ("<=", TARGET_RATIO), ".2f")
    rep.table("per step", ["plant", "path", "us per control step", "/ rstsm-hgo"], rows)
    return 0
