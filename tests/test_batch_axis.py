"""The batch convention of plants/base.py, the same on both plants: a single Params is a batch of one, one
disturbance may serve every run, the payload and the initial state broadcast, one shape per figure; the
plants' steps (the ideal model's max_step, a maximum; the twin's physics_step, exact); MuJoCo imported only
with the twin."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from mecanum_twin.model.disturbances import NoDisturbance, Sinusoidal
from mecanum_twin.model.params import Params
from mecanum_twin.plants import make_plant
from mecanum_twin.plants.ideal import IdealPlant

P = Params()
T = 0.005
Q0 = np.array([0.1, -0.2, 1.0])
KINDS = ("ideal", "mujoco")


def _u(k: int, B: int) -> np.ndarray:
    """Voltages of step k for B runs (run i scaled by 1 + i/2, so runs differ)."""
    return np.outer(1.0 + 0.5 * np.arange(B), 30 * np.sin(0.7 * k + np.arange(4)))


def _drive(pl, steps: int = 20, q0=Q0, payload_at: int | None = None, payload=None) -> np.ndarray:
    """Open loop from ``q0`` at rest: the poses and velocities after each control step, (steps, B, 6)."""
    B = pl.batch_size
    pl.reset(q0, np.zeros(3) if np.ndim(q0) == 1 else np.zeros((B, 3)))
    out = []
    for k in range(steps):
        if k == payload_at:
            pl.set_payload(*payload)
        pl.step(_u(k, B), k * T, T)
        out.append(np.concatenate([pl.measure(), pl.info().q_v], 1))
    return np.array(out)


def _plant(kind, params, disturbances, step=None, **kw):
    if kind == "mujoco":
        pytest.importorskip("mujoco")
    return make_plant(kind, params, disturbances, integration_step=step or (T if kind == "ideal" else 1e-3), **kw)


@pytest.mark.parametrize("kind", KINDS)
def test_single_params_is_a_batch_of_one(kind):
    one = _plant(kind, P, Sinusoidal())
    listed = _plant(kind, [P], [Sinusoidal()])
    assert one.params == listed.params == (P,) and one.batch_size == 1
    np.testing.assert_array_equal(_drive(one), _drive(listed))


@pytest.mark.parametrize("kind", KINDS)
def test_shared_disturbance_pose_and_payload_broadcast(kind):
    """One disturbance for two runs, a (3,) pose and a scalar payload give the numbers of the per-run forms."""
    ps = [P, P.replace(m_1=9.0)]
    shared = _drive(_plant(kind, ps, Sinusoidal()), q0=Q0, payload_at=5, payload=(30.0, True))
    per_run = _drive(_plant(kind, ps, [Sinusoidal(), Sinusoidal()]), q0=np.tile(Q0, (2, 1)),
                     payload_at=5, payload=(np.array([30.0, 30.0]), np.array([True, True])))
    np.testing.assert_array_equal(shared, per_run)
    assert not np.array_equal(shared[:, 0], shared[:, 1])     # the two runs do differ


@pytest.mark.parametrize("kind", KINDS)
def test_batch_refusals_are_the_same(kind):
    with pytest.raises(ValueError, match="one disturbance per run: 2 parameter sets, 1 disturbances"):
        _plant(kind, [P, P], [NoDisturbance()])
    with pytest.raises(TypeError, match="Params"):
        _plant(kind, [], [])
    with pytest.raises(TypeError, match="Params"):
        _plant(kind, {"m_1": 1.0}, NoDisturbance())
    with pytest.raises(ValueError, match="bogus"):          # options through blocks.check_options
        _plant(kind, P, NoDisturbance(), bogus=1)


def test_ideal_max_step_is_a_maximum():
    """Each period is cut into the fewest equal sub-steps no longer than max_step: 0.4 ms and 0.35 ms both give
    3 sub-steps of T/3 for T = 1 ms, and the same numbers; a max_step that divides T (within rounding) is used
    as it is; one longer than T gives one step."""
    dt = 1e-3

    def substeps(h):
        c = IdealPlant(P, NoDisturbance(), max_step=h)._substeps(dt)
        return c.n, c.h
    assert substeps(4e-4) == substeps(3.5e-4) == (3, dt / 3)
    assert substeps(dt / 3)[0] == 3 and substeps(2.5e-4)[0] == 4 and substeps(5e-4)[0] == 2
    assert substeps(1e-3) == substeps(0.02) == (1, dt)

    def run(h):
        pl = IdealPlant(P, Sinusoidal(), max_step=h)
        pl.reset(Q0, np.zeros(3))
        for k in range(50):
            pl.step(_u(k, 1), k * dt, dt)
        return pl.x
    np.testing.assert_array_equal(run(4e-4), run(3.5e-4))
    assert not np.array_equal(run(4e-4), run(5e-4))


def test_make_plant_gives_integration_step_to_each_plant_as_its_own():
    assert make_plant("ideal", P, NoDisturbance(), integration_step=4e-4).max_step == 4e-4
    pytest.importorskip("mujoco")
    tw = make_plant("mujoco", P, NoDisturbance(), integration_step=5e-4)
    assert tw.h == 5e-4 and all(m.opt.timestep == 5e-4 for m in tw.models)


def test_twin_physics_step_is_exact():
    """The twin's physics_step is MuJoCo's time step: a period is a whole number of them (run alone: the time
    advanced), anything else is refused, as is a step over the twin's bound."""
    pytest.importorskip("mujoco")
    from mecanum_twin.plants.mujoco.plant import MujocoPlant  # noqa: PLC0415
    from mecanum_twin.plants.mujoco.options import MUJOCO_MAX_STEP  # noqa: PLC0415

    pl = MujocoPlant(P, NoDisturbance(), physics_step=2.5e-4)
    pl.step(np.zeros((1, 4)), 0.0, 1e-3)
    assert pl.data(0).time == pytest.approx(1e-3, abs=1e-15)
    with pytest.raises(ValueError, match="multiple of the physics step"):
        pl.step(np.zeros((1, 4)), 1e-3, 1.1e-3)
    with pytest.raises(ValueError, match="physics_step"):
        MujocoPlant(P, NoDisturbance(), physics_step=2 * MUJOCO_MAX_STEP)


def test_chassis_height_has_one_shape():
    """chassis_height() and chassis_tilt() are (B,), a value per run; as logged diagnostics they are the same
    values as (B, 1) columns."""
    pytest.importorskip("mujoco")
    pl = make_plant("mujoco", [P, P.replace(m_1=20.0)], NoDisturbance(), integration_step=1e-3)
    h, tilt = pl.chassis_height(), pl.chassis_tilt()
    assert h.shape == tilt.shape == (2,)
    assert np.all(np.abs(h - P.r) < 1e-4) and h[1] < h[0]      # the heavier robot sinks a little more
    figs = pl._chassis_figures()
    np.testing.assert_array_equal(figs["chassis_height"], h[:, None])
    np.testing.assert_array_equal(figs["chassis_tilt"], tilt[:, None])


def _python(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)


def test_package_does_not_import_mujoco():
    r = _python("import sys, mecanum_twin, mecanum_twin.sim.scenario, mecanum_twin.plants, mecanum_twin.plants.mujoco, "
                "mecanum_twin.cli.main\n"
                "from mecanum_twin.plants import PLANT_OPTIONS\n"
                "print(sorted(m for m in sys.modules if m == 'mujoco' or m.startswith('mujoco.')))")
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"


def test_missing_mujoco_is_a_one_line_error(tmp_path):
    """With MuJoCo unimportable, the ideal plant still runs and ``--plant mujoco`` is refused in one line."""
    run = f"['run', 'circle', '--set', 'duration=0.01', '--quiet', '--out', {str(tmp_path)!r}"
    r = _python("import sys\nsys.modules['mujoco'] = None\n"
                "from mecanum_twin.cli.main import main\n"
                f"assert main({run}]) == 0\n"
                f"sys.exit(main({run}, '--plant', 'mujoco']))")
    assert r.returncode == 2, r.stderr
    assert "cannot import the MuJoCo plant" in r.stderr and "Traceback" not in r.stderr
