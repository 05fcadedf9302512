"""mecanum-twin sweep: sweep-file validation, expansion and seeds, identical results across workers and
backends, resume after an interruption, failed runs recorded. Runs are 0.3 s long to keep this file short."""
from __future__ import annotations

import csv
import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from mecanum_twin.cli import main as cli
from mecanum_twin.sim.outputs import TIMING_KEYS
from mecanum_twin.studies.sweep import POSE_NOISE_KEY, SWEEP_DIR, SweepError, expand, load_sweep, run_sweep
from mecanum_twin.sim import runner, simulate
from mecanum_twin.studies.sweep.spec import MAX_BATCH, MIN_BATCHES

# Two methods x PID gains that hold or diverge within 0.05 s (k_p = 1e6) x 2 noise levels: 8 runs of 0.3 s,
# in batches of 2 (4 batches); the diverged run must be recorded and the others must go on.
SMALL = f"""
name = "small"
base = "circle"
methods = ["pid", "rstsm-hgo"]
seed = 7
batch_size = 2
[set]
duration = 0.3
[grid]
"params.k_p" = [[13.0, 13.0, 50.0], [1e6, 1e6, 1e6]]
[zip]
"{POSE_NOISE_KEY}" = [[0.0, 0.0, 0.0], [1e-4, 1e-4, 1e-4]]
"params.eps" = [0.05, 0.02]
"""


def _write(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def _table(path: Path) -> list[list[str]]:
    """runs.csv without its timing columns (they differ between any two runs of anything)."""
    rows = list(csv.reader(io.StringIO(path.read_text())))
    keep = [i for i, h in enumerate(rows[0]) if h not in TIMING_KEYS]
    return [[r[i] for i in keep] for r in rows]


# ------------------------------------------------------------------ validation
BAD = [
    ("bogus = 1\nbase = 'circle'", "bogus: unknown key"),
    ("methods = ['pid']", "base: required"),
    ("base = 'nope'", "base: unknown scenario 'nope'"),
    ("base = 'circle'\nmethods = ['pid', 'lqr']", "methods: unknown value 'lqr'"),
    ("base = 'circle'\n[grid]\n'params.eps' = {start = 0.1, stop = 0.2}", "grid.params.eps: a range needs exactly one"),
    ("base = 'circle'\n[grid]\n'params.eps' = []", "grid.params.eps: expected a non-empty list"),
    ("base = 'circle'\n[zip]\n'params.eps' = [0.1, 0.2]\n'params.m_1' = [7.0]", "zip.params.m_1: has 1 values"),
    ("base = 'circle'\n[grid]\nmethod = ['pid']", "grid.method: set by the sweep itself"),
    ("base = 'circle'\n[grid]\n'params.m_1' = [7.0, -1.0]", "grid.params.m_1: the scenario rejects it (run 1"),
    ("base = 'circle'\n[grid]\n'params.m_9' = [1.0]", "grid.params.m_9: the scenario rejects it"),
    ("base = 'circle'\n[grid]\n'events[0].mass' = [1.0]", "grid.events[0].mass: the base scenario has no list events"),
    ("base = 'circle'\n[set]\n'params.eps' = 0.1\n[grid]\n'params.eps' = [0.1]", "grid.params.eps: params.eps is given twice"),
    ("base = 'circle'\n[monte_carlo]\ncount = 3\n[monte_carlo.draws]\n'params.m_1' = {dist = 'beta', low = 1, high = 2}",
     "monte_carlo.draws.params.m_1.dist: unknown value 'beta'"),
    ("base = 'circle'\n[monte_carlo]\ncount = 3\n[monte_carlo.draws]\n'params.m_1' = {dist = 'uniform', low = 2, high = 1}",
     "monte_carlo.draws.params.m_1.high: 1 must be above low 2"),
    ("base = 'circle'\n[monte_carlo]\ncount = 3\n[monte_carlo.draws]\n'trajectory.kind' = {dist = 'normal', mean = 1, std = 0.1, relative = true}",
     "monte_carlo.draws.trajectory.kind.relative: needs a numeric base value"),
    ("base = 'circle'\n[monte_carlo]\ncount = 0\n[monte_carlo.draws]\n'params.m_1' = {dist = 'normal', mean = 7, std = 1}",
     "monte_carlo.count: expected an integer >= 1"),
    ("base = 'circle'\nseed = -1", "seed: expected an integer >= 0"),
    ("base = 'circle'\n[grid\n", "not valid TOML"),
]


@pytest.mark.parametrize("text, expected", BAD, ids=[b[1][:30] for b in BAD])
def test_bad_sweep_file_is_one_line_naming_file_and_key(tmp_path, capsys, text, expected):
    f = _write(tmp_path, text)
    rc = cli.main(["sweep", str(f), "--out", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert f"{f}: " in err and expected in err, err
    assert not (tmp_path / "o" / "runs.csv").exists()      # nothing ran


def test_bad_options(tmp_path, capsys):
    f = _write(tmp_path, SMALL)
    for argv, expected in [(["--backend", "slurm"], "--backend: unknown value 'slurm'"),
                           (["--jobs", "0"], "--jobs: must be at least 1"),
                           (["--address", "auto"], "--address: only with --backend ray"),
                           (["--resume"], "--resume: "), ]:
        rc = cli.main(["sweep", str(f), "--out", str(tmp_path / "o"), "--quiet", *argv])
        err = capsys.readouterr().err
        assert rc == 2 and expected in err and err.count("\n") == 1, (argv, err)
    assert cli.main(["sweep", "no_such_sweep", "--quiet"]) == 2
    shipped = ", ".join(sorted(f.stem for f in SWEEP_DIR.glob("*.toml")))
    assert f"sweep file not found (shipped sweeps: {shipped})" in capsys.readouterr().err


def test_ray_missing_is_named(tmp_path, monkeypatch, capsys):
    import builtins

    real = builtins.__import__

    def no_ray(name, *a, **k):
        if name == "ray":
            raise ImportError("No module named 'ray'")
        return real(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_ray)
    rc = cli.main(["sweep", str(_write(tmp_path, SMALL)), "--backend", "ray", "--out", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and "pip install 'mecanum-twin[ray]'" in err and err.count("\n") == 1


# ------------------------------------------------------------------ expansion
def test_expansion_counts_seeds_and_batches(tmp_path):
    plan = expand(load_sweep(_write(tmp_path, SMALL)))
    assert len(plan.runs) == 2 * 2 * 2 and len(plan.points) == 4
    assert [len(b) for b in plan.batches] == [2, 2, 2, 2]      # pid/hgo and rstsm/hgo groups, 4 runs each
    # every run's seed comes from the sweep seed and its index, all distinct, and again the same next time
    seeds = [r.seed for r in plan.runs]
    assert len(set(seeds)) == len(seeds)
    assert seeds == [int(np.random.SeedSequence(7, spawn_key=(0, i)).generate_state(1)[0]) for i in range(8)]
    assert expand(load_sweep(_write(tmp_path, SMALL))).fingerprint == plan.fingerprint
    # zipped keys move together; the grid crosses them
    pairs = {(tuple(r.values["params.k_p"]), r.values["params.eps"], tuple(r.values[POSE_NOISE_KEY])) for r in plan.runs}
    assert len(pairs) == 4 and all((e == 0.05) == (n[0] == 0.0) for _, e, n in pairs)
    assert all(r.raw["duration"] == 0.3 and r.raw["seed"] == r.seed for r in plan.runs)


def test_ranges_and_monte_carlo_draws(tmp_path):
    text = """
base = "circle"
methods = ["pid", "rstsm-hgo"]
seed = 3
[grid]
"trajectory.omega" = { start = 0.1, stop = 0.3, step = 0.1 }
"params.eps" = { start = 0.001, stop = 0.1, num = 3, log = true }
[monte_carlo]
count = 40
[monte_carlo.draws]
"plant_params.m_1" = { dist = "uniform", low = 0.8, high = 1.2, relative = true }
"plant_params.J_1" = { dist = "normal", mean = 1.0, std = 0.05, relative = true }
"plant_params.k_a" = { dist = "log-uniform", low = 0.01, high = 0.02 }
"""
    sweep = load_sweep(_write(tmp_path, text))
    assert sweep.axes[0]["trajectory.omega"] == pytest.approx([0.1, 0.2, 0.3])
    assert sweep.axes[1]["params.eps"] == [0.001, pytest.approx(0.01), 0.1]
    plan = expand(sweep)
    assert len(plan.runs) == 2 * 3 * 3 * 40
    m1 = np.array([r.values["plant_params.m_1"] for r in plan.runs])
    ka = np.array([r.values["plant_params.k_a"] for r in plan.runs])
    assert 0.8 * 7.0 <= m1.min() and m1.max() <= 1.2 * 7.0 and m1.std() > 0.5      # Table 1: m_1 = 7 kg
    assert 0.01 <= ka.min() and ka.max() <= 0.02
    # common random numbers: draw d is the same robot at every grid point and for every method
    by_draw = {}
    for r in plan.runs:
        by_draw.setdefault(r.draw, set()).add((r.values["plant_params.m_1"], r.values["plant_params.J_1"]))
    assert all(len(v) == 1 for v in by_draw.values()) and len(by_draw) == 40
    # the nominal model is untouched: only the plant's parameters are drawn
    assert all("m_1" not in r.raw.get("params", {}) for r in plan.runs)


def test_shipped_sweeps_expand():
    names = sorted(p.stem for p in SWEEP_DIR.glob("*.toml"))
    assert {"payload_mass", "eps_noise", "mass_mc"} <= set(names)
    plans = {n: expand(load_sweep(n)) for n in names}
    sizes = {n: len(p.runs) for n, p in plans.items()}
    assert sizes["mass_mc"] == 200 and sizes["payload_mass"] == 36 and sizes["eps_noise"] == 24
    # no batch_size in the files: at least MIN_BATCHES batches (all workers of a small machine busy), at most
    # MAX_BATCH runs, and never two kinds of runs in one batch
    for p in plans.values():
        assert len(p.batches) >= min(MIN_BATCHES, len(p.runs)) and max(len(b) for b in p.batches) <= MAX_BATCH
        assert all(len({p.runs[i].group for i in b}) == 1 for b in p.batches)
        assert sorted(i for b in p.batches for i in b) == list(range(len(p.runs)))


# ------------------------------------------------------------------ running
@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """SMALL run once on one worker, uninterrupted: what every other way of running it must reproduce."""
    d = tmp_path_factory.mktemp("reference")
    res = run_sweep(_write(d, SMALL), d / "out", jobs=1)
    assert res.status == "complete" and res.ran == 8
    return d / "out"


def test_workers_give_identical_runs_and_a_diverged_run_is_recorded(tmp_path, reference):
    two = run_sweep(_write(tmp_path, SMALL), tmp_path / "two", jobs=2)
    assert two.status == "complete"
    assert _table(reference / "runs.csv") == _table(tmp_path / "two" / "runs.csv")
    rows = list(csv.DictReader(open(reference / "runs.csv")))
    assert len(rows) == 8 and [int(r["run"]) for r in rows] == list(range(8))
    bad = [r for r in rows if r["status"] != "complete"]
    # PID with k_p = 1e6 diverges, with and without noise; nothing else does, and the sweep went on
    assert {(r["method"], r["params.k_p"]) for r in bad} == {("pid", "[1000000.0, 1000000.0, 1000000.0]")}
    assert len(bad) == 2 and all(r["status"] == "diverged" and r["reason"].startswith("diverged at t =") for r in bad)
    summary = list(csv.DictReader(open(reference / "summary.csv")))
    assert (reference / "summary.csv").read_text() == (tmp_path / "two" / "summary.csv").read_text()
    assert len(summary) == 4 * 2 and {float(s["failed_share"]) for s in summary} == {0.0, 1.0}
    meta = json.loads((reference / "sweep.json").read_text())
    assert meta["status"] == "complete" and meta["runs"] == 8 and meta["runs_failed"] == 2
    assert meta["sweep"]["text"] == SMALL and meta["versions"]["numpy"] and meta["machine"]["cores"]


def test_cli_prints_summary_and_exits_1_on_diverged_runs(tmp_path, capsys):
    rc = cli.main(["sweep", str(_write(tmp_path, SMALL)), "--out", str(tmp_path / "o"), "--jobs", "1", "--quiet"])
    out, err = capsys.readouterr()
    assert rc == 1 and "2 of 8 runs did not complete (2 diverged" in err
    assert "max|e| [m] mean" in out and "100 %" in out and f"wrote {tmp_path / 'o'}/runs.csv" in out


def test_a_run_that_raises_is_recorded(tmp_path, monkeypatch):
    real = simulate.simulate_batch

    def flaky(scenarios, *a, **k):     # the eps = 0.02 runs raise, inside the batch and again alone
        if any(sc.params.eps == 0.02 for sc in scenarios):
            raise FloatingPointError("boom\nsecond line")
        return real(scenarios, *a, **k)

    monkeypatch.setattr(simulate, "simulate_batch", flaky)
    res = run_sweep(_write(tmp_path, SMALL), tmp_path / "o", jobs=1)
    rows = list(csv.DictReader(open(tmp_path / "o" / "runs.csv")))
    errs = [r for r in rows if r["status"] == "error"]
    assert len(errs) == 4 and all(r["params.eps"] == "0.02" and r["reason"] == "FloatingPointError: boom second line"
                                  for r in errs)
    assert sum(r["status"] == "complete" for r in rows) == 3        # the eps = 0.05 runs but diverged PID
    assert len(res.records) == 8


def test_resume_after_an_interruption_equals_an_uninterrupted_sweep(tmp_path, reference):
    f = _write(tmp_path, SMALL)

    def stop_after_two(batch, ran):
        if ran >= 4:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(f, tmp_path / "cut", jobs=2, on_batch=stop_after_two)
    cut = tmp_path / "cut"
    meta = json.loads((cut / "sweep.json").read_text())
    assert meta["status"] == "interrupted" and meta["runs_done"] >= 4
    assert len(list((cut / "parts").glob("batch-*.json"))) * 2 == meta["runs_done"]
    kept = _table(cut / "runs.csv")                 # the finished runs are in runs.csv already
    assert len(kept) - 1 == meta["runs_done"] and all(row in _table(reference / "runs.csv") for row in kept)

    again = run_sweep(f, cut, jobs=2, resume=True)
    assert again.ran == 8 - meta["runs_done"] and again.status == "complete"
    assert _table(cut / "runs.csv") == _table(reference / "runs.csv")
    assert (cut / "summary.csv").read_text() == (reference / "summary.csv").read_text()
    assert len(json.loads((cut / "sweep.json").read_text())["sessions"]) == 2
    assert run_sweep(f, cut, resume=True).ran == 0          # nothing left to run

    # another sweep in the same directory is not resumed into it
    with pytest.raises(SweepError, match="holds another sweep"):
        run_sweep(_write(tmp_path, SMALL.replace("seed = 7", "seed = 8")), cut, resume=True)


# the command, with each batch held back 0.5 s after it is computed: the kill lands while batches remain
_SLOW = ("import sys, time; import mecanum_twin.sim.simulate as b; real = b.simulate_batch; "
         "b.simulate_batch = lambda *a, **k: (real(*a, **k), time.sleep(0.5))[0]; from mecanum_twin.cli.main import main; "
         "sys.exit(main(sys.argv[1:]))")


def test_killed_sweep_keeps_finished_batches_and_resumes(tmp_path, reference):
    """A real kill (SIGKILL: no clean-up at all) after the first batch is on disk."""
    f = _write(tmp_path, SMALL)
    out = tmp_path / "o"
    args = ["sweep", str(f), "--out", str(out), "--jobs", "1", "--quiet"]
    proc = subprocess.Popen([sys.executable, "-c", _SLOW, *args], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while not list((out / "parts").glob("batch-*.json")) and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.05)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    n = len(list((out / "parts").glob("batch-*.json")))
    assert 1 <= n < 4 and not (out / "runs.csv").exists()      # killed: nothing but the parts was written
    rc = subprocess.run([sys.executable, "-m", "mecanum_twin.cli.main", *args, "--resume"], capture_output=True, text=True)
    assert rc.returncode == 1, rc.stderr          # 1: the diverged PID runs
    assert _table(out / "runs.csv") == _table(reference / "runs.csv")
    assert json.loads((out / "sweep.json").read_text())["sessions"][-1]["resumed_with"] == 2 * n


@pytest.fixture(scope="module")
def local_ray():
    ray = pytest.importorskip("ray", reason="Ray is not installed (pip install 'mecanum-twin[ray]')")
    ray.init(num_cpus=2, include_dashboard=False, logging_level="error", log_to_driver=False)
    yield ray
    ray.shutdown()


def test_ray_and_local_give_identical_runs(tmp_path, local_ray, reference):
    res = run_sweep(_write(tmp_path, SMALL), tmp_path / "ray", backend="ray")
    assert res.status == "complete" and local_ray.is_initialized()     # the caller's Ray is left running
    assert _table(tmp_path / "ray" / "runs.csv") == _table(reference / "runs.csv")
    meta = json.loads((tmp_path / "ray" / "sweep.json").read_text())
    assert meta["sessions"][0]["backend"] == "ray" and meta["sessions"][0]["workers"] == 2


# ------------------------------------------------------------------ claims over a sweep
def test_claim_regions_judge_like_reproduce(tmp_path, capsys):
    """A one-point sweep of the four methods gets the verdicts `reproduce` gives the same four runs."""
    from mecanum_twin.studies.reproduction.cases import extra_figures
    from mecanum_twin.studies.reproduction.claims import evaluate
    from mecanum_twin.studies.reproduction.rows import CaseRow
    from mecanum_twin.sim.scenario import METHODS, load_scenario
    from mecanum_twin.data import SCENARIO_DIR
    from mecanum_twin.sim.simulate import simulate
    from mecanum_twin.studies.sweep.claims import claim_regions

    f = _write(tmp_path, 'base = "circle"\nmethods = "all"\nseed = 1\n[set]\nduration = 1.0\n'
                         '[grid]\ncontrol_period = [0.002]\n')
    rc = cli.main(["sweep", str(f), "--out", str(tmp_path / "o"), "--quiet", "--claims"])
    assert rc == 0 and (tmp_path / "o" / "claims.md").is_file()
    assert "* A1 Circle: PID accuracy ~1e-3 m: " in capsys.readouterr().out
    reg = claim_regions(tmp_path / "o")
    assert reg.measurable == ["A1", "A2", "A3", "A4", "A5", "A6", "R1", "R2", "R3", "S2"]
    rows = []
    for run in expand(load_sweep(f)).runs:       # the same scenarios, judged as reproduce does
        res = simulate(load_scenario(SCENARIO_DIR / "circle.toml", {"duration": 1.0, "control_period": 0.002,
                                                                     "method": run.method, "seed": run.seed}))
        rows.append(CaseRow(path="circle", method=run.method, plant="ideal", variant=None, scenario="circle",
                            overrides=(), complete=res.complete, message=res.message, metrics=res.metrics,
                            figures=extra_figures(res, None), voltage_limit_V=None))
    assert {r.method for r in rows} == set(METHODS)
    expected = evaluate(rows)
    assert {c: reg.verdicts[c][0][0] for c in reg.measurable} == {c: expected[c].verdict for c in reg.measurable}
    assert {c: reg.measured[c][0][0] for c in reg.measurable} == {c: expected[c].measured for c in reg.measurable}


def test_set_option_fixes_a_key_for_every_run(tmp_path, capsys):
    f = _write(tmp_path, SMALL.replace("[set]\nduration = 0.3\n", ""))
    rc = cli.main(["sweep", str(f), "--out", str(tmp_path / "o"), "--quiet", "--set", "duration=0.5",
                   "--set", "params.eps=0.03"])
    err = capsys.readouterr().err
    assert rc == 2 and "--set: params.eps: the sweep file varies it (zip.params.eps)" in err
    sweep = load_sweep(f)
    sweep.fix("duration", 0.25)
    assert {r.raw["duration"] for r in expand(sweep).runs} == {0.25}


def test_ray_retries_a_task_whose_worker_died(tmp_path, local_ray):
    def _dies_once(i, where):     # nested: Ray ships it by value (the workers cannot import this test file)
        """A batch whose worker process dies the first time (a lost node, an OOM kill), then runs."""
        marker = Path(where) / f"died-{i}"
        if not marker.exists():
            marker.write_text("")
            os._exit(1)
        return [{"run": i}]

    session = runner.RaySession(2)
    got = dict(session.map(_dies_once, [(i, (i, str(tmp_path))) for i in range(3)], max_retries=2))
    assert got == {i: [{"run": i}] for i in range(3)} and len(list(tmp_path.glob("died-*"))) == 3
    (tmp_path / "again").mkdir()        # no retry allowed: the batch is lost, and said so
    lost = dict(session.map(_dies_once, [(9, (9, str(tmp_path / "again")))], max_retries=0))
    assert isinstance(lost[9], runner.TaskLost) and "Ray task failed" in lost[9].why


def test_reproduce_reports_where_the_claims_hold_over_a_sweep(tmp_path, capsys):
    """``reproduce --conditions DIR`` puts a finished sweep's claims section into report.md; a directory that
    is not a finished sweep is one line, exit 2, before anything runs."""
    f = _write(tmp_path, 'base = "circle"\nmethods = "all"\nseed = 1\n[set]\nduration = 1.0\n'
                         '[grid]\ncontrol_period = [0.001, 0.002]\n')
    assert cli.main(["sweep", str(f), "--out", str(tmp_path / "sw"), "--quiet"]) == 0
    capsys.readouterr()
    assert cli.main(["reproduce", "--plants", "ideal", "--duration", "1", "--no-figures", "--no-diagnostics",
                     "--quiet", "--out", str(tmp_path / "bad"), "--conditions", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "--conditions" in err and err.count("\n") == 1 and not (tmp_path / "bad" / "report.md").exists()
    rc = cli.main(["reproduce", "--plants", "ideal", "--duration", "1", "--no-figures", "--no-diagnostics",
                   "--quiet", "--out", str(tmp_path / "r"), "--conditions", str(tmp_path / "sw")])
    assert rc in (0, 1)
    report = (tmp_path / "r" / "report.md").read_text()
    assert "## Where the claims hold under the conditions the paper leaves unstated" in report
    assert "### Where the paper's claims hold: sweep `s`" in report and "| control_period |" in report
