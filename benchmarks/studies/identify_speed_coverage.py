"""Coverage of identify's 95 % intervals on speed-commanded logs: drive_kp, drive_ki and m_1.

The data (:mod:`benchmarks.speed.identify_speed`): ``excite --drive speed``'s program of ``seconds`` played
through the motor drivers on the ideal model with hidden values (drive_kp +15 %, drive_ki -10 %, m_1 +10 %),
wheel speeds and pose with white noise per seed (0.05 rad/s, 1e-4 m and rad), the levels given in
``[signals]``; fitted over 2 s pieces. Per seed, each parameter's error and whether its interval covers the
truth; per parameter the count covered, the mean error and the mean half-width. A true 95 % covers 17 to 20 of
20 seeds with probability 0.98 (scipy.stats.binom).
"""
from __future__ import annotations

from benchmarks.speed.identify_speed import data, noisy, spec, truth_of
from benchmarks.studies.identify_coverage import coverage_table, seed_row
from mecanum_twin.studies.identify.run import identify_logs

QUICK = {"seeds": "0:3"}


def run(rep, seeds: str = "0:20", seconds: float = 60.0) -> int:
    lo, hi = (int(x) for x in seeds.split(":"))
    ex, w, pose = data(seconds)
    rep.setting(f"ideal, {seconds:g} s setpoint program through the drivers; seeds {lo} to {hi - 1}")
    rows = []
    for seed in range(lo, hi):
        rows.append(seed_row(rep, seed, identify_logs([noisy(ex, w, pose, seed)], spec(), segment_s=2.0), truth_of))
    coverage_table(rep, rows)
    return 0
