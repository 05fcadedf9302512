"""The identification machinery's figures quoted in docs/calibration.md, on known-answer problems
(:mod:`mecanum_twin.studies.identify.synthetic`, the tests' own).

1. coverage of the 95 % intervals over ``seeds`` noisy data sets of the same truth (y = a exp(-b t) + c,
   40 samples, noise 0.05), for sigma = "fit" and "given";
2. the forward-difference Jacobian's error against the step on the ideal plant (k_a, R_a, k_v at nominal, 0.6 s
   at 1 kHz, pose and velocity), relative to a central difference at 1e-5 (truncation ~1e-10);
3. the end-to-end identification of k_a, R_a, k_v on the ideal plant: wall time, rounds, batches, runs;
4. (``twin``) the MuJoCo twin's Jacobian against the step (k_a, k_v, m_1 at nominal, 0.3 s at 1 kHz, the same
   program): each column's norm and each parameter's 95 % half-width (noise known) relative to the step 1e-3's,
   and each column's jitter (the difference between the forward and backward differences over their mean).
"""
from __future__ import annotations

import numpy as np

from benchmarks.timer import best_of
from mecanum_twin.model.params import Params
from mecanum_twin.studies.identify import identify, intervals, jacobian, params_residual, parse_fit
from mecanum_twin.studies.identify import synthetic as T

QUICK = {"seeds": 100, "twin": False}


def run(rep, seeds: int = 1000, twin: bool = True) -> int:

    rep.line(f"\n1. coverage of the 95 % intervals over {seeds} data sets (a, b, c):")
    for mode in ("fit", "given"):
        b = best_of(lambda mode=mode: T.coverage(mode, seeds), 1)
        rate, dt = b.value.mean(axis=0), b.s
        rep.line(f"   sigma = {mode:5s}: " + ", ".join(f"{r:.3f}" for r in rate)
              + f"   ({dt:.2f} s, {1e3 * dt / seeds:.1f} ms per fit and analysis)")

    P = Params()
    truth = P.replace(k_a=P.k_a * 1.08, k_v=P.k_v * 1.3)
    U = T.program(P)
    y = T.rollout([truth], U)[0]
    scale = np.array([1e-3, 1e-3, 1e-3, 1e-2, 1e-2, 1e-2])
    s = parse_fit({"plant": "ideal", "fit": {"plant_params.k_a": {"lo": 0.005, "hi": 0.03, "log": True},
                                             "plant_params.R_a": {"lo": 1.0, "hi": 4.0, "log": True},
                                             "plant_params.k_v": {"lo": 1e-4, "hi": 1e-2, "log": True}}})
    residual = params_residual(s, lambda ps: [((o - y) / scale).ravel() for o in T.rollout(ps, U)])
    lo = np.array([p.z_bounds[0] for p in s.params])
    hi = np.array([p.z_bounds[1] for p in s.params])

    def fz(zs):
        return residual([np.array([p.to_x(zi) for p, zi in zip(s.params, z)]) for z in zs])
    z = np.ones(3)
    ref, _ = jacobian(fz, z, None, 1e-5, lo, hi, "central")
    rep.line("\n2. ideal plant: forward-difference Jacobian against the step "
          "(max over columns of |J_h - J_ref| / |J_ref|)")
    for h in (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1.5e-8, 1e-9, 1e-10):
        J, _ = jacobian(fz, z, None, h, lo, hi)
        err = np.max(np.linalg.norm(J - ref, axis=0) / np.linalg.norm(ref, axis=0))
        rep.line(f"   h = {h:8.1e}: {err:.1e}")

    b = best_of(lambda: identify(residual, s), 1)
    idf, dt = b.value, b.s
    got = s.to_params(idf.result.values)
    rep.line(f"\n3. ideal plant, k_a, R_a, k_v from 0.6 s at 1 kHz: {dt:.2f} s, {len(idf.rounds)} rounds, "
          f"{idf.batches} batches, {sum(r.runs for r in idf.rounds)} runs, frozen: "
          + ", ".join(s.params[i].label for i in idf.frozen))
    rep.line(f"   motor gain error {got.motor_gain / truth.motor_gain - 1:+.1e}, damping error "
          f"{got.motor_damping / truth.motor_damping - 1:+.1e}")

    if twin:
        twin_step(rep, P)
    return 0


def twin_step(rep, P: Params) -> None:
    U = T.program(P)[:300]
    y = T.rollout([P], U, "mujoco")[0]
    scale = np.array([1e-3, 1e-3, 1e-3, 1e-2, 1e-2, 1e-2])
    s = parse_fit({"plant": "mujoco", "fit": {"plant_params.k_a": {"lo": 0.005, "hi": 0.03, "log": True},
                                              "plant_params.k_v": {"lo": 1e-4, "hi": 1e-2, "log": True},
                                              "plant_params.m_1": {"lo": 3.0, "hi": 15.0, "log": True}}})
    residual = params_residual(s, lambda ps: [((o - y) / scale).ravel() for o in T.rollout(ps, U, "mujoco")])
    lo = np.array([p.z_bounds[0] for p in s.params])
    hi = np.array([p.z_bounds[1] for p in s.params])

    def fz(zs):
        return residual([np.array([p.to_x(zi) for p, zi in zip(s.params, z)]) for z in zs])
    z = np.ones(3)
    b = best_of(lambda: fz([z])[0], 1)
    r0, t_run = b.value, b.s
    rows = {}
    for h in (1e-2, 3e-3, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1.5e-8):
        Jf, _ = jacobian(fz, z, r0, h, lo, hi)
        Jb, _ = jacobian(fz, z, r0, h, lo, z - 1e-12)          # hi at z: every column stepped backwards
        J = Jf
        _, half = intervals(r0, J, "given")
        jitter = np.linalg.norm(Jf - Jb, axis=0) / np.linalg.norm(0.5 * (Jf + Jb), axis=0)
        rows[h] = (np.linalg.norm(J, axis=0), half, jitter)
    n_ref, h_ref, _ = rows[1e-3]
    rep.line(f"\n4. twin (0.3 s at 1 kHz, one run {t_run:.2f} s): against the step; norms and half-widths / those at 1e-3 "
          "for (k_a, k_v, m_1)")
    for h, (nrm, half, jit) in rows.items():
        rep.line(f"   h = {h:8.1e}: column norm x " + ", ".join(f"{v:.3g}" for v in nrm / n_ref)
              + "; 95 % half-width x " + ", ".join(f"{v:.3g}" for v in half / h_ref)
              + "; jitter " + ", ".join(f"{v:.2g}" for v in jit))
