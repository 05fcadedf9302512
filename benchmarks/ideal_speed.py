"""Ideal-model closed-loop real-time factor for the 40 s circle, per method, on one core.

    python benchmarks/ideal_speed.py [--repeat 3]

Prints, per method, the best-of-N wall time and real-time factor (simulated s / wall s) at the default
control period (1 ms, the step the paper's accuracy needs) and at 5 ms, plus the bare loop (blocks that do
nothing) so the per-step cost of the blocks can be read off. Target: 100x faster than real time.
"""
from __future__ import annotations

import argparse
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")        # one core: no BLAS threads
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from mecanum_twin.blocks.controllers import Controller  # noqa: E402
from mecanum_twin.data import SCENARIO_DIR  # noqa: E402
from mecanum_twin.blocks.observers import Estimate, Observer  # noqa: E402
from mecanum_twin.plants.base import Plant, PlantInfo  # noqa: E402
from mecanum_twin.sim.scenario import load_scenario  # noqa: E402
from mecanum_twin.sim.simulate import build_blocks, simulate  # noqa: E402

CIRCLE = SCENARIO_DIR / "circle.toml"
METHODS = ["pid", "stsm-hosmo", "rstsm-hosmo", "rstsm-hgo"]


class _NullPlant(Plant):
    """A plant that does nothing (a batch of one): what the loop itself costs."""

    def __init__(self, params):
        self.params, self.q = (params,), np.zeros((1, 3))

    def reset(self, q, q_v):
        self.q = np.asarray(q, float)

    def step(self, U, t, dt, active=None):
        pass

    def measure(self):
        return self.q

    def info(self):
        return PlantInfo(np.zeros((1, 3)), None)

    def set_payload(self, mass, which):
        pass


class _NullObserver(Observer):
    def reset(self, q, q_v):
        return Estimate(q, np.zeros((1, 3)))

    def update(self, q, tau, dt, q_v_true=None):
        return Estimate(q, np.zeros((1, 3)))


class _NullController(Controller):
    def compute(self, q, est, ref, dt):
        return np.zeros((1, 3))


def _time_run(sc, blocks, repeat):
    best = np.inf
    for _ in range(repeat):
        p, o, c = blocks()
        t0 = time.perf_counter()
        simulate(sc, plant=p, observer=o, controller=c)
        best = min(best, time.perf_counter() - t0)
    return best


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    print(f"{'method':12s} {'T [ms]':>6s} {'wall [s]':>9s} {'RTF':>6s} {'us/step':>8s}")
    for T in (0.001, 0.005):
        sc0 = load_scenario(CIRCLE, [f"control_period={T}"])
        n = round(sc0.duration / T)
        null = _time_run(sc0, lambda: (_NullPlant(sc0.params), _NullObserver(sc0.params), _NullController(sc0.params)), args.repeat)
        print(f"{'(bare loop)':12s} {T * 1e3:6.0f} {null:9.3f} {sc0.duration / null:6.0f} {null / n * 1e6:8.1f}")
        for m in METHODS:
            sc = load_scenario(CIRCLE, [f"control_period={T}", f'method="{m}"'])
            wall = _time_run(sc, lambda: build_blocks(sc), args.repeat)
            print(f"{m:12s} {T * 1e3:6.0f} {wall:9.3f} {sc.duration / wall:6.0f} {wall / n * 1e6:8.1f}")
    print("target: RTF >= 100 (one core)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
