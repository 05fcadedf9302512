"""Coverage of identify's 95 % intervals for ``speed identify``'s six parameters.

The data: ``excite``'s floor program of ``seconds`` (x, y and omega parts) played on the plant with ``speed
identify``'s hidden parameters (k_a +8 %, R_a -5 %, k_v +30 %, m_1 +10 %, k_b -4 %, wheel 2's k_a_scale +5 %),
wheel speeds, pose and currents, plus white noise per seed (0.05 rad/s, 1e-4 m and rad, 0.01 A, each times its
``noise`` factor), the levels given in ``[signals]``; fitted over 1 s pieces with
:func:`mecanum_twin.studies.identify.run.identify_logs`. Per seed, each parameter's error and whether its
interval covers the truth; then per parameter the count covered, the mean error and the mean half-width. A true
95 % covers 27 to 30 of 30 seeds with probability 0.94 (scipy.stats.binom).
"""
from __future__ import annotations

import numpy as np

from benchmarks.speed.identify import NOISE, data, spec, truth_of
from mecanum_twin.io.logfile import Log
from mecanum_twin.studies.identify.run import identify_logs

QUICK = {"seeds": "0:3"}


def run(rep, plant: str = "ideal", seeds: str = "0:30", seconds: float = 10.0, noise: list = (1.0, 1.0, 1.0),
        pose_offsets: bool = True) -> int:
    if plant not in ("ideal", "mujoco"):
        raise SystemExit(f"--plant {plant!r}: allowed: ideal, mujoco")
    lo, hi = (int(x) for x in seeds.split(":"))
    fw, fp, fi = (float(x) for x in noise)
    ex, w, pose, i = data(plant, seconds)
    sp = spec(plant, pose_offsets=pose_offsets)
    rep.setting(f"{plant}, {seconds:g} s program, noise factors {fw:g}, {fp:g}, {fi:g}, pose offsets "
                f"{'profiled out' if pose_offsets else 'kept'}; seeds {lo} to {hi - 1}")
    rows = []
    for seed in range(lo, hi):
        rng = np.random.default_rng(seed)
        log = Log(ex.t, ex.U, w=w + fw * rng.normal(0, NOISE["w"], w.shape),
                  pose=pose + fp * rng.normal(0, NOISE["pose"], pose.shape),
                  i=i + fi * rng.normal(0, NOISE["i"], i.shape), metadata={"control_period": 0.001})
        rows.append(seed_row(rep, seed, identify_logs([log], sp, segment_s=1.0), truth_of))
    coverage_table(rep, rows)
    return 0


def seed_row(rep, seed: int, res, truth_of) -> dict:
    """One seed's fit: per parameter (error / truth, 95 % half-width / truth, covered), said on a line."""
    row = {}
    for key, e in res.idf.parameters().items():
        t = truth_of(key)
        ci = e["ci95"] or [np.nan, np.nan]
        row[key.removeprefix("plant_params.")] = (e["value"] / t - 1, (ci[1] - ci[0]) / 2 / t,
                                                   bool(ci[0] <= t <= ci[1]))
    rep.line(f"seed {seed} ({res.status}, {res.wall_s:.1f} s): " + ", ".join(
        f"{n} {100 * r[0]:+.2f} % {'in' if r[2] else 'OUT'}" for n, r in row.items()))
    return row


def coverage_table(rep, rows: list[dict]) -> None:
    """Per parameter over the seeds' rows: the count covered, the mean error, the mean half-width."""
    rep.table("coverage", ["parameter", "covered", "mean error", "mean 95 % half-width"],
              [[n, f"{sum(r[n][2] for r in rows)}/{len(rows)}", f"{100 * np.mean([r[n][0] for r in rows]):+.3f} %",
                f"{100 * np.mean([r[n][1] for r in rows]):.3f} %"] for n in rows[0]])
