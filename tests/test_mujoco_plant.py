"""The MuJoCo twin as a batched Plant (open loop: voltages in), against the continuous model of eq. (2) and
the paper's conventions; each run of a batch gives the numbers of the same run alone."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from mecanum_twin.model.disturbances import NoDisturbance, Sinusoidal
from mecanum_twin.model.kinematics import rotation, world_to_robot
from mecanum_twin.model.params import D_matrix, E_matrix, ModelCoeffs, Params
from mecanum_twin.plants import make_plant

mujoco = pytest.importorskip("mujoco")   # the twin is optional: without MuJoCo these tests are skipped

from mecanum_twin.plants.mujoco.model import step_time_constant  # noqa: E402
from mecanum_twin.plants.mujoco.plant import MujocoPlant  # noqa: E402

P = Params()
A = P.l_1 + P.l_2          # lever that puts yaw rates in m/s (wheel-contact speed)
AXES = {"vx": np.array([1.0, 0, 0]), "vy": np.array([0, 1.0, 0]), "wz": np.array([0, 0, 1.0])}


def steady_voltages(p: Params, v_robot) -> np.ndarray:
    """Eq. (2) at constant robot-frame velocity (C q_v = 0 for pure translation or pure rotation, tau = D q_v):
    every wheel's motor torque vanishes, so U = (motor_damping / motor_gain) E v; (..., 4)."""
    return p.motor_damping / p.motor_gain * (np.asarray(v_robot, float) @ E_matrix(p).T)


class Const:
    """A constant world-frame disturbance, vectorized over time like mecanum_twin.model.disturbances."""

    def __init__(self, f):
        self.f = np.asarray(f, float)

    def __call__(self, t):
        t = np.asarray(t, float)
        return np.broadcast_to(self.f, t.shape + (3,)).copy()


def plant(B=1, p=P, dist=None, **kw):
    return MujocoPlant([p] * B, [dist or NoDisturbance()] * B, **kw)


def drive(pl, U, T, dt, q0=None, **reset):
    """Open loop from rest: (q, robot-frame velocity, chassis height) per control step, (N, B, ...)."""
    B = pl.batch_size
    pl.reset(np.tile([0.1, -0.2, 1.0], (B, 1)) if q0 is None else q0, np.zeros((B, 3)), **reset)
    out = []
    for k in range(round(T / dt)):
        pl.step(U, k * dt, dt)
        q = pl.measure()
        out.append((q, world_to_robot(q[:, 2], pl.info().q_v), pl.chassis_height()))
    return tuple(np.array(x) for x in zip(*out))


def test_make_plant_and_options():
    pl = make_plant("mujoco", [P], [NoDisturbance()], integration_step=5e-4)
    assert isinstance(pl, MujocoPlant) and pl.model.opt.timestep == 5e-4 and pl.batch_size == 1
    with pytest.raises(ValueError, match="bogus"):
        make_plant("mujoco", [P], [NoDisturbance()], integration_step=1e-3, bogus=1)
    with pytest.raises(ValueError, match="fidelity"):
        plant(fidelity="exact")
    with pytest.raises(ValueError, match="physics_step"):
        plant(physics_step=2e-3)
    with pytest.raises(ValueError, match="one disturbance per run"):
        MujocoPlant([P, P], [NoDisturbance()])


def test_reset_pose_frames_and_rest():
    """theta is the heading of y_c: the chassis x-axis in the world is R(theta) x_c (eq. 1); the robots rest
    on their wheels with the axles at ~r; theta keeps the branch given."""
    q0 = np.array([[0.3, -0.2, 2.0 + 4 * math.pi], [-1.0, 0.5, -0.7]])
    pl = plant(2)
    pl.reset(q0, np.zeros((2, 3)))
    np.testing.assert_allclose(pl.measure(), q0, atol=1e-12)
    for i in range(2):
        R = pl.data(i).xmat[pl.chassis_id].reshape(3, 3)
        np.testing.assert_allclose(R[:, :2], rotation(q0[i, 2])[:, :2], atol=1e-5)
    assert np.all(np.abs(pl.chassis_height() - P.r) < 1e-4)
    np.testing.assert_allclose(pl.info().q_v, 0, atol=1e-12)
    pl.step(np.zeros((2, 4)), 0.0, 0.1)                    # settled: they stay put
    np.testing.assert_allclose(pl.measure(), q0, atol=1e-6)


def test_step_holds_dt_as_physics_steps():
    pl = plant()
    pl.step(np.zeros((1, 4)), 0.0, 0.005)
    assert math.isclose(pl.data(0).time, 0.005, abs_tol=1e-12)
    with pytest.raises(ValueError, match="multiple"):
        pl.step(np.zeros((1, 4)), 0.0, 0.0015)


PHASES = {"in phase": np.zeros(4), "dephased": np.array([0.0, 0.17, 0.33, 0.5])}   # roller pitch is 0.63 rad


def test_kinematics_through_E():
    """Steady wheel voltages for a pure v_x, v_y or omega_z (through E) move the robot that way: cross-coupling
    under 2 % of the commanded speed (yaw rates through the lever l_1 + l_2), main axis within 3 %. Wheels in
    phase (symmetric) and with different roller phases (the asymmetric case): six runs in one batch."""
    cases = [(a, ph) for a in AXES for ph in PHASES]
    cmd = np.array([AXES[a] * (0.5 if a == "wz" else 0.15) for a, _ in cases])
    pl = plant(len(cases))
    _, v, _ = drive(pl, steady_voltages(P, cmd), 1.5, 0.005, wheel_angles=np.array([PHASES[ph] for _, ph in cases]))
    mean = v[100:].mean(0) * [1, 1, A]                     # after 0.5 s, in m/s at the wheels
    ref = cmd * [1, 1, A]
    for i, case in enumerate(cases):
        ax = int(np.argmax(np.abs(ref[i])))
        speed = abs(ref[i, ax])
        cross = np.delete(mean[i] - ref[i], ax)
        assert np.all(np.abs(cross) < 0.02 * speed), (case, cross)
        assert abs(mean[i, ax] / ref[i, ax] - 1) < 0.03, case


def _step_taus(fidelity):
    """Small voltage steps from rest on each axis (5 mm/s; 5 mrad/s), 1 ms physics step: twin time constant
    over the continuous model's 1/lam (eq. 2), and steady state over the command, per axis."""
    cmd = np.eye(3) * 0.005
    pl = plant(3, fidelity=fidelity)
    _, v, _ = drive(pl, steady_voltages(P, cmd), 0.03, 1e-3)
    tau = np.array([step_time_constant(1e-3, v[:, i, i]) for i in range(3)])
    ss = np.array([v[-6:, i, i].mean() / 0.005 for i in range(3)])
    return tau * ModelCoeffs.of(P).lam, ss


def test_default_time_constants_match_the_continuous_model():
    """The default twin (theta-method on the motor damping) at the default 1 ms step: each axis's open-loop
    time constant within 5 % of M_ii/D_ii, steady state within 3 % (linear response: small amplitude, so
    accelerations stay inside friction)."""
    ratio, ss = _step_taus("default")
    assert np.all(np.abs(ratio - 1) < 0.05), ratio
    assert np.all(np.abs(ss - 1) < 0.03), ss


def test_fast_setting_is_backward_euler():
    """fidelity='fast': backward Euler on the motor damping, tau' = h / ln(1 + h/tau) (docs/twin.md), which is
    what the fast setting documents as its bias; steady state unchanged."""
    ratio, ss = _step_taus("fast")
    x = 1e-3 * ModelCoeffs.of(P).lam
    np.testing.assert_allclose(ratio, x / np.log1p(x), rtol=0.03)
    assert np.all(ratio > 1.2)
    assert np.all(np.abs(ss - 1) < 0.03), ss


def test_payload_changes_dynamics_like_the_ideal():
    """set_payload(50) on one run of two: its time constant grows with M (eq. 3's M_C) as in eq. (2); the
    other run is untouched."""
    U = steady_voltages(P, np.tile([0.005, 0, 0], (2, 1)))
    pl = plant(2)
    pl.set_payload(np.array([50.0, 0.0]), np.array([True, False]))
    assert pl.params[0].payload_mass == 50.0 and pl.params[1].payload_mass == 0.0
    _, v, z = drive(pl, U, 0.06, 1e-3)                     # reset settles with the payload on
    assert z[0, 0] < z[0, 1]
    tau = [step_time_constant(1e-3, v[:, i, 0]) for i in range(2)]
    lam = [ModelCoeffs.of(P.replace(payload_mass=m)).lam[0, 0] for m in (50.0, 0.0)]
    assert tau[0] > 4 * tau[1]
    np.testing.assert_allclose(np.array(tau) * lam, 1.0, atol=0.05)


def test_batch_runs_equal_the_same_runs_alone():
    """A mixed batch (different chassis masses, disturbances, initial states, payload times, an inactive
    stretch) gives each run exactly (bit for bit) the numbers of the same run alone."""
    ps = [P, P.replace(m_1=12.0), P.replace(m_1=9.0), P]
    ds = [NoDisturbance(), Sinusoidal(), Const([3.0, -2.0, 0.5]), Sinusoidal(amplitude=(2.0, 1.0, 0.3))]
    q0 = np.array([[0.0, 0.0, 1.0], [0.2, -0.1, 2.5], [-0.3, 0.4, -1.0], [0.0, 0.1, 0.3]])
    v0 = np.array([[0.0, 0.0, 0.0], [0.05, 0.0, 0.1], [0.0, -0.05, 0.0], [0.02, 0.02, -0.2]])
    U = steady_voltages(P, np.array([[0.1, 0, 0], [0, 0.1, 0], [0.05, 0.05, 0.2], [0, 0, -0.5]]))
    payload_at = [None, 0.02, 0.05, 0.02]                 # [s]; 30 kg
    stopped = (3, 0.03, 0.05)                             # run 3 inactive in [0.03, 0.05)

    def run(idx):
        B = len(idx)
        pl = MujocoPlant([ps[i] for i in idx], [ds[i] for i in idx], threads=min(2, B))
        pl.reset(q0[idx], v0[idx])
        out = []
        for k in range(80):
            t = k * 1e-3
            hit = np.array([payload_at[i] is not None and math.isclose(t, payload_at[i]) for i in idx])
            if hit.any():
                pl.set_payload(np.full(B, 30.0), hit)
            active = np.array([not (i == stopped[0] and stopped[1] <= t < stopped[2]) for i in idx])
            pl.step(U[idx], t, 1e-3, active)
            inf = pl.info()
            out.append(np.concatenate([pl.measure(), inf.q_v, inf.wheel_speed, inf.slip, pl.chassis_height()[:, None]], 1))
        return np.array(out)                              # (steps, B, 15)

    together = run([0, 1, 2, 3])
    for i in range(4):
        np.testing.assert_array_equal(together[:, i], run([i])[:, 0])
    assert np.ptp(together[30:50, 3, :3], axis=0).max() == 0.0     # the inactive run held still
    assert np.abs(together[-1, 1] - together[-1, 3]).max() > 1e-3    # and the runs do differ


def test_same_sequence_as_one_mjdata():
    """The batch steps the MjData sequence: a plain MjData of the same model, stepped with mj_step from the
    plant's start state, ends bit-identical; the plant's slip equals the solver's own friction-row
    velocities (J qvel, normal-force-weighted) of that MjData's last step."""
    pl = plant(1, dist=Sinusoidal())
    pl.reset(np.array([[0.0, 0.0, 0.4]]), np.zeros((1, 3)))
    m, d = pl.models[0], pl.data(0)
    U = steady_voltages(P, [[0.15, 0.0, 0.3]])
    for k in range(100):
        pl.step(U, k * 1e-3, 1e-3)
        d.ctrl[:] = U[0]
        fx, fy, mz = Sinusoidal()(k * 1e-3)
        d.xfrc_applied[pl.chassis_id, [0, 1, 5]] = fx, fy, mz
        mujoco.mj_step(m, d)
    np.testing.assert_array_equal(pl.data(0).qpos, d.qpos)
    np.testing.assert_array_equal(pl.data(0).qvel, d.qvel)
    wheel = {g: int(m.geom(g).name[5]) - 1 for g in range(m.ngeom) if "_roller" in m.geom(g).name}
    num, den = np.zeros(4), np.zeros(4)
    for c in range(d.ncon):
        a, g = d.contact.efc_address[c], d.contact.geom[c]
        w = wheel.get(g[0], wheel.get(g[1]))
        num[w] += d.efc_force[a] * math.hypot(d.efc_vel[a + 1], d.efc_vel[a + 2])
        den[w] += d.efc_force[a]
    np.testing.assert_allclose(pl.info().slip[0], num / den, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("axis", ["vx", "vy"])
def test_vertical_ripple_under_half_a_millimetre(axis):
    _, _, z = drive(plant(), steady_voltages(P, AXES[axis] * 0.15)[None], 1.5, 0.005)
    assert np.ptp(z[40:]) < 5e-4


def test_disturbance_is_world_frame_force_and_torque():
    """A constant delta with the motors shorted (U = 0) gives the ideal model's steady velocity D^-1 delta
    (D of eq. 3 is isotropic in x, y, so this holds in the world frame at any heading)."""
    delta = np.array([8.0, -5.0, 1.0])
    pl = plant(dist=Const(delta))
    pl.reset(np.array([[0.0, 0.0, 0.7]]), np.zeros((1, 3)))
    for k in range(30):
        pl.step(np.zeros((1, 4)), k * 0.005, 0.005)
    np.testing.assert_allclose(pl.info().q_v[0], np.linalg.solve(D_matrix(P), delta), rtol=0.03)


def test_theta_is_unwrapped_over_turns():
    w = 4.0
    q, _, _ = drive(plant(), steady_voltages(P, [0, 0, w])[None], 2.5, 0.005, q0=np.array([[0.0, 0.0, 3.0]]))
    th = q[:, 0, 2]
    assert np.all(np.abs(np.diff(th)) < 0.1)
    assert th[-1] - 3.0 > 2 * math.pi + 3
    assert abs((th[-1] - th[100]) / (w * 2.0) - 1) < 0.03


def test_info_wheel_speeds_and_slip():
    """Cruising in x: wheel speeds follow E R^-1 qdot and the contacts roll (median slip << speed)."""
    pl = plant()
    pl.reset(np.zeros((1, 3)), np.zeros((1, 3)))
    slips, err = [], []
    for k in range(200):
        pl.step(steady_voltages(P, [[0.15, 0, 0]]), k * 0.005, 0.005)
        inf = pl.info()
        if k > 50:
            slips.append(inf.slip)
            err.append(inf.wheel_speed - world_to_robot(pl.measure()[:, 2], inf.q_v) @ E_matrix(P).T)
    assert np.nanmedian(slips) < 1e-3 * 0.15
    assert np.abs(err).max() < 0.02 * 0.15 / P.r
    assert inf.slip.shape == (1, 4) and inf.wheel_speed.shape == (1, 4) and inf.q_v.shape == (1, 3)


def test_view_without_display_is_a_clear_error(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(RuntimeError, match="no display"):
        plant(view=True)


def test_time_varying_disturbance_sees_physics_step_times():
    """delta(t) is applied at every physics step's own time, whatever the control period: a 4 ms square wave
    gives the same trajectory stepped at 1 ms or 5 ms, and differs from delta sampled once per 5 ms."""
    def square(t):
        t = np.asarray(t, float)
        s = np.where((t // 0.004) % 2 == 0, 20.0, -20.0)
        return np.stack([s, 0.5 * s, 0.1 * s], -1)

    def held(t):
        return square(np.floor(np.asarray(t) / 5e-3 + 1e-9) * 5e-3)

    runs = []
    for dist, dt in ((square, 1e-3), (square, 5e-3), (held, 5e-3)):
        pl = plant(dist=dist)
        pl.reset(np.array([[0.0, 0.0, 0.4]]), np.zeros((1, 3)))
        for k in range(round(0.1 / dt)):
            pl.step(np.zeros((1, 4)), k * dt, dt)
        runs.append(np.concatenate([pl.measure(), pl.info().q_v], 1))
    np.testing.assert_array_equal(runs[0], runs[1])
    assert np.abs(runs[2] - runs[1]).max() > 1e-6


def test_engine_time_is_the_time_inside_the_step_calls():
    """``engine_time_s`` counts only MuJoCo's step calls (the floor a loop is measured against); the loop hands
    each run its share of the batch's."""
    import time

    from mecanum_twin import load_scenario, simulate_batch

    pl = MujocoPlant([P, P], [NoDisturbance(), Sinusoidal()], threads=1)
    e0 = pl.engine_time_s
    assert e0 > 0                                         # reset's settling steps
    U = steady_voltages(P, np.array([[0.1, 0, 0], [0, 0.1, 0]]))
    t0 = time.perf_counter()
    for k in range(50):
        pl.step(U, k * 1e-3, 1e-3)
        pl.info()
    wall = time.perf_counter() - t0
    assert 0 < pl.engine_time_s - e0 < wall
    scs = [load_scenario("circle", {"plant": plant, "duration": 0.05}) for plant in ("mujoco", "mujoco")]
    for threads in (1, 2):                                # one part, or two side by side (their sum)
        batch = simulate_batch(scs, threads=threads)
        assert batch.engine_time_s > 0 and sum(r.engine_time_s for r in batch) == pytest.approx(batch.engine_time_s)
        # + the settling before the loop's clock starts
        assert batch.engine_time_s < threads * batch.wall_time_s + 1.0
    ideal = simulate_batch([load_scenario("circle", {"duration": 0.05})])
    assert ideal.engine_time_s == 0.0 and ideal[0].engine_time_s == 0.0


def test_slip_and_chassis_figures_only_for_kept_runs(monkeypatch):
    """The twin's per-step diagnostics are computed only when the loop keeps a run's series (a sweep keeps
    none), and a kept run's are the plant's figures of that step."""
    from mecanum_twin import load_scenario, simulate_batch

    calls = []
    slip = MujocoPlant.contact_slip
    monkeypatch.setattr(MujocoPlant, "contact_slip", lambda self: calls.append(1) or slip(self))
    monkeypatch.setenv("MECANUM_TWIN_COMPILED", "0")     # the Python loop calls the method (the compiled one
    scs = [load_scenario("circle", {"plant": "mujoco", "duration": 0.02}) for _ in range(2)]   # its kernel)
    simulate_batch(scs, keep=())
    assert calls == []
    res = simulate_batch(scs, keep=[1])
    assert len(calls) == len(res[1].t) and res[1].slip.shape == (len(res[1].t), 4)
    assert np.isfinite(res[1].diagnostics["chassis_height"]).all() and res[0].slip is None


def test_voltages_beyond_the_limit_are_refused_before_mujoco_sees_them():
    """A run commanding a voltage beyond CTRL_LIMIT (or a non-finite one) is not stepped and its heading turns
    NaN (so the loop stops it as diverged); the other runs of the batch step with their own voltages as alone."""
    from mecanum_twin.plants.mujoco.kernels import CTRL_LIMIT

    U = np.array([[2.0, -1.0, 3.0, 0.5], [2.0, -1.0, CTRL_LIMIT * 1.5, 0.5], [np.nan, 0.0, 0.0, 0.0]])
    pl, alone = plant(3), plant(1)
    pl.step(U, 0.0, 0.01)
    alone.step(U[:1], 0.0, 0.01)
    q = pl.measure()
    np.testing.assert_array_equal(q[0], alone.measure()[0])
    assert np.isnan(q[1:, 2]).all() and np.isfinite(q[1:, :2]).all()
    assert (pl.data(1).ctrl == 0).all() and pl.data(1).time == 0.0 < pl.data(0).time   # never stepped
    assert pl.data(1).warning[mujoco.mjtWarning.mjWARN_BADCTRL].number == 0
    pl.step(np.where(np.isfinite(U), U, 0.0), 0.01, 0.01, active=np.array([True, False, False]))
    assert pl.data(1).time == pl.data(2).time == 0.0


DIVERGING = """
from mecanum_twin import simulate, simulate_batch
from mecanum_twin.sim.scenario import build_scenario
from mecanum_twin.sim.simulate import build_blocks

def tw(**over):
    return build_scenario({"duration": 0.3, "plant": "mujoco", **over}, "twin.toml")

bad = tw(params={"c": [5000.0] * 3})                  # a tune candidate whose voltages grow without bound
r = simulate(bad)
print("compiled", r.status, len(r.t))
scs = [tw(), bad]
plant, _, _ = build_blocks(scs, threads=2)             # MuJoCo's pool: the Python loop
print("python", *[f"{r.status} {len(r.t)}" for r in simulate_batch(scs, plant=plant)])
"""


def test_a_diverging_twin_run_leaves_no_mujoco_warning_or_log(tmp_path):
    """MuJoCo warns on stderr and writes MUJOCO_LOG.TXT into the working directory when it is given a huge
    voltage (or the accelerations one causes): the twin stops the run first, on both loops."""
    import os
    import subprocess
    import sys

    root = str(Path(__file__).resolve().parents[1])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([root, os.environ.get("PYTHONPATH", "")])}
    out = subprocess.run([sys.executable, "-c", DIVERGING], cwd=tmp_path, env=env, capture_output=True, text=True,
                         timeout=900)
    assert out.returncode == 0, out.stderr
    compiled, python = (line.split(maxsplit=1)[1].split() for line in out.stdout.splitlines())
    assert compiled[0] == "diverged" and python[:2] == ["complete", "301"], out.stdout
    assert python[2:] == compiled, out.stdout        # stopped at the same step on both loops
    text = out.stdout + out.stderr
    assert "WARNING" not in text and "Nan, Inf" not in text, text
    assert list(tmp_path.iterdir()) == []
