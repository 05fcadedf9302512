"""Eqs. (1)-(7) and (23) against values computed by hand from Table 1."""
import numpy as np
import pytest

from mecanum_twin.model.kinematics import E_pinv_T, rotation, tau_from_voltage, voltage_from_tau, wheel_speeds
from mecanum_twin.model.params import ModelCoeffs, Params, C_matrix, D_matrix, E_matrix, G_diag, M_C, M_matrix, f_drift

P = Params()


def test_derived_inertias():
    # J_1: plate 0.44 m x 0.70 m of 7 kg: 7 (0.44^2 + 0.70^2) / 12; J_2: disc 0.4 kg, r = 0.05 m
    assert P.J_1 == pytest.approx(7 * (0.1936 + 0.49) / 12, rel=1e-12)
    assert P.J_1 == pytest.approx(0.39877, abs=1e-5)
    assert P.J_2 == pytest.approx(5.0e-4, rel=1e-12)


def test_M_by_hand():
    # wheel + reflected rotor inertia: 5e-4 + 5.7e-7 * 64^2 = 2.834720e-3; times 4 / r^2 = 1600
    Iw = 5e-4 + 5.7e-7 * 4096
    assert P.wheel_inertia == pytest.approx(Iw, rel=1e-12)
    m = 7 + 4 * 0.4 + 1600 * Iw
    J = 4 * 0.4 * (0.22**2 + 0.35**2) + P.J_1 + 4 * 4.69e-4 + 1600 * Iw * 0.57**2
    assert np.allclose(M_matrix(P), np.diag([m, m, J]), rtol=1e-12, atol=0)
    assert np.diag(M_matrix(P)) == pytest.approx([13.1355, 13.1355, 2.1477], abs=1e-3)
    assert np.allclose(M_C(P), np.diag([8.6, 8.6, 4 * 0.4 * 0.1709 + P.J_1 + 4 * 4.69e-4]))


def test_D_by_hand():
    d = 64**2 * (0.013 * 0.0133 / 1.9 + 0.001)     # 4.468736 N m s/rad per wheel
    assert np.allclose(D_matrix(P), d * np.diag([1600, 1600, 1600 * 0.57**2]), rtol=1e-12)
    assert np.diag(D_matrix(P)) == pytest.approx([7150.0, 7150.0, 2323.0], abs=1.0)


def test_E_and_EtE():
    E = E_matrix(P)
    assert E.shape == (4, 3)
    assert np.allclose(E * 0.05, [[1, -1, -0.57], [1, 1, 0.57], [1, -1, 0.57], [1, 1, -0.57]])
    assert np.allclose(E.T @ E, np.diag([4, 4, 4 * 0.57**2]) / 0.05**2)


def test_C_and_f_and_G():
    qv = np.array([0.1, -0.2, 0.3])
    kc = 1600 * P.wheel_inertia
    assert np.allclose(C_matrix(P, qv), kc * 0.3 * np.array([[0, 1, 0], [-1, 0, 0], [0, 0, 0]]))
    M = M_matrix(P)
    expect = -np.linalg.solve(M, (C_matrix(P, qv) + D_matrix(P)) @ qv)
    assert np.allclose(f_drift(P, qv), expect, rtol=1e-12)
    assert np.allclose(G_diag(P), 1 / np.diag(M))
    # batched form agrees row by row
    Q = np.random.default_rng(1).normal(size=(5, 3))
    assert np.allclose(ModelCoeffs.of(P).f(Q), [f_drift(P, q) for q in Q])


def test_rotation_convention():
    # eq. (1): R(theta) = Rot_z(theta - pi/2); at theta = pi/2 it is the identity
    assert np.allclose(rotation(np.pi / 2), np.eye(3))
    th = 0.3
    a = th - np.pi / 2
    rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    assert np.allclose(rotation(th), rz)


def test_voltage_map_round_trip():
    rng = np.random.default_rng(0)
    for _ in range(20):
        th, tau = rng.uniform(-7, 7), rng.normal(0, 500, 3)
        U = voltage_from_tau(P, th, tau)
        assert U.shape == (4,)
        assert np.allclose(tau_from_voltage(P, th, U), tau, rtol=1e-12, atol=1e-9)
    assert np.allclose(E_matrix(P).T @ E_pinv_T(P), np.eye(3))


def test_voltage_map_by_hand():
    # pure x force at theta = pi/2 (robot frame = world): the four wheels share it equally.
    tau = np.array([400.0, 0, 0])
    U = voltage_from_tau(P, np.pi / 2, tau)
    # tau_w = r F / 4 per wheel; U = R_a tau_w / (k_a r_e)
    assert np.allclose(U, 1.9 * (0.05 * 400 / 4) / (0.013 * 64))


def test_motor_damping_is_D():
    # speed-dependent motor torque through E gives D: -R E^T (r_e^2 (k_a k_b/R_a + k_v)) E R^-1 qdot = -D qdot
    qv, th = np.array([0.2, -0.1, 0.4]), 0.7
    w = wheel_speeds(P, th, qv)
    tau_speed = -tau_from_voltage(P, th, P.motor_damping * w / P.motor_gain)
    assert np.allclose(tau_speed, -D_matrix(P) @ qv)


def test_param_replace_rederives():
    p = P.replace(m_1=9.0)
    assert p.J_1 == pytest.approx(9 * (0.1936 + 0.49) / 12)
    assert P.replace(J_1=1.0, m_1=9.0).J_1 == 1.0
    assert P.replace(J_1=1.0).replace(m_1=9.0).J_1 == 1.0    # an explicit J_1 is kept
