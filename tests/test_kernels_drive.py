"""Replay on the ideal plant in compiled stretches (mecanum_twin/sim/drive.py, issue 19): the same bits as
the Python loop (``MECANUM_TWIN_COMPILED=0``) on a twin-made log, with multiple shooting, several parameter sets
(the effects and the motor delay among them), payload changes, an irregular log and a log without a
disturbance; Ctrl-C between calls keeps what was computed."""
from __future__ import annotations

import numpy as np
import pytest

from mecanum_twin.cli.main import main
from mecanum_twin.model.disturbances import DisturbanceTable, NoDisturbance
from mecanum_twin.sim import drive as _kd
from mecanum_twin.logs import Log
from mecanum_twin.sim import rollout
from mecanum_twin.logs.replay import predict
from mecanum_twin.logs.run import run_to_log
from mecanum_twin.sim.loop import COMPILED_ENV
from mecanum_twin.model.params import Params
from mecanum_twin.plants.ideal import IdealPlant

PARAMS = [Params(), Params(R_a=2.1, motor_delay=0.0035), Params(F_c=0.02, k_a_scale=(1.0, 1.05, 1.0, 0.97))]


@pytest.fixture(scope="module")
def twin_log(tmp_path_factory):
    pytest.importorskip("mujoco")
    out = tmp_path_factory.mktemp("twin")
    assert main(["run", "circle", "--plant", "mujoco", "--quiet", "--set", "duration=1", "--out", str(out)]) == 0
    return run_to_log(out)


@pytest.fixture
def calls(monkeypatch):
    """The compiled calls made: ``(ja, jb)`` per call of the drive kernel."""
    made, real = [], _kd.drive

    def counting(*args):
        made.append(args[-2:])
        return real(*args)
    monkeypatch.setattr(_kd, "drive", counting)
    return made


def _both(monkeypatch, log, **kw):
    """The prediction on the Python loop and compiled, each with the progress calls it made."""
    out = []
    for flag in ("0", "1"):
        monkeypatch.setenv(COMPILED_ENV, flag)
        seen = []
        pred = predict(log, "ideal", progress=lambda k, n: seen.append((k, n)), **kw)
        pred.progress_calls = seen
        out.append(pred)
    return out


def _same(a, b):
    for f in ("pose", "q_v", "w", "i"):
        x, y = getattr(a, f), getattr(b, f)
        assert (x is None) == (y is None), f
        if x is not None:
            np.testing.assert_array_equal(x, y, err_msg=f)
    assert (a.steps, a.interrupted, a.pieces, a.h) == (b.steps, b.interrupted, b.pieces, b.h)
    assert a.progress_calls == b.progress_calls and a.progress_calls[0] == (0, a.steps)


@pytest.mark.parametrize("segment_s", [None, 0.3])
def test_compiled_replay_of_a_twin_log_is_the_python_loops_bit_for_bit(segment_s, twin_log, calls, monkeypatch):
    # pieces after the first see the log's sinusoid shifted (a numpy disturbance, evaluated ahead per step)
    ref, got = _both(monkeypatch, twin_log, params=PARAMS, segment_s=segment_s)
    _same(ref, got)
    assert ref.disturbance == "Sinusoidal" and np.isfinite(got.pose).all()
    # 1000 steps (299 with pieces: the longest piece's) in stretches of at most STRETCH: one call each, none on the Python loop
    assert calls == ([(0, 1000)] if segment_s is None else [(0, 299)])
    assert not np.array_equal(got.pose[0], got.pose[1]) and not np.array_equal(got.w[0], got.w[2])


def test_without_a_disturbance_no_piece_evaluates_one_in_numpy(twin_log, calls, monkeypatch):
    log = Log(twin_log.t, twin_log.U, w=twin_log.w, pose=twin_log.pose,
              metadata={k: v for k, v in twin_log.metadata.items() if k != "disturbance"})
    monkeypatch.setattr(rollout, "STRETCH", 120)
    numpy_delta = []        # a later piece's zero disturbance is not shifted: the kernel's table, never numpy
    real = DisturbanceTable.group_values
    monkeypatch.setattr(DisturbanceTable, "group_values", lambda *a: numpy_delta.append(1) or real(*a))
    ref, got = _both(monkeypatch, log, params=PARAMS, segment_s=0.25)
    _same(ref, got)
    assert calls == [(0, 120), (120, 240), (240, 250)] and len(got.pieces) == 4 and numpy_delta == []


def test_a_long_log_in_calls_of_at_most_stretch_steps(twin_log, calls, monkeypatch):
    # 3 s of the twin's voltages without a state logged: starts at rest; progress every 1000 steps as before
    U = np.concatenate([twin_log.U[:1000]] * 3 + [twin_log.U[:1]])
    log = Log(np.arange(3001) * 1e-3, U, metadata={"control_period": 1e-3})
    ref, got = _both(monkeypatch, log)
    _same(ref, got)
    assert got.progress_calls == [(0, 3000), (1000, 3000), (2000, 3000)]
    assert calls == [(0, 1000), (1000, 2000), (2000, 3000)]


def test_payload_changes_and_an_irregular_log(twin_log, calls, monkeypatch):
    # rows dropped at random: the grid steps are 1, 2 or 3 ms; a payload column changes it twice
    keep = np.sort(np.random.default_rng(1).choice(np.arange(1, 1000), 600, replace=False))
    rows = np.concatenate([[0], keep, [1000]])
    pay = np.full(len(rows), np.nan)
    pay[0], pay[200], pay[450] = 0.0, 30.0, 5.0
    log = Log(twin_log.t[rows], twin_log.U[rows], w=twin_log.w[rows], pose=twin_log.pose[rows], payload_mass=pay,
              metadata=twin_log.metadata)
    dts = np.diff(log.t)
    assert dts.max() > 2.5e-3 and dts.min() < 1.5e-3
    ref, got = _both(monkeypatch, log, params=PARAMS[:2], segment_s=0.4)
    _same(ref, got)
    # one call per stretch of equal step between payload changes: back to back, the whole grid
    assert len(calls) > 3 and [a for a, _ in calls[1:]] == [b for _, b in calls[:-1]]
    assert calls[0][0] == 0 and calls[-1][1] == got.steps
    whole = _both(monkeypatch, log, params=PARAMS[1])       # and the whole log in one piece
    _same(*whole)
    unloaded = Log(log.t, log.U, w=log.w, pose=log.pose, metadata=log.metadata)
    assert not np.array_equal(whole[1].pose[0], predict(unloaded, "ideal", PARAMS[1]).pose[0])   # the payload acts


def test_ctrl_c_between_calls_keeps_the_stretches_done(twin_log, monkeypatch):
    monkeypatch.setenv(COMPILED_ENV, "0")
    ref = predict(twin_log, "ideal", PARAMS)
    monkeypatch.setenv(COMPILED_ENV, "1")
    monkeypatch.setattr(rollout, "STRETCH", 250)
    real, n = _kd.drive, [0]

    def interrupted(*args):
        n[0] += 1
        if n[0] == 3:
            raise KeyboardInterrupt
        return real(*args)
    monkeypatch.setattr(_kd, "drive", interrupted)
    got = predict(twin_log, "ideal", PARAMS)
    assert got.interrupted and got.steps == 500
    np.testing.assert_array_equal(got.pose[:, :501], ref.pose[:, :501])
    assert np.isnan(got.pose[:, 501:]).all()


def test_a_plant_whose_methods_are_not_the_kernels_runs_on_the_python_loop(twin_log, calls, monkeypatch):
    class Own(IdealPlant):
        def step(self, U, t, dt, active=None):
            super().step(U, t, dt, active)

    pl = IdealPlant(Params(), [NoDisturbance()])
    assert _kd.accepts(pl) and not _kd.accepts(Own(Params(), [NoDisturbance()]))
    pl.step = pl.step                    # an instance's own method (a wrapper): Python
    assert not _kd.accepts(pl)
    monkeypatch.setenv(COMPILED_ENV, "0")
    predict(twin_log, "ideal")
    assert calls == []
