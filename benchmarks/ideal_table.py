"""The ideal-model results table of the README: the four methods on the paper's paths, next to the paper.

    python benchmarks/ideal_table.py            # print the markdown
    python benchmarks/ideal_table.py --write    # also replace the table between the README's markers

Figures: max |error| over the last 10 s (metrics.LAST_WINDOW_S) of each 40 s run (position: the larger of x
and y, metrics.max_xy_error).
"""
from __future__ import annotations

import argparse
import datetime
import platform
import re
import sys
import time
from pathlib import Path

from mecanum_twin.data import SCENARIO_DIR
from mecanum_twin.sim.runner import Case, run_cases
from mecanum_twin.io.machine import cpu_name
from mecanum_twin.sim.metrics import LAST_WINDOW_S, max_xy_error

ROOT = Path(__file__).resolve().parent.parent     # README.md (--write: a checkout)
METHODS = ["pid", "stsm-hosmo", "rstsm-hosmo", "rstsm-hgo"]
PAPER = {"pid": "~1e-3", "stsm-hosmo": "~1e-3 (slightly better than PID)", "rstsm-hosmo": "~1e-5", "rstsm-hgo": "~1e-6"}
SCENARIOS = [("circle", "circle + (26)"), ("circle_nominal", "circle, no disturbance"), ("eight", "eight + (26)"),
             ("anti_c", "anti-C + (26)"), ("circle_load", "circle + (26) + 50 kg at 20 s")]
SWEEP = [0.001, 0.002, 0.005]
START, END = "<!-- ideal-results:start -->", "<!-- ideal-results:end -->"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true", help="replace the table in README.md")
    ap.add_argument("--jobs", type=int, default=None)
    args = ap.parse_args(argv)
    def file(s):
        return str(SCENARIO_DIR / f"{s}.toml")

    cases = [Case(file(s), m, label=s) for s, _ in SCENARIOS for m in METHODS]
    cases += [Case(file("circle_nominal"), m, overrides=(f"control_period={T}",), label=f"T={T}")
              for T in SWEEP[1:] for m in METHODS]
    cases += [Case(file(s), m, overrides=('controller.switching="sign"',), label=f"sign-{s}")
              for s in ("circle", "circle_nominal") for m in METHODS[1:]]
    t0 = time.perf_counter()
    rows = run_cases(cases, args.jobs)
    wall = time.perf_counter() - t0
    by = {(r.case.label, r.case.method): r for r in rows}

    def cell(label, m, theta=False):
        r = by[(label, m)]
        v = f"{max_xy_error(r.metrics['max_error_last_10s']):.1e}"
        if theta:
            v += f" / {r.metrics['max_error_last_10s'][2]:.1e}"
        return v + ("" if r.complete else " (diverged)")

    lines = [f"Max |error| over the last {LAST_WINDOW_S:g} s of 40 s runs on the ideal model, position [m] / heading [rad],",
             "control period 1 ms, super-twisting in integral form (defaults). Produced by",
             "`python benchmarks/ideal_table.py --write` on " + f"{datetime.date.today()} ({platform.machine()}, "
             f"{cpu_name()}); wall time {wall:.0f} s.", "",
             "| method | paper (circle) | " + " | ".join(t for _, t in SCENARIOS) + " |",
             "|---|---|" + "---|" * len(SCENARIOS)]
    for m in METHODS:
        lines.append(f"| {m} | {PAPER[m]} | " + " | ".join(cell(s, m, True) for s, _ in SCENARIOS) + " |")
    lines += ["", "Control period (circle, no disturbance; position only) and the literal sign form of the switching term:", "",
              "| method | T = 1 ms | T = 2 ms | T = 5 ms | sign form, circle + (26) | sign form, no disturbance |",
              "|---|---|---|---|---|---|"]
    for m in METHODS:
        sweep = [cell("circle_nominal", m)] + [cell(f"T={T}", m) for T in SWEEP[1:]]
        sign = [cell(f"sign-{s}", m) if m != "pid" else "n/a" for s in ("circle", "circle_nominal")]
        lines.append(f"| {m} | " + " | ".join(sweep + sign) + " |")
    text = "\n".join(lines)
    print(text)
    if args.write:
        readme = ROOT / "README.md"
        body = readme.read_text()
        if START not in body or END not in body:
            print(f"README.md: markers {START} ... {END} not found", file=sys.stderr)
            return 2
        body = re.sub(re.escape(START) + ".*?" + re.escape(END), START + "\n" + text + "\n" + END, body, flags=re.S)
        readme.write_text(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
