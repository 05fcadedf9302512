"""`mecanum-twin tune`: tiny tunes (1 s runs, a few candidates) that must improve a bad start, repeat
exactly, survive diverging candidates, resume exactly; tune files validated with one-line errors."""
from __future__ import annotations

import csv
import json
import math
import textwrap
from pathlib import Path

import pytest

from mecanum_twin import load_scenario
from mecanum_twin.cli.main import main
from mecanum_twin.data import SCENARIO_DIR
from mecanum_twin.studies.tune.objective import PENALTY
from mecanum_twin.studies.tune.report import tuned_overrides
from mecanum_twin.studies.tune.spec import load_tune

# A 1 s circle starting on the path (so the start offset does not set the error); gains set per test;
# disturbance (26) keeps the error away from zero.
SCENARIO = """
name = "short_circle"
duration = 1.0
method = "rstsm-hgo"
[trajectory]
kind = "circle"
radius = 0.5
omega = 0.3141592653589793
[disturbance]
kind = "sinusoidal"
[initial]
offset = [0.0, 0.0, 0.0]
[params]
{params}
"""

TUNE = """
method = "rstsm-hgo"
scenarios = ["short.toml"]
seed = {seed}
budget = {budget}
[search]
population = 5
[[parameters]]
name = "c"
axes = "shared"
bounds = [0.5, 10000.0]
scale = "log"
[validation]
held_out = []
twin_duration = 0.5
"""


def _files(tmp_path: Path, params: str = 'c = [0.5, 0.5, 0.5]', seed: int = 0, budget: int = 10, tune: str = TUNE):
    (tmp_path / "short.toml").write_text(SCENARIO.format(params=params))
    f = tmp_path / "t.toml"
    f.write_text(tune.format(seed=seed, budget=budget))
    return f


def _tune(f: Path, out: Path, *extra: str) -> int:
    return main(["tune", str(f), "--out", str(out), "--quiet", "--no-figures", *extra])


def _history(out: Path) -> list[dict]:
    with (out / "history.csv").open() as fh:
        return list(csv.DictReader(fh))


def test_tiny_tune_improves_a_bad_start_and_writes_its_files(tmp_path, capsys):
    f = _files(tmp_path)                                  # c = 0.5 on every axis: a slow surface
    assert _tune(f, tmp_path / "o") == 0
    out = tmp_path / "o"
    rows = _history(out)
    assert len(rows) == 10 and [int(r["evaluation"]) for r in rows] == list(range(1, 11))
    start, best = float(rows[0]["objective"]), min(float(r["objective"]) for r in rows)
    assert float(rows[0]["c"]) == pytest.approx(0.5)      # DE's x0: the scenario's own gains
    assert best < 0.8 * start
    summary = json.loads((out / "summary.json").read_text())
    tuning = next(c for c in summary["checks"] if c["key"] == "tuning")
    assert tuning["tuned_objective"] == pytest.approx(best, rel=1e-12)   # the check reruns the best candidate
    assert tuning["tuned_objective"] < tuning["default_objective"]
    assert {c["key"] for c in summary["checks"]} == {"tuning", "other_plant", "noise"}
    # tuned.toml is a [params] fragment that loads into a scenario, and the report shows the table
    ov = tuned_overrides(out / "tuned.toml")
    sc = load_scenario(tmp_path / "short.toml", ov)
    assert sc.params.c == tuple(summary["tuned"]["c"])
    text = (out / "report.md").read_text()
    assert "| c | 0.5, 0.5, 0.5 |" in text and "transfer" in text
    assert "objective default" in capsys.readouterr().out


def test_same_file_same_history_whatever_the_jobs(tmp_path):
    f = _files(tmp_path, seed=3)
    assert _tune(f, tmp_path / "a") == 0
    assert _tune(f, tmp_path / "b", "--jobs", "2") == 0
    a, b = ((tmp_path / d / "history.csv").read_text() for d in "ab")
    assert a == b
    assert (tmp_path / "a" / "tuned.toml").read_text() == (tmp_path / "b" / "tuned.toml").read_text()
    f2 = _files(tmp_path, seed=4)
    assert _tune(f2, tmp_path / "c") == 0
    assert (tmp_path / "c" / "history.csv").read_text() != a     # the seed matters


def test_a_diverging_candidate_is_penalized_not_fatal(tmp_path):
    f = _files(tmp_path, params="c = [5000.0, 5000.0, 5000.0]")   # the start itself diverges at once
    assert _tune(f, tmp_path / "o") == 0
    rows = _history(tmp_path / "o")
    first = rows[0]
    assert first["short_status"] == "diverged"
    assert PENALTY <= float(first["objective"]) <= 2 * PENALTY and math.isfinite(float(first["objective"]))
    best = min(rows, key=lambda r: float(r["objective"]))
    assert best["short_status"] == "complete" and float(best["objective"]) < PENALTY
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    tuning = next(c for c in summary["checks"] if c["key"] == "tuning")
    assert tuning["default"][0]["status"] == "diverged" and tuning["tuned"][0]["status"] == "complete"


def test_resume_replays_the_history_and_ends_where_a_full_tune_does(tmp_path):
    f = _files(tmp_path, seed=1)
    assert _tune(f, tmp_path / "r", "--budget", "10") == 0            # 2 generations
    assert _tune(f, tmp_path / "r", "--budget", "15", "--resume") == 0  # goes on to 3
    assert _tune(f, tmp_path / "full", "--budget", "15") == 0
    assert (tmp_path / "r" / "history.csv").read_text() == (tmp_path / "full" / "history.csv").read_text()
    assert json.loads((tmp_path / "r" / "summary.json").read_text())["replayed"] == 10
    # a history from another tune is refused, in one line
    g = _files(tmp_path, seed=2)
    assert _tune(g, tmp_path / "r", "--resume") == 2


@pytest.mark.parametrize("edit, key", [
    (("seed = 0", "seed = 0\nbogus = 1"), "bogus: unknown key"),
    (('name = "c"', 'name = "m_1"'), "parameters[0].name: unknown value 'm_1'"),
    (("bounds = [0.5, 10000.0]", "bounds = [5.0, 1.0]"), "parameters[0].bounds"),
    (("bounds = [0.5, 10000.0]", "bounds = [0.0, 1.0]"), "log scale needs positive bounds"),
    (('axes = "shared"', 'axes = "diagonal"'), "parameters[0].axes: unknown value"),
    (("budget = 10", "budget = 3"), "budget: 3 is less than one generation of 5"),
    (('scenarios = ["short.toml"]', 'scenarios = ["nowhere"]'), "scenarios[0]: scenario 'nowhere' not found"),
    (('scenarios = ["short.toml"]', 'scenarios = []'), "scenarios: expected a non-empty list"),
    (('method = "rstsm-hgo"', 'method = "lqr"'), "method: unknown value 'lqr'"),
    (("[validation]", '[objective]\neffort = "watts"\n[validation]'), "objective.effort: unknown value 'watts'"),
    (("[validation]", '[set]\n"trajectory.omega" = 99.0\n[validation]'), "trajectory.omega"),
])
def test_bad_tune_file_is_one_line_exit_2(tmp_path, capsys, edit, key):
    f = _files(tmp_path)
    f.write_text(f.read_text().replace(*edit))
    assert _tune(f, tmp_path / "o") == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and str(f) in err and key in err, err


def test_bounds_the_scenario_rejects_fail_up_front(tmp_path, capsys):
    tune = TUNE.replace('name = "c"\naxes = "shared"\nbounds = [0.5, 10000.0]', 'name = "eps"\nbounds = [0.01, 2.0]')
    f = _files(tmp_path, tune=tune)
    assert _tune(f, tmp_path / "o") == 2
    err = capsys.readouterr().err
    assert "parameters (upper bounds)" in err and "params.eps" in err


def test_shipped_tune_files_validate():
    for name in ("rstsm_hgo", "pid"):
        spec = load_tune(SCENARIO_DIR / "tune" / f"{name}.toml")
        assert spec.budget >= spec.population and [s.name for s in spec.scenarios] == ["circle", "circle_load"]
    spec = load_tune(SCENARIO_DIR / "tune" / "rstsm_hgo.toml")
    assert spec.space.labels == ["c_xy", "c_theta", "k_1_xy", "k_1_theta", "k_2_xy", "k_2_theta", "eps"]
    assert [s.name for s in spec.held_out] == ["eight", "anti_c"]


def test_cli_options_are_checked(tmp_path, capsys):
    f = _files(tmp_path)
    assert _tune(f, tmp_path / "o", "--jobs", "0") == 2
    assert _tune(f, tmp_path / "o", "--budget", "2") == 2
    assert "--budget" in capsys.readouterr().err
    assert _tune(f, tmp_path / "o", "--duration", "-1") == 2
    assert main(["tune", str(tmp_path / "missing.toml")]) == 2
    assert "file not found" in capsys.readouterr().err


def test_a_shipped_tune_loads_by_name():
    from mecanum_twin.studies.tune.spec import load_tune

    assert load_tune("rstsm_hgo").name == "rstsm_hgo" and load_tune("pid").method == "pid"
