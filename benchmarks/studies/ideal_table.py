"""The ideal-model results table of the README: the four methods on the paper's paths, next to the paper.

Figures: max |error| over the last 10 s (metrics.LAST_WINDOW_S) of each 40 s run (position: the larger of x
and y, metrics.max_xy_error; heading after the slash). ``sweep``: also the control-period sweep and the literal
sign form of the switching term (a second table). The figures do not depend on ``--quick``: the runs are the
scenarios' own.
"""
from __future__ import annotations

from benchmarks.timer import best_of
from mecanum_twin.data import SCENARIO_DIR
from mecanum_twin.sim.runner import Case, run_cases
from mecanum_twin.sim.metrics import LAST_WINDOW_S, max_xy_error

METHODS = ["pid", "stsm-hosmo", "rstsm-hosmo", "rstsm-hgo"]
PAPER = {"pid": "~1e-3", "stsm-hosmo": "~1e-3 (slightly better than PID)", "rstsm-hosmo": "~1e-5", "rstsm-hgo": "~1e-6"}
SCENARIOS = [("circle", "circle + (26)"), ("circle_nominal", "circle, no disturbance"), ("eight", "eight + (26)"),
             ("anti_c", "anti-C + (26)"), ("circle_load", "circle + (26) + 50 kg at 20 s")]
PERIODS = [0.001, 0.002, 0.005]
QUICK = {"sweep": False}
CAPTION = (f"Max |error| over the last {LAST_WINDOW_S:g} s of 40 s runs on the ideal model, position [m] / heading "
           "[rad], control period 1 ms, super-twisting in integral form (defaults).")


def _file(s: str) -> str:
    return str(SCENARIO_DIR / f"{s}.toml")


def run(rep, sweep: bool = True, jobs: int = 0) -> int:
    cases = [Case(_file(s), m, label=s) for s, _ in SCENARIOS for m in METHODS]
    if sweep:
        cases += [Case(_file("circle_nominal"), m, overrides=(f"control_period={T}",), label=f"T={T}")
                  for T in PERIODS[1:] for m in METHODS]
        cases += [Case(_file(s), m, overrides=('controller.switching="sign"',), label=f"sign-{s}")
                  for s in ("circle", "circle_nominal") for m in METHODS[1:]]
    b = best_of(lambda: run_cases(cases, jobs or None), 1)
    by = {(r.case.label, r.case.method): r for r in b.value}
    rep.setting(f"{len(cases)} runs, wall time {b.s:.0f} s")

    def cell(label, m, theta=False):
        r = by[(label, m)]
        v = f"{max_xy_error(r.metrics['max_error_last_10s']):.1e}"
        if theta:
            v += f" / {r.metrics['max_error_last_10s'][2]:.1e}"
        return v + ("" if r.complete else " (diverged)")

    rep.table("results", ["method", "paper (circle)"] + [t for _, t in SCENARIOS],
              [[m, PAPER[m]] + [cell(s, m, True) for s, _ in SCENARIOS] for m in METHODS], CAPTION)
    if sweep:
        rows = []
        for m in METHODS:
            periods = [cell("circle_nominal", m)] + [cell(f"T={T}", m) for T in PERIODS[1:]]
            sign = [cell(f"sign-{s}", m) if m != "pid" else "n/a" for s in ("circle", "circle_nominal")]
            rows.append([m] + periods + sign)
        rep.table("periods", ["method", "T = 1 ms", "T = 2 ms", "T = 5 ms", "sign form, circle + (26)",
                              "sign form, no disturbance"], rows,
                  "\nControl period (circle, no disturbance; position only) and the literal sign form of the "
                  "switching term:")
    return 0
