"""The identification machinery's figures quoted in docs/calibration.md (issue 18), before the replay exists.

    python benchmarks/identify_checks.py [--seeds 1000]

Uses the synthetic model and the ideal-plant rollout helper of tests/test_identify.py (the tested code; the
helper is to be replaced by ``logs.replay.predict``). Printed:

1. coverage of the 95 % intervals over ``--seeds`` noisy data sets of the same truth (y = a exp(-b t) + c,
   40 samples, noise 0.05), for sigma = "fit" and "given";
2. the forward-difference Jacobian's error against the step on the ideal plant (k_a, R_a, k_v at nominal, 0.6 s
   at 1 kHz, pose and velocity), relative to a central difference at 1e-5 (truncation ~1e-10);
3. the end-to-end identification of tests/test_identify.py (k_a, R_a, k_v): wall time, rounds, batches, runs;
4. (unless ``--no-twin``) the MuJoCo twin's Jacobian against the step (k_a, k_v, m_1 at nominal, 0.3 s at 1 kHz,
   the same program): each column's norm and each parameter's 95 % half-width (noise known: 1 mm, 1 mrad,
   0.01 m/s, 0.01 rad/s) relative to the step 1e-3's, and each column's jitter (the difference between the
   forward and backward differences over their mean).
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]     # this checkout's package and its test helpers
import test_identify as T  # noqa: E402

from mecanum_twin.studies.identify import identify, jacobian, params_residual, parse_fit  # noqa: E402
from mecanum_twin.model.params import Params  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=1000)
    ap.add_argument("--no-twin", action="store_true", help="skip the MuJoCo twin's step check")
    a = ap.parse_args()
    print(f"machine: {platform.processor() or platform.machine()}, python {platform.python_version()}")

    print(f"\n1. coverage of the 95 % intervals over {a.seeds} data sets (a, b, c):")
    for mode in ("fit", "given"):
        t0 = time.perf_counter()
        rate = T.coverage(mode, a.seeds).mean(axis=0)
        dt = time.perf_counter() - t0
        print(f"   sigma = {mode:5s}: " + ", ".join(f"{r:.3f}" for r in rate)
              + f"   ({dt:.2f} s, {1e3 * dt / a.seeds:.1f} ms per fit and analysis)")

    P = Params()
    truth = P.replace(k_a=P.k_a * 1.08, k_v=P.k_v * 1.3)
    U = T._program(P)
    y = T._rollout([truth], U)[0]
    scale = np.array([1e-3, 1e-3, 1e-3, 1e-2, 1e-2, 1e-2])
    s = parse_fit({"plant": "ideal", "fit": {"plant_params.k_a": {"lo": 0.005, "hi": 0.03, "log": True},
                                             "plant_params.R_a": {"lo": 1.0, "hi": 4.0, "log": True},
                                             "plant_params.k_v": {"lo": 1e-4, "hi": 1e-2, "log": True}}})
    residual = params_residual(s, lambda ps: [((o - y) / scale).ravel() for o in T._rollout(ps, U)])
    lo = np.array([p.z_bounds[0] for p in s.params])
    hi = np.array([p.z_bounds[1] for p in s.params])

    def fz(zs):
        return residual([np.array([p.to_x(zi) for p, zi in zip(s.params, z)]) for z in zs])
    z = np.ones(3)
    ref, _ = jacobian(fz, z, None, 1e-5, lo, hi, "central")
    print("\n2. ideal plant: forward-difference Jacobian against the step "
          "(max over columns of |J_h - J_ref| / |J_ref|)")
    for h in (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1.5e-8, 1e-9, 1e-10):
        J, _ = jacobian(fz, z, None, h, lo, hi)
        err = np.max(np.linalg.norm(J - ref, axis=0) / np.linalg.norm(ref, axis=0))
        print(f"   h = {h:8.1e}: {err:.1e}")

    t0 = time.perf_counter()
    idf = identify(residual, s)
    dt = time.perf_counter() - t0
    got = s.to_params(idf.result.values)
    print(f"\n3. ideal plant, k_a, R_a, k_v from 0.6 s at 1 kHz: {dt:.2f} s, {len(idf.rounds)} rounds, "
          f"{idf.batches} batches, {sum(r.runs for r in idf.rounds)} runs, frozen: "
          + ", ".join(s.params[i].label for i in idf.frozen))
    print(f"   motor gain error {got.motor_gain / truth.motor_gain - 1:+.1e}, damping error "
          f"{got.motor_damping / truth.motor_damping - 1:+.1e}")

    if not a.no_twin:
        twin_step(P)


def twin_step(P: Params) -> None:
    from mecanum_twin.studies.identify import intervals   # noqa: PLC0415
    U = T._program(P)[:300]
    y = T._rollout([P], U, "mujoco")[0]
    scale = np.array([1e-3, 1e-3, 1e-3, 1e-2, 1e-2, 1e-2])
    s = parse_fit({"plant": "mujoco", "fit": {"plant_params.k_a": {"lo": 0.005, "hi": 0.03, "log": True},
                                              "plant_params.k_v": {"lo": 1e-4, "hi": 1e-2, "log": True},
                                              "plant_params.m_1": {"lo": 3.0, "hi": 15.0, "log": True}}})
    residual = params_residual(s, lambda ps: [((o - y) / scale).ravel() for o in T._rollout(ps, U, "mujoco")])
    lo = np.array([p.z_bounds[0] for p in s.params])
    hi = np.array([p.z_bounds[1] for p in s.params])

    def fz(zs):
        return residual([np.array([p.to_x(zi) for p, zi in zip(s.params, z)]) for z in zs])
    z = np.ones(3)
    t0 = time.perf_counter()
    r0 = fz([z])[0]
    t_run = time.perf_counter() - t0
    rows = {}
    for h in (1e-2, 3e-3, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1.5e-8):
        Jf, _ = jacobian(fz, z, r0, h, lo, hi)
        Jb, _ = jacobian(fz, z, r0, h, lo, z - 1e-12)          # hi at z: every column stepped backwards
        J = Jf
        _, half = intervals(r0, J, "given")
        jitter = np.linalg.norm(Jf - Jb, axis=0) / np.linalg.norm(0.5 * (Jf + Jb), axis=0)
        rows[h] = (np.linalg.norm(J, axis=0), half, jitter)
    n_ref, h_ref, _ = rows[1e-3]
    print(f"\n4. twin (0.3 s at 1 kHz, one run {t_run:.2f} s): against the step; norms and half-widths / those at 1e-3 "
          "for (k_a, k_v, m_1)")
    for h, (nrm, half, jit) in rows.items():
        print(f"   h = {h:8.1e}: column norm x " + ", ".join(f"{v:.3g}" for v in nrm / n_ref)
              + "; 95 % half-width x " + ", ".join(f"{v:.3g}" for v in half / h_ref)
              + "; jitter " + ", ".join(f"{v:.2g}" for v in jit))


if __name__ == "__main__":
    main()
