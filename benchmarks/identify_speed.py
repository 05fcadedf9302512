"""Speed of ``mecanum-twin identify`` (issue 18, "Speed"): 6 parameters from 60 s of 1 kHz data.

    python benchmarks/identify_speed.py [--twin-seconds 10] [--jobs N] [--no-twin]

The data: ``excite``'s default 60 s floor program (multisines 0.5-200 Hz in (v_x, v_y, omega) through E)
played on the ideal plant with hidden parameters (k_a +8 %, R_a -5 %, k_v +30 %, m_1 +10 %, k_b -4 %,
wheel 2's k_a_scale +5 %), logged noise-free with wheel speeds, pose and currents; fitted over 2 s pieces (every 4th
held out) with :func:`mecanum_twin.studies.identify.run.identify_logs`, the command's library call, the noise levels
given in ``[signals]`` (0.05 rad/s, 1e-4 m and rad, 0.01 A: noise-free logs need them, docs/calibration.md).
Printed beside each target: the ideal model's wall time (target: under 60 s on this machine); and, on the twin
(unless ``--no-twin``), the same kind of program ``--twin-seconds`` long (``excite --seconds``: x, y and omega
parts, so translation and rotation are both excited; 60 for the issue's full figure, about 10 min on 2
cores), pieces of 1 s (2 s at 60 s): wall time, its floor (the engine time of all its rollouts over the
``--jobs`` processes) and the ratio (target <= 2x).

Why not a cut of the 60 s program: its first 2 s are a rest and the x part only, and translation alone does not
determine the motor gain, the damping and the chassis mass apart (scaling k_a, k_v and M_11 together leaves
the wheel speeds unchanged; the currents fix only R_a and k_b): on the ideal model the direction is flagged,
on the twin the contacts break the symmetry weakly and the fit wandered along it (k_a, k_v -12 %, m_1 -21 %).
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mecanum_twin.studies.identify import parse_fit  # noqa: E402
from mecanum_twin.studies.identify.run import identify_logs  # noqa: E402
from mecanum_twin.logs.excite import excitation  # noqa: E402
from mecanum_twin.io.logfile import Log  # noqa: E402
from mecanum_twin.logs.replay import motor_current, predict  # noqa: E402
from mecanum_twin.model.params import Params  # noqa: E402

P = Params()
TRUTH = P.replace(k_a=P.k_a * 1.08, R_a=P.R_a * 0.95, k_v=P.k_v * 1.3, m_1=P.m_1 * 1.1, k_b=P.k_b * 0.96,
                  k_a_scale=(1.0, 1.05, 1.0, 1.0))
FIT = {"plant_params.k_a": {"lo": 0.005, "hi": 0.03, "log": True},
       "plant_params.R_a": {"lo": 1.0, "hi": 4.0, "log": True},
       "plant_params.k_v": {"lo": 1e-4, "hi": 1e-2, "log": True},
       "plant_params.m_1": {"lo": 4.0, "hi": 12.0},
       "plant_params.k_b": {"lo": 0.005, "hi": 0.03, "log": True},
       "plant_params.k_a_scale[1]": {"lo": 0.8, "hi": 1.2}}


SIGNALS = {"w": {"noise": 0.05}, "pose": {"noise": 1e-4}, "i": {"noise": 0.01}}


def data(plant: str, seconds: float = 60.0) -> Log:
    ex = excitation(seconds)
    pr = predict(ex, plant, TRUTH)
    return Log(ex.t, ex.U, w=pr.w[0], pose=pr.pose[0], i=motor_current(TRUTH, ex.U, pr.w[0]),
               metadata={"control_period": 0.001})


def show(name: str, res, target: str) -> None:
    par = res.idf.parameters()
    print(f"{name}: {res.status}, wall {res.wall_s:.1f} s ({target}); engine {res.engine_s:.1f} s; "
          f"{res.replays} replays, {len(res.idf.rounds)} round(s), frozen {list(res.idf.frozen)}")
    for key, e in par.items():
        n = key.removeprefix("plant_params.")
        t = getattr(TRUTH, n.split("[")[0])
        t = t[int(n[-2])] if "[" in n else t
        err = "" if t == 0 else f" ({100 * (e['value'] / t - 1):+.3f} %)"
        print(f"  {n}: truth {t:.6g} -> {e['value']:.6g}{err}, ci95 {e['ci95']}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--no-twin", action="store_true")
    ap.add_argument("--twin-seconds", type=float, default=10.0)
    ap.add_argument("--jobs", type=int, default=1)
    a = ap.parse_args()
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores; python {platform.python_version()}")
    spec = parse_fit({"plant": "ideal", "fit": FIT, "signals": SIGNALS})
    log = data("ideal")
    res = identify_logs([log], spec, segment_s=2.0)
    show("ideal, 60 s at 1 kHz, 6 parameters", res, "target < 60 s")
    if a.no_twin:
        return
    spec = parse_fit({"plant": "mujoco", "fit": FIT, "signals": SIGNALS})
    log = data("mujoco", a.twin_seconds)
    res = identify_logs([log], spec, segment_s=2.0 if a.twin_seconds >= 30 else 1.0, jobs=a.jobs)
    floor = res.engine_s / a.jobs
    print(f"twin floor (engine time / {a.jobs} process(es)): {floor:.1f} s; ratio wall/floor "
          f"{res.wall_s / floor:.2f}x (target <= 2x)")
    show(f"twin, {a.twin_seconds:g} s at 1 kHz, 6 parameters", res, "ratio target <= 2x")


if __name__ == "__main__":
    main()
