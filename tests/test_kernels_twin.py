"""The compiled chunk loop on the MuJoCo twin (kernels/twin.py, kernels/engine.py) against the Python loop on
MuJoCo's Batch: the same series (the plant's own: wheel speeds, slip, chassis figures), metrics and stops, bit
for bit; a plant with MuJoCo's pool on several threads stays on the Python loop (a batch split into parts on
threads: tests/test_batch_threads.py)."""
from __future__ import annotations

import numpy as np
import pytest

from mecanum_twin import simulate
from mecanum_twin import simulate_batch
from mecanum_twin.sim import loop as L
from mecanum_twin.sim.scenario import build_scenario
from mecanum_twin.sim.simulate import build_blocks
from test_chunk_loop import _both, _python, _same, calls  # noqa: F401  (calls: the fixture)


def _tw(**over):
    return build_scenario({"duration": 0.25, "plant": "mujoco", **over}, "twin.toml")


def test_the_twin_gives_the_python_loops_bits(monkeypatch, calls):
    fast = _both(monkeypatch, calls, [_tw(disturbance={"kind": "sinusoidal"})])
    assert fast[0].slip is not None and np.isfinite(fast[0].slip).mean() > 0.5
    assert set(fast[0].diagnostics) == {"chassis_height", "chassis_tilt"}
    assert fast.engine_time_s > 0


def test_a_batch_on_one_thread_and_a_run_alone(monkeypatch, calls):
    scs = [_tw(seed=i, plant_params={"payload_mass": 10.0 * i}, initial={"offset": [0.02 * i, 0.0, 0.03]},
               **({"supply": {"U_max": 20.0}} if i == 1 else {}),
               **({"sensing": {"noise_std": [1e-3, 1e-3, 2e-3]}} if i == 2 else {}))
           for i in range(3)]
    batch = _both(monkeypatch, calls, scs, keep="all", threads=1)
    _same(batch[1], simulate(scs[1]))                    # a run's numbers do not depend on its batch


def test_a_payload_event_and_a_second_method(monkeypatch, calls):
    sc = _tw(method="stsm-hosmo", events=[{"kind": "payload", "time": 0.1555, "mass": 40.0}])
    fast = _both(monkeypatch, calls, [sc])
    assert not np.array_equal(fast[0].q, simulate(_tw(method="stsm-hosmo")).q)     # the event acted


@pytest.mark.parametrize("options", [{"actuator": "dcmotor", "fidelity": "fast"}, {"lifted": True}])
def test_the_twins_options(monkeypatch, calls, options):
    _both(monkeypatch, calls, [_tw(plant_options={"mujoco": options}, plant_params={"motor_delay": 0.003})])


def test_a_diverging_twin_run_stops(monkeypatch, calls):
    scs = [_tw(duration=0.6), _tw(params={"c": [5000.0] * 3}, duration=0.6)]
    batch = _both(monkeypatch, calls, scs, threads=1)
    assert [r.status for r in batch] == ["complete", "diverged"]


def test_a_plant_with_a_pool_of_several_threads_stays_on_the_python_loop(monkeypatch, calls):
    scs = [_tw(), _tw(seed=3)]
    plant, _, _ = build_blocks(scs, threads=2)     # the caller's own plant: MuJoCo's pool, not parts on threads
    _both(monkeypatch, calls, scs, expect_compiled=False, plant=plant)


def test_an_interrupted_twin_run_keeps_its_rows(monkeypatch, calls):
    sc = _tw()
    whole = simulate(sc)

    def ctrl_c(k, n):
        if k >= 200:
            raise KeyboardInterrupt

    fast = simulate(sc, progress=ctrl_c)
    assert fast.status == "interrupted" and len(fast.t) == 200
    np.testing.assert_array_equal(fast.q, whole.q[:200])
    _same(fast, _python(monkeypatch, lambda: simulate(sc, progress=ctrl_c)))


def test_the_state_goes_back_to_the_batch_after_a_compiled_run(calls):
    """After the compiled loop the plant's batch rows hold each run's state (the Python methods read them): its
    pose is the last row's."""
    sc = _tw()
    plant, observer, controller = build_blocks([sc])
    res = L.ClosedLoop([sc], plant, observer, controller, [0], ()).run(None, "rstsm-hgo")[0]
    assert calls[0] > 0 and res.complete
    np.testing.assert_array_equal(plant.measure()[0], res.q[-1])
    np.testing.assert_array_equal(plant.data(0).qpos[:2], res.q[-1, :2])
