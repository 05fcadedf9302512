"""The one runner (mecanum_twin.sim.runner): every command goes through it, Ctrl-C keeps what the running
tasks computed, tune on Ray gives the numbers of tune on local processes, one check per shared option."""
from __future__ import annotations

import csv
import json
import os

import pytest

from mecanum_twin.cli import main as cli
from mecanum_twin.sim import runner
from mecanum_twin.data import SCENARIO_DIR
from mecanum_twin.sim import simulate
from mecanum_twin.sim.runner import BatchOut, LostError, Recipe, Runner, TaskLost, run_batch
from mecanum_twin.sim.scenario import load_scenario
from mecanum_twin.studies.sweep import run_sweep
from mecanum_twin.studies.sweep.spec import MAX_BATCH, MIN_BATCHES

from test_sweep import SMALL, _table, _write
from test_tune import _files, _tune

CIRCLE = str(SCENARIO_DIR / "circle.toml")


@pytest.fixture
def spy(monkeypatch):
    """Every batch any command hands the runner in this process, as ``(row function, number of items)``."""
    calls = []
    real = runner.Runner.run

    def spying(self, fn, tasks, *a, **k):
        tasks = list(tasks)
        assert fn is run_batch
        calls.extend((getattr(r.row, "func", r.row).__name__, len(items)) for _, (r, items) in tasks)
        return real(self, fn, tasks, *a, **k)

    monkeypatch.setattr(runner.Runner, "run", spying)
    return calls


def test_every_command_runs_its_batches_through_the_runner(tmp_path, spy, capsys):
    assert cli.main(["compare", CIRCLE, "--quiet", "--methods", "pid,rstsm-hgo", "--set", "duration=0.2",
                     "--jobs", "1", "--out", str(tmp_path / "c")]) == 0
    assert spy == [("_pair_row", 1), ("_pair_row", 1)]             # a batch of one per compared run
    spy.clear()
    assert cli.main(["reproduce", "--plants", "ideal", "--methods", "pid", "--paths", "circle", "--duration", "0.3",
                     "--no-figures", "--no-diagnostics", "--quiet", "--jobs", "1", "--out", str(tmp_path / "r")]) in (0, 1)
    assert spy == [("_pair_row", 1)]
    spy.clear()
    assert cli.main(["sweep", str(_write(tmp_path, SMALL)), "--jobs", "1", "--quiet", "--out", str(tmp_path / "s")]) == 1
    assert spy == [("item_record", 2)] * 4                         # 8 runs in batches of 2; 2 diverge
    spy.clear()
    assert _tune(_files(tmp_path), tmp_path / "t") == 0
    assert len(spy) >= 2 and {name for name, _ in spy} == {"item_row"}
    assert spy[0][1] == 5                                           # a generation: 5 candidates x 1 scenario


def _cut_second(monkeypatch, at_step: int = 50):
    """Ctrl-C (what SIGINT raises in the main thread) inside the loop of the second batch run here."""
    real, seen = simulate.simulate_batch, []

    def ctrl_c_in_second(scs, keep=None, progress=None, threads=None):
        seen.append(len(scs))

        def bar(k, n):
            if len(seen) == 2 and k >= at_step:
                raise KeyboardInterrupt
        return real(scs, keep=keep, progress=bar, threads=threads)

    monkeypatch.setattr(simulate, "simulate_batch", ctrl_c_in_second)
    return seen


def _row(item, sc, res):
    return item, res.status, res.metrics.get("sim_time_s")


def test_ctrl_c_keeps_what_the_running_batch_computed(monkeypatch):
    """Here (one worker): the batch that was running comes back with its runs marked interrupted, the batches
    after it never run, then KeyboardInterrupt."""
    seen = _cut_second(monkeypatch)
    recipe = Recipe(load=lambda item: load_scenario(CIRCLE, {"duration": 1.0, "method": item}), row=_row)
    got = []
    with Runner(1) as r, pytest.raises(KeyboardInterrupt):
        for key, out in r.run(run_batch, [(k, (recipe, [m])) for k, m in enumerate(("pid", "rstsm-hgo", "stsm-hosmo"))]):
            got.append((key, out))
    assert seen == [1, 1] and [k for k, _ in got] == [0, 1]
    assert got[0][1].rows[0][1] == "complete" and not got[0][1].interrupted
    (item, status, reached), = got[1][1].rows
    assert got[1][1].interrupted and status == "interrupted" and 0 < reached < 1.0


def test_interrupted_sweep_keeps_finished_batches_not_the_cut_one(tmp_path, monkeypatch):
    """The sweep's rule on the runner's Ctrl-C: the cut batch is not a result (its runs stay missing, for
    --resume); the one before it is on disk; resuming gives the uninterrupted runs.csv."""
    f = _write(tmp_path, SMALL.replace("[1e6, 1e6, 1e6]", "[20.0, 20.0, 50.0]"))   # no run diverges
    _cut_second(monkeypatch, at_step=10)
    with pytest.raises(KeyboardInterrupt):
        run_sweep(f, tmp_path / "cut", jobs=1)
    meta = json.loads((tmp_path / "cut" / "sweep.json").read_text())
    rows = list(csv.DictReader(open(tmp_path / "cut" / "runs.csv")))
    assert meta["status"] == "interrupted" and meta["runs_done"] == 2 and len(rows) == 2
    assert all(r["status"] != "interrupted" for r in rows)
    monkeypatch.undo()
    run_sweep(f, tmp_path / "cut", jobs=1, resume=True)
    run_sweep(f, tmp_path / "ref", jobs=1)
    assert _table(tmp_path / "cut" / "runs.csv") == _table(tmp_path / "ref" / "runs.csv")


def test_a_batch_function_sees_the_runs_interrupted_by_status():
    """Interruption is read from Result.status, not from the message's text."""
    class Res:
        status, complete, message, metrics = "interrupted", False, "stopped by the user", {}

    out = runner._out(Recipe(load=None, row=lambda it, sc, res: res.status), [("a", None, Res())])
    assert out == BatchOut(["interrupted"], True)


def _square_where(x):
    return x * x, os.getpid()


def _dies_at_one(x):
    if x == 1:
        os._exit(1)          # a worker that dies (an OOM kill, a crash in a library)
    return x


def test_any_task_function_runs_on_the_pool_and_comes_back_in_order():
    """A task is any module-level function: its values in the order given, computed in the pool's workers; a
    worker that dies is a lost task (run) or a LostError (run_all), not a hang."""
    with Runner(2) as r:
        got = r.run_all(_square_where, [(k, (k,)) for k in range(6)])
    assert [v for v, _ in got] == [k * k for k in range(6)] and os.getpid() not in {pid for _, pid in got}
    with Runner(2) as r:
        out = dict(r.run(_dies_at_one, [(k, (k,)) for k in range(3)]))
    assert isinstance(out[1], TaskLost) and "worker process died" in out[1].why
    with Runner(2) as r, pytest.raises(LostError, match="worker process died"):
        r.run_all(_dies_at_one, [(k, (k,)) for k in range(3)])


def test_tune_on_ray_gives_the_history_of_local_processes(tmp_path):
    ray = pytest.importorskip("ray", reason="Ray is not installed (pip install 'mecanum-twin[ray]')")
    f = _files(tmp_path, seed=3)
    assert _tune(f, tmp_path / "local", "--jobs", "2") == 0
    ray.init(num_cpus=2, include_dashboard=False, logging_level="error", log_to_driver=False)
    try:
        assert _tune(f, tmp_path / "ray", "--backend", "ray") == 0
        assert ray.is_initialized()                              # the caller's Ray is left running
    finally:
        ray.shutdown()
    a, b = ((tmp_path / d / "history.csv").read_text() for d in ("local", "ray"))
    assert a == b
    assert (tmp_path / "local" / "tuned.toml").read_text() == (tmp_path / "ray" / "tuned.toml").read_text()
    meta = json.loads((tmp_path / "ray" / "summary.json").read_text())["meta"]
    assert meta["backend"] == "ray" and meta["where"] == "Ray tasks on 2 CPUs"
    assert "--backend ray" in meta["command"]


@pytest.mark.parametrize("argv", [["compare", CIRCLE], ["reproduce"], ["sweep", "eps_noise"], ["tune", "pid"]])
def test_jobs_below_one_is_the_same_one_line_error_everywhere(argv, tmp_path, capsys):
    assert cli.main([*argv, "--jobs", "0", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err == "mecanum-twin: error: argument --jobs: must be at least 1, got 0 " \
                  f"(see mecanum-twin {argv[0]} --help)\n"
    assert not (tmp_path / "o").exists()


def test_tune_address_needs_ray(tmp_path, capsys):
    assert _tune(_files(tmp_path), tmp_path / "o", "--address", "auto") == 2
    assert capsys.readouterr().err == "mecanum-twin: error: --address: only with --backend ray\n"


def test_sweep_help_states_the_batch_rule_of_the_code(capsys):
    assert cli.main(["sweep", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert f"at most {MAX_BATCH} and at least {MIN_BATCHES} batches" in text


def test_max_runs_option_reaches_the_plan_count(tmp_path, capsys):
    """``--max-runs`` is passed to the functions that count a plan (sweep: 8 runs; tune: 10 x 1)."""
    import inspect

    from mecanum_twin.studies.sweep.spec import load_sweep
    from mecanum_twin.studies.tune.spec import load_tune

    if not all("max_runs" in inspect.signature(f).parameters for f in (load_sweep, load_tune)):
        pytest.skip("load_sweep / load_tune take no max_runs yet (the plan-size limit is another branch's)")
    f = _write(tmp_path, SMALL)
    assert cli.main(["sweep", str(f), "--max-runs", "7", "--quiet", "--out", str(tmp_path / "s")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "8" in err and "at most 7" in err
    assert _tune(_files(tmp_path), tmp_path / "t", "--max-runs", "9") == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "at most 9" in err and not (tmp_path / "t" / "history.csv").exists()


def test_interrupted_tune_keeps_its_finished_generations(tmp_path, monkeypatch, capsys):
    """Ctrl-C in the second generation's batch: exit 130, history.csv holds the first generation only, nothing
    else is written; --resume then ends where an uninterrupted tune does."""
    f = _files(tmp_path)
    _cut_second(monkeypatch, at_step=10)
    assert _tune(f, tmp_path / "o") == 130
    assert "rerun with --resume" in capsys.readouterr().err
    with open(tmp_path / "o" / "history.csv") as fh:
        assert [r["generation"] for r in csv.DictReader(fh)] == ["0"] * 5
    assert not (tmp_path / "o" / "tuned.toml").exists()
    monkeypatch.undo()
    assert _tune(f, tmp_path / "o", "--resume") == 0 and _tune(f, tmp_path / "full") == 0
    assert (tmp_path / "o" / "history.csv").read_text() == (tmp_path / "full" / "history.csv").read_text()
