"""Roller slip on the twin: independent per-motor multisines against programs shaped in (v_x, v_y, omega).

    nice python benchmarks/excite_slip.py [--seconds 4] [--amplitudes 6 2]

Why the experiment design maps its programs through E (docs/logs.md, "Experiment design"): voltages with a
component in E's left null space make the wheels fight, and the rollers slip. Three programs, the same
peak voltage per wheel, the same Schroeder multisine band (1-200 Hz), played open
loop on the MuJoCo twin (plant.step directly: the loop's eq. (23) would remove the null-space part):

* independent: each motor its own multisine (its own time shift);
* shaped, together: three multisines, one per direction, each along its column of E (the sum scaled to the
  same per-wheel peak);
* excite: `excitation(seconds, amplitude)`'s own program (one direction at a time, rests between).

Printed per program: the share of the input power in E's left null space; the slip share
RMS(w - E R(theta)^-1 qdot) / RMS(w) (wheel speeds against the no-slip speeds of the chassis motion); and
the contact slip speed RMS / RMS(r w) (PlantInfo.slip, the rollers' tangential speed over the floor); and the
traction share the floor check of excite estimates on the ideal model (excite.excursion: above 1 it refuses a
floor program; it cannot see the null-space part, which the ideal model drops).
"""
from __future__ import annotations

import argparse
import os
import time

import numpy as np

from mecanum_twin.model.disturbances import NoDisturbance
from mecanum_twin.model.kinematics import wheel_speeds
from mecanum_twin.logs import Log
from mecanum_twin.logs.excite import direction_patterns, excitation, excursion, multisine, null_direction
from mecanum_twin.model.params import Params
from mecanum_twin.plants import make_plant

P = Params()
DT = 1e-3
BAND_HZ = (1.0, 200.0)   # excite's default top, 1 s periods (so a 4 s program holds its three parts)


def programs(seconds: float, amplitude: float, seed: int = 0) -> dict[str, np.ndarray]:
    n = int(round(seconds / DT))
    period = int(round(1 / (BAND_HZ[0] * DT)))
    rng = np.random.default_rng(seed)

    def ms():
        return multisine(n, DT, BAND_HZ, shift=float(rng.integers(0, period)) * DT)
    indep = amplitude * np.column_stack([ms() for _ in range(4)])
    shaped = np.column_stack([ms() for _ in range(3)]) @ direction_patterns(P)
    shaped *= amplitude / np.abs(shaped).max()
    log = excitation(seconds, amplitude, params=P, rest=0.25, band=BAND_HZ, friction=np.inf)   # no traction refusal
    return {"independent": indep, "shaped, together": shaped, "excite (one direction at a time)": log.U}


def play(U: np.ndarray) -> dict[str, float]:
    plant = make_plant("mujoco", [P], [NoDisturbance()], integration_step=DT)
    plant.reset(np.array([[0.0, 0.0, np.pi / 2]]), np.zeros((1, 3)))
    n = len(U)
    w, w_kin, slip, r_w = (np.empty((n, 4)) for _ in range(4))
    t0 = time.perf_counter()
    for k in range(n):
        plant.step(U[k][None], k * DT, DT)
        info = plant.info()
        q = plant.measure()
        w[k] = info.wheel_speed[0]
        w_kin[k] = wheel_speeds(P, q[0, 2], info.q_v[0])
        slip[k] = info.slip[0]
        r_w[k] = P.r * w[k]
    wall = time.perf_counter() - t0
    plant.close()
    rms = lambda x: float(np.sqrt(np.nanmean(x**2)))   # noqa: E731
    nul = null_direction(P)
    return {"null_power": float(np.mean((U @ nul) ** 2) / np.mean(np.sum(U**2, 1))),
            "slip_share": rms(w - w_kin) / rms(w), "contact_slip": rms(slip) / rms(r_w),
            "traction": excursion(Log(np.arange(n) * DT, U), P)["traction"],
            "U_rms": rms(U), "w_rms": rms(w), "wall_s": wall}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=4.0)
    ap.add_argument("--amplitudes", type=float, nargs="+", default=[6.0, 2.0], help="peak voltages per wheel [V]")
    args = ap.parse_args(argv)
    print(f"twin, Table 1 parameters, {args.seconds:g} s at {DT * 1e3:g} ms, band {BAND_HZ[0]:g}-{BAND_HZ[1]:g} Hz; "
          f"load avg {os.getloadavg()[0]:.2f}")
    print(f"{'peak':>5s} {'program':34s} {'null-space power':>16s} {'slip share':>10s} {'contact slip':>12s} "
          f"{'traction':>8s} {'U rms [V]':>9s} {'w rms':>7s} {'wall [s]':>8s}")
    out = {}
    for amp in args.amplitudes:
        for name, U in programs(args.seconds, amp).items():
            r = out[(amp, name)] = play(U)
            print(f"{amp:5.1f} {name:34s} {r['null_power']:16.1%} {r['slip_share']:10.1%} {r['contact_slip']:12.1%} "
                  f"{r['traction']:8.2f} {r['U_rms']:9.2f} {r['w_rms']:7.3f} {r['wall_s']:8.1f}")
    return out


if __name__ == "__main__":
    main()
