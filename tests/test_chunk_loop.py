"""The compiled chunk loop (mecanum_twin/sim/chunk.py) against the Python loop (ClosedLoop.step): the same
series, metrics and stops, bit for bit, for every block kind and the loop's features; a block of the user's own
on the Python loop; the rows of an interrupted run kept."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from mecanum_twin import simulate
from mecanum_twin import simulate_batch
from mecanum_twin.sim import loop as L
from mecanum_twin.cli.main import main
from mecanum_twin.blocks.controller_kernels import pid_step
from mecanum_twin.blocks.controllers import PID, RobustSuperTwisting
from mecanum_twin.compiled import jit
from mecanum_twin.data import SCENARIO_DIR
from mecanum_twin.sim.outputs import TIMING_KEYS
from mecanum_twin.plants.ideal import IdealPlant
from mecanum_twin.sim.scenario import build_scenario
from mecanum_twin.sim.simulate import build_blocks


def _sc(**over):
    return build_scenario({"duration": 0.35, **over}, "chunk.toml")


@pytest.fixture
def calls(monkeypatch):
    """The number of compiled chunk calls made (0: the batch ran on the Python loop)."""
    n = [0]
    real = L._CompiledChunks.chunk

    def counted(self, k0, k1):
        n[0] += 1
        return real(self, k0, k1)

    monkeypatch.setattr(L._CompiledChunks, "chunk", counted)
    return n


def _python(monkeypatch, fn):
    with monkeypatch.context() as m:
        m.setenv(L.COMPILED_ENV, "0")
        return fn()


def _same(a, b):
    """Two BatchResults (or Results) with the same series, metrics (but the wall time) and stops."""
    a, b = (list(x) if not hasattr(x, "series") else [x] for x in (a, b))
    assert len(a) == len(b)
    for i, (x, y) in enumerate(zip(a, b)):
        assert (x.status, x.message) == (y.status, y.message), i
        assert x.series.keys() == y.series.keys(), i
        for name, v in x.series.items():
            if isinstance(v, dict):
                assert v.keys() == y.series[name].keys(), (i, name)
                for key in v:
                    assert np.array_equal(v[key], y.series[name][key], equal_nan=True), (i, name, key)
            else:
                assert np.array_equal(v, y.series[name], equal_nan=True), (i, name)
        mx, my = ({k: v for k, v in m.items() if k not in TIMING_KEYS} for m in (x.metrics, y.metrics))
        assert mx.keys() == my.keys() and all(_same_value(mx[k], my[k]) for k in mx), (i, mx, my)


def _same_value(a, b) -> bool:
    """Equal, NaN equal to NaN (a diverged run's figures), lists element by element."""
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same_value(u, v) for u, v in zip(a, b))
    return a == b or (isinstance(a, float) and isinstance(b, float) and a != a and b != b)


def _both(monkeypatch, calls, scs, expect_compiled=True, **kw):
    fast = simulate_batch(scs, **kw)
    assert (calls[0] > 0) == expect_compiled
    slow = _python(monkeypatch, lambda: simulate_batch(scs, **kw))
    _same(fast, slow)
    return fast


@pytest.mark.parametrize("over", [
    {"method": "pid"}, {"method": "stsm-hosmo"}, {"method": "rstsm-hosmo"}, {"method": "rstsm-hgo"},
    {"method": "rstsm-hgo", "observer": {"kind": "exact"}},
    {"method": "stsm-hosmo", "controller": {"kind": "stsm", "switching": "sign"}},
    {"method": "pid", "controller": {"kind": "pid", "mode": "direct"}, "observer": {"kind": "exact"}},
], ids=lambda o: "-".join(str(v.get("kind", "") if isinstance(v, dict) else v) for v in o.values()))
def test_every_method_gives_the_python_loops_bits(monkeypatch, calls, over):
    _both(monkeypatch, calls, [_sc(**over)])


def test_a_batch_of_five_different_runs(monkeypatch, calls):
    scs = [_sc(seed=i, params={"c": [2.0 + 0.3 * i] * 3, "k_1": [5.0 + i] * 3},
               plant_params={"payload_mass": 5.0 * i}, initial={"offset": [0.02 * i, -0.01 * i, 0.05]},
               **({"supply": {"U_max": 40.0}} if i % 2 else {}),
               **({"sensing": {"noise_std": [1e-3, 1e-3, 2e-3]}} if i == 3 else {}))
           for i in range(5)]
    batch = _both(monkeypatch, calls, scs)
    _same(batch[2], simulate(scs[2]))                    # a run's numbers do not depend on its batch


def test_a_payload_event_inside_a_chunk(monkeypatch, calls):
    sc = _sc(events=[{"kind": "payload", "time": 0.1555, "mass": 40.0},
                     {"kind": "payload", "time": 0.2, "mass": 10.0}])
    _both(monkeypatch, calls, [sc])
    assert calls[0] == 4                                  # chunk calls; the events split two of them


def test_a_diverging_run_stops_and_the_others_go_on(monkeypatch, calls):
    scs = [_sc(), _sc(params={"c": [5000.0] * 3}), _sc(seed=4)]
    batch = _both(monkeypatch, calls, scs)
    assert [r.status for r in batch] == ["complete", "diverged", "complete"]
    assert 0 < len(batch[1].t) < len(batch[0].t)
    everyone = _both(monkeypatch, calls, [_sc(params={"c": [5000.0] * 3})] * 2)   # the whole batch stops
    assert [r.status for r in everyone] == ["diverged"] * 2


@pytest.mark.parametrize("sensing", [
    {"noise_std": [2e-3, 2e-3, 5e-3], "quantization": [1e-3, 1e-3, 2e-3], "delay_steps": 3},
    {"sample_period": 0.004, "delay_steps": 2, "quantization": [5e-4, 0.0, 0.0]},
])
def test_sensing(monkeypatch, calls, sensing):
    _both(monkeypatch, calls, [_sc(sensing=sensing), _sc(seed=9, sensing=sensing), _sc()])


def test_the_supply_limit(monkeypatch, calls):
    _both(monkeypatch, calls, [_sc(supply={"U_max": 3.0}), _sc(), _sc(supply={"U_max": 60.0})])


@pytest.mark.parametrize("keep", [(), (1, 3), "all"])
def test_kept_subsets(monkeypatch, calls, keep):
    _both(monkeypatch, calls, [_sc(seed=i) for i in range(4)], keep=keep)


@pytest.mark.parametrize("compiled", ["1", "0"])
def test_with_no_run_kept_only_the_metrics_series_are_written(monkeypatch, compiled):
    """keep=() skips the rows of the loop series the metrics do not read: the figures are those of the same
    batch with every run kept (a series the metrics read but not written would leave them reading zeros)."""
    monkeypatch.setenv(L.COMPILED_ENV, compiled)
    scs = [_sc(seed=i, **({"supply": {"U_max": 3.0}} if i == 1 else {})) for i in range(3)]
    alone, kept = simulate_batch(scs, keep=()), simulate_batch(scs, keep="all")
    for x, y in zip(alone, kept):
        mx, my = ({k: v for k, v in m.items() if k not in TIMING_KEYS} for m in (x.metrics, y.metrics))
        assert mx.keys() == my.keys() and all(_same_value(mx[k], my[k]) for k in mx)
    log = L.SeriesLog(3, np.arange(3.0), (), None, [])
    assert log.written == set(L.SeriesLog.METRICS_READ) < {name for name in log.buf}


def test_the_ideal_plants_options_and_effects(monkeypatch, calls):
    effects = {"F_c": 0.4, "motor_delay": 0.003, "R_a_scale": [1.0, 1.05, 0.95, 1.0]}
    scs = [_sc(plant_params=effects), _sc(plant_params={"motor_delay": 0.0015})]
    _both(monkeypatch, calls, scs, scheme="etdrk4", include_C=False)


class _MyRSTSM(RobustSuperTwisting):
    """A user's own controller: its compute is numpy of its own, so the batch runs on the Python loop."""

    def compute(self, q, est, ref, dt):
        return super().compute(q, est, ref, dt)


def test_a_users_own_controller_runs_on_the_python_loop(monkeypatch, calls):
    sc = _sc()
    mine = simulate(sc, controller=_MyRSTSM([sc.params]))
    assert calls[0] == 0
    _same(mine, simulate(sc))                              # and gives the built-in's numbers
    assert calls[0] > 0


def test_the_python_loop_on_request(calls):
    sc = _sc()
    plant, observer, controller = build_blocks([sc])
    loop = L.ClosedLoop([sc], plant, observer, controller, [0], (), compiled=False)
    loop.run(None, "rstsm-hgo")
    assert calls[0] == 0


def test_an_interrupted_run_keeps_its_rows(monkeypatch, calls):
    sc = _sc()
    whole = simulate(sc)

    def ctrl_c(k, n):                                      # after the second chunk's flush
        if k >= 200:
            raise KeyboardInterrupt

    for path in (lambda: simulate(sc, progress=ctrl_c), lambda: _python(monkeypatch, lambda: simulate(sc, progress=ctrl_c))):
        res = path()
        assert res.status == "interrupted" and len(res.t) == 200     # rows 0..199, each flushed once
        np.testing.assert_array_equal(res.q, whole.q[:200])
    _same(simulate(sc, progress=ctrl_c), _python(monkeypatch, lambda: simulate(sc, progress=ctrl_c)))


def test_an_interrupt_inside_a_chunk_keeps_the_rows_before_it(monkeypatch, calls):
    """Ctrl-C between two compiled calls of a chunk (here: at a payload event, step 155): the rows before the
    event's step are kept, as on the Python loop, where it comes in the step's own code."""
    sc = _sc(events=[{"kind": "payload", "time": 0.155, "mass": 40.0}])
    whole = simulate(sc)

    def interrupt(self, mass, which):
        raise KeyboardInterrupt

    monkeypatch.setattr(IdealPlant, "set_payload", interrupt)
    fast = simulate(sc)
    slow = _python(monkeypatch, lambda: simulate(sc))
    assert fast.status == "interrupted" and len(fast.t) == 155
    np.testing.assert_array_equal(fast.q, whole.q[:155])
    _same(fast, slow)


def test_shipped_scenarios_write_the_same_files(tmp_path, monkeypatch):
    """`run` of every shipped scenario (3 s; a payload event moved to 1.5 s), compiled and on the Python loop: the
    same bytes of timeseries.csv and the same metrics.json but for the wall time."""
    for path in sorted(SCENARIO_DIR.glob("*.toml")):
        sets = ["--set", "duration=3"]
        if "[[events]]" in path.read_text():
            sets += ["--set", 'events=[{kind="payload", time=1.5, mass=50.0}]']
        outs = []
        for env in ("1", "0"):
            monkeypatch.setenv(L.COMPILED_ENV, env)
            out = tmp_path / f"{path.stem}-{env}"
            assert main(["run", str(path), "--quiet", *sets, "--out", str(out)]) == 0
            outs.append(out)
        a, b = outs
        assert (a / "timeseries.csv").read_bytes() == (b / "timeseries.csv").read_bytes(), path.name
        ma, mb = (json.loads((o / "metrics.json").read_text()) for o in outs)
        for k in TIMING_KEYS:
            ma.pop(k), mb.pop(k)
        assert ma == mb, path.name


ANNOUNCE = """
import sys
sys.path.insert(0, sys.argv[1])
from mecanum_twin import compiled as chunk
import probe
chunk.announce_compile(probe.f, "the chunk loop for probe")   # cold: one line
probe.f(1.0)
chunk.announce_compile(probe.f, "the chunk loop for probe")   # compiled in this process: nothing
"""


def test_a_cold_first_call_says_it_compiles_once(tmp_path):
    """The one line on stderr: before the first compile on a machine only, not again in the process, and not in
    a later process that reads the cache (a tiny cached function stands in for an entry point)."""
    (tmp_path / "probe.py").write_text("from mecanum_twin.compiled import jit\n\n\n@jit\ndef f(x):\n    return x + 1.0\n")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache"), "PYTHONPATH": os.pathsep.join(
        [str(tmp_path), os.environ.get("PYTHONPATH", "")])}
    runs = [subprocess.run([sys.executable, "-c", ANNOUNCE, str(tmp_path)], env=env, capture_output=True,
                           text=True, check=True).stderr for _ in range(2)]
    assert runs[0].count("compiling the chunk loop for probe") == 1 and "\n" not in runs[0].strip()
    assert runs[1] == ""


def test_an_interrupt_that_pre_empts_a_calls_return(monkeypatch):
    """Ctrl-C delivered as a compiled call returns (the call's rows and stops not yet taken in): every run keeps
    the rows of the calls before, and a run that diverged in the lost call is reported interrupted there too, with
    no row it did not flush."""
    scs = [_sc(), _sc(params={"c": [5000.0] * 3})]
    whole = simulate_batch(scs)
    real = L._CompiledChunks.__init__

    def init(drv, loop, fn):
        real(drv, loop, fn)

        def lost(*a):
            fn(*a)
            if not loop.alive.all():
                raise KeyboardInterrupt
        drv.fn = lost

    monkeypatch.setattr(L._CompiledChunks, "__init__", init)
    ok, bad = simulate_batch(scs)
    assert ok.status == bad.status == "interrupted" and len(ok.t) == len(bad.t)     # (here: in the first call)
    assert len(ok.t) % L.CHUNK_STEPS == 0 and len(bad.t) <= len(whole[1].t)
    np.testing.assert_array_equal(ok.q, whole[0].q[:len(ok.t)])
    assert np.isfinite(bad.q).all()


class _OwnKernelPID(PID):
    """A user's PID with a kernel of its own (not registered): its batch runs on the Python loop."""

    kernel = staticmethod(jit(pid_step.py_func))


def test_a_kernel_nobody_registered_runs_on_the_python_loop(monkeypatch, calls):
    sc = _sc(method="pid")
    mine = simulate(sc, controller=_OwnKernelPID([sc.params]))
    assert calls[0] == 0
    _same(mine, _python(monkeypatch, lambda: simulate(sc)))
