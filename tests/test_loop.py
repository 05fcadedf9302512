"""The loop's outcomes: a run's status is a field of its Result, and simulate_batch's default keep is safe."""
from __future__ import annotations

import importlib

import numpy as np
import pytest

from mecanum_twin import simulate
from mecanum_twin import simulate_batch
from mecanum_twin.sim.results import STATUSES, Result
from mecanum_twin.sim.scenario import build_scenario
from mecanum_twin.sim.series import ARRAYS

sim = importlib.import_module("mecanum_twin.sim.simulate")   # the module (the package's `simulate` is the function)


def _sc(**over):
    return build_scenario({"duration": 0.3, **over}, "loop.toml")


def test_status_is_a_field_not_read_from_the_message():
    assert STATUSES == ("complete", "diverged", "interrupted", "error")
    kw = dict(method="m", plant="ideal", wall_time_s=0.0)
    res = Result.empty(status="diverged", message="complete", **kw)     # the words do not decide it
    assert res.status == "diverged" and not res.complete
    assert Result.empty(status="error", message="ValueError: x", **kw).status == "error"
    with pytest.raises(ValueError, match="one of complete, diverged, interrupted, error"):
        Result.empty(status="stopped", message="", **kw)


def test_complete_diverged_and_interrupted_runs():
    ok = simulate(_sc())
    assert (ok.status, ok.complete, ok.message) == ("complete", True, "complete")
    bad = simulate(_sc(params={"c": [5000, 5000, 5000]}))
    assert bad.status == "diverged" and not bad.complete and bad.message.startswith("diverged at t = ")

    def ctrl_c(k, n):
        if k >= 200:
            raise KeyboardInterrupt

    stopped = simulate(_sc(), progress=ctrl_c)
    assert stopped.status == "interrupted" and stopped.message.startswith("interrupted at t = ")
    assert stopped.metrics["complete"] is False and 0 < len(stopped.t) < len(ok.t)
    np.testing.assert_array_equal(stopped.q, ok.q[:len(stopped.t)])   # what it computed is kept, unchanged


def test_default_keep_refuses_a_batch_whose_series_do_not_fit():
    sc = build_scenario({"duration": 40.0}, "big.toml")
    with pytest.raises(ValueError) as err:
        simulate_batch([sc] * 500)          # refused before anything is built or run
    msg = str(err.value)
    assert "\n" not in msg and "keep=" in msg and "5.5 GiB" in msg
    assert sim.keep_all_bytes([sc] * 500) == 8 * 500 * 40001 * sum(s.width for s in ARRAYS if s.drive != "speed")


def test_default_keep_keeps_all_under_the_limit_and_explicit_keep_overrides(monkeypatch):
    scs = [_sc(), _sc(seed=3)]
    assert all(len(r.t) == 301 for r in simulate_batch(scs))      # small: all kept by default
    monkeypatch.setattr(sim, "KEEP_ALL_MAX_BYTES", sim.keep_all_bytes(scs) - 1)
    with pytest.raises(ValueError, match="keep="):
        simulate_batch(scs)
    assert [len(r.t) for r in simulate_batch(scs, keep="all")] == [301, 301]
    assert [len(r.t) for r in simulate_batch(scs, keep=[1])] == [0, 301]
    assert [len(r.t) for r in simulate_batch(scs, keep=())] == [0, 0]
    with pytest.raises(ValueError, match='keep='):
        simulate_batch(scs, keep="some")
