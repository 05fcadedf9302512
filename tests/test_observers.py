"""Observer convergence on known signals: the nominal model's own trajectory."""
import numpy as np
import pytest

from mecanum_twin.model.disturbances import NoDisturbance
from mecanum_twin.model.kinematics import VoltageMap
from mecanum_twin.blocks.observers import HOSMO, ExactObserver, HighGainObserver, power_sign
from mecanum_twin.model.params import ModelCoeffs, Params
from mecanum_twin.plants.ideal import IdealPlant

P = Params()
T = 1e-3


def _drive(observer, delta=None, seconds=3.0, v0_guess=(0.2, -0.2, 0.5)):
    """Drive the ideal plant with smooth voltages; return times, true velocities and estimates."""
    plant = IdealPlant(P, delta or NoDisturbance(), max_step=T)
    plant.reset([[0.0, 0.5, -1.0]], [[0.0, 0.0, 0.0]])       # a batch of one: (1, 3)
    vmap = VoltageMap(P)
    est = observer.reset(plant.measure() + 1e-3, np.array([v0_guess]))   # wrong initial estimate
    out = []
    tau = np.zeros((1, 3))
    for k in range(int(seconds / T)):
        t = k * T
        if k:
            est = observer.update(plant.measure(), tau, T, q_v_true=plant.info().q_v)
        out.append((t, plant.info().q_v[0].copy(), est.q_v[0].copy(), est.q[0].copy(), plant.measure()[0].copy(),
                    est))
        tau = np.array([[300 * np.sin(t), 200 * np.cos(0.7 * t), 40 * np.sin(1.3 * t)]])
        plant.step(vmap.voltage(plant.measure()[:, 2], tau), t, T)
    return out


def test_power_sign():
    assert np.allclose(power_sign(np.array([-4.0, 0.0, 9.0]), 0.5), [-2.0, 0.0, 3.0])


@pytest.mark.parametrize("cls", [HighGainObserver, HOSMO])
def test_velocity_estimate_converges(cls):
    run = _drive(cls(P), seconds=4.0)
    e0 = np.abs(run[0][1] - run[0][2]).max()
    late = np.max([np.abs(qv - qvh) for t, qv, qvh, *_ in run if t > 3.0], axis=0)
    pos = max(np.abs(q - qh).max() for t, _, _, qh, q, _ in run if t > 3.0)
    assert e0 > 0.1
    if cls is HOSMO:
        # nominal model: only the discrete sign term's chatter is left, one step of l3 L sgn(e) through z1
        bound = 2 * np.asarray(P.hosmo_lambda[2]) * np.asarray(P.hosmo_L) * T**2
        assert np.all(late < bound + 1e-6)
    else:
        assert np.all(late < 1e-6)          # linear observer on the exact model: exact up to rounding
    assert pos < 1e-7


def test_hgo_error_decays_exponentially():
    # eigenvalues of A0 are (1/eps) x those of F = [[-a1, 1], [-a2, 0]] (Theorem 1); with the stiff f the
    # estimate error must shrink by orders of magnitude within 0.5 s
    run = _drive(HighGainObserver(P), seconds=1.0)
    err = np.array([np.abs(qv - qvh).max() for _, qv, qvh, *_ in run])
    assert err[500] < 1e-3 * err[0]


def test_hgo_bias_under_unmodelled_disturbance():
    # the HGO runs on the nominal model: a constant force delta leaves the predicted steady bias
    # e_v = g delta h1 / (h2 + lam h1) (from the error dynamics, eq. 10 with f linear)
    d = np.array([10.0, 0.0, 0.0])
    run = _drive(HighGainObserver(P), delta=lambda t: np.broadcast_to(d, np.shape(t) + (3,)).copy(), seconds=3.0)
    m = ModelCoeffs.of(P)
    h1, h2 = P.alpha_1 / P.eps, P.alpha_2 / P.eps**2
    expect = m.g[0, 0] * d[0] * h1 / (h2 + m.lam[0, 0] * h1)
    t, qv, qvh, *_ = run[-1]
    assert (qv - qvh)[0] == pytest.approx(expect, rel=0.02)


def test_hosmo_estimates_perturbation():
    d = np.array([10.0, -6.0, 2.0])
    obs = HOSMO(P)
    run = _drive(obs, delta=lambda t: np.broadcast_to(d, np.shape(t) + (3,)).copy(), seconds=4.0)
    g = ModelCoeffs.of(P).g[0]
    assert np.allclose(obs.z2[0], g * d, rtol=0.05, atol=1e-3)   # z2: the lumped perturbation estimate
    assert np.abs(run[-1][1] - run[-1][2]).max() < 1e-4


def test_exact_observer_passes_truth():
    run = _drive(ExactObserver(P), seconds=0.1)
    assert all(np.array_equal(qv, qvh) for t, qv, qvh, *_ in run[1:])
