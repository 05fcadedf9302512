"""The ideal plant (eq. 2/5) against a tight scipy reference, open loop, 40 s."""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from mecanum_twin.model.disturbances import Sinusoidal
from mecanum_twin.model.kinematics import VoltageMap, wheel_speeds
from mecanum_twin.model.params import ModelCoeffs, Params
from mecanum_twin.plants.ideal import IdealPlant, ideal_rhs

P = Params()
T = 0.02   # voltage held constant over each period


def _voltages(n):
    rng = np.random.default_rng(42)
    k = np.arange(n)[:, None]
    return 20 * np.sin(0.3 * k * T + np.arange(4)) + rng.normal(0, 3, (n, 4))


@pytest.fixture(scope="module")
def reference():
    n = int(40 / T)
    Us, delta = _voltages(n), Sinusoidal()
    model, vmap = ModelCoeffs.of(P), VoltageMap(P)
    x = np.array([0.0, 0.5, -np.pi / 2, 0, 0, 0])
    for k in range(n):
        sol = solve_ivp(lambda t, x: ideal_rhs(model, vmap, Us[k], delta, t, x), (k * T, (k + 1) * T), x,
                        method="DOP853", rtol=1e-12, atol=1e-13)
        x = sol.y[:, -1]
    return Us, x


@pytest.mark.parametrize("scheme,h", [("etd2", 5e-3), ("etdrk4", 5e-3), ("etd2", 1e-3)])
def test_open_loop_matches_solve_ivp(reference, scheme, h):
    Us, x_ref = reference
    plant = IdealPlant(P, Sinusoidal(), max_step=h, scheme=scheme)
    plant.reset([[0.0, 0.5, -np.pi / 2]], [[0, 0, 0]])     # a batch of one
    for k, U in enumerate(Us):
        plant.step(U[None], k * T, T)
    q, q_v = plant.measure()[0], plant.info().q_v[0]
    assert np.max(np.abs(q[:2] - x_ref[:2])) < 1e-7      # m
    assert abs(q[2] - x_ref[2]) < 1e-7                    # rad
    assert np.max(np.abs(q_v - x_ref[3:])) < 1e-6


def test_batch_rows_are_the_runs_alone(reference):
    # three runs with different masses and voltages, stepped together, equal each run stepped alone
    Us, _ = reference
    ps = [P, P.replace(m_1=9.0), P.replace(k_a=0.011)]
    U3 = np.stack([Us[:300], -Us[:300], 0.5 * Us[:300]], 1)
    q0 = np.array([[0.0, 0.5, -np.pi / 2], [0.1, 0.2, 0.3], [-0.2, 0.0, 1.0]])

    def run(params, rows):
        plant = IdealPlant(params, [Sinusoidal()] * len(params), max_step=5e-3)
        plant.reset(q0[rows], np.zeros((len(rows), 3)))
        for k in range(len(U3)):
            plant.step(U3[k, rows], k * T, T)
        return plant.x

    together = run(ps, [0, 1, 2])
    for i in range(3):
        np.testing.assert_array_equal(together[i], run([ps[i]], [i])[0])


def test_steady_state_velocity_is_motor_law():
    # constant U: qdot -> D^-1 tau(U) in the robot frame (no C term when not rotating)
    plant = IdealPlant(P, lambda t: np.zeros(np.shape(t) + (3,)), max_step=5e-3)
    plant.reset([[0, 0, np.pi / 2]], [[0, 0, 0]])
    U = np.full((1, 4), 12.0)      # all wheels forward: pure +x_c
    for k in range(100):
        plant.step(U, k * T, T)
    w = wheel_speeds(P, plant.measure()[0, 2], plant.info().q_v[0])
    # at steady state every wheel's motor torque is zero: r_e k_a U / R_a = r_e^2 (k_a k_b/R_a + k_v) omega
    assert np.allclose(w, P.motor_gain * 12.0 / P.motor_damping, rtol=1e-9)


def test_payload_changes_inertia():
    plant = IdealPlant(P, lambda t: np.zeros(np.shape(t) + (3,)))
    m0 = 1 / plant.model.g[0, 0]
    plant.set_payload(np.array([50.0]), np.array([True]))
    assert 1 / plant.model.g[0, 0] == pytest.approx(m0 + 50.0)
    assert 1 / plant.model.g[0, 2] > 1 / ModelCoeffs.of(P).g[0, 2] + 2.0   # plate of the footprint: +2.85 kg m^2
