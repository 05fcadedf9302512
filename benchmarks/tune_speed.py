"""The shipped RSTSM-HGO tune on the ideal model: its wall time and how much it beats the paper's gains.

    python benchmarks/tune_speed.py [--budget N] [--duration S] [--jobs N] [--out DIR]

Runs ``mecanum-twin tune scenarios/tune/rstsm_hgo.toml`` (with the options given: a reduced budget or
duration is stated in the output) and prints the search time, the total time and the objective ratio
default / tuned on the tuning scenarios. Targets (issue "Gain tuning on batches"): the whole tune within
5 minutes, the tuned objective at least 2x better than the paper's gains on the tuning scenarios.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

from mecanum_twin.cli.main import main
from mecanum_twin.data import SCENARIO_DIR
from mecanum_twin.io.machine import cpu_name

TUNE = SCENARIO_DIR / "tune" / "rstsm_hgo.toml"
TARGET_S, TARGET_RATIO = 300.0, 2.0


def run(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--budget", type=int)
    ap.add_argument("--duration", type=float)
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--out")
    a = ap.parse_args(argv)
    out = Path(a.out) if a.out else Path(tempfile.mkdtemp(prefix="tune-bench-"))
    cmd = ["tune", str(TUNE), "--out", str(out), "--jobs", str(a.jobs), "--quiet"]
    cmd += ["--budget", str(a.budget)] if a.budget else []
    cmd += ["--duration", repr(a.duration)] if a.duration else []
    rc = main(cmd)
    if rc != 0:
        return rc
    s = json.loads((out / "summary.json").read_text())
    tuning = next(c for c in s["checks"] if c["key"] == "tuning")
    ratio = tuning["default_objective"] / tuning["tuned_objective"]
    m = s["meta"]
    setting = ("the shipped file as is" if not (a.budget or a.duration) else
               "REDUCED: " + ", ".join(x for x in (f"budget {a.budget}" if a.budget else "",
                                                  f"runs of {a.duration:g} s" if a.duration else "") if x))
    print(f"\nmachine: {cpu_name()}, {a.jobs} process(es); {setting}; {s['evaluated']} candidates")
    print(f"search {m['search_s']:.1f} s, validation {m['checks_s']:.1f} s, total {m['total_s']:.1f} s "
          f"(target: total <= {TARGET_S:.0f} s: {'met' if m['total_s'] <= TARGET_S else 'NOT met'})")
    print(f"objective on the tuning scenarios: paper's gains {tuning['default_objective']:.4g}, tuned "
          f"{tuning['tuned_objective']:.4g}: {ratio:.2f}x (target >= {TARGET_RATIO:g}x: "
          f"{'met' if ratio >= TARGET_RATIO else 'NOT met'})")
    for c in s["checks"]:
        print(f"  {c['title']} ({c['plant']}): {c['verdict']}")
    print(f"files: {out}")
    return 0


if __name__ == "__main__":
    sys.exit(run())
