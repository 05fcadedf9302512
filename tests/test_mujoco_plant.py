"""The MuJoCo twin as a Plant, against the ideal model of eq. (2) and the paper's conventions."""
from __future__ import annotations

import math

import numpy as np
import pytest

from mecanum_twin.disturbances import NoDisturbance
from mecanum_twin.kinematics import rotation, world_to_robot
from mecanum_twin.params import D_matrix, E_matrix, Params
from mecanum_twin.plants import make_plant
from mecanum_twin.plants.ideal import IdealPlant
from mecanum_twin.plants.mujoco.plant import MujocoPlant

P = Params()
A = P.l_1 + P.l_2          # lever that puts yaw rates in m/s (wheel-contact speed)
AXES = {"vx": np.array([1.0, 0, 0]), "vy": np.array([0, 1.0, 0]), "wz": np.array([0, 0, 1.0])}


def steady_voltages(p: Params, v_robot) -> np.ndarray:
    """Eq. (2) at constant robot-frame velocity (C q_v = 0 for pure translation or pure rotation, tau = D q_v):
    every wheel's motor torque vanishes, so U = (motor_damping / motor_gain) E v."""
    return p.motor_damping / p.motor_gain * (E_matrix(p) @ np.asarray(v_robot, float))


class Const:
    """A constant world-frame disturbance, vectorized over time like mecanum_twin.disturbances."""

    def __init__(self, f):
        self.f = np.asarray(f, float)

    def __call__(self, t):
        t = np.asarray(t, float)
        return np.broadcast_to(self.f, t.shape + (3,)).copy()


def drive(plant, U, T, dt, theta0=1.0, **reset):
    plant.reset(np.array([0.1, -0.2, theta0]), np.zeros(3), **reset)
    out = []
    for k in range(round(T / dt)):
        plant.step(U, k * dt, dt)
        q = plant.measure()
        out.append((q, world_to_robot(q[2], plant.info().q_v), plant.chassis_height() if hasattr(plant, "chassis_height") else 0.0))
    q, v, z = (np.array(x) for x in zip(*out))
    return q, v, z


def time_constant(dt, v, ax):
    """Time to 63.2 % of the final value (mean of the last fifth), linearly interpolated between samples."""
    vf = v[-len(v) // 5:, ax].mean()
    y = np.concatenate([[0.0], v[:, ax] / vf])
    i = int(np.argmax(y >= 1 - math.exp(-1)))
    return dt * (i - 1 + (1 - math.exp(-1) - y[i - 1]) / (y[i] - y[i - 1])), vf


@pytest.fixture(scope="module")
def plant():
    return MujocoPlant(P, NoDisturbance(), integration_step=1e-3)


def test_make_plant_and_options():
    pl = make_plant("mujoco", P, NoDisturbance(), integration_step=5e-4)
    assert isinstance(pl, MujocoPlant) and pl.model.opt.timestep == 5e-4
    with pytest.raises(ValueError, match="unknown mujoco plant option"):
        make_plant("mujoco", P, NoDisturbance(), integration_step=1e-3, bogus=1)
    with pytest.raises(ValueError, match="integration_step"):
        MujocoPlant(P, NoDisturbance(), integration_step=2e-3)


def test_reset_pose_frames_and_rest(plant):
    """theta is the heading of y_c: the chassis x-axis in the world is R(theta) x_c (eq. 1); the robot rests
    on its wheels with the axles at ~r."""
    q0 = np.array([0.3, -0.2, 2.0 + 4 * math.pi])          # theta keeps its branch
    plant.reset(q0, np.zeros(3))
    np.testing.assert_allclose(plant.measure(), q0, atol=1e-12)
    R = plant.data.xmat[plant.chassis_id].reshape(3, 3)
    np.testing.assert_allclose(R[:, :2], rotation(q0[2])[:, :2], atol=1e-5)
    assert abs(plant.chassis_height() - P.r) < 1e-4
    np.testing.assert_allclose(plant.info().q_v, 0, atol=1e-12)
    before = plant.measure()
    plant.step(np.zeros(4), 0.0, 0.1)                      # settled: it stays put
    np.testing.assert_allclose(plant.measure(), before, atol=1e-6)


def test_step_holds_dt_as_physics_steps(plant):
    plant.reset(np.zeros(3), np.zeros(3))
    t0 = plant.data.time
    plant.step(np.zeros(4), 0.0, 0.005)
    assert math.isclose(plant.data.time - t0, 0.005, abs_tol=1e-12)
    with pytest.raises(ValueError, match="multiple"):
        plant.step(np.zeros(4), 0.0, 0.0015)


PHASES = {"in phase": None, "dephased": np.array([0.0, 0.17, 0.33, 0.5])}   # roller pitch is 0.63 rad


@pytest.mark.parametrize("phases", list(PHASES))
@pytest.mark.parametrize("axis", list(AXES))
def test_kinematics_through_E(plant, axis, phases):
    """Steady wheel voltages for a pure v_x, v_y or omega_z (through E) move the robot that way: cross-coupling
    under 2 % of the commanded speed (yaw rates through the lever l_1 + l_2), main axis within 3 %. Wheels in
    phase (symmetric) and with different roller phases (the asymmetric case)."""
    cmd = AXES[axis] * (0.5 if axis == "wz" else 0.15)
    _, v, _ = drive(plant, steady_voltages(P, cmd), 1.5, 0.005, wheel_angles=PHASES[phases])
    mean = v[100:].mean(0) * [1, 1, A]                     # after 0.5 s, in m/s at the wheels
    ref = cmd * [1, 1, A]
    speed = np.abs(ref).max()
    cross = np.delete(mean - ref, np.argmax(np.abs(ref)))
    assert np.all(np.abs(cross) < 0.02 * speed), cross
    assert abs(mean[np.argmax(np.abs(ref))] / speed * np.sign(ref.sum()) - 1) < 0.03


@pytest.mark.parametrize("axis", list(AXES))
def test_voltage_step_matches_ideal(axis):
    """Open-loop voltage step from rest on each axis: steady state within 3 % and time constant within 10 %
    of the ideal model (eq. 2). Small amplitude (5 mm/s, 5 mrad/s x lever): Table 1's motors give the ideal
    model ~1.8 ms time constants, so a 0.15 m/s step would need ~8 g, beyond friction (mu = 1) and tipping;
    the model's linear response is what this checks. Physics step 0.1 ms, where backward-Euler
    discretization of the stiff motor damping is under 3 % (docs/twin.md shows 1 ms)."""
    cmd = AXES[axis] * 0.005
    U = steady_voltages(P, cmd)
    dt = 1e-4
    _, v_i, _ = drive(IdealPlant(P, NoDisturbance(), integration_step=dt), U, 0.02, dt)
    _, v_m, _ = drive(MujocoPlant(P, NoDisturbance(), integration_step=dt), U, 0.02, dt)
    ax = int(np.argmax(cmd))
    tau_i, ss_i = time_constant(dt, v_i, ax)
    tau_m, ss_m = time_constant(dt, v_m, ax)
    assert abs(ss_m / ss_i - 1) < 0.03
    assert abs(tau_m / tau_i - 1) < 0.10, (tau_m, tau_i)


def test_payload_changes_dynamics_like_the_ideal():
    """set_payload(50): the time constant grows with M (eq. 3's M_C); the twin follows the ideal."""
    cmd = np.array([0.005, 0, 0])
    U = steady_voltages(P, cmd)
    dt = 1e-4
    taus = []
    for cls in (IdealPlant, MujocoPlant):
        pl = cls(P, NoDisturbance(), integration_step=dt)
        pl.reset(np.zeros(3), np.zeros(3))
        pl.set_payload(50.0)
        if cls is MujocoPlant:
            pl.reset(np.zeros(3), np.zeros(3))               # settle with the payload on
            assert pl.chassis_height() < P.r
        v = []
        for k in range(600):
            pl.step(U, k * dt, dt)
            v.append(world_to_robot(pl.measure()[2], pl.info().q_v))
        taus.append(time_constant(dt, np.array(v), 0)[0])
    assert taus[0] > 4 * 1.8e-3                               # the payload does slow the ideal model
    assert abs(taus[1] / taus[0] - 1) < 0.10, taus


@pytest.mark.parametrize("axis", ["vx", "vy"])
def test_vertical_ripple_under_half_a_millimetre(plant, axis):
    _, _, z = drive(plant, steady_voltages(P, AXES[axis] * 0.15), 1.5, 0.005)
    assert np.ptp(z[40:]) < 5e-4


def test_disturbance_is_world_frame_force_and_torque(plant):
    """A constant delta with the motors shorted (U = 0) gives the ideal model's steady velocity D^-1 delta
    (D of eq. 3 is isotropic in x, y, so this holds in the world frame at any heading)."""
    delta = np.array([8.0, -5.0, 1.0])
    pl = MujocoPlant(P, Const(delta), integration_step=1e-3)
    pl.reset(np.array([0.0, 0.0, 0.7]), np.zeros(3))
    for k in range(30):
        pl.step(np.zeros(4), k * 0.005, 0.005)
    np.testing.assert_allclose(pl.info().q_v, np.linalg.solve(D_matrix(P), delta), rtol=0.03)


def test_theta_is_unwrapped_over_turns(plant):
    w = 4.0
    q, v, _ = drive(plant, steady_voltages(P, [0, 0, w]), 2.5, 0.005, theta0=3.0)
    assert np.all(np.abs(np.diff(q[:, 2])) < 0.1)
    assert q[-1, 2] - 3.0 > 2 * math.pi + 3
    assert abs((q[-1, 2] - q[100, 2]) / (w * 2.0) - 1) < 0.03


def test_info_wheel_speeds_and_slip(plant):
    """Cruising in x: wheel speeds follow E R^-1 qdot and the contacts roll (median slip << speed)."""
    plant.reset(np.zeros(3), np.zeros(3))
    slips, err = [], []
    for k in range(200):
        plant.step(steady_voltages(P, [0.15, 0, 0]), k * 0.005, 0.005)
        inf = plant.info()
        if k > 50:
            slips.append(inf.slip)
            err.append(inf.wheel_speed - E_matrix(P) @ world_to_robot(plant.measure()[2], inf.q_v))
    assert np.nanmedian(slips) < 1e-3 * 0.15
    assert np.abs(err).max() < 0.02 * 0.15 / P.r
    assert plant.info().slip.shape == (4,)


def test_view_without_display_is_a_clear_error(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(RuntimeError, match="no display"):
        MujocoPlant(P, NoDisturbance(), view=True)


def test_time_varying_disturbance_sees_physics_step_times():
    """delta(t) is applied at every physics step's own time, whatever the control period: a 4 ms square wave
    gives the same trajectory stepped at 1 ms or 5 ms, and differs from delta sampled once per 5 ms."""
    def square(t):
        t = np.asarray(t, float)
        s = np.where((t // 0.004) % 2 == 0, 20.0, -20.0)
        return np.stack([s, 0.5 * s, 0.1 * s], -1)

    runs = []
    for dt in (1e-3, 5e-3):
        pl = MujocoPlant(P, square, integration_step=1e-3)
        pl.reset(np.array([0.0, 0.0, 0.4]), np.zeros(3))
        for k in range(round(0.1 / dt)):
            pl.step(np.zeros(4), k * dt, dt)
        runs.append(np.concatenate([pl.measure(), pl.info().q_v]))
    np.testing.assert_allclose(runs[0], runs[1], rtol=0, atol=1e-12)
    held = MujocoPlant(P, lambda t: square(np.floor(np.asarray(t) / 5e-3 + 1e-9) * 5e-3), integration_step=1e-3)
    held.reset(np.array([0.0, 0.0, 0.4]), np.zeros(3))
    for k in range(20):
        held.step(np.zeros(4), k * 5e-3, 5e-3)
    assert np.abs(np.concatenate([held.measure(), held.info().q_v]) - runs[1]).max() > 1e-6
