"""A batch on several threads (mecanum_twin/sim/threads.py): parts of contiguous runs, each its own compiled closed
loop, give the whole batch's bits on one thread; the thread count's rules; Ctrl-C and an error in a part."""
from __future__ import annotations

import sys
import threading

import numpy as np
import pytest

from mecanum_twin import simulate
from mecanum_twin import simulate_batch
from mecanum_twin.sim import loop as L
from mecanum_twin.sim import threads as TH
from mecanum_twin.plants.ideal import IdealPlant
from mecanum_twin.sim.scenario import build_scenario
from mecanum_twin.sim.simulate import build_blocks
from test_chunk_loop import _same, calls  # noqa: F401  (calls: the fixture)

PER = IdealPlant.RUNS_PER_THREAD


def _sc(i, duration=0.35, **over):
    """Run ``i`` of a batch whose runs differ: seeds, gains, masses, starts, supply, noise and one payload."""
    return build_scenario({
        "duration": duration, "seed": i, "params": {"c": [2.0 + 0.01 * i] * 3},
        "plant_params": {"payload_mass": 0.5 * (i % 7)}, "initial": {"offset": [0.001 * i, 0.0, 0.02]},
        **({"supply": {"U_max": 30.0}} if i % 5 == 1 else {}),
        **({"sensing": {"noise_std": [1e-3, 1e-3, 2e-3]}} if i % 3 == 0 else {}),
        **({"events": [{"kind": "payload", "time": 0.4443 * duration, "mass": 40.0}]} if i == 40 else {}),
        **over}, "chunk.toml")


@pytest.fixture
def parts(monkeypatch):
    """The sizes of the parts each batch was cut into, per simulate_batch call (one thread: not recorded)."""
    seen = []
    real = TH.run_parts

    def spy(loops, progress, method):
        seen.append([len(lp.scs) for lp in loops])
        return real(loops, progress, method)

    monkeypatch.setattr(sys.modules["mecanum_twin.sim.simulate"], "run_parts", spy)
    return seen


def test_parts_on_threads_give_the_bits_of_one_thread(parts, calls):
    scs = [_sc(i) for i in range(2 * PER + 3)]
    scs[7] = _sc(7, params={"c": [5000.0] * 3})                   # diverges; the rest of its part goes on
    whole = simulate_batch(scs, keep=[0, 7, 40, 2 * PER + 2], threads=1)
    assert parts == [] and calls[0] > 0
    split = simulate_batch(scs, keep=[0, 7, 40, 2 * PER + 2], threads=2)
    assert len(parts) == 1 and sorted(parts[0]) == [PER + 1, PER + 2]
    _same(split, whole)
    assert split[7].status == "diverged" and len(split[40].t) > 0 and len(split[1].t) == 0
    assert split[40].metrics != simulate(_sc(40, events=[])).metrics   # the payload event acted


def test_the_thread_count():
    assert TH.thread_count(2, 2 * PER, PER) == 2
    assert TH.thread_count(2, 2 * PER - 1, PER) == 1       # a part would be too small
    assert TH.thread_count(8, 3 * PER, PER) == 3
    assert TH.thread_count(1, 10 * PER, PER) == 1
    assert TH.thread_count(None, 10 * PER, 0) == 1          # a plant that never splits
    assert TH.part_bounds(7, 3) == [(0, 2), (2, 5), (5, 7)]


def test_one_thread_where_the_batch_does_not_run_compiled(parts, monkeypatch):
    scs = [_sc(i, duration=0.05) for i in range(2 * PER)]
    monkeypatch.setenv(L.COMPILED_ENV, "0")
    slow = simulate_batch(scs, threads=2, keep=())
    assert parts == []
    monkeypatch.delenv(L.COMPILED_ENV)
    _same(simulate_batch(scs, threads=2, keep=()), slow)
    assert parts == [[PER, PER]]


def test_blocks_or_monitors_of_the_callers_own_keep_one_thread(parts):
    scs = [_sc(i, duration=0.05) for i in range(2 * PER)]
    plant, _, _ = build_blocks(scs)
    simulate_batch(scs, plant=plant, threads=2, keep=())

    class Monitor:
        def on_chunk(self, log, k0, k1):
            pass
    simulate_batch(scs, monitors=[Monitor()], threads=2, keep=[0])
    assert parts == []


def test_ctrl_c_stops_every_part_after_its_chunk_and_keeps_the_rows(parts):
    scs = [_sc(i, duration=10.0) for i in range(2 * PER)]      # long enough to be cut at the first report
    whole = simulate_batch(scs, keep=[0, PER], threads=1)
    seen = []

    def ctrl_c(k, n):
        seen.append(k)
        raise KeyboardInterrupt

    cut = simulate_batch(scs, keep=[0, PER], threads=2, progress=ctrl_c)
    assert parts == [[PER, PER]] and len(seen) == 1
    for i in (0, PER):
        r = cut[i]
        assert r.status == "interrupted" and 0 < len(r.t) < len(whole[i].t)
        assert len(r.t) % L.CHUNK_STEPS == 0                   # whole chunks
        np.testing.assert_array_equal(r.q, whole[i].q[:len(r.t)])
    assert all(r.status == "interrupted" for r in cut)


def test_an_error_in_a_part_stops_the_others_and_is_raised(parts, monkeypatch):
    scs = [_sc(i) for i in range(2 * PER)]
    real = L.ClosedLoop.run_chunks
    stopped = []

    def failing(self, progress, cancel=None):
        if self.scs[0] is scs[PER]:
            raise RuntimeError("part two failed")
        real(self, progress, cancel)
        stopped.append((threading.current_thread().name, self.k, cancel.is_set()))

    monkeypatch.setattr(L.ClosedLoop, "run_chunks", failing)
    with pytest.raises(RuntimeError, match="part two failed"):
        simulate_batch(scs, threads=2, keep=())
    assert parts == [[PER, PER]] and len(stopped) == 1 and stopped[0][0].startswith("mecanum-twin batch part")


def test_the_twin_on_threads_runs_compiled_with_the_pools_bits(parts, calls, monkeypatch):
    scs = [build_scenario({"duration": 0.1, "plant": "mujoco", "seed": i,
                           "plant_params": {"payload_mass": 5.0 * i}}, "twin.toml") for i in range(3)]
    split = simulate_batch(scs, threads=2)
    assert parts == [[2, 1]] and calls[0] > 0 and split.engine_time_s > 0
    monkeypatch.setenv(L.COMPILED_ENV, "0")
    _same(split, simulate_batch(scs, threads=2))                # MuJoCo's pool on the Python loop
