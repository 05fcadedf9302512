"""Coverage of identify's 95 % intervals for the speed benchmark's six parameters (issue 18, "Identifiability").

    python benchmarks/identify_coverage.py [--plant ideal|mujoco] [--seeds 0:30] [--seconds 10]
                                           [--noise 1,1,1] [--no-pose-offsets]

The data: ``excite``'s floor program of ``--seconds`` (x, y and omega parts) played on the plant with the
speed benchmark's hidden parameters (benchmarks/identify_speed.py: k_a +8 %, R_a -5 %, k_v +30 %, m_1 +10 %,
k_b -4 %, wheel 2's k_a_scale +5 %), wheel speeds, pose and currents, plus white noise per seed (0.05 rad/s,
1e-4 m and rad, 0.01 A, each times its ``--noise`` factor), the levels given in ``[signals]``; fitted over 1 s
pieces with :func:`mecanum_twin.studies.identify.run.identify_logs`. Prints, per seed, each parameter's error and
whether its interval covers the truth; then per parameter the count covered, the mean error and the mean
half-width. A true 95 % covers 27 to 30 of 30 seeds with probability 0.94 (scipy.stats.binom).
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from identify_speed import FIT, TRUTH  # noqa: E402

from mecanum_twin.studies.identify import parse_fit  # noqa: E402
from mecanum_twin.studies.identify.run import identify_logs  # noqa: E402
from mecanum_twin.logs.excite import excitation  # noqa: E402
from mecanum_twin.io.logfile import Log  # noqa: E402
from mecanum_twin.logs.replay import motor_current, predict  # noqa: E402

LEVELS = {"w": 0.05, "pose": 1e-4, "i": 0.01}


def truth_of(label: str) -> float:
    v = getattr(TRUTH, label.split("[")[0])
    return float(v[int(label[-2])] if "[" in label else v)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--plant", default="ideal", choices=("ideal", "mujoco"))
    ap.add_argument("--seeds", default="0:30")
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--noise", default="1,1,1", help="factors on the w, pose, i noise")
    ap.add_argument("--no-pose-offsets", action="store_true")
    a = ap.parse_args()
    lo, hi = (int(x) for x in a.seeds.split(":"))
    fw, fp, fi = (float(x) for x in a.noise.split(","))
    ex = excitation(a.seconds)
    pr = predict(ex, a.plant, TRUTH)
    w, pose, i = pr.w[0], pr.pose[0], motor_current(TRUTH, ex.U, pr.w[0])
    spec = parse_fit({"plant": a.plant, "fit": FIT, "signals": {k: {"noise": v} for k, v in LEVELS.items()},
                      "options": {"pose_offsets": not a.no_pose_offsets}})
    rows = []
    for seed in range(lo, hi):
        rng = np.random.default_rng(seed)
        log = Log(ex.t, ex.U, w=w + fw * rng.normal(0, LEVELS["w"], w.shape),
                  pose=pose + fp * rng.normal(0, LEVELS["pose"], pose.shape),
                  i=i + fi * rng.normal(0, LEVELS["i"], i.shape), metadata={"control_period": 0.001})
        res = identify_logs([log], spec, segment_s=1.0)
        row = {}
        for key, e in res.idf.parameters().items():
            n, t = key.removeprefix("plant_params."), truth_of(key.removeprefix("plant_params."))
            ci = e["ci95"] or [np.nan, np.nan]
            row[n] = (e["value"] / t - 1, (ci[1] - ci[0]) / 2 / t, bool(ci[0] <= t <= ci[1]))
        rows.append(row)
        print(f"seed {seed} ({res.status}, {res.wall_s:.1f} s): " + ", ".join(
            f"{n} {100 * r[0]:+.2f} % {'in' if r[2] else 'OUT'}" for n, r in row.items()), flush=True)
    print(f"{a.plant}, {a.seconds:g} s program, noise factors {a.noise}, pose offsets "
          f"{'kept' if a.no_pose_offsets else 'profiled out'}; {len(rows)} seeds:")
    for n in rows[0]:
        cov = sum(r[n][2] for r in rows)
        print(f"  {n}: covered {cov}/{len(rows)}, mean error {100 * np.mean([r[n][0] for r in rows]):+.3f} %, "
              f"mean 95 % half-width {100 * np.mean([r[n][1] for r in rows]):.3f} %")


if __name__ == "__main__":
    main()
