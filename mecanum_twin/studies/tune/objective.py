"""The tune's objective: tracking error plus a weighted effort term, over the tuning scenarios.

    J = aggregate_s [ error_s + effort_weight * effort_s ]          (aggregate: mean or max over scenarios s)

A run that diverged, went over the voltage limit, or gave a non-finite figure scores a large finite
penalty instead (so the search ranks it last and goes on): ``PENALTY * (2 - fraction of the run done)``,
so of two diverged candidates the one that lasted longer ranks better.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from mecanum_twin.sim.metrics import max_xy_error

PENALTY = 1e3   # [objective units, m]: far above any tracking error a finished run can have (BLOWUP_LIMIT is 1e3 m)

# error name -> (what it is, the metric it reads)
ERRORS = {
    "max_xy_error": ("max position error over the last 10 s (larger of |e_x|, |e_y|) [m]",
                     lambda m: max_xy_error(m["max_error_last_10s"])),
    "rms_position_error": ("RMS position error over the last 10 s [m]",
                           lambda m: float(m["rms_position_error_last_10s"])),
}
# effort name -> (what it is, the metric it reads)
EFFORTS = {
    "chattering_index_V": ("chattering index: RMS of the voltages above 5 Hz [V]",
                           lambda m: float(m["chattering_index_V"])),
    "mean_abs_voltage_V": ("mean |U| over the four motors and the run [V]",
                           lambda m: float(m["control_effort_Vs"]) / (4.0 * float(m["sim_time_s"]))
                           if m["sim_time_s"] > 0 else math.nan),
    "peak_voltage_V": ("peak |U| [V]", lambda m: float(m["peak_voltage_V"])),
    "none": ("no effort term", lambda m: 0.0),
}


@dataclass(frozen=True)
class RunScore:
    """One run's part of the objective."""

    error: float          # NaN when the run did not finish
    effort: float
    score: float          # error + weight * effort, or the penalty
    status: str           # complete | diverged | over_voltage | non_finite
    message: str = ""
    heading: float = math.nan   # max |e_theta| over the last 10 s [rad]: not in the objective, reported beside it


def score_run(obj, metrics: dict, complete: bool, message: str, duration: float) -> RunScore:
    """Score one run's metrics (``metrics.json``'s keys) against the objective ``obj`` (spec.Objective)."""
    hd = metrics.get("max_error_last_10s")
    heading = float(hd[2]) if complete and isinstance(hd, (list, tuple)) and len(hd) == 3 else math.nan
    if not complete:
        done = float(metrics.get("sim_time_s", 0.0) or 0.0) / duration if duration > 0 else 0.0
        frac = min(max(done, 0.0), 1.0) if math.isfinite(done) else 0.0
        return RunScore(math.nan, math.nan, PENALTY * (2.0 - frac), "diverged", message)
    try:
        err = ERRORS[obj.error][1](metrics)
        eff = EFFORTS[obj.effort][1](metrics)
    except (KeyError, TypeError, ValueError, ZeroDivisionError) as exc:
        return RunScore(math.nan, math.nan, PENALTY, "non_finite", f"metric missing: {exc}")
    if not (math.isfinite(err) and math.isfinite(eff)):
        return RunScore(err, eff, PENALTY, "non_finite", "a metric is not finite", heading)
    if obj.voltage_limit is not None and not float(metrics.get("peak_voltage_V", math.inf)) <= obj.voltage_limit:
        return RunScore(err, eff, PENALTY, "over_voltage",
                        f"peak voltage {metrics.get('peak_voltage_V')} V > limit {obj.voltage_limit:g} V", heading)
    return RunScore(err, eff, err + obj.effort_weight * eff, "complete", message, heading)


def aggregate(obj, scores: list[RunScore]) -> float:
    """The candidate's objective from its runs' scores (mean or worst over the scenarios)."""
    vals = [s.score for s in scores]
    return max(vals) if obj.aggregate == "max" else sum(vals) / len(vals)


def describe(obj) -> str:
    """The objective in words, for the report and the printout."""
    agg = "mean" if obj.aggregate == "mean" else "worst"
    eff = "" if obj.effort == "none" or obj.effort_weight == 0 else \
        f" + {obj.effort_weight:g} m/V x {obj.effort} ({EFFORTS[obj.effort][0]})"
    lim = "" if obj.voltage_limit is None else f"; runs with a peak voltage over {obj.voltage_limit:g} V are penalized"
    return (f"{agg} over the scenarios of [{obj.error} ({ERRORS[obj.error][0]}){eff}]; diverged or non-finite "
            f"runs score {PENALTY:g} x (2 - fraction of the run done){lim}")
