"""``run --log-out``: a run written as a robot log (docs/logs.md, "Logs the twin writes"), and the wheel
encoders of ``[sensing]`` (mecanum_twin/blocks/sensing.py) that it records."""

import numpy as np
import pytest

from mecanum_twin.cli.main import main
from mecanum_twin.logs import read_log
from mecanum_twin.io.logfile import COLUMNS, INPUTS
from mecanum_twin.logs.logout import result_log
from mecanum_twin.sim.scenario import load_scenario
from mecanum_twin.blocks.sensing import ENCODER_STREAM, PoseSensor, SensorSpec, encoder_readings
from mecanum_twin.sim.simulate import simulate

NOISY = ["sensing.noise_std=[1e-3, 1e-3, 2e-3]", "sensing.quantization=[1e-4, 1e-4, 1e-3]",
         "sensing.sample_period=0.002", "sensing.delay_steps=2", "seed=5"]
ENCODERS = ["sensing.encoder_counts_per_rev=512", "sensing.wheel_speed_noise_std=0.2",
            'sensing.wheel_speed_source="counts"']


def _run(*sets, name="circle", duration=0.3):
    sc = load_scenario(name, [f"duration={duration}", *sets])
    return sc, simulate(sc)


def _cli(tmp_path, *args, name="circle", duration=0.3):
    log = tmp_path / "log.csv"
    rc = main(["run", name, "--quiet", "--out", str(tmp_path / "run"), "--log-out", str(log),
               "--set", f"duration={duration}", *[x for s in args for x in ("--set", s)]])
    return rc, log


def test_the_written_log_reads_back_with_the_run_and_its_provenance(tmp_path, capsys):
    rc, path = _cli(tmp_path, *NOISY)
    assert rc == 0 and f"wrote {path}" in capsys.readouterr().out
    header = next(line for line in path.read_text().splitlines() if not line.startswith("#"))
    commands = INPUTS["w_cmd"] + INPUTS["twist_cmd"]      # a voltage-driven run writes no command columns
    assert header.split(",") == [c for c in COLUMNS if not c.startswith("i") and c != "payload_mass" and c not in commands]
    log = read_log(path)
    sc, res = _run(*NOISY)                               # the same run, in this process
    np.testing.assert_array_equal(log.t, res.t)
    np.testing.assert_array_equal(log.U, res.U)
    np.testing.assert_array_equal(log.pose, res.y)       # the pose the controller saw ...
    assert not np.array_equal(log.pose, res.q)           # ... not the plant's
    m = log.metadata
    assert (m["scenario"], m["plant"], m["method"], m["seed"], m["control_period"]) == \
        ("circle", "ideal", "rstsm-hgo", 5, 0.001)
    assert m["voltage_source"] == "measured" and m["pose_convention"] == "paper" and m["status"] == "complete"
    assert m["params"]["m_1"] == sc.plant_params.m_1 and m["disturbance"]["kind"] == "sinusoidal"
    assert m["sensing"]["delay_steps"] == 2 and m["scenario_file"].endswith("circle.toml")


def test_the_logged_pose_is_the_sensor_applied_to_the_plant_pose():
    sc, res = _run(*NOISY)
    sensor = PoseSensor([sc.sensing], [sc.seed])          # the loop's sensor, fed the plant's poses again
    seen = np.array([sensor.measure(res.q[k:k + 1], k)[0] for k in range(len(res.t))])
    np.testing.assert_array_equal(res.y, seen)


@pytest.mark.parametrize("plant", ["ideal", "mujoco"])
def test_without_sensing_the_log_is_the_run(plant):
    if plant == "mujoco":
        pytest.importorskip("mujoco")
    sc, res = _run(f"plant={plant!r}".replace("'", '"'), duration=0.1)
    log = result_log(res)
    assert sc.sensing.ideal and sc.sensing.encoder_ideal
    np.testing.assert_array_equal(log.pose, res.q)
    np.testing.assert_array_equal(log.w, res.wheel_speed)  # an ideal encoder reports the plant's speed
    T = sc.control_period                                   # the angle: the trapezoid rule over each period
    np.testing.assert_allclose(np.diff(log.phi, axis=0), T / 2 * (res.wheel_speed[1:] + res.wheel_speed[:-1]),
                               rtol=0, atol=1e-12)
    assert not np.isnan(log.phi).any() and log.payload_mass is None and "events" not in log.metadata


def test_counts_per_rev_quantizes_the_angles_and_counts_give_the_speeds():
    sc, res = _run("sensing.encoder_counts_per_rev=256", 'sensing.wheel_speed_source="counts"')
    log = result_log(res)
    ideal, _ = encoder_readings(SensorSpec(), sc.control_period, res.wheel_speed, sc.seed)
    res_rad = 2 * np.pi / 256
    counts = log.phi / res_rad
    np.testing.assert_allclose(counts, np.round(counts), rtol=0, atol=1e-9)     # whole counts
    assert np.abs(log.phi - ideal).max() <= res_rad / 2 + 1e-12                  # the nearest count
    assert len(np.unique(np.round(counts[:, 0]))) > 3                            # the wheel did turn
    assert np.isnan(log.w[0]).all()                                              # no difference in row 0
    np.testing.assert_array_equal(log.w[1:], np.diff(log.phi, axis=0) / sc.control_period)


def test_wheel_speed_noise_has_the_declared_std():
    std = 0.3
    sc, res = _run(f"sensing.wheel_speed_noise_std={std}", duration=2.0)
    noise = (result_log(res).w - res.wheel_speed).ravel()       # 2001 rows x 4 wheels
    n = noise.size
    # for n normal samples the sample std's standard error is std / sqrt(2 n) and the mean's std / sqrt(n); a
    # 5-sigma bound on each fails with probability below 1e-6 for a seed drawn at random
    assert abs(noise.std() / std - 1) < 5 / np.sqrt(2 * n)
    assert abs(noise.mean()) < 5 * std / np.sqrt(n)
    # its own stream: not the pose sensor's (default_rng(seed)), and another seed gives other noise
    assert not np.allclose(noise.reshape(-1, 4)[:10] / std, np.random.default_rng(sc.seed).standard_normal((10, 4)))
    z = np.random.default_rng([sc.seed, ENCODER_STREAM]).standard_normal((len(res.t), 4))
    np.testing.assert_allclose(noise.reshape(-1, 4), std * z, rtol=0, atol=1e-12)
    _, other = encoder_readings(sc.sensing, sc.control_period, res.wheel_speed, sc.seed + 1)
    assert not np.allclose(other - res.wheel_speed, noise.reshape(-1, 4))


def test_the_encoders_change_no_number_of_the_run():
    """The loop never reads the encoders: a noisy-pose run's series are identical with them on."""
    _, a = _run(*NOISY)
    _, b = _run(*NOISY, *ENCODERS)
    for name in ("q", "y", "q_hat", "q_v_hat", "tau", "U", "wheel_speed"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert a.metrics["rms_error"] == b.metrics["rms_error"]


def test_payload_events_give_the_payload_column(tmp_path):
    rc, path = _cli(tmp_path, "events=[{kind=\"payload\", time=0.1, mass=20.0}]", "params.payload_mass=1.0")
    log = read_log(path)
    assert rc == 0 and log.metadata["events"] == [{"kind": "payload", "time": 0.1, "mass": 20.0}]
    k = int(np.searchsorted(log.t, 0.1 - 1e-12))              # the event's first step (t_k >= 0.1)
    assert (log.payload_mass[:k] == 1.0).all() and (log.payload_mass[k:] == 20.0).all()


def test_an_interrupted_run_writes_its_rows_marked(tmp_path):
    sc = load_scenario("circle", ["duration=0.5"])

    def stop(k, N):
        if k >= 200:
            raise KeyboardInterrupt
    res = simulate(sc, progress=stop)
    assert res.status == "interrupted"
    from mecanum_twin.logs.logout import write_result_log
    write_result_log(tmp_path / "log.csv", res)
    log = read_log(tmp_path / "log.csv")
    assert log.metadata["status"] == "interrupted" and "interrupted at" in log.metadata["notes"]
    assert len(log) == len(res.t) < 501
    np.testing.assert_array_equal(log.U, res.U)


@pytest.mark.parametrize("where", ["a file as its directory", "a directory"])
def test_a_bad_log_out_path_is_one_line_before_the_run(tmp_path, capsys, where):
    (tmp_path / "f").write_text("")
    bad = tmp_path / "f" / "log.csv" if where == "a file as its directory" else tmp_path
    rc = main(["run", "circle", "--quiet", "--out", str(tmp_path / "run"), "--log-out", str(bad),
               "--set", "duration=0.1"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and err.count("--log-out") == 1, err
    assert not (tmp_path / "run" / "timeseries.csv").exists()          # nothing ran


def test_a_diverged_run_writes_the_rows_a_log_holds_marked(tmp_path):
    """A diverged run's last row may hold non-finite voltages (or above 1 kV, which no log holds): the rows
    before it are written, with its status and the rows left out in the notes."""
    sc, res = _run(duration=0.1)
    res.series["U"] = res.U.copy()
    res.series["U"][-1] = np.nan
    res.series["y"] = res.y.copy()
    res.series["y"][-1] = np.inf
    res.status, res.message = "diverged", "diverged at t = 0.100 s"
    log = result_log(res)
    assert len(log) == len(res.t) - 1 and log.metadata["status"] == "diverged"
    assert "diverged at t = 0.100 s" in log.metadata["notes"] and "t = 0.1 s on are left out" in log.metadata["notes"]
    res.series["U"][1] = 2000.0
    with pytest.raises(Exception, match="1 row with voltages a log holds"):
        result_log(res)
