"""Every equation's function against its formula, written out again here from the paper
(shared/paper, eq. numbers are its own) and the project's readings of it (docs/equations.md, "item N").

Inputs are hand-chosen, nonzero and different on every axis, and most checks run a batch of two parameter
sets that differ in every field, so a swapped index, a changed coefficient, a dropped term or a per-run
parameter read from the wrong run fails. The formulas below do not call the package's helpers: each is
retyped from the equation it cites (the only package objects used are the ones under test, and ``Params``
as the container of Table 1's symbols).
"""
from math import factorial

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from mecanum_twin.blocks.controllers import (PID, RobustSuperTwisting, SuperTwisting, adaptive_law_rate,
    double_power_surface, equivalent_control, linear_surface, signed_sqrt)
from mecanum_twin.model.disturbances import DisturbanceTable, NoDisturbance, PayloadStep, Sinusoidal
from mecanum_twin.model.kinematics import (E_pinv_T, VoltageMap, robot_to_world, rotation, tau_from_voltage,
    voltage_from_tau, wheel_speeds, world_to_robot)
from mecanum_twin.blocks.observers import HOSMO, Estimate, HighGainObserver, nominal_input, power_sign
from mecanum_twin.model.params import (B_matrix, C_matrix, D_matrix, E_matrix, EtE, G_diag, M_C, M_matrix, ModelCoeffs,
    Params, coriolis_xy, f_drift)
from mecanum_twin.plants.ideal import IdealPlant, ideal_rhs
from mecanum_twin.model.references import Circle, RefSample

# Two parameter sets that differ in every field the equations read (run 0 has a payload, an explicit J_1;
# run 1 derives J_1 and J_2). Gains are off Table 1 on purpose: gamma is large enough that (21)'s leakage
# term is not lost in the last digits, beta_1 != beta_2 so the two powers of (20) cannot be swapped unseen.
P0 = Params(m_1=6.3, m_2=0.37, J_1=0.41, J_2=4.7e-4, J_3=5.1e-4, r_e=58.0, R_a=2.1, k_a=0.0125, k_b=0.0141,
            k_v=0.0013, r=0.048, l_1=0.21, l_2=0.33, J_m=6.1e-7,
            c=(2.1, 2.6, 6.8), k_1=(1.6, 1.9, 9.7), k_2=(1.3, 1.55, 47.0), beta_1=0.62, beta_2=0.71,
            gamma=0.3, Delta=2e-3, eta_delta=80.0, alpha_1=1.8, alpha_2=1.3, eps=0.04,
            k_p=(12.0, 14.0, 47.0), k_d=(0.9, 1.2, 4.6), k_I=(1.6, 1.9, 0.8),
            hosmo_lambda=(1.9, 2.2, 1.15), hosmo_L=(1.1, 1.4, 40.0), payload_mass=3.0)
P1 = Params(m_1=7.6, m_2=0.43, J_3=4.4e-4, r_e=66.0, R_a=1.8, k_a=0.0137, k_b=0.0129, k_v=0.0008,
            r=0.052, l_1=0.23, l_2=0.36, J_m=5.3e-7,
            c=(2.5, 2.3, 7.4), k_1=(1.8, 1.5, 10.9), k_2=(1.5, 1.35, 53.0), beta_1=0.55, beta_2=0.8,
            gamma=0.05, Delta=5e-4, eta_delta=120.0, alpha_1=2.3, alpha_2=0.9, eps=0.06,
            k_p=(13.5, 12.5, 52.0), k_d=(1.1, 0.8, 5.4), k_I=(1.9, 1.6, 0.7),
            hosmo_lambda=(2.1, 2.0, 1.05), hosmo_L=(1.3, 1.2, 50.0))
PS = (P0, P1)

# states of the two runs: poses, velocities, headings, forces (world frame), voltages
Q = np.array([[0.31, -0.17, 0.4], [-0.22, 0.45, -1.3]])
QV = np.array([[0.12, -0.27, 0.9], [-0.35, 0.08, -1.7]])
TAU = np.array([[143.0, -88.0, 27.0], [-61.0, 212.0, -14.0]])
U4 = np.array([[3.1, -1.7, 2.4, -0.6], [-2.2, 4.3, 0.9, 1.8]])


# ------------------------------------------------------------------ Table 1's symbols, retyped
def wheel_I(p):
    """``I + J_m r_e^2`` of eq. (3), with I the wheel's axle inertia J_2 (docs item 2)."""
    return p.J_2 + p.J_m * p.r_e ** 2


def E_lit(p):
    """Eq. (4) literally."""
    a = p.l_1 + p.l_2
    return np.array([[1.0, -1.0, -a], [1.0, 1.0, a], [1.0, -1.0, a], [1.0, 1.0, -a]]) / p.r


def EtE_diag(p):
    """``E^T E`` (docs item 1), by hand for eq. (4)'s E: diag(4, 4, 4 (l_1 + l_2)^2) / r^2."""
    return np.array([4.0, 4.0, 4.0 * (p.l_1 + p.l_2) ** 2]) / p.r ** 2


def M_diag(p):
    """Eqs. (3)-(4): ``M = M_C + (J_2 + J_m r_e^2) E^T E``; the payload (docs item 9) adds its mass to m_1 and
    a plate of the chassis footprint to the inertia."""
    m = p.m_1 + p.payload_mass + 4 * p.m_2
    J_pay = p.payload_mass * ((2 * p.l_1) ** 2 + (2 * p.l_2) ** 2) / 12.0
    Jz = 4 * p.m_2 * (p.l_1 ** 2 + p.l_2 ** 2) + p.J_1 + J_pay + 4 * p.J_3
    return np.array([m, m, Jz]) + wheel_I(p) * EtE_diag(p)


def D_diag(p):
    """Eq. (3): ``D = r_e^2 (k_a k_b / R_a + k_v) E^T E``."""
    return p.r_e ** 2 * (p.k_a * p.k_b / p.R_a + p.k_v) * EtE_diag(p)


def kc_of(p):
    """Eq. (3)'s C coefficient, ``(4 / r^2)(I + J_m r_e^2)``."""
    return 4.0 / p.r ** 2 * wheel_I(p)


def C_times_qv(p, qv):
    """Eq. (3)-(4): ``C(q_v) q_v = kc thetadot B q_v``, ``B q_v = (ydot, -xdot, 0)``."""
    xd, yd, thd = qv
    return kc_of(p) * thd * np.array([yd, -xd, 0.0])


def f_lit(p, qv):
    """Eq. (6): ``f = -M^{-1} (C(q_v) + D) q_v`` (M and D diagonal)."""
    return -(C_times_qv(p, qv) + D_diag(p) * qv) / M_diag(p)


def R_lit(th):
    """Eq. (1)."""
    s, c = np.sin(th), np.cos(th)
    return np.array([[s, c, 0.0], [-c, s, 0.0], [0.0, 0.0, 1.0]])


def motor_gain(p):
    """``r_e k_a / R_a``: wheel torque per volt (docs item 6)."""
    return p.r_e * p.k_a / p.R_a


def signed_pow(x, a):
    """Remark 1: ``[x]^a = |x|^a sgn(x)``."""
    return np.sign(x) * np.abs(x) ** a


def close(a, b, rtol=1e-12, atol=0.0):
    np.testing.assert_allclose(a, b, rtol=rtol, atol=atol)


# ------------------------------------------------------------------ eqs. (1), (3)-(7): the model matrices
def test_derived_inertias_and_payload_inertia():
    # docs item 3: J_1 a plate 2 l_1 x 2 l_2, J_2 a disc; run 1 derives both, run 0 gives both
    close(P1.J_1, P1.m_1 * ((2 * P1.l_1) ** 2 + (2 * P1.l_2) ** 2) / 12.0)
    close(P1.J_2, 0.5 * P1.m_2 * P1.r ** 2)
    assert (P0.J_1, P0.J_2) == (0.41, 4.7e-4)
    # docs item 9: the 50 kg load adds +2.85 kg m^2 (a plate of the chassis footprint)
    close(Params(payload_mass=50.0).payload_J, 50.0 * (0.44 ** 2 + 0.70 ** 2) / 12.0)
    close(P0.payload_J, 3.0 * ((2 * 0.21) ** 2 + (2 * 0.33) ** 2) / 12.0)


@pytest.mark.parametrize("p", PS, ids=["run0", "run1"])
def test_model_matrices(p):
    close(E_matrix(p), E_lit(p))
    close(B_matrix(), [[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    close(EtE(p), np.diag(EtE_diag(p)), atol=1e-9)
    m = p.m_1 + p.payload_mass + 4 * p.m_2
    Jz = 4 * p.m_2 * (p.l_1 ** 2 + p.l_2 ** 2) + p.J_1 + p.payload_mass * ((2 * p.l_1) ** 2 + (2 * p.l_2) ** 2) / 12 + 4 * p.J_3
    close(M_C(p), np.diag([m, m, Jz]))
    close(M_matrix(p), np.diag(M_diag(p)), atol=1e-9)
    close(D_matrix(p), np.diag(D_diag(p)), atol=1e-6)
    close(G_diag(p), 1.0 / M_diag(p))                         # eq. (7)
    close(p.wheel_inertia, wheel_I(p))
    close(p.motor_gain, motor_gain(p))
    close(p.motor_damping, p.r_e ** 2 * (p.k_a * p.k_b / p.R_a + p.k_v))


@pytest.mark.parametrize("i", [0, 1])
def test_C_term_and_drift(i):
    p, qv = PS[i], QV[i]
    kc = kc_of(p)
    close(C_matrix(p, qv), kc * qv[2] * np.array([[0, 1, 0], [-1, 0, 0], [0, 0, 0]]))
    close(C_matrix(p, QV)[i], C_matrix(p, qv))                # batched (..., 3) -> (..., 3, 3)
    close(f_drift(p, qv), f_lit(p, qv))
    close(f_drift(p, QV)[i], f_lit(p, qv))
    # the element-wise C term: (kc thd ydot, -kc thd xdot)
    cx, cy = coriolis_xy(kc, qv[0], qv[1], qv[2])
    close([cx, cy], C_times_qv(p, qv)[:2])


def test_model_coefficients_of_a_batch():
    mc = ModelCoeffs.of(PS)
    close(mc.g, [1.0 / M_diag(p) for p in PS])
    close(mc.lam, [D_diag(p) / M_diag(p) for p in PS])
    close(mc.kc, [[kc_of(p)] for p in PS])
    close(mc.coriolis_force(QV), [C_times_qv(p, qv) for p, qv in zip(PS, QV)])
    close(mc.f(QV), [f_lit(p, qv) for p, qv in zip(PS, QV)])
    # one Params is a batch of one
    close(ModelCoeffs.of(P1).f(QV[1:]), [f_lit(P1, QV[1])])


# ------------------------------------------------------------------ eq. (1): R(theta)
def test_rotation_and_frame_changes():
    th = Q[:, 2]
    close(rotation(0.4), R_lit(0.4))
    close(rotation(th), [R_lit(t) for t in th])
    v = np.array([[0.7, -0.3, 0.2], [-0.45, 0.85, -0.6]])
    to_world = [R_lit(t) @ x for t, x in zip(th, v)]
    to_robot = [R_lit(t).T @ x for t, x in zip(th, v)]     # R is orthogonal: R^{-1} = R^T
    close(robot_to_world(th, v), to_world)
    close(world_to_robot(th, v), to_robot)
    close(robot_to_world(th, v.T.copy(), axis=0), np.transpose(to_world))   # axis-major (3, B) form
    close(world_to_robot(th, v.T.copy(), axis=0), np.transpose(to_robot))
    # docs item 4: R(theta) = Rot_z(theta - pi/2): the robot's y_c axis points at theta
    close(robot_to_world(0.4, [0.0, 1.0, 0.0]), [np.cos(0.4), np.sin(0.4), 0.0], atol=1e-15)


# ------------------------------------------------------------------ eq. (23): the voltage map, both ways
def test_voltage_map_both_directions():
    th = Q[:, 2]
    U_lit = [p.R_a / (p.k_a * p.r_e) * np.linalg.pinv(E_lit(p).T) @ R_lit(t).T @ tau
             for p, t, tau in zip(PS, th, TAU)]                       # eq. (23), E^+ read as (E^T)^+ (docs item 5)
    tau_lit = [R_lit(t) @ E_lit(p).T @ (motor_gain(p) * u) for p, t, u in zip(PS, th, U4)]
    for i, p in enumerate(PS):
        close(E_pinv_T(p), np.linalg.pinv(E_lit(p).T))
        close(voltage_from_tau(p, th[i], TAU[i]), U_lit[i])
        close(tau_from_voltage(p, th[i], U4[i]), tau_lit[i])
        close(tau_from_voltage(p, th[i], voltage_from_tau(p, th[i], TAU[i])), TAU[i])   # E^T (E^T)^+ = I
        # wheel speeds omega = E R^{-1} qdot (docs item 5)
        close(wheel_speeds(p, th[i], QV[i]), E_lit(p) @ R_lit(th[i]).T @ QV[i])
    vm = VoltageMap(PS)                                                 # the hot-loop form, per run
    close(vm.voltage(th, TAU), U_lit)
    close(vm.tau(th, U4), tau_lit)
    close(vm.robot_force(U4), [E_lit(p).T @ (motor_gain(p) * u) for p, u in zip(PS, U4)])


def test_motor_law_voltage_part_is_the_mapped_torque():
    # docs item 6: wheel torque r_e k_a (U - k_b r_e omega)/R_a - r_e^2 k_v omega; at omega = 0 it is r_e k_a U / R_a,
    # and tau = R E^T tau_w
    p, th, u = P0, 0.9, U4[0]
    tau_w = p.r_e * p.k_a * u / p.R_a
    close(tau_from_voltage(p, th, u), R_lit(th) @ E_lit(p).T @ tau_w)


# ------------------------------------------------------------------ eq. (25): the circle
def test_circle_25():
    t = np.array([0.0, 1.3, 7.9, 23.4])
    w = np.pi / 10
    ref = Circle()(t)
    close(ref.q, np.stack([0.5 * np.sin(w * t), 0.5 * np.cos(w * t), -(w * t + np.pi / 2)], -1), atol=1e-15)
    close(ref.q_v, np.stack([0.5 * w * np.cos(w * t), -0.5 * w * np.sin(w * t), np.full(4, -w)], -1), atol=1e-15)
    close(ref.q_a, np.stack([-0.5 * w * w * np.sin(w * t), -0.5 * w * w * np.cos(w * t), np.zeros(4)], -1), atol=1e-15)
    ref = Circle(radius=0.8, omega=0.45, center=(0.3, -0.2))(t)
    close(ref.q, np.stack([0.3 + 0.8 * np.sin(0.45 * t), -0.2 + 0.8 * np.cos(0.45 * t), -(0.45 * t + np.pi / 2)], -1),
          atol=1e-15)
    close(ref.q_a[:, :2], -0.45 ** 2 * (ref.q[:, :2] - [0.3, -0.2]), atol=1e-15)


# ------------------------------------------------------------------ eq. (26) and the payload step
def test_disturbance_26():
    t = np.array([0.0, 1.3, 7.9, 23.4])
    w = np.pi / 10
    lit = np.stack([5 * np.sin(w * t) + 0.1, -5 * np.cos(w * t) + 0.1, 5 * np.cos(w * t) + 0.1], -1)
    close(Sinusoidal()(t), lit, atol=1e-14)
    close(Sinusoidal()(2.6), [5 * np.sin(w * 2.6) + 0.1, -5 * np.cos(w * 2.6) + 0.1, 5 * np.cos(w * 2.6) + 0.1])
    d = Sinusoidal(amplitude=(1.5, -2.5, 0.7), omega=1.7, phase=(0.3, -0.9, 2.1), bias=(0.2, -0.4, 0.05))
    close(d(t), np.stack([1.5 * np.sin(1.7 * t + 0.3) + 0.2, -2.5 * np.sin(1.7 * t - 0.9) - 0.4,
                          0.7 * np.sin(1.7 * t + 2.1) + 0.05], -1), atol=1e-15)
    close(NoDisturbance()(t), np.zeros((4, 3)))


def test_disturbance_table_per_run():
    d0, d1 = Sinusoidal(), Sinusoidal(amplitude=(1.5, -2.5, 0.7), omega=1.7, phase=(0.3, -0.9, 2.1), bias=(0.2, -0.4, 0.05))
    table = DisturbanceTable([d0, d1, d0])
    off = np.array([0.0, 5e-4, 1e-3])
    for t in (0.0, 0.137, 2.6):                 # on the 1 ms grid
        got = table(t, 1e-3, off)               # (stages, 3, B)
        for j, d in enumerate((d0, d1, d0)):
            close(got[:, :, j], d(t + off), atol=1e-14)
    got = table(0.1375, 1e-3, off)              # off the grid
    close(got[:, :, 1], d1(0.1375 + off), atol=1e-14)


def test_payload_step():
    # Section 5: a 50 kg load at 20 s (docs item 9)
    assert (PayloadStep().time, PayloadStep().mass) == (20.0, 50.0)
    plant = IdealPlant(PS, [Sinusoidal(), NoDisturbance()], max_step=1e-3)
    plant.set_payload(np.array([50.0, 20.0]), np.array([False, True]))
    close(plant.model.g[0], 1.0 / M_diag(P0))                             # not selected: unchanged (3 kg)
    close(plant.model.g[1], 1.0 / M_diag(P1.replace(payload_mass=20.0)))
    close(1.0 / plant.model.g[1] - M_diag(P1),
          [20.0, 20.0, 20.0 * ((2 * P1.l_1) ** 2 + (2 * P1.l_2) ** 2) / 12], rtol=1e-9)
    close(plant.model.lam[1], D_diag(P1) / M_diag(P1.replace(payload_mass=20.0)))


# ------------------------------------------------------------------ eqs. (2)/(5): the ideal plant
def N_lit(p, F, delta, x, with_C=True):
    """The non-stiff part of eq. (5)'s q_v': ``G (R(theta) F + delta - C(q_v) q_v)`` (the stiff -D q_v / M is the
    linear part); F the motors' robot-frame force E^T (r_e k_a / R_a) U."""
    return (R_lit(x[2]) @ F + delta - (C_times_qv(p, x[3:]) if with_C else 0.0)) / M_diag(p)


def rhs_lit(p, U, dist, t, x):
    """Eq. (5): ``[q_v, f(q_v) + G (tau + delta)]`` with tau = R E^T (r_e k_a/R_a) U (docs item 6)."""
    tau = R_lit(x[2]) @ E_lit(p).T @ (motor_gain(p) * U)
    return np.concatenate([x[3:], f_lit(p, x[3:]) + (tau + dist(t)) / M_diag(p)])


def phi_lit(Z, k, terms=60):
    """``phi_k(Z) = sum_j Z^j / (j + k)!`` by its series (2x2, ||Z|| of a few units)."""
    out, Zj = np.zeros_like(Z), np.eye(len(Z))
    for j in range(terms):
        out = out + Zj / factorial(j + k)
        Zj = Zj @ Z
    return out


def etd_step_lit(p, U, dist, t, x, h, scheme, with_C=True):
    """Cox-Matthews ETD2RK / ETDRK4 for ``u' = L u + N(u, t)`` per axis (u = (q_i, v_i), L = [[0, 1], [0, -lam_i]]),
    written out from Cox & Matthews (2002) with phi-functions from their series."""
    lam = D_diag(p) / M_diag(p)
    F = E_lit(p).T @ (motor_gain(p) * U)

    def N(y, s):                         # (3,) velocity forcing; position forcing is 0
        return N_lit(p, F, dist(s), y, with_C)

    def lin(y, fn, hh, k):               # per axis: phi_k(hh L) applied to (p_i, v_i), or to (0, n_i)
        out = np.empty(6)
        for i in range(3):
            Z = hh * np.array([[0.0, 1.0], [0.0, -lam[i]]])
            v = phi_lit(Z, k) @ (np.array([y[i], y[3 + i]]) if fn is None else np.array([0.0, fn[i]]))
            out[i], out[3 + i] = v
        return out

    if scheme == "etd2":
        Nu = N(x, t)
        a = lin(x, None, h, 0) + h * lin(None, Nu, h, 1)
        return a + h * lin(None, N(a, t + h) - Nu, h, 2)
    h2 = h / 2
    Nu = N(x, t)
    a = lin(x, None, h2, 0) + h2 * lin(None, Nu, h2, 1)
    Na = N(a, t + h2)
    b = lin(x, None, h2, 0) + h2 * lin(None, Na, h2, 1)
    Nb = N(b, t + h2)
    c = lin(a, None, h2, 0) + h2 * lin(None, 2 * Nb - Nu, h2, 1)
    Nc = N(c, t + h)

    def ph(fn, k):
        return lin(None, fn, h, k)
    return (lin(x, None, h, 0) + h * (ph(Nu, 1) - 3 * ph(Nu, 2) + 4 * ph(Nu, 3))
            + h * 2 * (ph(Na + Nb, 2) - 2 * ph(Na + Nb, 3)) + h * (4 * ph(Nc, 3) - ph(Nc, 2)))


DISTS = (Sinusoidal(), Sinusoidal(amplitude=(30.0, -45.0, 12.0), omega=40.0, phase=(0.3, -0.9, 2.1),
                                  bias=(4.0, -6.0, 1.5)))


@pytest.mark.parametrize("scheme", ["etd2", "etdrk4"])
@pytest.mark.parametrize("dt,h", [(1e-3, 1e-3), (4e-3, 2e-3)])
def test_ideal_plant_step_is_the_scheme_on_eq5(scheme, dt, h):
    t0 = 0.37
    plant = IdealPlant(PS, list(DISTS), max_step=h, scheme=scheme)
    plant.reset(Q, QV)
    plant.step(U4 * 10, t0, dt)
    got = plant.x
    for i, p in enumerate(PS):
        x = np.concatenate([Q[i], QV[i]])
        n = round(dt / h)
        for k in range(n):
            x = etd_step_lit(p, U4[i] * 10, DISTS[i], t0 + k * h, x, h, scheme)
        close(got[i], x, rtol=1e-10, atol=1e-12)
        # and it solves eq. (5): the scheme's error over the step is small against the step's change
        ref = solve_ivp(lambda t, y: rhs_lit(p, U4[i] * 10, DISTS[i], t, y), (t0, t0 + dt),
                        np.concatenate([Q[i], QV[i]]), method="DOP853", rtol=1e-12, atol=1e-14).y[:, -1]
        change = np.abs(ref - np.concatenate([Q[i], QV[i]]))
        assert np.all(np.abs(got[i] - ref) <= 1e-3 * change + 1e-12)


def test_ideal_rhs_reference_form():
    for i, p in enumerate(PS):
        x = np.concatenate([Q[i], QV[i]])
        got = ideal_rhs(ModelCoeffs.of(p), VoltageMap(p), U4[i], DISTS[i], 0.81, x)
        close(got, rhs_lit(p, U4[i], DISTS[i], 0.81, x), atol=1e-12)


def test_ideal_plant_without_C():
    # plant_options.ideal.include_C = false (docs item 7): the same scheme on eq. (5) without C(q_v) q_v
    plant = IdealPlant(PS, list(DISTS), max_step=1e-3, include_C=False)
    plant.reset(Q, QV)
    plant.step(U4 * 10, 0.2, 1e-3)
    for i, p in enumerate(PS):
        x = etd_step_lit(p, U4[i] * 10, DISTS[i], 0.2, np.concatenate([Q[i], QV[i]]), 1e-3, "etd2", with_C=False)
        close(plant.x[i], x, rtol=1e-10, atol=1e-12)


# ------------------------------------------------------------------ Remark 1 and the surfaces (14), (20)
def test_power_sign_and_signed_sqrt():
    x = np.array([-2.3, -0.04, 0.0, 0.09, 1.7])
    close(power_sign(x, 0.6), signed_pow(x, 0.6))
    close(power_sign(x, 1.0 / 3.0), signed_pow(x, 1.0 / 3.0))
    close(signed_sqrt(x), signed_pow(x, 0.5))


EPS_P = np.array([[0.013, -0.021, 0.008], [-0.0045, 0.0172, -0.031]])
EPS_V = np.array([[-0.034, 0.0051, 0.062], [0.027, -0.0093, -0.018]])


def test_linear_surface_14():
    c = np.array([P0.c, P1.c])
    close(linear_surface(c, EPS_P, EPS_V), c * EPS_P + EPS_V)


def test_double_power_surface_20():
    c = np.array([[2.3, 2.9, 7.7], [2.2, 2.45, 6.9]])
    b1 = np.array([[P0.beta_1] * 3, [P1.beta_1] * 3])
    b2 = np.array([[P0.beta_2] * 3, [P1.beta_2] * 3])
    lit = c * np.sign(EPS_P) * np.abs(EPS_P) ** b1 + np.sign(EPS_V) * np.abs(EPS_V) ** b2
    close(double_power_surface(c, EPS_P, EPS_V, b1, b2), lit)
    close(double_power_surface(2.42, 0.02, -0.03, 0.6, 0.75), 2.42 * 0.02 ** 0.6 - 0.03 ** 0.75)


def test_adaptive_law_21():
    # docs item 18: chat' = eta_delta (eps^2 / (|eps| + Delta) - gamma |eps| chat), per axis
    c_hat = np.array([[2.3, 2.9, 7.7], [2.2, 2.45, 6.9]])
    eta = np.array([[80.0] * 3, [120.0] * 3])
    gam = np.array([[0.3] * 3, [0.05] * 3])
    Dl = np.array([[2e-3] * 3, [5e-4] * 3])
    lit = eta * (EPS_P ** 2 / (np.abs(EPS_P) + Dl) - gam * np.abs(EPS_P) * c_hat)
    close(adaptive_law_rate(c_hat, EPS_P, eta, gam, Dl), lit)
    # one axis by hand, Table 1's constants: 100 (0.02^2 / 0.021 - 1e-4 * 0.02 * 2.42)
    close(adaptive_law_rate(2.42, -0.02, 100.0, 1e-4, 1e-3), 100 * (0.0004 / 0.021 - 1e-4 * 0.02 * 2.42))


def test_equivalent_control():
    # docs item 15: tau = (1/g)(c epshat_v + qddot_d - f(qhat_v) + v)
    mc = ModelCoeffs.of(PS)
    c = np.array([P0.c, P1.c])
    qa = np.array([[-0.049, -0.012, 0.0], [0.031, -0.044, 0.2]])
    v = np.array([[0.8, -1.1, 3.3], [-0.4, 0.7, -2.9]])
    lit = [M_diag(p) * (c[i] * EPS_V[i] + qa[i] - f_lit(p, QV[i]) + v[i]) for i, p in enumerate(PS)]
    close(equivalent_control(mc, c, EPS_V, qa, QV, v), lit)


# ------------------------------------------------------------------ the controllers, one step each
QD = Q + EPS_P                                     # reference pose so that eps_p = q_d - q = EPS_P (docs item 13)
QHV = np.array([[0.09, -0.24, 0.85], [-0.31, 0.1, -1.65]])   # observer velocity
QDV = QHV + EPS_V                                  # epshat_v = qdot_d - qhat_v = EPS_V
QDA = np.array([[-0.049, -0.012, 0.0], [0.031, -0.044, 0.2]])
REF = RefSample(QD, QDV, QDA)
EST = Estimate(Q + 1e-3, QHV)
DT = 1e-3


def bracket(i, c, v):
    """(22)'s bracket with the stabilizing sign (docs items 15, 19): ``(1/g)(c epshat_v + qddot_d - f(qhat_v) + v)``."""
    p = PS[i]
    return M_diag(p) * (c * EPS_V[i] + QDA[i] - f_lit(p, QHV[i]) + v)


def test_pid_24():
    pid = PID(PS)
    I0 = np.array([[0.004, -0.007, 0.002], [-0.003, 0.006, -0.009]])
    pid.integral = I0.copy()
    tau = pid.compute(Q, EST, REF, DT)
    for i, p in enumerate(PS):
        integ = I0[i] + EPS_P[i] * DT                       # int_0^t eps_p, Euler (docs item 21)
        v = np.array(p.k_p) * EPS_P[i] + np.array(p.k_d) * EPS_V[i] + np.array(p.k_I) * integ
        close(tau[i], M_diag(p) * (QDA[i] - f_lit(p, QHV[i]) + v))   # computed torque, c = 0
        close(pid.integral[i], integ)
    direct = PID(PS, mode="direct")
    direct.integral = I0.copy()
    tau = direct.compute(Q, EST, REF, DT)
    for i, p in enumerate(PS):
        integ = I0[i] + EPS_P[i] * DT
        close(tau[i], np.array(p.k_p) * EPS_P[i] + np.array(p.k_d) * EPS_V[i] + np.array(p.k_I) * integ)


@pytest.mark.parametrize("switching", ["integral", "sign"])
def test_stsm(switching):
    ctl = SuperTwisting(PS, switching=switching)
    w0 = np.array([[0.21, -0.37, 1.4], [-0.15, 0.29, -2.2]])
    ctl.w = w0.copy()
    tau = ctl.compute(Q, EST, REF, DT)
    for i, p in enumerate(PS):
        c, k1, k2 = (np.array(getattr(p, k)) for k in ("c", "k_1", "k_2"))
        s = c * EPS_P[i] + EPS_V[i]                                          # (14)
        if switching == "integral":                                          # docs item 16: w' = k_2 sgn(s)
            v = k1 * signed_pow(s, 0.5) + w0[i]
            close(ctl.w[i], w0[i] + DT * k2 * np.sign(s))
        else:                                                                # literal (19): w = k_2 sgn(s)
            v = k1 * signed_pow(s, 0.5) + k2 * np.sign(s)
        close(tau[i], bracket(i, c, v))
        close(ctl.internals["s"][i], s)


@pytest.mark.parametrize("switching", ["integral", "sign"])
def test_rstsm_20_21_22(switching):
    ctl = RobustSuperTwisting(PS, switching=switching)
    w0 = np.array([[0.21, -0.37, 1.4], [-0.15, 0.29, -2.2]])
    ch0 = np.array([[2.3, 2.9, 7.7], [2.2, 2.45, 6.9]])     # chat away from c: chat, not c, must enter (20), (22)
    ctl.w, ctl.c_hat = w0.copy(), ch0.copy()
    tau = ctl.compute(Q, EST, REF, DT)
    for i, p in enumerate(PS):
        k1, k2 = np.array(p.k_1), np.array(p.k_2)
        s = ch0[i] * signed_pow(EPS_P[i], p.beta_1) + signed_pow(EPS_V[i], p.beta_2)          # (20), docs item 17
        if switching == "integral":
            v = k1 * signed_pow(s, 0.5) + w0[i]
            close(ctl.w[i], w0[i] + DT * k2 * np.sign(s))
        else:
            v = k1 * signed_pow(s, 0.5) + k2 * np.sign(s)
        close(tau[i], bracket(i, ch0[i], v))                                                   # (22)
        close(ctl.internals["s"][i], s)
        close(ctl.internals["c_hat"][i], ch0[i])
        a = np.abs(EPS_P[i])                                                                   # (21), Euler
        rate = p.eta_delta * (EPS_P[i] ** 2 / (a + p.Delta) - p.gamma * a * ch0[i])
        close(ctl.c_hat[i], ch0[i] + DT * rate)
    fresh = RobustSuperTwisting(PS)
    close(fresh.c_hat, [P0.c, P1.c])                        # chat(0) = c (docs item 18)


# ------------------------------------------------------------------ eq. (8): the high-gain observer
ZP = Q - np.array([[2.1e-3, -1.4e-3, 3.3e-3], [-2.6e-3, 1.9e-3, -1.2e-3]])   # estimate off the measurement
ZV = QHV
Q_NEW = Q + np.array([[1.6e-4, -2.4e-4, 9e-4], [-3.1e-4, 0.8e-4, -1.7e-3]])


def hgo_rates(p, zp, zv, q, tau):
    """Eq. (8): ``qhat_p' = qhat_v + (alpha_1/eps) e_p``, ``qhat_v' = (alpha_2/eps^2) e_p + f(qhat_v) + g tau``."""
    e = q - zp
    return zv + p.alpha_1 / p.eps * e, p.alpha_2 / p.eps ** 2 * e + f_lit(p, zv) + tau / M_diag(p)


def test_hgo_8_rates_at_a_tiny_step():
    # over a step short against every time constant, the update is eq. (8)'s rate times the step
    h = 1e-8
    obs = HighGainObserver(PS)
    obs.reset(ZP, ZV)
    obs.q_prev = Q.copy()
    est = obs.update(Q, TAU, h)
    for i, p in enumerate(PS):
        rp, rv = hgo_rates(p, ZP[i], ZV[i], Q[i], TAU[i])
        close((est.q[i] - ZP[i]) / h, rp, rtol=1e-5)
        close((est.q_v[i] - ZV[i]) / h, rv, rtol=1e-5)


def test_hgo_8_one_control_step():
    # docs item 10: exact for the linear part (gains and -lam qhat_v) with the measurement interpolated
    # linearly over the step and tau held; only the C term frozen at the step's start
    obs = HighGainObserver(PS)
    obs.reset(ZP, ZV)
    obs.q_prev = Q.copy()
    est = obs.update(Q_NEW, TAU, DT)
    for i, p in enumerate(PS):
        h1, h2 = p.alpha_1 / p.eps, p.alpha_2 / p.eps ** 2
        lam = D_diag(p) / M_diag(p)
        u = (TAU[i] - C_times_qv(p, ZV[i])) / M_diag(p)

        def rhs(t, z, h1=h1, h2=h2, lam=lam, u=u, i=i):
            q = Q[i] + (Q_NEW[i] - Q[i]) * t / DT
            zp, zv = z[:3], z[3:]
            return np.concatenate([zv + h1 * (q - zp), h2 * (q - zp) - lam * zv + u])
        ref = solve_ivp(rhs, (0.0, DT), np.concatenate([ZP[i], ZV[i]]), method="DOP853", rtol=1e-13,
                        atol=1e-16).y[:, -1]
        close(est.q[i], ref[:3], rtol=1e-9, atol=1e-13)
        close(est.q_v[i], ref[3:], rtol=1e-9, atol=1e-12)


def test_nominal_input():
    mc = ModelCoeffs.of(PS)
    close(nominal_input(mc, QV, TAU), [(tau - C_times_qv(p, qv)) / M_diag(p) for p, qv, tau in zip(PS, QV, TAU)])


# ------------------------------------------------------------------ the HOSMO (ref. [20], docs item 11)
Z2 = np.array([[0.35, -0.52, 2.6], [-0.44, 0.61, -3.1]])


def hosmo_gains(p):
    lam, L = np.array(p.hosmo_lambda), np.array(p.hosmo_L)
    return lam[0] * L ** (1 / 3), lam[1] * L ** (2 / 3), lam[2] * L


def hosmo_substep(p, z0, z1, z2, q, tau, h):
    """One substep as docs item 11 describes: ``e = q - z0`` and the Levant terms held over it (explicit Euler),
    the stiff ``-lam z1`` integrated exactly and ``z0`` integrating ``z1``'s exact path: solved here with solve_ivp.
    ``z0' = z1 + k0 [e]^(2/3)``, ``z1' = z2 + f(z1) + g tau + k1 [e]^(1/3)``, ``z2' = k2 sgn(e)``."""
    k0, k1, k2 = hosmo_gains(p)
    e = q - z0
    lam = D_diag(p) / M_diag(p)
    drive = z2 + (tau - C_times_qv(p, z1)) / M_diag(p) + k1 * signed_pow(e, 1 / 3)

    def rhs(t, y):
        return np.concatenate([y[3:] + k0 * signed_pow(e, 2 / 3), -lam * y[3:] + drive])
    y = solve_ivp(rhs, (0.0, h), np.concatenate([z0, z1]), method="DOP853", rtol=1e-13, atol=1e-16).y[:, -1]
    return y[:3], y[3:], z2 + h * k2 * np.sign(e)


def test_hosmo_rates_at_a_tiny_step():
    h = 1e-8
    obs = HOSMO(PS)
    obs.reset(ZP, ZV)
    obs.z2, obs.q_prev = Z2.copy(), Q.copy()
    est = obs.update(Q, TAU, h)
    for i, p in enumerate(PS):
        k0, k1, k2 = hosmo_gains(p)
        e = Q[i] - ZP[i]
        close((est.q[i] - ZP[i]) / h, ZV[i] + k0 * signed_pow(e, 2 / 3), rtol=1e-5)
        close((est.q_v[i] - ZV[i]) / h, Z2[i] + f_lit(p, ZV[i]) + TAU[i] / M_diag(p) + k1 * signed_pow(e, 1 / 3),
              rtol=1e-5)
        close((obs.z2[i] - Z2[i]) / h, k2 * np.sign(e), rtol=1e-6)


@pytest.mark.parametrize("dt,max_step", [(1e-3, 1e-3), (2.5e-3, 1e-3)])
def test_hosmo_control_step(dt, max_step):
    obs = HOSMO(PS, max_step=max_step)
    obs.reset(ZP, ZV)
    obs.z2, obs.q_prev = Z2.copy(), Q.copy()
    est = obs.update(Q_NEW, TAU, dt)
    n = int(np.ceil(dt / max_step - 1e-9))
    for i, p in enumerate(PS):
        z0, z1, z2 = ZP[i], ZV[i], Z2[i]
        for k in range(n):   # measurement at each substep's start, interpolated linearly (first-order hold)
            z0, z1, z2 = hosmo_substep(p, z0, z1, z2, Q[i] + (Q_NEW[i] - Q[i]) * k / n, TAU[i], dt / n)
        close(est.q[i], z0, rtol=1e-9, atol=1e-13)
        close(est.q_v[i], z1, rtol=1e-9, atol=1e-12)
        close(obs.z2[i], z2, rtol=1e-12)


# ------------------------------------------------------------------ the supply limit (docs item 25)
def test_supply_limit_clips_the_mapped_voltage_and_the_observer_is_told_the_clipped_force():
    # not a function of its own (it lives in the loop): a 20 ms run that soon asks for more than 10 V
    from pathlib import Path

    from mecanum_twin.sim.scenario import load_scenario
    from mecanum_twin.sim.simulate import simulate
    sc = load_scenario(Path(__file__).resolve().parent.parent / "scenarios/circle.toml",
                       ["duration=0.02", "supply.U_max=10.0"])
    assert not any(sc.sensing.noise_std)          # the measured pose is the true one
    res = simulate(sc)
    p = sc.params                                  # the controller's side of (23): nominal parameters
    wanted = np.array([voltage_from_tau(p, q[2], tau) for q, tau in zip(res.q, res.tau)])
    assert np.abs(wanted).max() > 11.0 and np.abs(wanted[:3]).max() < 10.0   # the limit acts, and not on every step
    close(res.U, np.clip(wanted, -10.0, 10.0), rtol=1e-12, atol=1e-12)
    # the HGO, replayed on the logged poses with the force the clipped voltages give, lands on the logged estimate
    obs = HighGainObserver(p)
    obs.reset(res.q[0], np.zeros(3)[None])
    for k in range(1, len(res.t)):
        est = obs.update(res.q[k][None], tau_from_voltage(p, res.q[k - 1, 2], res.U[k - 1])[None], sc.control_period)
        close(est.q[0], res.q_hat[k], rtol=1e-9, atol=1e-12)
        close(est.q_v[0], res.q_v_hat[k], rtol=1e-9, atol=1e-9)
