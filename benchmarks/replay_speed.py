"""Speed of replay on the MuJoCo twin (docs/logs.md, "Replay"): a batch of segments against the bare engine.

    python benchmarks/replay_speed.py [--seconds 4] [--segment 0.5] [--repeats 3]

A log is made by the twin itself (the circle in closed loop for ``--seconds``, as ``run --out`` writes it)
and replayed with ``--segment``: B pieces, one batch. Both figures are physics steps per second, one thread
(``threads=1``: the bare engine is one ``MjData`` at a time), best of ``--repeats`` (other load on a shared
machine only slows a run down):

* replay: ``predict(log, "mujoco", segment_s=...)``'s stepping (grid loop: hold the logged U, ``plant.step``,
  ``measure`` and ``info`` at every sample), model build and the reset's settling excluded;
* bare engine: ``mujoco.mj_step`` on the same plant's own models and states (``plant.models[i]``,
  ``plant.data(i)``), run after run, the same number of steps at constant voltages.

Target: replay throughput >= 75 % of the bare engine's (issue 17).
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from mecanum_twin.cli.main import main  # noqa: E402
from mecanum_twin.logs import replay  # noqa: E402
from mecanum_twin.logs.run import run_to_log  # noqa: E402
from mecanum_twin.io.machine import cpu_name  # noqa: E402

TARGET = 0.75


class _Timed:
    """make_plant, with the plant's step calls timed from the first one (build and reset excluded)."""

    def __init__(self):
        self.plant = None
        self.t0 = None

    def __call__(self, *a, **kw):
        pl = self.plant = replay_make_plant(*a, **kw)
        step = pl.step

        def timed(*args, **kwargs):
            if self.t0 is None:
                self.t0 = time.perf_counter()
            return step(*args, **kwargs)
        pl.step = timed
        return pl


replay_make_plant = replay.make_plant


def measure_replay(log, segment: float) -> tuple[float, int, object]:
    timer = _Timed()
    replay.make_plant = timer
    try:
        pred = replay.predict(log, "mujoco", segment_s=segment, plant_options={"threads": 1})
    finally:
        replay.make_plant = replay_make_plant
    wall = time.perf_counter() - timer.t0          # predict returns right after its last step and read-out
    n = sum(b - a - 1 for a, b in pred.pieces)   # physics steps over the runs (1 ms log, 1 ms step)
    return wall, n, timer.plant


def measure_bare(plant, steps_per_run: list[int], U: np.ndarray) -> float:
    datas = [plant.data(i) for i in range(plant.batch_size)]
    for d, u in zip(datas, U):
        d.ctrl[:] = u
    t0 = time.perf_counter()
    for m, d, n in zip(plant.models, datas, steps_per_run):
        for _ in range(n):
            mujoco.mj_step(m, d)
    return time.perf_counter() - t0


def main_(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=4.0)
    ap.add_argument("--segment", type=float, default=0.5)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        assert main(["run", "circle", "--plant", "mujoco", "--set", f"duration={args.seconds!r}", "--out", tmp]) == 0
        log = run_to_log(tmp)
    best_r = best_b = np.inf
    for _ in range(args.repeats):
        wall, n, plant = measure_replay(log, args.segment)
        pieces = replay.pieces(log, args.segment)
        steps = [b - a - 1 for a, b in pieces]
        U = np.array([log.U[a] for a, _ in pieces])
        bare = measure_bare(plant, steps, U)
        best_r, best_b = min(best_r, wall / n), min(best_b, bare / sum(steps))
    print(f"machine: {cpu_name()}; log: the circle on the twin, {args.seconds:g} s at 1 ms, {len(log.t)} rows; "
          f"--segment {args.segment:g}: {len(pieces)} pieces in one batch, threads = 1, best of {args.repeats}")
    print(f"replay      : {1 / best_r:12.0f} physics steps/s")
    print(f"bare mj_step: {1 / best_b:12.0f} physics steps/s")
    ratio = best_b / best_r
    print(f"replay / bare: {100 * ratio:.1f} % (target >= {100 * TARGET:.0f} %): {'met' if ratio >= TARGET else 'NOT met'}")


if __name__ == "__main__":
    main_()
