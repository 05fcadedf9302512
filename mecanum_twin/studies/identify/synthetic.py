"""Known-answer problems for the identification machinery: a synthetic exponential model (the 95 % intervals'
coverage over repeated noisy data sets) and a plant driven open loop by a fixed multisine program (the
Jacobian's step, the end-to-end fit). Used by the tests and by ``python -m benchmarks study identify_checks``."""
from __future__ import annotations

import numpy as np

from mecanum_twin.model.disturbances import NoDisturbance
from mecanum_twin.model.params import E_matrix, Params
from mecanum_twin.plants import IdealPlant, make_plant
from mecanum_twin.studies.identify import analyze, fit, parse_fit

T = np.linspace(0.0, 1.0, 40)
# keys chosen among the real fields only for their bounds; the synthetic models read the values as numbers
ABC = {"plant_params.m_1": {"lo": 1.0, "hi": 20.0, "log": True, "init": 5.0},       # a
       "plant_params.r_e": {"lo": 0.5, "hi": 50.0, "log": True, "init": 2.0},       # b
       "plant_params.F_c": {"lo": 0.0, "hi": 5.0, "init": 0.5}}                    # c (linear, may be 0)
TRUTH = np.array([7.0, 3.0, 1.2])
DT, N_STEPS = 1e-3, 600      # the plant program: 0.6 s at 1 kHz


def spec_of(fit_table: dict, **options):
    return parse_fit({"plant": "ideal", "fit": fit_table, "options": options})


def exp_model(v):
    """y = a exp(-b t) + c: smooth and nonlinear in b."""
    a, b, c = v
    return a * np.exp(-b * T) + c


def residual_of(model, y, sigma=1.0):
    return lambda vs: [(model(v) - y) / sigma for v in vs]


def coverage(sigma_mode: str, n_sets: int, noise: float = 0.05) -> np.ndarray:
    """For each of ``n_sets`` noisy data sets of the same truth (seeds 0, 1, ...): whether each parameter's 95 %
    interval covers the truth, (n_sets, 3). Raises if a fit does not converge."""
    y0 = exp_model(TRUTH)
    s = spec_of(ABC, sigma=sigma_mode)
    hits = np.zeros((n_sets, 3), bool)
    for seed in range(n_sets):
        y = y0 + noise * np.random.default_rng(seed).standard_normal(T.size)
        res = fit(residual_of(exp_model, y, noise if sigma_mode == "given" else 1.0), s)
        if res.status != "converged":
            raise RuntimeError(f"coverage: seed {seed} {res.status}")
        an = analyze(res, s)
        hits[seed] = (an.ci[:, 0] <= TRUTH) & (TRUTH <= an.ci[:, 1])
    return hits


def program(p: Params) -> np.ndarray:
    """Voltages shaped in (v_x, v_y, omega) and mapped through E, multisines whose band reaches the motors' ~2 ms
    time constant, (N_STEPS, 4)."""
    t = np.arange(N_STEPS) * DT
    sines = lambda fs, ph: sum(a * np.sin(2 * np.pi * f * t + q) for a, f, q in zip((1.0, 0.5, 0.3), fs, ph))  # noqa
    v = np.stack([sines((3, 47, 181), (0, 1, 2)), sines((5, 71, 233), (0.3, 1.7, 0)),
                  sines((2, 59, 199), (0.8, 0.4, 1)) / (p.l_1 + p.l_2)], -1)
    return 1.3 * v @ (E_matrix(p) * p.r).T


def rollout(params: list[Params], U: np.ndarray, plant: str = "ideal") -> np.ndarray:
    """One batch of the plant driven open loop by ``U`` from rest, no disturbance; pose and world velocity after
    every control period, (B, len(U), 6)."""
    pl = (IdealPlant(params, NoDisturbance(), max_step=DT) if plant == "ideal"
          else make_plant(plant, params, NoDisturbance(), integration_step=DT))
    pl.reset(np.zeros(3), np.zeros(3))
    out = np.empty((len(params), len(U), 6))
    for k in range(len(U)):
        pl.step(np.broadcast_to(U[k], (len(params), 4)), k * DT, DT)
        out[:, k, :3] = pl.measure()
        out[:, k, 3:] = pl.info().q_v
    return out
