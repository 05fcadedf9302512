"""Roller slip on the twin: independent per-motor multisines against programs shaped in (v_x, v_y, omega).

Why the experiment design maps its programs through E (docs/logs.md, "Experiment design"): voltages with a
component in E's left null space make the wheels fight, and the rollers slip. Three programs, the same peak
voltage per wheel, the same Schroeder multisine band (1-200 Hz), played open loop on the MuJoCo twin
(plant.step directly: the loop's eq. (23) would remove the null-space part):

* independent: each motor its own multisine (its own time shift);
* shaped, together: three multisines, one per direction, each along its column of E (the sum scaled to the
  same per-wheel peak);
* excite: `excitation(seconds, amplitude)`'s own program (one direction at a time, rests between).

Per program: the share of the input power in E's left null space; the slip share RMS(w - E R(theta)^-1 qdot) /
RMS(w); the contact slip speed RMS / RMS(r w) (PlantInfo.slip); and the traction share the floor check of
excite estimates on the ideal model (excite.excursion: above 1 it refuses a floor program).
"""
from __future__ import annotations

import numpy as np

from benchmarks.timer import best_of
from mecanum_twin.logs import Log
from mecanum_twin.logs.excite import direction_patterns, excitation, excursion, multisine, null_direction
from mecanum_twin.model.disturbances import NoDisturbance
from mecanum_twin.model.kinematics import wheel_speeds
from mecanum_twin.model.params import Params
from mecanum_twin.plants import make_plant

P = Params()
DT = 1e-3
BAND_HZ = (1.0, 200.0)   # excite's default top, 1 s periods (so a 4 s program holds its three parts)
QUICK = {"amplitudes": [6.0]}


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

    def steps():
        for k in range(n):
            plant.step(U[k][None], k * DT, DT)
            info = plant.info()
            q = plant.measure()
            w[k] = info.wheel_speed[0]
            w_kin[k] = wheel_speeds(P, q[0, 2], info.q_v[0])
            slip[k] = info.slip[0]
            r_w[k] = P.r * w[k]
    wall = best_of(steps, 1).s
    plant.close()
    rms = lambda x: float(np.sqrt(np.nanmean(x**2)))   # noqa: E731
    nul = null_direction(P)
    return {"null_power": float(np.mean((U @ nul) ** 2) / np.mean(np.sum(U**2, 1))),
            "slip_share": rms(w - w_kin) / rms(w), "contact_slip": rms(slip) / rms(r_w),
            "traction": excursion(Log(np.arange(n) * DT, U), P)["traction"],
            "U_rms": rms(U), "w_rms": rms(w), "wall_s": wall}


def run(rep, seconds: float = 4.0, amplitudes: list = (6.0, 2.0)) -> int:
    rep.setting(f"twin, Table 1 parameters, {seconds:g} s at {DT * 1e3:g} ms, band {BAND_HZ[0]:g}-{BAND_HZ[1]:g} Hz")
    rows = []
    for amp in amplitudes:
        for name, U in programs(seconds, float(amp)).items():
            r = play(U)
            rows.append([f"{amp:.1f}", name, f"{r['null_power']:.1%}", f"{r['slip_share']:.1%}",
                         f"{r['contact_slip']:.1%}", f"{r['traction']:.2f}", f"{r['U_rms']:.2f}", f"{r['w_rms']:.3f}",
                         f"{r['wall_s']:.1f}"])
    rep.table("programs", ["peak [V]", "program", "null-space power", "slip share", "contact slip", "traction",
                           "U rms [V]", "w rms", "wall [s]"], rows)
    return 0
