"""Identification machinery (issue 18; docs/calibration.md): the fit file, the batched Jacobian, the solver, the
95 % intervals (with their coverage over repeated noisy data sets) and the identifiability flags.

Most tests use small synthetic residual models (no plant). The end-to-end tests drive the plants open loop with
:mod:`mecanum_twin.studies.identify.synthetic`'s program and rollout (the benchmark's identify_checks uses the
same)."""
from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.stats import binom

from mecanum_twin.studies.identify import (FD_STEP, FitError, ResidualError, analyze, fit, identify, intervals, jacobian,
    load_fit, params_residual, parse_fit, signal_weights, weighted_residual)
from mecanum_twin.model.params import E_matrix, Params
from mecanum_twin.io.tomlfile import InputError
from mecanum_twin.studies.identify.synthetic import (ABC, DT, N_STEPS, TRUTH, T, coverage, exp_model,
    program as _program, residual_of, rollout as _rollout, spec_of)

# ------------------------------------------------------------------ 1. the fit file
def test_fit_file_parsed(tmp_path):
    f = tmp_path / "fit.toml"
    f.write_text('plant = "mujoco"\n[fit]\n"plant_params.m_1" = { lo = 4.0, hi = 12.0 }\n'
                 '"plant_params.k_v" = { lo = 1e-4, hi = 1e-2, log = true }\n'
                 '"plant_params.J_m" = { lo = 1e-7, hi = 5e-6, log = true, init = 5.7e-7 }\n'
                 '"plant_params.k_a_scale[2]" = { lo = 0.8, hi = 1.2 }\n'
                 '[fit.plant_params]\nF_c = { lo = 0.0, hi = 0.5 }\n'
                 '[signals]\nw = { noise = 0.05 }\ntheta = { noise = 0.002, weight = 2.0 }\n'
                 '[options]\nsegment = 2.0\nmax_evaluations = 30\ntolerance = 1e-10\nsigma = "given"\n')
    s = load_fit(f)
    assert s.plant == "mujoco" and s.labels == ["m_1", "k_v", "J_m", "k_a_scale[2]", "F_c"]
    assert s.fd_step == FD_STEP["mujoco"] == 1e-3 and load_fit(f, plant="ideal").fd_step == FD_STEP["ideal"]
    assert s.fd_scheme == "central" and load_fit(f, plant="ideal").fd_scheme == "forward"
    m1, kv, jm, ka2, fc = s.params
    assert (m1.init, m1.nominal, kv.log, jm.init, ka2.index, ka2.init, fc.init) == (7.0, 7.0, True, 5.7e-7, 2, 1.0, 0.0)
    assert s.options.segment == 2.0 and s.options.max_evaluations == 30 and s.options.sigma == "given"
    p = s.to_params([8.0, 2e-3, 1e-6, 0.9, 0.1])
    assert p.m_1 == 8.0 and p.k_a_scale == (1.0, 1.0, 0.9, 1.0) and p.F_c == 0.1
    assert p.J_1 == Params(m_1=8.0).J_1           # a derived J_1 moves with m_1
    w = signal_weights(s, ["w1", "theta", "x"], default_noise={"x": 0.01})
    assert w == {"w1": 1 / 0.05, "theta": 2.0 / 0.002, "x": 1 / 0.01}
    r = weighted_residual({"w1": np.array([1.0, 2.0]), "theta": np.zeros(2), "x": np.ones(2)},
                          {"w1": np.array([0.9, np.nan]), "theta": np.zeros(2), "x": np.zeros(2)}, w)
    assert np.allclose(r, [0.1 / 0.05, 0, 0, 100, 100])


def test_scaled_space():
    """z = 1 at init; a step dz is a relative change of about dz (log: exactly a factor e^dz); linear at init 0
    is scaled by the bounds' width."""
    s = spec_of(ABC)
    a, b, c = s.params
    for p in s.params:
        assert p.to_z(p.init) == 1.0 and np.isclose(p.to_x(p.to_z(p.init * 1.3 + 0.01)), p.init * 1.3 + 0.01)
    assert np.isclose(a.to_x(1.0 + 1e-3) / a.init, np.exp(1e-3))
    assert np.isclose(c.to_x(1.0 + 1e-3) - c.init, 1e-3 * 0.5)
    c0 = parse_fit({"fit": {"plant_params.F_c": {"lo": 0.0, "hi": 0.4}}}).params[0]
    assert c0.init == 0.0 and c0.ref == 0.4 and np.isclose(c0.to_x(1.5), 0.2)
    assert a.to_x(100.0) == a.hi and a.to_x(100.0, clip=False) > a.hi


@pytest.mark.parametrize("fit_table, options, match", [
    ({"plant_params.mass": {"lo": 1, "hi": 2}}, {}, r"fit\.plant_params\.mass: unknown; allowed: m_1, m_2"),
    ({"plant_params.eps": {"lo": 0.01, "hi": 0.1}}, {}, "a controller or observer gain"),
    ({"params.m_1": {"lo": 1, "hi": 2}}, {}, "not a fittable key"),
    ({"plant_params.m_1": {"lo": 9.0, "hi": 4.0}}, {}, "lo = 9 is not below hi = 4"),
    ({"plant_params.m_1": {"lo": 4.0, "hi": 4.0}}, {}, "lo = 4 is not below hi = 4"),
    ({"plant_params.m_1": {"lo": 4.0, "hi": 12.0, "init": 13.0}}, {}, r"m_1\.init: 13 is outside the bounds"),
    ({"plant_params.m_1": {"lo": 8.0, "hi": 12.0}}, {}, "the nominal value 7 .* is outside the bounds"),
    ({"plant_params.F_c": {"lo": -1.0, "hi": 1.0}}, {}, r"F_c\.lo: -1 is out of range; allowed: >= 0"),
    ({"plant_params.m_1": {"lo": 0.0, "hi": 12.0}}, {}, r"m_1\.lo: 0 is out of range; allowed: > 0"),
    ({"plant_params.F_c": {"lo": 0.0, "hi": 1.0, "log": True}}, {}, "a log scale needs lo > 0"),
    ({"plant_params.k_a_scale": {"lo": 0.8, "hi": 1.2}}, {}, r"fit its entries, plant_params\.k_a_scale\[0\]"),
    ({"plant_params.k_a_scale[4]": {"lo": 0.8, "hi": 1.2}}, {}, r"index 4 is out of range; allowed: 0 \.\. 3"),
    ({"plant_params.m_1[0]": {"lo": 1, "hi": 9}}, {}, "a scalar: no"),
    ({"plant_params.m_1": {"lo": 1}}, {}, r"m_1\.hi: missing"),
    ({"plant_params.m_1": {"lo": 1, "hi": 9, "scale": "log"}}, {}, r"m_1\.scale: unknown key; allowed: hi, init"),
    ({"plant_params.m_1": 5.0}, {}, "expected a table"),
    ({}, {}, "empty: name at least one"),
    ({"plant_params.m_1": {"lo": 1, "hi": 9}}, {"iterations": 5}, r"options\.iterations: unknown key"),
    ({"plant_params.m_1": {"lo": 1, "hi": 9}}, {"fd_step": 0.0}, r"options\.fd_step: 0 is out of range"),
    ({"plant_params.m_1": {"lo": 1, "hi": 9}}, {"sigma": "known"}, "unknown value 'known'; allowed: fit, given"),
])
def test_bad_fit_files(fit_table, options, match):
    with pytest.raises(FitError, match=match) as e:
        parse_fit({"plant": "ideal", "fit": fit_table, "options": options}, "f.toml")
    assert isinstance(e.value, InputError) and "\n" not in str(e.value) and str(e.value).startswith("f.toml: ")


def test_bad_fit_files_top_level(tmp_path):
    for raw, match in (({"fit": {}, "plant": "gazebo"}, "plant: unknown value 'gazebo'; allowed: ideal, mujoco"),
                       ({"plant": "ideal"}, "fit: missing"),
                       ({"fit": {"plant_params.m_1": {"lo": 1, "hi": 9}}, "bounds": 1}, "bounds: unknown key"),
                       ({"fit": {"plant_params.m_1": {"lo": 1, "hi": 9}}, "signals": {"w5": {"noise": 1}}},
                        r"signals\.w5: unknown key"),
                       ({"fit": {"plant_params.m_1": {"lo": 1, "hi": 9}}, "signals": {"w": {"noise": 0}}},
                        r"signals\.w\.noise: 0 is out of range"),
                       ({"fit": {"plant_params.m_1": {"lo": 1, "hi": 9}},
                         "signals": {"w": {"noise": 1}, "w2": {"noise": 1}}}, "w2 is given twice")):
        with pytest.raises(FitError, match=match):
            parse_fit(raw, "f.toml")
    with pytest.raises(FitError, match="fit file not found"):
        load_fit(tmp_path / "none.toml")
    (tmp_path / "bad.toml").write_text("[fit\n")
    with pytest.raises(FitError, match="not valid TOML"):
        load_fit(tmp_path / "bad.toml")


# ------------------------------------------------------------------ 2. the batched Jacobian and the solver
class Counting:
    """A residual that records the size of every batch it is called with."""

    def __init__(self, fn):
        self.fn, self.calls = fn, []

    def __call__(self, vs):
        self.calls.append(len(vs))
        return self.fn(vs)


def test_jacobian_is_one_batch_and_bit_identical_to_one_at_a_time():
    y = exp_model(TRUTH)
    s = spec_of(ABC)
    lo, hi = (np.array([p.z_bounds[k] for p in s.params]) for k in (0, 1))
    fz_of = lambda f: (lambda zs: f([np.array([p.to_x(zi) for p, zi in zip(s.params, z)]) for z in zs]))  # noqa
    z = np.array([1.0, 1.0, hi[2]])      # at init (where 1 + h - 1 < 1 - (1 - h)); the third at its upper bound
    for scheme, n_runs in (("forward", 4), ("central", 7)):
        seen = []
        batched = Counting(lambda vs: seen.extend(vs) or residual_of(exp_model, y)(vs))
        J, r0 = jacobian(fz_of(batched), z, None, 1e-6, lo, hi, scheme)
        if scheme == "forward":     # up where there is room (rounding of z +- h must not turn it), down at hi
            zs = [np.array([p.to_z(x) for p, x in zip(s.params, v)]) for v in seen[1:]]
            assert zs[0][0] > z[0] and zs[1][1] > z[1] and zs[2][2] < z[2]
        assert batched.calls == [n_runs]          # r0 and every column in ONE call
        single = Counting(residual_of(exp_model, y))
        J1, r1 = jacobian(lambda zs: [fz_of(single)([zi])[0] for zi in zs], z, None, 1e-6, lo, hi, scheme)
        assert single.calls == [1] * n_runs and np.array_equal(J, J1) and np.array_equal(r0, r1)
        a, b, c = (s.params[k].to_x(z[k]) for k in range(3))
        exact = np.stack([a * np.exp(-b * T), -a * b * T * np.exp(-b * T), np.full(T.size, s.params[2].ref)], 1)
        assert np.allclose(J, exact, rtol=1e-4, atol=1e-6)
    J2, _ = jacobian(fz_of(residual_of(exp_model, y)), z, r0, 1e-6, lo, hi)     # r0 given: n runs only
    assert np.array_equal(J2, jacobian(fz_of(residual_of(exp_model, y)), z, None, 1e-6, lo, hi)[0])


@pytest.mark.parametrize("speculative, scheme", [(False, "forward"), (True, "forward"), (False, "central")])
def test_fit_recovers_identifiable_parameters_and_counts_batches(speculative, scheme):
    counted = Counting(residual_of(exp_model, exp_model(TRUTH)))
    s = spec_of(ABC, speculative=speculative, fd_scheme=scheme)
    res = fit(counted, s)
    assert res.status == "converged" and np.allclose(res.values, TRUTH, rtol=1e-7)
    assert res.batches == len(counted.calls) and res.runs == sum(counted.calls)
    n_jac = 3 if scheme == "forward" else 6
    if speculative:     # each trial point's batch holds the Jacobian's points too: one batch per evaluation
        assert set(counted.calls) == {1 + n_jac} and len(counted.calls) == res.nfev
    else:               # a trial point alone, or a whole Jacobian (3 columns, or 6 points central) in one batch
        assert set(counted.calls) == {1, n_jac} and counted.calls.count(n_jac) == res.njev


def test_budget_bounds_and_interrupt():
    y = exp_model(TRUTH)
    res = fit(residual_of(exp_model, y), spec_of(ABC, max_evaluations=2))
    assert res.status == "max_evaluations" and res.nfev <= 2
    # the truth's c = 1.2 lies above hi = 1.0: the estimate stops at the bound (trf stays strictly inside)
    res = fit(residual_of(exp_model, y), spec_of(ABC | {"plant_params.F_c": {"lo": 0.0, "hi": 1.0, "init": 0.5}}))
    assert 1.0 - 1e-9 < res.values[2] <= 1.0
    # Ctrl-C inside the 6th batch: the best point evaluated so far comes back, marked interrupted
    calls = []

    def interrupted(vs):
        calls.append(1)
        if len(calls) == 6:
            raise KeyboardInterrupt
        return residual_of(exp_model, y)(vs)
    res = fit(interrupted, spec_of(ABC))
    start = 0.5 * float(np.sum((exp_model(spec_of(ABC).init_values()) - y) ** 2))
    assert res.status == "interrupted" and res.cost < start and res.J is None
    assert np.isclose(res.cost, 0.5 * np.sum((exp_model(res.values) - y) ** 2))
    calls.clear()
    idf = identify(interrupted, spec_of(ABC))
    assert idf.status == "interrupted" and all(v["ci95"] is None for v in idf.parameters().values())


def test_broken_residual_is_named():
    y = exp_model(TRUTH)
    with pytest.raises(ResidualError, match=r"not finite \(a run diverged\?\) at m_1 = 5, r_e = 2, F_c = 0.5"):
        fit(lambda vs: [np.full(T.size, np.nan) for _ in vs], spec_of(ABC))
    with pytest.raises(ResidualError, match="has 39 entries, not 40"):
        fit(lambda vs: [(exp_model(v) - y)[: 40 if v[0] == 5.0 else 39] for v in vs], spec_of(ABC))
    with pytest.raises(ResidualError, match="returned 1 vectors for 3 parameter sets"):
        fit(lambda vs: [exp_model(vs[0]) - y], spec_of(ABC))


# ------------------------------------------------------------------ 3. identifiability
def test_intervals_formula():
    """Linear model y = X b + e: the textbook interval b_j +- t_{m-n} s sqrt((X^T X)^-1_jj), s^2 = SSR/(m-n);
    a parameter on a null eigenvector gets an infinite interval, one off it a finite one."""
    rng = np.random.default_rng(3)
    X = rng.standard_normal((30, 3))
    r = rng.standard_normal(30)
    cov, half = intervals(r, X)
    s2 = r @ r / 27
    from scipy.stats import norm, t
    assert np.allclose(half, t.ppf(0.975, 27) * np.sqrt(s2 * np.diag(np.linalg.inv(X.T @ X))), rtol=1e-10)
    assert np.allclose(cov, s2 * np.linalg.inv(X.T @ X), rtol=1e-8)
    assert np.allclose(intervals(r, X, "given")[1], norm.ppf(0.975) * np.sqrt(np.diag(np.linalg.inv(X.T @ X))))
    Xs = np.column_stack([X[:, 0], X[:, 0], X[:, 1]])       # columns 0 and 1 equal: their difference is free
    _, half = intervals(r, Xs)
    assert np.isinf(half[:2]).all() and np.isfinite(half[2])
    assert np.isinf(intervals(r[:3], X[:3])[1]).all()     # no degree of freedom left for s^2


def test_non_separable_pair_is_flagged_with_its_combination_and_refitted():
    """A model that depends on a/b only: a/b is recovered, b is frozen at its nominal value, and the result says
    which combination the data determine."""
    def model(v):
        a, b, c = v
        return np.exp(-(a / b) * T) + c * T
    fit_table = {"plant_params.m_1": {"lo": 1.0, "hi": 20.0, "log": True},      # a, nominal 7
                 "plant_params.R_a": {"lo": 0.5, "hi": 5.0, "log": True},       # b, nominal 1.9
                 "plant_params.F_c": {"lo": 0.0, "hi": 2.0, "init": 0.5}}      # c
    truth = np.array([9.0, 2.5, 0.8])
    s = spec_of(fit_table)
    idf = identify(residual_of(model, model(truth)), s)
    par = idf.parameters()
    assert list(idf.frozen) == [1] and len(idf.rounds) == 2 and idf.status == "converged"
    json.loads(json.dumps({"parameters": par, "correlation": idf.correlation()}))     # identify.json's shape
    assert idf.correlation()["labels"] == ["m_1", "F_c"]
    b = par["plant_params.R_a"]
    assert b["identifiable"] is False and b["value"] == 1.9 and b["ci95"] is None
    assert "m_1/R_a is determined, m_1 and R_a separately are not" in b["reason"] and "frozen" in b["reason"]
    a = par["plant_params.m_1"]
    assert a["identifiable"] is True and "m_1/R_a is determined" in a["reason"]
    assert np.isclose(a["value"] / 1.9, truth[0] / truth[1], rtol=1e-7)          # the combination is right
    assert np.isclose(par["plant_params.F_c"]["value"], 0.8, rtol=1e-7)
    # a product: a * b determined when the model depends on a b
    s2 = spec_of(fit_table)
    an = analyze(fit(residual_of(lambda v: np.exp(-v[0] * v[1] * T / 20) + v[2] * T,
                                 np.exp(-truth[0] * truth[1] * T / 20) + truth[2] * T), s2), s2)
    assert [d.text for d in an.directions] == ["m_1*R_a is determined, m_1 and R_a separately are not"]
    # two linear parameters: a sum (F_c's nominal is 0, floor_friction's 1; the model sees c + 2 f only)
    s3 = spec_of({"plant_params.F_c": {"lo": 0.0, "hi": 2.0, "init": 0.5},
                  "plant_params.floor_friction": {"lo": 0.2, "hi": 3.0}})
    lin = lambda v: np.exp(-(v[0] + 2 * v[1]) * T)    # noqa: E731
    idf3 = identify(residual_of(lin, lin(np.array([0.7, 1.1]))), s3)
    assert "F_c + 2 floor_friction is determined, F_c and floor_friction separately are not" in idf3.frozen[0]
    assert np.isclose(idf3.result.values[0] + 2 * idf3.result.values[1], 0.7 + 2 * 1.1, rtol=1e-7)


def test_outputs_identified_toml_and_tables():
    """identified.toml reads back (tomllib) into the declared [plant_params] with the identified bits, a vector
    entry whole; the frozen one says why; the tables name every parameter."""
    import tomllib
    from mecanum_twin.studies.identify.outputs import correlation_table, identified_toml, parameter_table, summary
    from mecanum_twin.model.params import PARAM_OPTIONS
    from mecanum_twin.io.tomlfile import check_declared

    def model(v):
        a, b, c = v
        return np.exp(-(a / b) * T) + c * T
    s = spec_of({"plant_params.m_1": {"lo": 1.0, "hi": 20.0, "log": True},
                 "plant_params.R_a": {"lo": 0.5, "hi": 5.0, "log": True},
                 "plant_params.k_a_scale[2]": {"lo": 0.5, "hi": 2.0}})
    idf = identify(residual_of(model, model(np.array([9.0, 2.5, 0.8]))), s)
    text = identified_toml(idf, header="from lab.csv")
    raw = tomllib.loads(text)
    table = check_declared(InputError, "identified.toml", "plant_params", raw["plant_params"], PARAM_OPTIONS)
    assert table == {"m_1": idf.result.values[0], "R_a": 1.9, "k_a_scale": (1.0, 1.0, idf.result.values[2], 1.0)}
    assert "R_a = 1.9   # not identifiable, R_a: m_1/R_a is determined" in text and text.startswith("# from lab.csv")
    assert "# [params]\n# m_1 = " in text
    js = summary(idf)
    assert js["frozen"] == ["plant_params.R_a"] and js["rounds"] == 2 and js["status"] == "converged"
    assert js["evaluations"] == idf.evaluations and js["runs"] > js["batches"] > 0
    tab = parameter_table(idf)
    assert "| `R_a` | Ohm | 1.9 | 1.9 | - | **no** |" in tab and "| `k_a_scale[2]` |" in tab
    assert correlation_table(idf).splitlines()[0] == "| | `m_1` | `k_a_scale[2]` |"


def test_weakly_determined_parameter_flagged_by_its_interval():
    """A parameter with a tiny, noisy effect: its interval is wider than the threshold, it is frozen with that
    reason, and the others are still fitted."""
    rng = np.random.default_rng(1)
    def model(v):
        a, b, c = v
        return a * np.exp(-b * T) + 1e-3 * c
    y = model(TRUTH) + 0.05 * rng.standard_normal(T.size)
    idf = identify(residual_of(model, y), spec_of(ABC))
    par = idf.parameters()
    assert list(idf.frozen) == [2] and par["plant_params.F_c"]["identifiable"] is False
    why = par["plant_params.F_c"]["reason"]
    assert "95 % interval is +-" in why and "threshold +-50 %" in why
    for k, x in zip(("plant_params.m_1", "plant_params.r_e"), TRUTH[:2]):
        lo, hi = par[k]["ci95"]
        assert par[k]["identifiable"] and lo < x < hi


@pytest.mark.parametrize("sigma_mode", ["fit", "given"])
def test_interval_coverage(sigma_mode):
    """Over 200 noisy data sets of the same truth, each parameter's 95 % interval covers the truth in 180 to 198
    of them (0.90-0.99). For a true 95 % coverage this band fails with probability 0.16 % per parameter; a true
    coverage of 80 % passes it with probability 1e-4, one of 50 % with 1e-33 (intervals 40x too narrow, issue
    18's trial, cover far less than 50 %)."""
    n = 200
    assert binom.cdf(179, n, 0.95) + binom.sf(198, n, 0.95) < 2e-3 and binom.sf(179, n, 0.80) < 2e-4
    rate = coverage(sigma_mode, n).mean(axis=0)
    assert np.all((rate >= 0.90) & (rate <= 0.99)), rate


# ------------------------------------------------------------------ 4. end to end on the ideal plant
def test_ideal_plant_motor_gain_and_damping_recovered_and_k_a_R_a_flagged():
    """Noise-free data from the ideal plant with k_a +8 % and k_v +30 %: without currents only k_a/R_a and the
    damping k_a k_b/R_a + k_v are determined, so fitting k_a, R_a and k_v flags R_a (frozen at nominal) with the
    combination named, and the motor gain and damping come back to 0.5 %. The Jacobian's batch gives the same
    bits as its runs one at a time (the plant's batches do not mix runs)."""
    P = Params()
    truth = P.replace(k_a=P.k_a * 1.08, k_v=P.k_v * 1.3)
    U = _program(P)
    y = _rollout([truth], U)[0]
    scale = np.array([1e-3, 1e-3, 1e-3, 1e-2, 1e-2, 1e-2])     # ~ the signals' noise levels: m, rad, m/s, rad/s
    s = parse_fit({"plant": "ideal", "fit": {"plant_params.k_a": {"lo": 0.005, "hi": 0.03, "log": True},
                                             "plant_params.R_a": {"lo": 1.0, "hi": 4.0, "log": True},
                                             "plant_params.k_v": {"lo": 1e-4, "hi": 1e-2, "log": True}}})
    residual = params_residual(s, lambda ps: [((o - y) / scale).ravel() for o in _rollout(ps, U)])
    idf = identify(residual, s)
    par = idf.parameters()
    assert list(idf.frozen) == [1] and idf.status == "converged"
    assert "k_a/R_a is determined, k_a and R_a separately are not" in par["plant_params.R_a"]["reason"]
    got = s.to_params(idf.result.values)
    for name in ("motor_gain", "motor_damping"):
        assert abs(getattr(got, name) / getattr(truth, name) - 1) < 5e-3
    assert abs(got.k_a / truth.k_a - 1) < 5e-3 and abs(got.k_v / truth.k_v - 1) < 5e-3   # R_a's truth is nominal
    # batch versus one at a time, bit for bit, at the optimum of the first round
    z = np.ones(3)
    lo, hi = np.array([p.z_bounds[0] for p in s.params]), np.array([p.z_bounds[1] for p in s.params])
    fz = lambda zs: residual([np.array([p.to_x(zi) for p, zi in zip(s.params, zz)]) for zz in zs])  # noqa
    J, r0 = jacobian(fz, z, None, FD_STEP["ideal"], lo, hi)
    J1, r1 = jacobian(lambda zs: [fz([zz])[0] for zz in zs], z, None, FD_STEP["ideal"], lo, hi)
    assert np.array_equal(J, J1) and np.array_equal(r0, r1)


def _currents(params: list[Params], U: np.ndarray, out: np.ndarray) -> np.ndarray:
    """TEST HELPER: the motor currents ``i = (U - k_b r_e omega) / R_a`` of each run's wheel speeds ``omega``
    (eq. (3)'s motor model), (B, N_STEPS, 4), from ``_rollout``'s output."""
    from mecanum_twin.model.kinematics import wheel_speeds
    return np.stack([(U - p.k_b * p.r_e * wheel_speeds(p, o[:, 2], o[:, 3:])) / p.R_a for p, o in zip(params, out)])


def test_ideal_plant_currents_separate_k_a_and_R_a():
    """With the currents logged as well, k_a, R_a and k_v are each determined: none is flagged, and all three
    come back to 0.5 % from noise-free data (truth k_a +8 %, R_a -5 %, k_v +30 %)."""
    P = Params()
    truth = P.replace(k_a=P.k_a * 1.08, R_a=P.R_a * 0.95, k_v=P.k_v * 1.3)
    U = _program(P)
    scale = np.array([1e-3, 1e-3, 1e-3, 1e-2, 1e-2, 1e-2])

    def signals(ps):
        out = _rollout(ps, U)
        return [np.concatenate([(o / scale).ravel(), (i / 1e-2).ravel()]) for o, i in zip(out, _currents(ps, U, out))]
    y = signals([truth])[0]
    s = parse_fit({"plant": "ideal", "fit": {"plant_params.k_a": {"lo": 0.005, "hi": 0.03, "log": True},
                                             "plant_params.R_a": {"lo": 1.0, "hi": 4.0, "log": True},
                                             "plant_params.k_v": {"lo": 1e-4, "hi": 1e-2, "log": True}}})
    idf = identify(params_residual(s, lambda ps: [r - y for r in signals(ps)]), s)
    assert idf.frozen == {} and idf.status == "converged" and len(idf.rounds) == 1
    got = s.to_params(idf.result.values)
    for name in ("k_a", "R_a", "k_v"):
        assert abs(getattr(got, name) / getattr(truth, name) - 1) < 5e-3, name
    assert all(v["identifiable"] for v in idf.parameters().values())


def test_ideal_plant_translation_only_leaves_an_inertia_combination():
    """Excitation in v_x, v_y only (omega = 0): J_1 has no effect (flagged, frozen), and m_1 and J_m enter only
    through M_11 = m_1 + 4 m_2 + (J_2 + J_m r_e^2) 4/r^2 (eq. 3, no C term without rotation): their direction is
    flagged, the larger member frozen at nominal, and M_11 itself comes back to 0.5 %."""
    from mecanum_twin.model.params import M_matrix
    P = Params()
    truth = P.replace(m_1=8.0, J_1=P.J_1 * 1.2, J_m=P.J_m * 1.25)
    t = np.arange(N_STEPS) * DT
    sines = lambda fs, ph: sum(a * np.sin(2 * np.pi * f * t + q) for a, f, q in zip((1.0, 0.5, 0.3), fs, ph))  # noqa
    v = np.stack([sines((3, 47, 181), (0, 1, 2)), sines((5, 71, 233), (0.3, 1.7, 0)), 0 * t], -1)
    U = 1.3 * v @ (E_matrix(P) * P.r).T
    y = _rollout([truth], U)[0]
    scale = np.array([1e-3, 1e-3, 1e-3, 1e-2, 1e-2, 1e-2])
    s = parse_fit({"plant": "ideal", "fit": {"plant_params.m_1": {"lo": 3.0, "hi": 15.0, "log": True},
                                             "plant_params.J_1": {"lo": 0.05, "hi": 1.0, "log": True},
                                             "plant_params.J_m": {"lo": 1e-7, "hi": 5e-6, "log": True}}})
    idf = identify(params_residual(s, lambda ps: [((o - y) / scale).ravel() for o in _rollout(ps, U)]), s)
    par = idf.parameters()
    assert sorted(idf.frozen) == [1, 2]
    assert "does not depend on it" in par["plant_params.J_1"]["reason"]
    assert "is determined, m_1 and J_m separately are not" in par["plant_params.J_m"]["reason"]
    got = s.to_params(idf.result.values)
    assert abs(M_matrix(got)[0, 0] / M_matrix(truth)[0, 0] - 1) < 5e-3


def test_twin_motor_constants_recovered_and_k_a_R_a_flagged():
    """The same on the MuJoCo twin (0.3 s at 1 kHz, the same program, on the floor; its defaults: central
    differences, step 1e-3): R_a flagged as not separable from k_a, k_a and k_v recovered to 0.5 % from
    noise-free data. (Forward differences at 1e-3 leave k_a and R_a 9.5e-3 apart and miss the flag.)"""
    P = Params()
    truth = P.replace(k_a=P.k_a * 1.08, k_v=P.k_v * 1.3)
    U = _program(P)[:300]
    y = _rollout([truth], U, "mujoco")[0]
    scale = np.array([1e-3, 1e-3, 1e-3, 1e-2, 1e-2, 1e-2])
    s = parse_fit({"plant": "mujoco", "fit": {"plant_params.k_a": {"lo": 0.005, "hi": 0.03, "log": True},
                                              "plant_params.R_a": {"lo": 1.0, "hi": 4.0, "log": True},
                                              "plant_params.k_v": {"lo": 1e-4, "hi": 1e-2, "log": True}}})
    assert (s.fd_step, s.fd_scheme) == (1e-3, "central")
    idf = identify(params_residual(s, lambda ps: [((o - y) / scale).ravel() for o in _rollout(ps, U, "mujoco")]), s)
    par = idf.parameters()
    assert list(idf.frozen) == [1] and idf.status == "converged"
    assert "k_a/R_a is determined, k_a and R_a separately are not" in par["plant_params.R_a"]["reason"]
    got = s.to_params(idf.result.values)
    assert abs(got.k_a / truth.k_a - 1) < 5e-3 and abs(got.k_v / truth.k_v - 1) < 5e-3
    # the twin's batch gives each run's bits as alone: the Jacobian too (its central 2n points)
    s2 = parse_fit({"plant": "mujoco", "fit": {"plant_params.k_a": {"lo": 0.005, "hi": 0.03, "log": True}}})
    residual = params_residual(s2, lambda ps: [((o - y[:100]) / scale).ravel()
                                               for o in _rollout(ps, U[:100], "mujoco")])
    fz = lambda zs: residual([np.array([s2.params[0].to_x(zz[0])]) for zz in zs])  # noqa
    lo, hi = (np.array([b]) for b in s2.params[0].z_bounds)
    J, r0 = jacobian(fz, np.ones(1), None, 1e-3, lo, hi, "central")
    J1, r1 = jacobian(lambda zs: [fz([zz])[0] for zz in zs], np.ones(1), None, 1e-3, lo, hi, "central")
    assert np.array_equal(J, J1) and np.array_equal(r0, r1)


# ------------------------------------------------------------------ the model's structure: exact null directions
def _structural(keys, with_currents=False):
    """The structural directions flagged at the nominal point when fitting ``keys`` (plant_params fields) from
    logs without (or with) currents; a Jacobian is not needed: the directions come from the closed form."""
    from mecanum_twin.model.params import Params
    from mecanum_twin.studies.identify import parse_fit
    from mecanum_twin.studies.identify.identifiability import structural_directions
    from mecanum_twin.studies.identify.run import motor_structure
    from mecanum_twin.studies.identify.solve import FitResult

    bounds = {"k_a": (0.005, 0.03), "R_a": (0.5, 4.0), "k_b": (0.005, 0.05), "k_v": (1e-5, 1e-2), "m_1": (5, 50)}
    spec = parse_fit({"plant": "ideal", "fit": {f"plant_params.{k}": {"lo": bounds[k][0], "hi": bounds[k][1],
                                                                      "log": True} for k in keys}})
    import mecanum_twin.studies.identify.run as run
    logs = [object()]   # motor_structure reads a log's signals only (log_signals, stood in for below)
    signals = ("w1", "w2", "w3", "w4", "x", "y", "theta") + (("i1", "i2", "i3", "i4") if with_currents else ())
    orig, run.log_signals = run.log_signals, lambda log: signals
    try:
        st = motor_structure(spec, logs, Params())
    finally:
        run.log_signals = orig
    if st is None:
        return None
    values = spec.init_values()
    z = np.array([p.to_z(v) for p, v in zip(spec.params, values)], float)
    res = FitResult(values, z, tuple(range(len(keys))), np.zeros(3), np.zeros((3, len(keys))), 0.0, "converged", "")
    return [(tuple(spec.params[i].label for i in d.members), d.text) for d in structural_directions(res, spec, st)]


def test_structural_directions_are_the_motor_combinations():
    """k_a with R_a: only k_a/R_a is seen; k_b with k_v: only k_a k_b/R_a + k_v; m_1 is outside the motors and never
    a member; with R_a, k_b and k_v all free the one null direction is (k_b, k_v); with currents there is none."""
    assert _structural(("k_a", "R_a", "k_v", "m_1")) == [(("k_a", "R_a"), "k_a/R_a is determined, k_a and R_a "
                                                          "separately are not")]
    (members, _), = _structural(("m_1", "k_v", "R_a", "k_b"))
    assert members == ("k_v", "k_b")
    assert _structural(("k_a", "k_v", "m_1")) == []
    assert _structural(("k_a", "R_a"), with_currents=True) is None


def test_each_iteration_is_reported_as_it_is_accepted():
    """``progress`` sees the start and every accepted step (the points least_squares asks the Jacobian at),
    with their cost, the step to them in the scaled space and the free parameters; the fit is unchanged."""
    import io

    from mecanum_twin.studies.identify.solve import IterationLines

    y = exp_model(TRUTH) + 0.01 * np.sin(40 * T)
    s = spec_of(ABC)
    seen, lines = [], io.StringIO()
    plain = IterationLines(lines, tty=False)

    def progress(it):
        seen.append(it)
        plain(it)
    res = fit(residual_of(exp_model, y), s, progress=progress)
    alone = fit(residual_of(exp_model, y), s)
    assert np.array_equal(res.values, alone.values) and res.history == alone.history
    assert [it.iteration for it in seen] == list(range(len(res.accepted))) and len(seen) > 3
    assert [it.cost for it in seen] == [res.history[i] for i in res.accepted]
    assert seen[0].step == 0.0 and all(it.step > 0 for it in seen[1:])
    assert list(seen[-1].values) == s.labels and list(seen[-1].values.values()) == list(res.values)
    assert all(a.runs < b.runs for a, b in zip(seen, seen[1:]))
    text = lines.getvalue()
    assert "\r" not in text and text.splitlines() == [it.text() for it in seen]
    first = text.splitlines()[0]
    assert first.startswith("identify: iteration 0, cost ") and f"{s.labels[0]} 5," in first


def test_on_a_terminal_the_iteration_line_is_redrawn():
    import io

    from mecanum_twin.studies.identify.solve import IterationLines

    out = io.StringIO()
    lines = IterationLines(out, tty=True)
    res = fit(residual_of(exp_model, exp_model(TRUTH)), spec_of(ABC), progress=lines)
    lines.close()
    text = out.getvalue()
    assert "\n" not in text and text.count("\r") == len(res.accepted) + 2 and text.endswith("\r")
    assert "identify: iteration 0, " in text
