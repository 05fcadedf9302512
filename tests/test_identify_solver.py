"""The fit's solvers and its own counts (docs/calibration.md, "How long a fit takes"): ``options.solver = "lm"``
(``mujoco.minimize.least_squares``, the damping schedule ``options.mu_factor``), ``options.fd_iterate``
(the iterations' difference scheme, the optimum's Jacobian in ``fd_scheme``'s), and identify.json's
``solver`` block (evaluations, Jacobians, runs, run-steps, the fit's own time)."""
from __future__ import annotations

import numpy as np
import pytest

from mecanum_twin.io.logfile import Log
from mecanum_twin.logs.excite import excitation
from mecanum_twin.logs.replay import predict
from mecanum_twin.model.params import Params
from mecanum_twin.studies.identify import FitError, fit, jacobian, parse_fit
from mecanum_twin.studies.identify.identifiability import fit_line
from mecanum_twin.studies.identify.run import identify_logs
from mecanum_twin.studies.identify.synthetic import ABC, TRUTH, exp_model, residual_of, spec_of
from test_identify import Counting


@pytest.mark.parametrize("mu_factor", [10.0, 10.0 ** 0.1])
def test_lm_solver_reaches_trf_optimum_and_counts_its_batches(mu_factor):
    """The "lm" solver finds the optimum trf finds (noisy data: the same least-squares point to 1e-6), and its
    counts are those of the batches it ran: one run a trial point, n (forward) a Jacobian."""
    y = exp_model(TRUTH) + np.random.default_rng(3).normal(0.0, 0.05, exp_model(TRUTH).shape)
    ref = fit(residual_of(exp_model, y), spec_of(ABC, fd_scheme="forward"))
    counted = Counting(residual_of(exp_model, y))
    res = fit(counted, spec_of(ABC, fd_scheme="forward", solver="lm", mu_factor=mu_factor))
    assert res.solver == "lm" and ref.solver == "trf" and res.status == "converged"
    assert np.allclose(res.values, ref.values, rtol=1e-6) and abs(res.cost - ref.cost) <= 1e-9 * ref.cost
    assert res.batches == len(counted.calls) and res.runs == sum(counted.calls)
    assert set(counted.calls) == {1, 3} and counted.calls.count(1) == res.nfev
    assert counted.calls.count(3) == res.njev       # the optimum's Jacobian is an accepted point's, cached
    assert res.wall_s > 0 and res.cpu_s > 0
    assert res.accepted[0] == 0 and set(res.accepted) <= set(res.trials)


def test_lm_budget():
    res = fit(residual_of(exp_model, exp_model(TRUTH)), spec_of(ABC, solver="lm", max_evaluations=2))
    assert res.status == "max_evaluations" and res.nfev <= 2 and res.J is not None


def test_fd_iterate_forward_keeps_the_central_jacobian_at_the_optimum():
    """Forward differences in the iterations (n runs a Jacobian), the optimum's Jacobian central: the one the
    intervals and flags use is, bit for bit, the central difference at the returned point."""
    y = exp_model(TRUTH)
    counted = Counting(residual_of(exp_model, y))
    s = spec_of(ABC, fd_scheme="central", fd_iterate="forward", solver="lm")
    res = fit(counted, s)
    assert res.status == "converged" and np.allclose(res.values, TRUTH, rtol=1e-6)
    assert counted.calls.count(3) == res.njev and counted.calls[-1] == 6 and counted.calls.count(6) == 1
    lo = np.array([p.z_bounds[0] for p in s.params])
    hi = np.array([p.z_bounds[1] for p in s.params])
    fz = lambda zs: residual_of(exp_model, y)([np.array([float(p.to_x(v)) for p, v in zip(s.params, z)])  # noqa: E731
                                               for z in zs])
    J, _ = jacobian(fz, res.z, res.residual, s.fd_step, lo, hi, "central")
    assert np.array_equal(res.J, J)


def test_solver_options_parsed_and_refused():
    s = parse_fit({"fit": ABC, "options": {"solver": "lm", "mu_factor": 4.0, "fd_iterate": "forward"}})
    assert (s.options.solver, s.options.mu_factor, s.fd_iterate, s.fd_scheme) == ("lm", 4.0, "forward", "forward")
    d = parse_fit({"plant": "mujoco", "fit": ABC})
    assert (d.options.solver, d.fd_iterate) == ("trf", "central")
    for options, match in (({"solver": "dogbox"}, r"options\.solver"), ({"mu_factor": 1.0}, r"options\.mu_factor"),
                           ({"fd_iterate": "backward"}, r"options\.fd_iterate")):
        with pytest.raises(FitError, match=match) as e:
            parse_fit({"fit": ABC, "options": options}, "fit.toml")
        assert "\n" not in str(e.value) and str(e.value).startswith("fit.toml")


def test_identify_json_reports_the_fit_itself():
    """identify.json's ``solver``: the fit's evaluations, Jacobians, runs and run-steps (each run's pieces'
    steps) and its own time, apart from the validation's replays, which the whole command's counts add."""
    P = Params()
    ex = excitation(seconds=3.0, dt=0.001, band=(2.0, 200.0), rest=0.2, seed=0)
    pr = predict(ex, "ideal", P.replace(k_a=P.k_a * 1.08, k_v=P.k_v * 1.3))
    log = Log(ex.t, ex.U, w=pr.w[0], pose=pr.pose[0], metadata={"control_period": 0.001})
    spec = parse_fit({"plant": "ideal", "fit": {"plant_params.k_a": {"lo": 0.005, "hi": 0.03, "log": True},
                                                "plant_params.k_v": {"lo": 1e-4, "hi": 1e-2, "log": True}},
                      "signals": {"w": {"noise": 0.01}, "pose": {"noise": 1e-4}}})
    res = identify_logs([log], spec, segment_s=1.0)
    c = res.to_json()["solver"]
    assert c["method"] == "trf" and c["rounds"] == len(res.idf.rounds)
    assert c["evaluations"] == res.idf.evaluations and c["runs"] == sum(r.runs for r in res.idf.rounds)
    fitted_steps = sum(b - a - 1 for a, b in res.pieces.fit[0].cut)      # 1 kHz log on a 1 ms step
    assert c["run_steps"] == c["runs"] * fitted_steps
    assert c["replays"] < res.replays                  # the validation's replays come after the fit's
    assert 0 < c["wall_s"] < res.wall_s and c["cpu_s"] > 0
    line = fit_line(c)
    assert line.startswith(f"fit (trf): {c['evaluations']} evaluations, {c['jacobians']} Jacobians, {c['runs']} runs")


def test_lm_stops_where_the_step_is_below_the_difference_step():
    """A residual with a jitter below the difference step (as the twin's contacts): "lm" does not run trial
    points closer to its current point than ``fd_step`` in every coordinate; it ends there, the estimate the
    point its last Jacobian was taken at (that Jacobian is the result's), fewer rejected trials than the 15 of
    mujoco.minimize's damping ramp from 0 to mu_max = 1e8 at mu_factor 10."""
    from mecanum_twin.studies.identify.synthetic import T

    y = exp_model(TRUTH)

    def jittery(vs):
        return [exp_model(v) - y + 1e-3 * np.sin(1e6 * (v[0] + v[1] + v[2]) + np.arange(T.size)) for v in vs]
    res = fit(jittery, spec_of(ABC, fd_step=1e-3, solver="lm"))
    assert res.status == "converged" and "shorter than the difference step 0.001" in res.message
    assert len(res.trials) - len(res.accepted) < 15
    assert res.history[res.accepted[-1]] == res.cost
