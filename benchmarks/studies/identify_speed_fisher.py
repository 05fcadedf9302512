"""What a speed loop hides: the Fisher information's standard errors (``fisher_errors``: ``J^T J`` of the
residual in noise units at the truth) of the drivers' gains, m_1 and the motor constants k_a, k_v on a
speed-commanded log, against the speed loop's bandwidth and the program's amplitude and length.

The truth: Table 1 with drivers designed by :func:`mecanum_twin.blocks.drivers.pi_design` for each
``bandwidths`` [rad/s] (the integral zero on the motor pole, the speed loop first order with time constant
1/bandwidth, the feed-forward the motor's steady state); the data: ``excite --drive speed``'s program
(:mod:`benchmarks.speed.identify_speed`: wheel speeds and pose, noise 0.05 rad/s, 1e-4 m and rad), fitted set
drive_kp, drive_ki, m_1, k_a, k_v over 2 s pieces. One row per (bandwidth, amplitude, seconds): each
parameter's relative standard error (1 sigma) and the ratio of the smallest to the largest singular value of J.
"""
from __future__ import annotations

import numpy as np

from benchmarks.speed.identify_speed import MOTOR_FIT, P, data, noisy, spec
from mecanum_twin.blocks.drivers import pi_design
from mecanum_twin.studies.identify.run import fisher_errors

QUICK = {"bandwidths": [100.0], "amplitudes": [1.5], "seconds": [20.0]}


def run(rep, bandwidths: list = (25.0, 50.0, 100.0, 200.0, 400.0), amplitudes: list = (0.5, 1.5),
        seconds: list = (20.0, 60.0)) -> int:
    wide = {"plant_params.drive_kp": {"lo": 0.01, "hi": 100.0, "log": True},     # around every design's truth
            "plant_params.drive_ki": {"lo": 1.0, "hi": 1e6, "log": True},
            "plant_params.m_1": {"lo": 4.0, "hi": 12.0}}
    sp = spec({**wide, **MOTOR_FIT})
    rep.setting(f"ideal; bandwidths {list(bandwidths)} rad/s, amplitudes {list(amplitudes)} rad/s, "
                f"programs of {list(seconds)} s; fitted {', '.join(sp.labels)}")
    rows = []
    for bw in bandwidths:
        truth = P.replace(**pi_design(P, float(bw)))
        for amp in amplitudes:
            for sec in seconds:
                ex, w, pose = data(float(sec), truth, amplitude=float(amp))
                se = fisher_errors([noisy(ex, w, pose, 0)], sp, truth, segment_s=2.0)
                rows.append([f"{bw:g}", f"{amp:g}", f"{sec:g}", *(f"{100 * se[n]:.3g} %" for n in sp.labels)])
                rep.line(" ".join(rows[-1]))
    rep.table("standard errors", ["bandwidth [rad/s]", "amplitude [rad/s]", "seconds",
                                  *(f"se({n})" for n in sp.labels)], rows)
    return 0
