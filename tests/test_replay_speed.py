"""Replay of a command log (docs/logs.md, "Replay"): a speed-driven run's --log-out log (wheel-speed setpoints and
the twist, no voltages) replayed through the motor drivers with the true parameters gives back its wheel speeds,
on both plants, at driver periods of 1 ms and 10 ms: noise-free to the bit (the closed loop's own ticks), with
sensing noise to the noise; the twist through E, voltages beside the commands, batches, and the bad inputs."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from mecanum_twin.cli.main import main
from mecanum_twin.io.logfile import LogError, read_log, write_log
from mecanum_twin.logs.replay import predict
from mecanum_twin.logs.setup import log_setup

SPEED = ["--method", "kinematic", "--set", 'drive.kind="speed"']
PERIOD = {0.001: [], 0.01: ["--set", "control_period=0.01", "--set", "params.drive_period=0.01"]}
NOISE_W = 0.05          # rad/s, the logged wheel speeds' noise in the noisy logs
NOISE_POSE = [0.001, 0.001, 0.002]


def _speed_log(tmp_path_factory, plant, period, noise=False, seconds=1.0):
    out = tmp_path_factory.mktemp(f"speed-{plant}-{period}")
    sets = (["--set", f"sensing.wheel_speed_noise_std={NOISE_W}", "--set", f"sensing.noise_std={NOISE_POSE}"]
            if noise else [])
    path = out / "log.csv"
    assert main(["run", "circle", "--plant", plant, *SPEED, *PERIOD[period], *sets, "--set", f"duration={seconds}",
                 "--out", str(out / "run"), "--log-out", str(path)]) == 0
    return read_log(path)


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    return {(plant, period): _speed_log(tmp_path_factory, plant, period, seconds=1.0 if plant == "ideal" else 0.4)
            for plant in ("ideal", "mujoco") for period in PERIOD}


def _truth(log):
    return log_setup(log).params


@pytest.mark.parametrize("plant", ["ideal", "mujoco"])
@pytest.mark.parametrize("period", list(PERIOD))
def test_a_speed_runs_log_replayed_with_the_truth_gives_its_wheel_speeds(logs, plant, period):
    # The log holds the setpoints the drivers were given, the run starts at rest (integrals 0, as the replay's
    # drivers start) and the replay ticks the drivers at the closed loop's instants from the same state: the
    # same numbers to rounding (no sensing noise in the circle scenario; the tick times are the closed loop's
    # k T + i h against the replay's n h, which may differ in the last bit, and the disturbance with them).
    log = logs[plant, period]
    assert log.U is None and log.inputs == "wheel_speed"
    assert _truth(log).drive_period == period
    pred = predict(log, plant, _truth(log))
    assert pred.inputs == "command" and pred.h == pytest.approx(period if plant == "ideal" else min(period, 1e-3))
    np.testing.assert_allclose(pred.w[0], log.w, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(pred.pose[0], log.pose, rtol=1e-12, atol=1e-12)


def test_wrong_driver_gains_do_not_reproduce_the_wheels(logs):
    log = logs["ideal", 0.001]
    p = _truth(log)
    far = predict(log, "ideal", p.replace(drive_kp=p.drive_kp * 0.2, drive_ki=p.drive_ki * 0.2))
    assert np.sqrt(np.mean((far.w[0] - log.w) ** 2)) > 0.05


@pytest.mark.parametrize("period", list(PERIOD))
def test_with_sensing_noise_the_wheel_speeds_agree_to_the_noise(tmp_path_factory, period):
    log = _speed_log(tmp_path_factory, "ideal", period, noise=True, seconds=2.0)
    pred = predict(log, "ideal", _truth(log))
    e = pred.w[0] - log.w
    rms = np.sqrt(np.mean(e[5:] ** 2))                # after the first rows (the start is the noisy logged state)
    assert 0.9 * NOISE_W < rms < 1.1 * NOISE_W


def test_the_twist_through_E_gives_the_setpoints_replay(logs):
    log = logs["ideal", 0.001]
    twist_only = dataclasses.replace(log, w_cmd=None)
    assert twist_only.inputs == "twist"
    a, b = predict(log, "ideal", _truth(log)), predict(twist_only, "ideal", _truth(log))
    np.testing.assert_allclose(b.w[0], a.w[0], rtol=0, atol=1e-9)


def test_voltages_beside_commands_replay_either_way_to_the_same_numbers(logs):
    # The drivers tick once per row at 1 ms: their voltages held over the row are the plant's whole input, so a
    # log of those voltages beside the commands replays the same through either input.
    log = logs["ideal", 0.001]
    cmd = predict(log, "ideal", _truth(log), inputs="command")
    U = cmd.U[0].copy()
    np.testing.assert_array_equal(U[-1], U[-2])       # the last row starts no step: the tick before's shown
    both = dataclasses.replace(log, U=np.ascontiguousarray(U))
    assert both.voltage_and_command
    volt = predict(both, "ideal", _truth(log))                       # default: the voltages
    assert volt.inputs == "voltage"
    np.testing.assert_array_equal(volt.w, cmd.w)
    np.testing.assert_array_equal(predict(both, "ideal", _truth(log), inputs="command").w, cmd.w)


def test_parameter_sets_in_one_batch_equal_each_alone(logs):
    log = logs["ideal", 0.01]
    p = _truth(log)
    ps = [p, p.replace(drive_kp=2.5, m_1=7.5)]
    both = predict(log, "ideal", ps, segment_s=0.3)
    for k, q in enumerate(ps):
        np.testing.assert_array_equal(both.w[k], predict(log, "ideal", q, segment_s=0.3).w[0])


def test_bad_inputs_are_one_line(logs, tmp_path, capsys):
    log = logs["ideal", 0.001]
    path = tmp_path / "speed.csv"
    write_log(path, log)
    cases = {
        "does not divide the log's control_period": ["--set", "plant_params.drive_period=0.003"],
        "has no voltages": ["--inputs", "voltage"],
        "does not divide the log's sample interval 0.001 s": [],   # a 1 ms log, a 2 ms driver period, no metadata
    }
    for what, extra in cases.items():
        src = path
        if not extra:
            meta = {k: v for k, v in log.metadata.items() if k != "control_period"}
            src = tmp_path / "no_period.csv"
            write_log(src, dataclasses.replace(log, metadata=meta))
            extra = ["--set", "plant_params.drive_period=0.002"]
        capsys.readouterr()
        assert main(["replay", str(src), "--plant", "ideal", "--params", "log", *extra, "--out",
                     str(tmp_path / "r")]) == 2
        err = capsys.readouterr().err.strip()
        assert what in err and "\n" not in err and "Traceback" not in err
    twisted = dataclasses.replace(log, twist_cmd=log.twist_cmd * 1.5)
    write_log(tmp_path / "disagree.csv", twisted)
    assert main(["replay", str(tmp_path / "disagree.csv"), "--plant", "ideal", "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip()
    assert "mapped through eq. (4)'s E" in err and "\n" not in err
    with pytest.raises(LogError, match="drive_period 0.0025 s is not a whole multiple"):
        predict(logs["mujoco", 0.01], "mujoco", _truth(log).replace(drive_period=0.0025), integration_step=0.001)


def test_the_cli_prints_what_drove_it(logs, tmp_path, capsys):
    path = tmp_path / "speed.csv"
    write_log(path, logs["ideal", 0.01])
    assert main(["replay", str(path), "--plant", "ideal", "--params", "log", "--out", str(tmp_path / "r")]) == 0
    out = capsys.readouterr().out
    assert "inputs: command (wheel_speed" in out and "drive_period = 0.01 s" in out
    import json

    rep = json.loads((tmp_path / "r" / "replay.json").read_text())
    assert rep["ideal"]["w1"]["rms_error"] < 1e-12
    header = (tmp_path / "r" / "replay.csv").read_text().splitlines()[0].split(",")
    assert "w_cmd1" in header and "ideal_U1" in header and "U1" not in header
