"""The validation of a tune: the default and the tuned gains side by side on

* the tuning scenarios (what was optimized),
* held-out paths (scenarios the search never saw),
* the other plant (tuned on the ideal model: a short check on the MuJoCo twin, and the reverse),
* measurement noise (the tune's ``[validation.noise]`` overrides),

each scored with the tune's own objective, so "transfers" means the same thing everywhere: the tuned gains
score better than the default ones and none of their runs fails.
"""
from __future__ import annotations

import importlib
import math
from dataclasses import dataclass, field

from mecanum_twin.plants import PLANTS
from mecanum_twin.sim.scenario import load_scenario
from mecanum_twin.studies.tune.objective import RunScore, aggregate
from mecanum_twin.studies.tune.search import Evaluator, score_items
from mecanum_twin.studies.tune.spec import RunSpec, TuneSpec, run_overrides


@dataclass
class CheckResult:
    key: str                        # tuning | held_out | other_plant | noise
    title: str
    plant: str
    duration_s: list[float]         # per run (as simulated)
    runs: list[RunSpec]
    default: list[RunScore] = field(default_factory=list)
    tuned: list[RunScore] = field(default_factory=list)
    note: str = ""
    skipped: str = ""               # why the check did not run ("" = it ran)

    def objective(self, spec: TuneSpec, which: str) -> float:
        scores = self.default if which == "default" else self.tuned
        return aggregate(spec.objective, scores) if scores else math.nan

    def ratio(self, spec: TuneSpec) -> float:
        """How many times better the tuned gains score than the default ones (> 1: better)."""
        d, t = self.objective(spec, "default"), self.objective(spec, "tuned")
        return d / t if t > 0 else math.inf

    def verdict(self, spec: TuneSpec) -> str:
        if self.skipped:
            return "not checked"
        if any(s.status != "complete" for s in self.tuned):
            return "does not transfer (a tuned run failed)"
        r = self.ratio(spec)
        return f"transfers ({r:.2f}x better)" if r > 1 else f"does not transfer ({1 / r:.2f}x worse)"


def other_plant(plant: str) -> str:
    return next(p for p in PLANTS if p != plant)


def _durations(spec: TuneSpec, runs: list[RunSpec], plant: str, duration: float | None) -> list[float]:
    return [load_scenario(rs.path, run_overrides(spec, rs, plant, duration)).duration for rs in runs]


def plan(spec: TuneSpec, duration: float | None = None) -> list[CheckResult]:
    """The checks the tune runs after the search (``duration``: the command's ``--duration``, if any)."""
    pl, other = spec.plant, other_plant(spec.plant)
    tuning_d = _durations(spec, spec.scenarios, pl, duration)
    checks = [CheckResult("tuning", "tuning scenarios", pl, tuning_d, spec.scenarios)]
    if spec.held_out:
        checks.append(CheckResult("held_out", "held-out scenarios (not used for tuning)", pl,
                                  _durations(spec, spec.held_out, pl, duration), spec.held_out))
    # The twin runs ~2-3x real time: its check is short (validation.twin_duration), stated in the report.
    d_other = min(min(tuning_d), spec.twin_duration) if other == "mujoco" else None
    c = CheckResult("other_plant", f"tuning scenarios on the {other} plant", other,
                    _durations(spec, spec.scenarios, other, d_other if d_other is not None else duration),
                    spec.scenarios)
    if other == "mujoco":
        c.note = (f"shortened to {d_other:g} s (validation.twin_duration; events moved to the same fraction of "
                  "the run): the error is still the last-10-s figure, over the whole run if it is shorter")
    try:
        importlib.import_module(f"mecanum_twin.plants.{'mujoco.plant' if other == 'mujoco' else 'ideal'}")
    except ImportError as exc:
        c.skipped = f"cannot import the {other} plant: {exc}"
    checks.append(c)
    noise = ", ".join(f"{k} = {v}" for k, v in spec.noise.items())
    checks.append(CheckResult("noise", f"tuning scenarios with measurement noise ({noise})", pl, tuning_d,
                              spec.scenarios))
    return checks


def run_checks(spec: TuneSpec, tuned: dict, runner: Evaluator, duration: float | None = None,
               progress=None) -> list[CheckResult]:
    """Run every planned check with the default gains (``{}``) and the ``tuned`` param overrides; each check
    is one batch. ``progress(check)`` after each."""
    checks = plan(spec, duration)
    for c in checks:
        if c.skipped:
            continue
        extra = spec.noise if c.key == "noise" else None
        d = c.duration_s[0] if c.key == "other_plant" and c.plant == "mujoco" else duration
        c.default, c.tuned = score_items(spec, c.runs, c.plant, [{}, tuned], runner, d, extra, label=c.key)
        if progress is not None:
            progress(c)
    return checks
