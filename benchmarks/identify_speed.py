"""Speed of ``mecanum-twin identify`` (issue 18, "Speed"): 6 parameters from 60 s of 1 kHz data.

    python benchmarks/identify_speed.py [--twin-seconds 2] [--no-twin]

The data: ``excite``'s default 60 s floor program (multisines 0.5-200 Hz in (v_x, v_y, omega) through E)
played on the ideal plant with hidden parameters (k_a +8 %, R_a -5 %, k_v +30 %, m_1 +10 %, k_b -4 %,
wheel 2's k_a_scale +5 %), logged noise-free with wheel speeds, pose and currents; fitted over 2 s pieces (every 4th
held out) with :func:`mecanum_twin.identify.run.identify_logs`, the command's library call. Printed beside
each target: the ideal model's wall time (target: under 60 s on this machine); and, on the twin (unless
``--no-twin``), a ``--twin-seconds`` cut of the same data (the twin's full 60 s does not fit a test budget
on 2 shared cores): wall time, its floor (the engine time of all its rollouts over the processes: 1, the
command runs the batches in one process) and the ratio (target <= 2x).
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

from mecanum_twin.identify import parse_fit  # noqa: E402
from mecanum_twin.identify.run import identify_logs  # noqa: E402
from mecanum_twin.logs.excite import excitation  # noqa: E402
from mecanum_twin.logs.format import Log  # noqa: E402
from mecanum_twin.logs.replay import motor_current, predict  # noqa: E402
from mecanum_twin.params import Params  # noqa: E402

P = Params()
TRUTH = P.replace(k_a=P.k_a * 1.08, R_a=P.R_a * 0.95, k_v=P.k_v * 1.3, m_1=P.m_1 * 1.1, k_b=P.k_b * 0.96,
                  k_a_scale=(1.0, 1.05, 1.0, 1.0))
FIT = {"plant_params.k_a": {"lo": 0.005, "hi": 0.03, "log": True},
       "plant_params.R_a": {"lo": 1.0, "hi": 4.0, "log": True},
       "plant_params.k_v": {"lo": 1e-4, "hi": 1e-2, "log": True},
       "plant_params.m_1": {"lo": 4.0, "hi": 12.0},
       "plant_params.k_b": {"lo": 0.005, "hi": 0.03, "log": True},
       "plant_params.k_a_scale[1]": {"lo": 0.8, "hi": 1.2}}


def data(plant: str, seconds: float | None = None) -> Log:
    ex = excitation(60.0)
    if seconds is not None:
        ex = ex.slice(0, int(round(seconds / 0.001)))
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
    ap.add_argument("--twin-seconds", type=float, default=2.0)
    a = ap.parse_args()
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores; python {platform.python_version()}")
    spec = parse_fit({"plant": "ideal", "fit": FIT})
    log = data("ideal")
    res = identify_logs([log], spec, segment_s=2.0)
    show("ideal, 60 s at 1 kHz, 6 parameters", res, "target < 60 s")
    if a.no_twin:
        return
    spec = parse_fit({"plant": "mujoco", "fit": FIT})
    log = data("mujoco", a.twin_seconds)
    res = identify_logs([log], spec, segment_s=min(2.0, a.twin_seconds / 4))
    floor = res.engine_s / 1
    print(f"twin floor (engine time / 1 process): {floor:.1f} s; ratio wall/floor {res.wall_s / floor:.2f}x "
          "(target <= 2x)")
    show(f"twin, {a.twin_seconds:g} s at 1 kHz, 6 parameters", res, "ratio target <= 2x")


if __name__ == "__main__":
    main()
