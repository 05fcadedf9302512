"""Replay on the MuJoCo twin: a batch of log segments against the bare engine, physics steps per second.

A log is made by the twin itself (the circle in closed loop for ``seconds``, as ``run --out`` writes it) and
replayed in pieces of ``segment`` s, one batch, one thread (``threads=1``: the bare engine is one ``MjData`` at
a time), best of ``repeats``, the two alternated:

* replay: ``predict(log, "mujoco", segment_s=...)``'s stepping (hold the logged U, ``plant.step``, ``measure``
  and ``info`` at every sample), model build and the reset's settling excluded;
* bare engine: ``mujoco.mj_step`` on the same plant's own models and states, run after run, the same number
  of steps at constant voltages.

Target: replay throughput >= 75 % of the bare engine's.

Beside it (``speed``), the same circle on a speed drive (``--method kinematic``, ``[drive] kind = "speed"``,
drivers at 1 ms) written by ``run --log-out`` as a command log and replayed the same way through the motor
drivers (``inputs="command"``: the Python loop, a driver tick and a plant step per period): its physics steps
per second beside the voltage log's.
"""
from __future__ import annotations

import contextlib
import io
import tempfile
import time

import mujoco
import numpy as np

from benchmarks.timer import rounds
from mecanum_twin.cli.main import main as cli
from mecanum_twin.logs import replay
from mecanum_twin.logs.run import run_to_log

TARGET = 0.75
QUICK = {"seconds": 1.0, "repeats": 1}


class _Timed:
    """make_plant, with the plant's step calls timed from the first one (build and reset excluded)."""

    def __init__(self, make):
        self.make, self.plant, self.t0 = make, None, None

    def __call__(self, *a, **kw):
        pl = self.plant = self.make(*a, **kw)
        step = pl.step

        def timed(*args, **kwargs):
            if self.t0 is None:
                self.t0 = time.perf_counter()
            return step(*args, **kwargs)
        pl.step = timed
        return pl


def measure_replay(log, segment: float) -> tuple[float, int, object]:
    """(stepping wall time, physics steps, the plant) of one replay (a command log's through the drivers)."""
    made = replay.make_plant
    timer = replay.make_plant = _Timed(made)
    try:
        pred = replay.predict(log, "mujoco", segment_s=segment, plant_options={"threads": 1})
    finally:
        replay.make_plant = made
    wall = time.perf_counter() - timer.t0          # predict returns right after its last step and read-out
    return wall, sum(b - a - 1 for a, b in pred.pieces), timer.plant


def measure_bare(plant, steps_per_run: list[int], U: np.ndarray) -> float:
    datas = [plant.data(i) for i in range(plant.batch_size)]
    for d, u in zip(datas, U):
        d.ctrl[:] = u
    t0 = time.perf_counter()
    for m, d, n in zip(plant.models, datas, steps_per_run):
        for _ in range(n):
            mujoco.mj_step(m, d)
    return time.perf_counter() - t0


def speed_log(seconds: float, plant: str = "mujoco"):
    """The circle on a speed drive, ``run --log-out``'s command log (wheel-speed setpoints and twist)."""
    from mecanum_twin.io.logfile import read_log

    with tempfile.TemporaryDirectory() as tmp:
        with contextlib.redirect_stdout(io.StringIO()):
            rc = cli(["run", "circle", "--plant", plant, "--quiet", "--method", "kinematic", "--set",
                      'drive.kind="speed"', "--set", f"duration={seconds!r}", "--out", tmp, "--log-out",
                      f"{tmp}/log.csv"])
        if rc != 0:
            raise SystemExit(f"run circle on a speed drive: exit {rc}")
        return read_log(f"{tmp}/log.csv")


def run(rep, seconds: float = 4.0, segment: float = 0.5, repeats: int = 3, speed: bool = True) -> int:
    with tempfile.TemporaryDirectory() as tmp:
        with contextlib.redirect_stdout(io.StringIO()):
            rc = cli(["run", "circle", "--plant", "mujoco", "--quiet", "--set", f"duration={seconds!r}", "--out", tmp])
        if rc != 0:
            raise SystemExit(f"run circle on the twin: exit {rc}")
        log = run_to_log(tmp)
    slog = speed_log(seconds) if speed else None
    cut = replay.pieces(log, segment)
    steps = [b - a - 1 for a, b in cut]
    U = np.array([log.U[a] for a, _ in cut])
    plant = [None]

    def rep_one():
        wall, n, plant[0] = measure_replay(log, segment)
        return wall / n

    def bare_one():
        if plant[0] is None:
            measure_replay(log, segment)
        return measure_bare(plant[0], steps, U) / sum(steps)
    def speed_one():
        wall, n, _ = measure_replay(slog, segment)
        return wall / n
    timed = {"replay": rep_one, "bare": bare_one, **({"speed": speed_one} if speed else {})}
    best = rounds(timed, repeats, time_of=lambda v: v)
    rep.setting(f"log: the circle on the twin, {seconds:g} s at 1 ms, {len(log.t)} rows; segment {segment:g} s: "
                f"{len(cut)} pieces in one batch, threads = 1, best of {repeats}")
    r, b = best["replay"].s, best["bare"].s
    rep.figure("replay", "replay", 1 / r, "physics steps/s", None, ".0f")
    rep.figure("bare", "bare mj_step", 1 / b, "physics steps/s", None, ".0f")
    rep.figure("ratio", "replay / bare", 100 * b / r, "%", (">=", 100 * TARGET), ".1f")
    if speed:
        sp = best["speed"].s
        rep.table("side by side", ["log", "physics steps/s", "us per physics step"],
                  [["voltages (U)", f"{1 / r:.0f}", f"{1e6 * r:.1f}"],
                   ["commands (w_cmd, through the drivers)", f"{1 / sp:.0f}", f"{1e6 * sp:.1f}"]],
                  "replay on the twin, voltage log beside command log")
        rep.figure("speed", "replay of the command log", 1 / sp, "physics steps/s", None, ".0f")
        rep.figure("speed ratio", "command log / voltage log, per step", 100 * r / sp, "%", None, ".1f")
    return 0
