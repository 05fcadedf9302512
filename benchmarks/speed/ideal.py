"""The ideal model's real-time factor for the 40 s circle, per method, on one core, beside the bare loop.

Per method, the best-of-``repeats`` wall time and real-time factor (simulated s / wall s) at the default control
period (1 ms, the step the paper's accuracy needs) and at 5 ms, and the bare loop (blocks that do nothing) so
the per-step cost of the blocks can be read off. Target: 100x faster than real time.
"""
from __future__ import annotations

import numpy as np

from benchmarks.timer import best_of
from mecanum_twin.blocks.controllers import Controller
from mecanum_twin.blocks.observers import Estimate, Observer
from mecanum_twin.plants.base import Plant, PlantInfo
from mecanum_twin.sim.scenario import load_scenario
from mecanum_twin.sim.simulate import build_blocks, simulate

METHODS = ["pid", "stsm-hosmo", "rstsm-hosmo", "rstsm-hgo"]
TARGET_RTF = 100.0
QUICK = {"repeats": 1, "duration": 4.0}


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


def _wall(sc, blocks, repeats: int) -> float:
    """Best of ``repeats`` of ``simulate`` with fresh blocks (built outside the timing), after one untimed run
    (a method's first run compiles or loads its kernels)."""
    def once():
        p, o, c = blocks()
        return best_of(lambda: simulate(sc, plant=p, observer=o, controller=c), 1).s
    once()
    return best_of(once, repeats, time_of=lambda s: s).s


def run(rep, repeats: int = 3, duration: float = 0.0) -> int:
    over = [f"duration={duration:g}"] if duration else []
    rep.setting(f"circle, {'its 40' if not duration else f'{duration:g}'} s, one process, best of {repeats}")
    rows = []
    for T in (0.001, 0.005):
        sc0 = load_scenario("circle", [f"control_period={T}", *over])
        n = round(sc0.duration / T)
        null = _wall(sc0, lambda: (_NullPlant(sc0.params), _NullObserver(sc0.params), _NullController(sc0.params)),
                     repeats)
        rows.append(["(bare loop)", f"{T * 1e3:g}", f"{null:.3f}", f"{sc0.duration / null:.0f}",
                     f"{null / n * 1e6:.1f}"])
        for m in METHODS:
            sc = load_scenario("circle", [f"control_period={T}", f'method="{m}"', *over])
            wall = _wall(sc, lambda: build_blocks(sc), repeats)
            rows.append([m, f"{T * 1e3:g}", f"{wall:.3f}", f"{sc.duration / wall:.0f}", f"{wall / n * 1e6:.1f}"])
            if T == 0.001:
                rep.figure(f"rtf {m}", f"{m}, 1 ms: real-time factor", sc.duration / wall, "x", (">=", TARGET_RTF),
                           ".0f")
    rep.table("methods", ["method", "T [ms]", "wall [s]", "real-time factor", "us per step"], rows)
    return 0
