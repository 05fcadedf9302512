"""The speed drive: the motor drivers' law at chosen inputs (PI, feed-forward, supply limit, conditional
integration, encoder), the PI design behind the defaults, the kinematic law, the setpoint map, the refusals, and
speed-driven closed loops (batched = alone, Python loop = compiled, the circle tracked on both plants)."""
import math
import os

import numpy as np
import pytest

from mecanum_twin.blocks import driver_kernels as dk
from mecanum_twin.blocks.controllers import Kinematic
from mecanum_twin.blocks.drivers import Driver, pi_design, wheel_motor_model
from mecanum_twin.blocks.observers import Estimate
from mecanum_twin.model.kinematics import rotation
from mecanum_twin.model.params import E_matrix, M_matrix, Params
from mecanum_twin.model.references import RefSample
from mecanum_twin.plants.driven import driver_voltages
from mecanum_twin.plants.ideal import IdealPlant
from mecanum_twin.sim.scenario import ScenarioError, build_scenario, load_scenario
from mecanum_twin.sim.simulate import simulate, simulate_batch

SPEED = ['method="kinematic"', 'drive.kind="speed"']


class Wheels:
    """A plant stand-in that reports given wheel angles and speeds to the driver."""

    def __init__(self, B=1):
        self.phi, self.w = np.zeros((B, 4)), np.zeros((B, 4))

    def read_wheels(self, dargs, t):
        dargs.phi[...] = self.phi
        dargs.w[...] = self.w
        dargs.t_last[0] = t


def _driver(U_max=None, **fields):
    p = Params(drive_kp=2.0, drive_ki=100.0, drive_kff=10.0, drive_period=1e-3, **fields)
    d = Driver(p, None if U_max is None else [U_max])
    wh = Wheels()
    d.reset(wh)
    return d, wh


def test_pi_with_feed_forward_and_its_integral():
    d, wh = _driver()
    ws = np.array([[1.0, -2.0, 0.5, 3.0]])
    wh.w[:] = [0.5, -1.0, 0.0, 2.0]
    e = ws - wh.w
    U1 = d.tick(wh, 0.0, ws)
    np.testing.assert_allclose(U1, 10.0 * ws + 2.0 * e, rtol=1e-15)          # I = 0 at the first tick
    U2 = d.tick(wh, 1e-3, ws)
    np.testing.assert_allclose(U2, 10.0 * ws + 2.0 * e + 100.0 * e * 1e-3, rtol=1e-15)
    np.testing.assert_array_equal(d.args.w_meas, wh.w)                      # drive_counts = 0: the true speed


def test_per_wheel_factors():
    d, wh = _driver(drive_kp_scale=(1.0, 2.0, 1.0, 1.0), drive_kff_scale=(1.0, 1.0, 0.5, 1.0))
    ws = np.ones((1, 4))
    U = d.tick(wh, 0.0, ws)                                                  # wheels at rest: e = 1
    np.testing.assert_allclose(U, [[12.0, 14.0, 7.0, 12.0]], rtol=1e-15)


def test_supply_limit_and_conditional_integration():
    d, wh = _driver(U_max=5.0)
    ws = np.array([[3.0, 1.0, 0.1, -3.0]])
    wh.w[:] = [2.0, 3.0, 0.0, -2.0]
    U = d.tick(wh, 0.0, ws)
    # unclipped: 30 + 2 = 32, 10 - 4 = 6, 1 + 0.2 = 1.2, -32
    np.testing.assert_array_equal(U, [[5.0, 5.0, 1.2, -5.0]])
    # wheels 1 and 4 clipped with the error pushing further: integral held; wheel 2 clipped but its error
    # (-2) pulls back: integrated; wheel 3 not clipped: integrated
    np.testing.assert_allclose(d.args.integral, [[0.0, -2e-3, 0.1e-3, 0.0]], rtol=1e-15)
    assert dk.conditional_integration(1.0, 2.0, 6.0, 5.0, 0.1) == 1.0
    assert dk.conditional_integration(1.0, -2.0, 6.0, 5.0, 0.1) == pytest.approx(0.8)
    assert dk.conditional_integration(1.0, 2.0, 4.0, 4.0, 0.1) == pytest.approx(1.2)


def test_encoder_speed_is_the_count_difference_over_the_period():
    d, wh = _driver(drive_counts=100.0)
    step = 2 * math.pi / 100
    wh.phi[:] = [0.5, -0.5, 3 * step - 1e-12, 10.0]
    wh.w[:] = 99.0                                                           # not read with an encoder
    d.tick(wh, 1e-3, np.zeros((1, 4)))
    counts = np.floor(np.array([0.5, -0.5, 3 * step - 1e-12, 10.0]) / step)   # from 0 at the reset
    np.testing.assert_allclose(d.args.w_meas[0], counts * step / 1e-3, rtol=1e-14)
    assert list(counts[:3]) == [7.0, -8.0, 2.0]
    wh.phi[:] += step                                                        # one more count on each wheel
    d.tick(wh, 2e-3, np.zeros((1, 4)))
    np.testing.assert_allclose(d.args.w_meas[0], step / 1e-3, rtol=1e-9)


def test_defaults_are_the_pi_design_for_100_rad_s():
    p = Params()
    J, b, dmp = wheel_motor_model(p)
    assert J == pytest.approx(M_matrix(p)[0, 0] * p.r**2 / 4) and b == p.r_e * p.k_a / p.R_a
    assert dmp == pytest.approx(p.r_e**2 * (p.k_a * p.k_b / p.R_a + p.k_v))
    design = pi_design(p, 100.0)
    for name, v in design.items():
        assert getattr(p, name) == pytest.approx(v, rel=5e-3), name     # the defaults: 3 digits of the design
    assert design["drive_ki"] / design["drive_kp"] == pytest.approx(dmp / J)   # the zero cancels the motor pole


def test_the_speed_loop_is_first_order_at_its_bandwidth():
    """Without feed-forward, the designed PI makes each wheel's speed loop first order with time constant
    1/bandwidth (10 ms): 1 - 1/e of a step at 10 ms, 1 - 1/e^2 at 20 ms, on the ideal plant driven along x
    (where the wheel model is eq. (2)'s exactly), to the 1 ms hold's lag."""
    p = Params(drive_kff=0.0)
    plant = IdealPlant(p, lambda t: np.zeros(np.shape(t) + (3,)), max_step=1e-3)
    plant.reset(np.array([[0.0, 0.0, math.pi / 2]]), np.zeros((1, 3)))
    d = Driver(p)
    d.reset(plant)
    w_set = np.full((1, 4), 10.0)
    speeds = []
    for k in range(20):
        U = driver_voltages(plant, d, w_set, k * 1e-3, 1e-3)
        assert U.shape == (1, 1, 4)
        plant.read_wheels(d.args, (k + 1) * 1e-3)
        speeds.append(d.args.w[0].copy())
    speeds = np.array(speeds) / 10.0
    assert np.ptp(speeds, axis=1).max() < 1e-12                         # the four wheels alike
    assert abs(speeds[9, 0] - (1 - math.exp(-1))) < 0.03
    assert abs(speeds[19, 0] - (1 - math.exp(-2))) < 0.03


def test_kinematic_law_at_chosen_inputs():
    ps = [Params(kin_k=(1.0, 2.0, 3.0)), Params(kin_k=(0.5, 0.5, 0.5))]
    ctrl = Kinematic(ps)
    y = np.array([[0.1, -0.2, 0.7], [1.0, 2.0, -2.0]])
    ref = RefSample(np.array([[0.2, -0.1, 0.6], [1.1, 2.2, -1.5]]), np.array([[0.3, 0.1, -0.2], [0.0, -0.4, 0.1]]),
                    np.zeros((2, 3)))
    est = Estimate(q=y, q_v=np.full((2, 3), 99.0))                        # no velocity is read
    twist = ctrl.compute(y, est, ref, 1e-3)
    for b, p in enumerate(ps):
        v = ref.q_v[b] + np.array(p.kin_k) * (ref.q[b] - y[b])
        np.testing.assert_allclose(twist[b], np.linalg.solve(rotation(y[b, 2]), v), rtol=1e-14, atol=1e-15)
    alone = Kinematic(ps[1]).compute(y[1:], Estimate(q=y[1:], q_v=est.q_v[1:]), RefSample(ref.q[1:], ref.q_v[1:],
                                                                                           ref.q_a[1:]), 1e-3)
    np.testing.assert_array_equal(alone, twist[1:])


def test_refusals_name_the_key():
    with pytest.raises(ScenarioError, match=r"drive\.kind.*kinematic"):
        load_scenario("circle", ['method="kinematic"'])
    with pytest.raises(ScenarioError, match=r"drive\.kind.*rstsm"):
        load_scenario("circle", ['drive.kind="speed"'])
    with pytest.raises(ScenarioError, match=r"params\.drive_period.*does not divide"):
        load_scenario("circle", SPEED + ["params.drive_period=0.0003"])
    with pytest.raises(ScenarioError, match=r"params\.drive_period.*physics step"):
        load_scenario("circle", SPEED + ['plant="mujoco"', "control_period=0.002", "integration_step=0.001",
                                         "params.drive_period=0.0005"])
    with pytest.raises(ScenarioError, match=r"drive\.kind"):
        load_scenario("circle", ['drive.kind="torque"'])


def test_cli_refuses_in_one_line(capsys):
    from mecanum_twin.cli.main import main

    assert main(["run", "circle", "--method", "kinematic", "--set", "duration=0.01"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "drive.kind" in err and "Traceback" not in err


def _speed(extra=(), **kw):
    return load_scenario("circle", SPEED + list(extra), **kw)


def test_speed_run_logs_commands_and_batched_is_alone():
    a = _speed(["duration=0.3", "params.kin_k=[3.0, 4.0, 5.0]", "supply.U_max=60.0"])
    b = _speed(["duration=0.3", "params.drive_kp=1.0", "params.drive_counts=2048", "seed=3",
                "sensing.noise_std=[0.001, 0.001, 0.002]"])
    both = simulate_batch([a, b])
    for alone, batched in zip((simulate(a), simulate(b)), both):
        for name, arr in alone.series.items():
            if not isinstance(arr, dict):
                np.testing.assert_array_equal(arr, batched.series[name], err_msg=name)
    r = both[0]
    assert r.w_cmd.shape == (len(r.t), 4) and r.twist_cmd.shape == (len(r.t), 3)
    np.testing.assert_allclose(r.w_cmd, r.twist_cmd @ E_matrix(a.params).T, rtol=1e-12, atol=1e-12)   # eq. (4)
    assert np.abs(r.U).max() <= 60.0 and np.abs(r.U).max() == 60.0         # the drivers' supply limit acts
    assert simulate(load_scenario("circle", ["duration=0.01"])).w_cmd is None   # a voltage run has none


@pytest.mark.parametrize("plant", ["ideal", "mujoco"])
def test_python_loop_is_the_compiled_loop(plant, monkeypatch):
    over = ["duration=0.2", "control_period=0.002", "params.drive_counts=4096", "supply.U_max=100.0",
            f'plant="{plant}"', "params.drive_period=" + ("0.0005" if plant == "ideal" else "0.001"),
            'events=[{kind="payload", time=0.1, mass=5.0}]']
    sc = _speed(over)
    fast = simulate(sc)
    monkeypatch.setenv("MECANUM_TWIN_COMPILED", "0")
    slow = simulate(sc)
    for name, arr in fast.series.items():
        if isinstance(arr, dict):
            continue
        np.testing.assert_array_equal(arr, slow.series[name], err_msg=name)
    assert fast.metrics == {**slow.metrics, "wall_time_s": fast.metrics["wall_time_s"],
                            "realtime_factor": fast.metrics["realtime_factor"]}


@pytest.mark.parametrize("plant, duration, period", [("ideal", 20.0, 0.001), ("ideal", 20.0, 0.01),
                                                     ("mujoco", 8.0, 0.001)])
def test_a_speed_driven_robot_tracks_the_circle(plant, duration, period):
    """Kinematic + drivers on the circle under the disturbance (26), the loop and the drivers at ``period``:
    once the initial offset (5 cm, 0.05 rad) has decayed (K = 5/s: 0.2 s), the pose stays within 1 mm and
    5 mrad of the reference."""
    r = simulate(_speed([f"duration={duration}", f'plant="{plant}"', f"control_period={period}",
                         f"params.drive_period={period}"]))
    assert r.complete
    late = np.abs(r.error[r.t > duration / 2])
    assert late[:, :2].max() < 1e-3 and late[:, 2].max() < 5e-3
    assert np.abs(r.error[0]).max() > 0.04                                  # it did start off the path


def test_log_out_of_a_speed_run_carries_its_commands(tmp_path):
    from mecanum_twin.io.logfile import read_log
    from mecanum_twin.logs.logout import write_result_log

    r = simulate(_speed(["duration=0.05"]))
    write_result_log(tmp_path / "log.csv", r)
    log = read_log(tmp_path / "log.csv")
    assert log.U is None and log.inputs == "wheel_speed" and log.input_kinds == ("wheel_speed", "twist")
    np.testing.assert_array_equal(log.w_cmd, r.w_cmd)
    np.testing.assert_array_equal(log.twist_cmd, r.twist_cmd)
    header = (tmp_path / "log.csv").read_text().splitlines()
    assert any(line.startswith("t,") and "w_cmd1" in line and "vx_cmd" in line and "U1" not in line
               for line in header)


def test_tune_changes_the_kinematic_gains_and_the_drivers(tmp_path):
    """A tiny tune of the kinematic method: its kin_k and the drivers' drive_kp are tunable (and only for it),
    and its runs get a speed drive."""
    from mecanum_twin.cli.main import main
    from mecanum_twin.studies.tune.spec import TuneError, load_tune, method_gains, run_overrides

    assert method_gains("kinematic") == ("kin_k", "drive_kp", "drive_ki", "drive_kff")
    (tmp_path / "short.toml").write_text('duration = 0.3\n[initial]\noffset = [0.02, 0.0, 0.0]\n')
    tune = tmp_path / "t.toml"
    tune.write_text('method = "kinematic"\nscenarios = ["short.toml"]\nbudget = 5\n[search]\npopulation = 5\n'
                    '[[parameters]]\nname = "kin_k"\naxes = "shared"\nbounds = [1.0, 20.0]\n'
                    '[[parameters]]\nname = "drive_kp"\nbounds = [0.5, 5.0]\n'
                    '[validation]\nheld_out = []\ntwin_duration = 0.2\n')
    spec = load_tune(tune)
    assert run_overrides(spec, spec.scenarios[0], "ideal")["drive.kind"] == "speed"
    assert main(["tune", str(tune), "--out", str(tmp_path / "o"), "--quiet", "--no-figures", "--jobs", "1"]) == 0
    assert (tmp_path / "o" / "history.csv").read_text().splitlines()[0].count("drive_kp") == 1
    bad = tmp_path / "bad.toml"
    bad.write_text(tune.read_text().replace('method = "kinematic"', 'method = "pid"'))
    with pytest.raises(TuneError, match="'kin_k' is not used by method 'pid'"):
        load_tune(bad)


def test_compare_runs_kinematic_on_a_speed_drive_beside_a_torque_method(tmp_path, capsys):
    from mecanum_twin.cli.main import main

    out = tmp_path / "cmp"
    assert main(["compare", "circle", "--methods", "rstsm-hgo,kinematic", "--set", "duration=0.05", "--jobs", "1",
                 "--quiet", "--out", str(out)]) == 0
    assert (out / "kinematic-ideal" / "metrics.json").is_file() and (out / "rstsm-hgo-ideal").is_dir()
    header = (out / "kinematic-ideal" / "timeseries.csv").read_text().splitlines()[0]
    assert "w_cmd1" in header and "vx_cmd" in header
    assert "w_cmd1" not in (out / "rstsm-hgo-ideal" / "timeseries.csv").read_text().splitlines()[0]


def test_a_controller_of_the_other_drive_is_refused_by_the_loop():
    sc = load_scenario("circle", ["duration=0.01"])
    with pytest.raises(ValueError, match="drive"):
        simulate(sc, controller=Kinematic(sc.params))


def test_a_sweep_runs_kinematic_on_a_speed_drive_and_its_driver_periods(tmp_path):
    from mecanum_twin.cli.main import main

    f = tmp_path / "s.toml"
    f.write_text('base = "circle"\nmethods = ["rstsm-hgo", "kinematic"]\n[set]\nduration = 0.05\n'
                 '[grid]\n"params.drive_period" = [0.001, 0.0005]\n')
    assert main(["sweep", str(f), "--out", str(tmp_path / "o"), "--quiet", "--jobs", "1"]) == 0
    rows = (tmp_path / "o" / "runs.csv").read_text().splitlines()
    assert sum("kinematic" in r for r in rows) == 2 and sum("rstsm-hgo" in r for r in rows) == 2


def test_setpoints_replayed_through_the_drivers_give_the_closed_loops_motion():
    """A speed-driven run's logged setpoints, played open loop through the drivers from its initial state (a
    rollout of :class:`~mecanum_twin.sim.rollout.DrivenSetpoints`, one tick per grid step; and steps of two
    ticks), give its motion: the drivers' voltages depend only on the setpoints and the plant's state."""
    from mecanum_twin.sim.rollout import DrivenSetpoints, rollout
    from mecanum_twin.sim.simulate import build_blocks

    sc = _speed(["duration=0.2", "control_period=0.002", "params.drive_period=0.002", "params.drive_counts=1024"])
    r = simulate(sc)
    plant = build_blocks(sc)[0]
    n = len(r.t)
    inputs = DrivenSetpoints(np.ascontiguousarray(r.w_cmd[:, None]), Driver(plant.params))
    ro = rollout(plant, sc.q0[None], sc.q_v0[None], np.arange(n), sc.control_period, inputs)
    np.testing.assert_array_equal(ro.pose[:, 0], r.q)
    # coarser steps: each of two driver periods, the ticks inside: near the same path
    half = DrivenSetpoints(np.ascontiguousarray(r.w_cmd[:, None]),
                           Driver([p.replace(drive_period=0.001) for p in plant.params]))
    ro2 = rollout(plant, sc.q0[None], sc.q_v0[None], np.arange(n), sc.control_period, half)
    assert np.abs(ro2.pose[-1, 0] - r.q[-1]).max() < 1e-3