"""The shipped RSTSM-HGO tune on the ideal model: its wall time and how much it beats the paper's gains.

Runs ``mecanum-twin tune scenarios/tune/rstsm_hgo.toml`` (a reduced ``budget`` or ``duration`` is stated in the
setting line). Targets: the whole tune within 5 minutes, the tuned objective at least 2x better than the paper's
gains on the tuning scenarios.
"""
from __future__ import annotations

import json
import tempfile
from pathlib import Path

from mecanum_twin.cli.main import main as cli
from mecanum_twin.data import SCENARIO_DIR

TUNE = SCENARIO_DIR / "tune" / "rstsm_hgo.toml"
TARGET_S, TARGET_RATIO = 300.0, 2.0
QUICK = {"budget": 24, "duration": 4.0}


def run(rep, budget: int = 0, duration: float = 0.0, jobs: int = 1, out: str = "") -> int:
    where = Path(out) if out else Path(tempfile.mkdtemp(prefix="tune-bench-"))
    cmd = ["tune", str(TUNE), "--out", str(where), "--jobs", str(jobs), "--quiet"]
    cmd += ["--budget", str(budget)] if budget else []
    cmd += ["--duration", repr(duration)] if duration else []
    rep.setting(f"{TUNE.name}, {jobs} process(es); " + (
        "the shipped file as is" if not (budget or duration) else "REDUCED: " + ", ".join(
            x for x in (f"budget {budget}" if budget else "", f"runs of {duration:g} s" if duration else "") if x)))
    rc = cli(cmd)
    if rc != 0:
        return rc
    s = json.loads((where / "summary.json").read_text())
    tuning = next(c for c in s["checks"] if c["key"] == "tuning")
    m = s["meta"]
    rep.figure("total", f"tune, {s['evaluated']} candidates: total wall time", m["total_s"], "s",
               ("<=", TARGET_S) if not (budget or duration) else None, ".1f",
               f"search {m['search_s']:.1f} s, validation {m['checks_s']:.1f} s")
    rep.figure("ratio", "objective, paper's gains / tuned", tuning["default_objective"] / tuning["tuned_objective"],
               "x", (">=", TARGET_RATIO) if not (budget or duration) else None, ".2f",
               f"{tuning['default_objective']:.4g} / {tuning['tuned_objective']:.4g} on the tuning scenarios")
    for c in s["checks"]:
        rep.line(f"  {c['title']} ({c['plant']}): {c['verdict']}")
    rep.line(f"files: {where}")
    return 0
