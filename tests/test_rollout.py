"""The shared rollout room (mecanum_twin/sim/rollout.py): a batch restarted from measured states and driven by
held inputs over a grid gives each run's numbers alone, on both plants; the Python loop and the compiled drive
agree; an input kind that reads the plant's state plugs in through the same two members; eq. (4)'s inverse."""
from __future__ import annotations

import numpy as np
import pytest

from mecanum_twin.model.disturbances import NoDisturbance
from mecanum_twin.model.kinematics import wheel_speeds
from mecanum_twin.model.params import E_matrix, Params
from mecanum_twin.plants import make_plant
from mecanum_twin.sim.loop import COMPILED_ENV
from mecanum_twin.sim.rollout import HeldVoltages, rollout, velocity_from_wheels

H = 1e-3
PARAMS = [Params(), Params(m_1=12.0), Params(R_a=2.1)]


def _start(B, seed=0):
    """Measured states: poses and wheel speeds in E's column space (a twist through eq. 4)."""
    rng = np.random.default_rng(seed)
    q0 = np.column_stack([rng.normal(0, 1, B), rng.normal(0, 1, B), rng.uniform(-3, 3, B)])
    qv0 = np.stack([velocity_from_wheels(PARAMS[b % 3], q0[b, 2], E_matrix(PARAMS[b % 3]) @ rng.normal(0, 0.2, 3))
                    for b in range(B)])
    return q0, qv0


def _drive(kind, runs, U, q0, qv0, grid, wheels=False, inputs=None):
    pl = make_plant(kind, [PARAMS[b % 3] for b in runs], [NoDisturbance() for _ in runs], integration_step=H)
    try:
        return rollout(pl, q0[runs], qv0[runs], grid, H, inputs or HeldVoltages(np.ascontiguousarray(U[:, runs])),
                       carried=[PARAMS[b % 3].payload_mass for b in runs], wheels=wheels)
    finally:
        pl.close()


@pytest.mark.parametrize("kind", ["ideal", "mujoco"])
def test_a_batch_of_restarts_gives_each_run_alone(kind):
    if kind == "mujoco":
        pytest.importorskip("mujoco")
    B, J = 3, 121
    q0, qv0 = _start(B)
    U = np.random.default_rng(1).normal(0, 3, (J, B, 4))
    grid = np.arange(J)
    wheels = kind == "mujoco"
    batch = _drive(kind, list(range(B)), U, q0, qv0, grid, wheels)
    assert batch.steps == J - 1 and not batch.interrupted and np.isfinite(batch.pose).all()
    if kind == "ideal":                        # restarted exactly where asked (the twin settles onto its wheels)
        np.testing.assert_array_equal(batch.pose[0], q0)
    for b in range(B):
        alone = _drive(kind, [b], U, q0, qv0, grid, wheels)
        np.testing.assert_array_equal(alone.pose[:, 0], batch.pose[:, b])
        np.testing.assert_array_equal(alone.q_v[:, 0], batch.q_v[:, b])
        if wheels:
            np.testing.assert_array_equal(alone.w[:, 0], batch.w[:, b])
    assert not np.array_equal(batch.pose[-1, 0] - q0[0], batch.pose[-1, 1] - q0[1])


class _AskedEachStep:
    """An input kind whose voltages come from the plant's state at each step (as a motor driver's would):
    here the held voltages plus zero times the plant's velocity, so it must give HeldVoltages' numbers."""

    kind = "test"
    table = None

    def __init__(self, U):
        self.U, self.asked = U, 0

    def voltages(self, j, plant):
        self.asked += 1
        return self.U[j] + 0.0 * plant.info().q_v[:, :1]


def test_an_input_kind_that_reads_the_state_runs_the_python_loop(monkeypatch):
    B, J = 2, 41
    q0, qv0 = _start(B, seed=3)
    U = np.random.default_rng(4).normal(0, 3, (J, B, 4))
    grid = np.arange(J) * 2                       # a 2 ms grid of 1 ms steps' plant
    monkeypatch.setenv(COMPILED_ENV, "1")
    held = _drive("ideal", [0, 1], U, q0, qv0, grid)
    asked = _AskedEachStep(U)
    got = _drive("ideal", [0, 1], U, q0, qv0, grid, inputs=asked)
    assert asked.asked == J - 1
    np.testing.assert_array_equal(got.pose, held.pose)
    monkeypatch.setenv(COMPILED_ENV, "0")
    np.testing.assert_array_equal(_drive("ideal", [0, 1], U, q0, qv0, grid).q_v, held.q_v)


def test_velocity_from_wheels_inverts_eq_4():
    p = Params(l_1=0.3, r=0.06)
    v = np.array([0.2, -0.1, 0.7])                # robot frame
    theta = 0.4
    w = E_matrix(p) @ v
    q_v = velocity_from_wheels(p, theta, w)
    s, c = np.sin(theta), np.cos(theta)           # eq. (1): R = [[s, c, 0], [-c, s, 0], [0, 0, 1]]
    np.testing.assert_allclose(q_v, [s * v[0] + c * v[1], -c * v[0] + s * v[1], v[2]], rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(wheel_speeds(p, theta, q_v), w, rtol=1e-13)
