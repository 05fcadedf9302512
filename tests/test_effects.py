"""The effects a real robot has and the paper leaves out (docs/twin.md, "Effects"): each one's default is the
paper's model (bit for bit), and a short open-loop run shows each effect on each plant that carries it."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from mecanum_twin.model.disturbances import NoDisturbance
from mecanum_twin.model.kinematics import world_to_robot
from mecanum_twin.model.params import DRIVE_FIELDS, EFFECT_FIELDS, PARAM_OPTIONS, E_matrix, Params, params_dict
from mecanum_twin.plants.ideal import IdealPlant
from mecanum_twin.sim.scenario import ScenarioError, load_scenario

P = Params()
START = [0.0, 0.0, math.pi / 2]       # the twin's reference pose (where `lifted` welds the chassis)
F_C = 0.2                             # [N m] at the wheel axle


def U_for(p: Params, v_robot) -> np.ndarray:
    """The voltages that hold robot-frame velocity ``v_robot`` steady on eq. (2) (pure translation / rotation)."""
    return p.motor_damping / p.motor_gain * (np.asarray(v_robot, float) @ E_matrix(p).T)


def dead_band(p: Params) -> float:
    """The voltage below which dry friction ``F_c`` holds a wheel: ``R_a F_c / (k_a r_e)`` [V]."""
    return p.R_a * p.F_c / (p.k_a * p.r_e)


def run(pl, U, steps, dt=0.01, q0=START):
    """Open loop from rest; (pose, robot-frame velocity) at the end, (B, 3) each."""
    pl.reset(q0, [0.0, 0.0, 0.0])
    U = np.broadcast_to(np.asarray(U, float), (pl.batch_size, 4))
    for k in range(steps):
        pl.step(U, k * dt, dt)
    q = pl.measure()
    return q, world_to_robot(q[:, 2], pl.info().q_v)


# ------------------------------------------------------------------ declarations and the defaults
def test_fields_are_declared_with_units_and_default_to_the_paper():
    assert set(EFFECT_FIELDS) <= set(PARAM_OPTIONS)
    for name in ("F_c", "roller_damping", "motor_delay"):
        assert PARAM_OPTIONS[name].default == 0.0 and PARAM_OPTIONS[name].unit
    assert PARAM_OPTIONS["floor_friction"].default == 1.0
    for name in ("R_a_scale", "k_a_scale", "k_b_scale", "k_v_scale"):
        assert PARAM_OPTIONS[name].n == 4 and PARAM_OPTIONS[name].default == (1.0,) * 4
    assert not P.per_wheel and Params(k_b_scale=(1, 1, 1.01, 1)).per_wheel
    # the summary of a default run names none of them (metrics.json as before the effects existed)
    # (the speed drive's fields, at their defaults, are left out as well: a voltage run's summary is unchanged)
    assert set(params_dict(P)) == {f.name for f in dataclasses.fields(P)} - set(EFFECT_FIELDS) - set(DRIVE_FIELDS)
    assert params_dict(P.replace(F_c=0.1))["F_c"] == 0.1


def test_scenario_validates_them():
    sc = load_scenario("circle", ["plant_params.F_c=0.1", "plant_params.k_a_scale=[1, 1.02, 0.98, 1]",
                                  "plant_params.motor_delay=0.002", "plant_options.mujoco.actuator='dcmotor'"])
    assert sc.plant_params.k_a_scale == (1.0, 1.02, 0.98, 1.0) and sc.params.F_c == 0.0
    for bad, msg in (("plant_params.R_a_scale=[1, 1, 1]", "list of 4 numbers"), ("plant_params.F_c=-1", ">= 0"),
                     ("plant_params.floor_friction=0", "> 0"), ("plant_options.mujoco.actuator='x'", "general")):
        with pytest.raises(ScenarioError, match=msg):
            load_scenario("circle", [bad])


def test_ideal_plant_unchanged_beside_runs_with_effects():
    """A default run's numbers do not depend on effect runs in its batch (the effect path adds exact zeros)."""
    U = U_for(P, [0.3, 0.1, 0.5])
    alone, _ = run(IdealPlant(P, NoDisturbance()), U, 50)
    mixed, _ = run(IdealPlant([P, P.replace(F_c=F_C, k_a_scale=(1.03, 1, 0.97, 1), motor_delay=0.02)],
                              NoDisturbance()), U, 50)
    assert np.array_equal(alone[0], mixed[0])


# ------------------------------------------------------------------ 1. dry friction: the dead band
def test_dry_friction_dead_band_ideal():
    p = P.replace(F_c=F_C)
    u0 = dead_band(p)
    patterns = np.array([[1, 1, 1, 1], [-1, 1, -1, 1], [-1, 1, 1, -1], [1, 0, 0, 0]], float)
    pl = IdealPlant([p] * 8, NoDisturbance())
    U = np.concatenate([0.95 * u0 * patterns, 1.2 * u0 * patterns])
    q, v = run(pl, U, 100)
    assert np.all(np.abs(v[:4]) < 1e-12) and np.all(np.abs(q[:4] - START) < 1e-12)   # below: at rest
    assert np.all(np.abs(v[4:]).max(axis=1) > 1e-4)                                  # above: it moves
    # moving, the friction is F_c against each wheel: at 3 u0 the steady speed is 2/3 of the frictionless one
    q, v = run(IdealPlant([p, P], NoDisturbance()), 3 * u0, 100)
    assert v[0, 0] == pytest.approx(2 / 3 * v[1, 0], rel=1e-9)


def test_dry_friction_dead_band_twin_lifted():
    pytest.importorskip("mujoco")
    from mecanum_twin.plants.mujoco.plant import MujocoPlant

    p = P.replace(F_c=F_C)
    u0 = dead_band(p)
    pl = MujocoPlant([p] * 4, NoDisturbance(), lifted=True)
    assert pl.model.dof_frictionloss[pl._wheel_dof].tolist() == [F_C] * 4
    U = np.array([[0.9], [-0.9], [1.1], [2.0]]) * u0 * np.ones(4)
    pl.reset(START, [0, 0, 0])
    phi0 = pl._qpos[:, pl._wheel_qpos].copy()
    for k in range(100):
        pl.step(U, k * 0.01, 0.01)
    turned = np.abs(pl._qpos[:, pl._wheel_qpos] - phi0)
    w = np.abs(pl.info().wheel_speed)
    free = (2.0 * u0 * p.motor_gain - F_C) / p.motor_damping     # the wheel's speed at 2 u0 with friction
    assert np.all(turned[:2] < 1e-3 * turned[3])                  # below the dead band the wheels hold
    assert w[2] == pytest.approx(0.1 * free, rel=0.02)              # 1.1 u0: (1.1 - 1) / (2 - 1) of it
    assert w[3] == pytest.approx(free, rel=0.02)
    assert np.all(np.abs(pl.measure() - START) < 1e-6)            # the stand holds the chassis


# ------------------------------------------------------------------ 2., 3. rollers' bearings and the floor
def test_roller_damping_and_floor_friction_twin():
    pytest.importorskip("mujoco")
    from mecanum_twin.plants.mujoco.plant import MujocoPlant

    pl = MujocoPlant([P, P.replace(roller_damping=0.01), P.replace(floor_friction=0.05)], NoDisturbance())
    _, side = run(pl, U_for(P, [0.0, 0.3, 0.0]), 50)
    _, ahead = run(pl, U_for(P, [0.3, 0.0, 0.0]), 50)
    # strafing turns the rollers: their bearings' friction slows it; driving straight does not turn them
    assert side[1, 1] < 0.97 * side[0, 1]
    assert ahead[1, 0] == pytest.approx(ahead[0, 0], rel=1e-4)
    # a slippery floor caps the acceleration at mu g: 0.05 s of a hard start
    _, v = run(pl, U_for(P, [3.0, 0.0, 0.0]), 5)
    assert v[0, 0] > 0.5 and 0.5 * 0.05 * 9.81 * 0.05 < v[2, 0] < 1.1 * 0.05 * 9.81 * 0.05


# ------------------------------------------------------------------ 4. per-wheel motors
def test_per_wheel_factors_ideal():
    # all four alike: the per-wheel path gives the scalar model (k_a x 1.1 on every wheel = k_a' = 1.1 k_a)
    U = U_for(P, [0.2, 0.1, 0.3])
    q1, v1 = run(IdealPlant(P.replace(k_a_scale=(1.1,) * 4, R_a_scale=(0.95,) * 4), NoDisturbance()), U, 50)
    q2, v2 = run(IdealPlant(P.replace(k_a=1.1 * P.k_a, R_a=0.95 * P.R_a), NoDisturbance()), U, 50)
    np.testing.assert_allclose(v1, v2, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(q1, q2, rtol=1e-9, atol=1e-12)


def test_per_wheel_factors_ideal_against_solve_ivp():
    """The per-wheel ideal plant (diagonal of D exact, its off-diagonal rest and the friction with the forcing)
    against eq. (2) with the full D = r_e^2 E^T diag(d_i) E, Coulomb friction while moving, by DOP853."""
    from scipy.integrate import solve_ivp

    from mecanum_twin.model.kinematics import robot_to_world
    from mecanum_twin.model.params import M_matrix, ModelCoeffs

    q = P.replace(k_a_scale=(1.06, 0.95, 1.0, 0.97), R_a_scale=(1.0, 1.04, 0.98, 1.0), k_v_scale=(1, 2, 1, 0.5),
                  F_c=0.05)
    U = U_for(P, [0.3, 0.2, 0.6])            # every wheel well above its dead band all along
    g, d = q.wheel_motor()
    E = E_matrix(q)
    D = q.r_e**2 * (E.T * d) @ E
    m = np.diag(M_matrix(q))
    model = ModelCoeffs.of(q)

    def rhs(t, x):
        th, v = x[2], x[3:]
        vr = np.asarray(world_to_robot(th, v[None])[0])
        w = E @ vr
        f = E.T @ (q.r_e * g * U - q.F_c * np.sign(w)) - D @ vr
        return np.concatenate([v, (robot_to_world(th, f[None])[0] - model.coriolis_force(v[None])[0]) / m])

    T = 0.5
    ref = solve_ivp(rhs, (0, T), np.array([*START, 0.0, 0.0, 0.0]), method="DOP853", rtol=1e-11, atol=1e-13,
                    first_step=1e-5)
    # start moving (the friction's sign is set) before comparing: from 0.02 s on
    pl = IdealPlant(q, NoDisturbance(), max_step=1e-3)
    pl.reset(START, [0, 0, 0])
    for k in range(50):
        pl.step(U[None], k * 0.01, 0.01)
    x_ref = ref.y[:, -1]
    np.testing.assert_allclose(pl.measure()[0], x_ref[:3], atol=2e-5)
    np.testing.assert_allclose(pl.info().q_v[0], x_ref[3:], atol=2e-5)


def test_per_wheel_factors_both_plants():
    """A weaker wheel 2 and a stronger wheel 1 on a straight run: the robot turns and drifts, alike on both."""
    pytest.importorskip("mujoco")
    from mecanum_twin.plants.mujoco.model import build_scene_spec
    from mecanum_twin.plants.mujoco.plant import MujocoPlant

    ones = P.replace(R_a_scale=(1.0,) * 4, k_v_scale=(1.0,) * 4)
    assert build_scene_spec(ones).to_xml() == build_scene_spec(P).to_xml()
    q = P.replace(k_a_scale=(1.05, 0.95, 1.0, 1.0), R_a_scale=(1.0, 1.02, 0.98, 1.0), k_b_scale=(1, 1, 1.03, 1))
    U = U_for(P, [0.3, 0.0, 0.0])
    _, v_i = run(IdealPlant([P, q], NoDisturbance()), U, 100)
    pl = MujocoPlant([P, q], NoDisturbance())
    gain = pl.models[1].actuator_gainprm[:, 0]
    assert gain.tolist() == pytest.approx((P.k_a * np.array(q.k_a_scale) / (P.R_a * np.array(q.R_a_scale))).tolist())
    _, v_t = run(pl, U, 100)
    assert abs(v_i[0, 2]) < 1e-12 and abs(v_i[1, 2]) > 1e-3 and abs(v_i[1, 1]) > 1e-4
    np.testing.assert_allclose(v_t[1, 1:], v_i[1, 1:], rtol=0.1)      # the drift and the turn: twin ~ ideal


# ------------------------------------------------------------------ 5. delay
def test_motor_delay_both_plants():
    d = 0.02
    U = U_for(P, [0.3, 0.0, 0.0])
    pls = [IdealPlant([P, P.replace(motor_delay=d)], NoDisturbance())]
    try:
        from mecanum_twin.plants.mujoco.plant import MujocoPlant

        pls.append(MujocoPlant([P, P.replace(motor_delay=d)], NoDisturbance()))
        assert pls[1].models[1].actuator_delay.tolist() == [d] * 4 and pls[1].models[0].actuator_delay.max() == 0
    except ImportError:
        pass
    for pl in pls:
        pl.reset(START, [0, 0, 0])
        v = []
        for k in range(8):
            pl.step(np.tile(U, (2, 1)), k * 0.01, 0.01)
            v.append(world_to_robot(pl.measure()[:, 2], pl.info().q_v)[:, 0])
        v = np.array(v)
        tol = 0.0 if isinstance(pl, IdealPlant) else 1e-4   # the twin's contacts creep by ~1e-7 m/s at rest
        assert np.all(np.abs(v[:2, 1]) <= tol) and v[2, 1] > 0.03   # nothing for two periods, then it goes
        np.testing.assert_allclose(v[2:, 1], v[:-2, 0], rtol=0, atol=tol)   # the same response, 20 ms late


# ------------------------------------------------------------------ 6. MuJoCo's <dcmotor>
def test_dcmotor_option():
    pytest.importorskip("mujoco")
    from mecanum_twin.plants.mujoco.plant import MujocoPlant

    import mujoco

    pl = MujocoPlant(P, NoDisturbance(), actuator="dcmotor", lifted=True)
    assert set(pl.model.actuator_gaintype.tolist()) == {int(mujoco.mjtGain.mjGAIN_DCMOTOR)}
    assert pl.model.actuator_gainprm[0, 1] == pytest.approx(math.sqrt(P.k_a * P.k_b))
    # with k_a = k_b the one constant is exact: the lifted wheel's steady speed is the general actuator's
    p = P.replace(k_b=P.k_a)
    U = np.full(4, 6.0)
    w = []
    for act in ("general", "dcmotor"):
        pl = MujocoPlant(p, NoDisturbance(), actuator=act, lifted=True)
        run(pl, U, 20)
        w.append(pl.info().wheel_speed[0])
    np.testing.assert_allclose(w[1], w[0], rtol=1e-3)
    assert w[0][0] == pytest.approx(6.0 * p.motor_gain / p.motor_damping, rel=1e-3)
