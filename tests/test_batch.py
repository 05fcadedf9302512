"""simulate_batch: each run of a batch gives the numbers it gives alone (ideal plant: bit-identical)."""
import numpy as np
import pytest

from mecanum_twin import load_scenario, simulate_batch
from mecanum_twin import simulate
from mecanum_twin.data import SCENARIO_DIR
from mecanum_twin.sim.simulate import group_batches

CIRCLE = SCENARIO_DIR / "circle.toml"
SERIES = ("q", "q_hat", "q_v_hat", "q_v", "tau", "U", "wheel_speed")


def _mixed(method="rstsm-hgo", duration=1.5):
    """Runs that differ in everything a batch allows: masses (nominal and plant), payload time, initial state,
    seed and sensing, supply limit, disturbance and path."""
    sets = [
        {},
        {"plant_params.m_1": 8.4, "params.eps": 0.04},
        {"events": [{"kind": "payload", "time": duration / 2, "mass": 30.0}], "initial.offset": [0.02, 0.0, -0.1]},
        {"sensing.noise_std": [1e-4, 1e-4, 2e-4], "seed": 3, "supply.U_max": 24.0},
        {"sensing.noise_std": [1e-4, 1e-4, 2e-4], "seed": 4, "sensing.quantization": [1e-4, 1e-4, 1e-3],
         "sensing.delay_steps": 2, "sensing.sample_period": 0.002},
        {"disturbance.amplitude": [2.0, 0.0, 1.0], "trajectory.radius": 0.8},
    ]
    base = {"duration": duration, "method": method}
    scs = [load_scenario(CIRCLE, {**base, **s}) for s in sets]
    scs.append(load_scenario(SCENARIO_DIR / "eight.toml", base))   # another path
    return scs


@pytest.mark.parametrize("method", ["rstsm-hgo", "pid", "stsm-hosmo"])
def test_batched_runs_equal_the_runs_alone(method):
    scs = _mixed(method)
    batch = simulate_batch(scs)
    assert len(batch) == len(scs)
    for sc, res in zip(scs, batch):
        alone = simulate(sc)
        assert res.metrics.keys() == alone.metrics.keys()
        for k, v in alone.metrics.items():
            if k not in ("wall_time_s", "realtime_factor"):
                np.testing.assert_array_equal(np.asarray(res.metrics[k]), np.asarray(v), err_msg=k)
        for name in SERIES:
            np.testing.assert_array_equal(getattr(res, name), getattr(alone, name), err_msg=name)
        for name, arr in alone.internals.items():
            np.testing.assert_array_equal(res.internals[name], arr, err_msg=name)


def test_keep_holds_series_only_for_the_asked_runs():
    scs = _mixed(duration=0.5)
    full = simulate_batch(scs)
    part = simulate_batch(scs, keep=[2])
    assert len(part[2].t) == len(full[2].t) and len(part[0].t) == 0
    np.testing.assert_array_equal(part[2].q, full[2].q)
    for a, b in zip(part, full):
        assert a.metrics["rms_error"] == b.metrics["rms_error"]


def test_a_diverging_run_stops_alone():
    # a surface gain far beyond what a 1 ms period resolves makes one run blow up; the others finish as alone
    scs = [load_scenario(CIRCLE, {"duration": 2.0, **s}) for s in ({}, {"params.c": [5000, 5000, 5000]}, {"seed": 5})]
    batch = simulate_batch(scs)
    assert [r.status for r in batch] == ["complete", "diverged", "complete"]
    assert "diverged at t =" in batch[1].message and len(batch[1].t) < len(batch[0].t)
    assert np.all(np.isfinite(batch[1].q[:-1]))
    np.testing.assert_array_equal(batch[2].q, simulate(scs[2]).q)
    assert batch[1].metrics["complete"] is False
    alone = simulate(scs[1])               # it stopped mid-chunk: its sums are over its own rows, as alone
    assert alone.message == batch[1].message
    for k, v in alone.metrics.items():
        if k not in ("wall_time_s", "realtime_factor"):
            np.testing.assert_array_equal(np.asarray(batch[1].metrics[k]), np.asarray(v), err_msg=k)


def test_mixed_timing_needs_grouping():
    scs = [load_scenario(CIRCLE, {"duration": 0.2}), load_scenario(CIRCLE, {"duration": 0.2, "control_period": 0.002}),
           load_scenario(CIRCLE, {"duration": 0.2, "method": "pid"}), load_scenario(CIRCLE, {"duration": 0.2})]
    with pytest.raises(ValueError, match="group_batches"):
        simulate_batch(scs)
    assert group_batches(scs) == [[0, 3], [1], [2]]
    assert group_batches(scs, max_size=1) == [[0], [3], [1], [2]]


def test_a_block_built_for_one_run_is_refused_in_a_batch():
    from mecanum_twin.blocks.controllers import PID

    scs = _mixed(duration=0.1)[:2]
    with pytest.raises(ValueError, match="built for 1 run"):
        simulate_batch(scs, controller=PID(scs[0].params))
