"""The MuJoCo model itself (mecanum_twin.plants.mujoco.model): built from Params, its motor law, mass properties,
wheel geometry (the paper's E), rolling contour, collision filter, and the committed XML files."""
from __future__ import annotations

import math

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")   # the twin is optional: without MuJoCo these tests are skipped

from mecanum_twin.plants.mujoco import model as mjcf  # noqa: E402
from mecanum_twin.model.params import E_matrix, M_C, Params

P0 = Params()
P_ALT = Params().replace(r=0.06, m_1=10.0, l_1=0.2, l_2=0.3)   # a scenario override of geometry and mass


@pytest.fixture(scope="module")
def model():
    return mjcf.build_model(P0)


def _roller_geoms(m):
    return np.array([g for g in range(m.ngeom) if "_roller" in m.geom(g).name])


@pytest.mark.parametrize("fidelity", mjcf.FIDELITY)
def test_actuator_law_matches_motor_equation(fidelity):
    """Wheel torque (actuator + the joint's share of the damping) = r_e (k_a/R_a) U - r_e^2 (k_a k_b/R_a + k_v)
    omega (the law behind D in eq. 3), however the damping is split; nothing else is driven or damped."""
    p = P0
    model = mjcf.build_model(p, fidelity=fidelity)
    d = mujoco.MjData(model)
    rng = np.random.default_rng(1)
    dofs = [model.jnt_dofadr[model.joint(f"wheel{i}").id] for i in range(1, 5)]
    for _ in range(5):
        U = rng.uniform(-40, 40, 4)
        w = rng.uniform(-30, 30, 4)
        d.ctrl[:] = U
        d.qvel[:] = 0.0
        d.qvel[dofs] = w
        mujoco.mj_forward(model, d)
        expected = p.r_e * p.k_a / p.R_a * U - p.r_e**2 * (p.k_a * p.k_b / p.R_a + p.k_v) * w
        np.testing.assert_allclose(d.qfrc_actuator[dofs] + d.qfrc_damper[dofs], expected, rtol=0, atol=1e-9)
        others = np.setdiff1d(np.arange(model.nv), dofs)
        assert np.all(d.qfrc_actuator[others] == 0.0) and np.all(d.qfrc_damper[others] == 0.0)


def test_damping_split_is_the_theta_method_minimax():
    """The default's implicit share theta: in [1/2, 1) (A-stable, better than backward Euler); the theta-method
    ratio it implies on the three axes of eq. (2) is within 2 % at 1 ms, balanced between the axes, and tends
    to the trapezoidal rule (theta -> 1/2) as the step shrinks. theta = 1 is backward Euler."""
    x = 1e-3 * mjcf.ModelCoeffs.of(P0).lam
    th = mjcf.damping_split(P0, 1e-3)
    assert 0.5 < th < 1.0
    r = mjcf.theta_method_ratio(x, th)
    assert np.abs(r - 1).max() < 0.02
    assert math.isclose(r.max() - 1, 1 - r.min(), rel_tol=1e-3)
    assert abs(mjcf.damping_split(P0, 1e-5) - 0.5) < 1e-3
    np.testing.assert_allclose(mjcf.theta_method_ratio(x, 1.0), x / np.log1p(x))
    m = mjcf.build_model(P0)
    assert m.opt.solver == mujoco.mjtSolver.mjSOL_PGS       # PGS keeps the actuator share explicit
    k = m.jnt_dofadr[m.joint("wheel1").id]
    np.testing.assert_allclose(m.dof_damping[k], th * P0.motor_damping)
    fast = mjcf.build_model(P0, fidelity="fast")
    assert fast.opt.solver == mujoco.mjtSolver.mjSOL_NEWTON and np.all(fast.dof_damping == 0.0)
    with pytest.raises(ValueError, match="fidelity"):
        mjcf.build_model(P0, fidelity="slow")


@pytest.mark.parametrize("p", [P0, P_ALT], ids=["table1", "override"])
def test_wheel_geometry_is_the_papers_E(p):
    """From the compiled geometry alone: wheel i's centre (x_i, y_i) and its bottom roller's axis n (in the
    floor plane) give the no-slip-along-the-roller row omega_i = (n_x v_cx + n_y v_cy) / (r n_x) with
    v_c = (v_x - omega y_i, v_y + omega x_i): it must be row i of E (eq. 4)."""
    m = mjcf.build_model(p)
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    ch = m.body("chassis").id
    R_c = d.xmat[ch].reshape(3, 3)
    rows = []
    for i in range(1, 5):
        w = m.body(f"wheel{i}").id
        c = R_c.T @ (d.xpos[w] - d.xpos[ch])
        geoms = [g for g in _roller_geoms(m) if m.body(m.geom_bodyid[g]).parentid == w]
        g = min(geoms, key=lambda g: d.geom_xpos[g][2])          # the roller touching the floor
        n = R_c.T @ d.geom_xmat[g].reshape(3, 3)[:, 0]            # its spin axis, chassis frame
        assert abs(n[2]) < 1e-12                                  # horizontal at the bottom
        rows.append(np.array([n[0], n[1], -c[1] * n[0] + c[0] * n[1]]) / (p.r * n[0]))
        np.testing.assert_allclose(c[:2], [mjcf.WHEEL_CORNERS[i - 1][0] * p.l_1, mjcf.WHEEL_CORNERS[i - 1][1] * p.l_2])
    np.testing.assert_allclose(np.array(rows), E_matrix(p), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("p", [P0, P_ALT.replace(payload_mass=50.0)], ids=["table1", "override+payload"])
def test_mass_matrix_is_eq3(p):
    """Joint-space inertia at rest: chassis translation m_1 + 4 m_2 (+ payload), yaw M_C[2,2] (eq. 4),
    wheel axle J_2 + J_m r_e^2 (eq. 3's I + J_m r_e^2)."""
    m = mjcf.build_model(p)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    mass = p.m_1 + 4 * p.m_2 + p.payload_mass
    np.testing.assert_allclose(np.diag(M)[:3], mass, rtol=1e-12)
    np.testing.assert_allclose(M[5, 5], M_C(p)[2, 2], rtol=1e-9)
    for i in range(1, 5):
        k = m.jnt_dofadr[m.joint(f"wheel{i}").id]
        np.testing.assert_allclose(M[k, k], p.J_2 + p.J_m * p.r_e**2, rtol=1e-9)
    np.testing.assert_allclose(m.body_mass[m.body("chassis").id], p.m_1)


@pytest.mark.parametrize("p", [P0, P_ALT], ids=["table1", "override"])
def test_rolling_contour_is_a_circle_of_radius_r(p):
    """Turn the wheels through one roller pitch; the axle height over a flat floor (lowest point of any
    roller ellipsoid, from the compiled geoms) stays within 0.1 mm of r and averages r."""
    m = mjcf.build_model(p)
    d = mujoco.MjData(m)
    geoms = _roller_geoms(m)
    w1 = m.jnt_qposadr[m.joint("wheel1").id]
    ch = m.body("chassis").id
    mine = [g for g in geoms if m.body(m.geom_bodyid[g]).parentid == m.body("wheel1").id]
    heights = []
    for phi in np.linspace(0, 2 * math.pi / mjcf.N_ROLLERS, 61):
        d.qpos[w1] = phi
        mujoco.mj_kinematics(m, d)
        low = min(d.geom_xpos[g][2] - np.linalg.norm(d.geom_xmat[g].reshape(3, 3)[2] * m.geom_size[g]) for g in mine)
        heights.append(d.xpos[ch][2] - low)
    heights = np.array(heights)
    assert np.ptp(heights) < 1e-4
    assert abs(heights.mean() - p.r) < 1e-3 * p.r


def test_only_rollers_touch_only_the_floor(model):
    m = model
    floor = m.geom("floor").id
    rollers = set(_roller_geoms(m).tolist())
    for a in range(m.ngeom):
        for b in range(a + 1, m.ngeom):
            can = bool(m.geom_contype[a] & m.geom_conaffinity[b]) or bool(m.geom_contype[b] & m.geom_conaffinity[a])
            assert can == ((a == floor and b in rollers) or (b == floor and a in rollers)), (m.geom(a).name, m.geom(b).name)


def test_contact_and_solver_settings(model):
    o = model.opt
    assert o.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    assert o.impratio == mjcf.IMPRATIO
    assert o.enableflags & mujoco.mjtEnableBit.mjENBL_DIAGEXACT
    assert o.integrator == mujoco.mjtIntegrator.mjINT_DISCRETE
    assert mjcf.CONTACT_SOLREF[0] >= 2 * 1e-3      # resolvable at the default 1 ms step
    np.testing.assert_allclose(mjcf.build_model(P0, timestep=2.5e-4).opt.timestep, 2.5e-4)


def test_committed_xml_matches_builder():
    assert (mjcf.MODELS_DIR / "mecanum.xml").read_text() == mjcf.robot_xml(), "run: python -m mecanum_twin.plants.mujoco.model"
    assert (mjcf.MODELS_DIR / "scene.xml").read_text() == mjcf.scene_xml(), "run: python -m mecanum_twin.plants.mujoco.model"
    m = mujoco.MjModel.from_xml_path(str(mjcf.MODELS_DIR / "scene.xml"))
    ref = mjcf.build_model(P0)
    assert (m.nq, m.nv, m.nu, m.ngeom, m.nbody) == (ref.nq, ref.nv, ref.nu, ref.ngeom, ref.nbody)
    assert m.nsensordata == ref.nsensordata and np.all(m.sensor_intprm == ref.sensor_intprm)
    np.testing.assert_allclose(m.dof_damping, ref.dof_damping, rtol=1e-5)
    np.testing.assert_allclose(m.body_mass, ref.body_mass, rtol=1e-5)


def test_param_override_changes_model():
    a, b = mjcf.build_model(P0), mjcf.build_model(P_ALT)
    assert b.body_mass[b.body("chassis").id] == 10.0
    np.testing.assert_allclose(b.body_pos[b.body("chassis").id][2], 0.06)
    np.testing.assert_allclose(b.body_pos[b.body("wheel1").id][:2], [0.2, 0.3])
    g = _roller_geoms(a)[0]
    np.testing.assert_allclose(b.geom_size[g] / a.geom_size[g], 0.06 / 0.05, rtol=1e-6)
    p2 = P0.replace(k_a=0.02)
    gear, gain, bias = mjcf.motor_actuator_params(p2, mjcf.damping_split(p2, 1e-3))
    m2 = mjcf.build_model(p2)
    assert m2.actuator_gainprm[0, 0] == gain and m2.actuator_gear[0, 0] == gear
    assert math.isclose(m2.actuator_biasprm[0, 2], bias, rel_tol=1e-12)


def test_roller_geometry_ripple_is_small():
    geo = mjcf.roller_geometry(0.05)
    assert geo.ripple < 5e-5
    assert geo.b < geo.a and 0 < geo.d < 0.05
