"""Bad input a new user meets (issue 16): a sweep key given twice, a plan too big to run, a run too long for its
buffers, a tuned gain the method does not read. Each is one line on stderr naming the file and the key, with
what is allowed, exit status 2, no traceback and nothing written; each is refused before anything is built
(the tests would take minutes, or run out of memory, otherwise)."""
from __future__ import annotations

import textwrap
import time
from pathlib import Path

import pytest

from mecanum_twin.cli.main import main
from mecanum_twin.sim.scenario import MAX_CONTROL_STEPS
from mecanum_twin.studies.sweep import SweepError, load_sweep
from mecanum_twin.studies.sweep.expand import expand
from mecanum_twin.studies.sweep.spec import plan_size
from mecanum_twin.io.tomlfile import MAX_RUNS
from mecanum_twin.studies.tune.spec import TuneError, load_tune

ROOT = Path(__file__).resolve().parents[1]


def _one_line_error(capsys, argv, out: Path, *needles) -> str:
    """``main(argv)`` returns 2 with one stderr line holding every needle, no traceback, and ``out`` not made."""
    t0 = time.perf_counter()
    rc = main(argv)
    wall = time.perf_counter() - t0
    o, err = capsys.readouterr()
    assert rc == 2, (rc, err)
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("mecanum-twin: error: "), lines[0]
    for n in needles:
        assert n in lines[0], (n, lines[0])
    assert not out.exists(), "a refused input must write nothing"
    assert wall < 30, f"refused only after {wall:.0f} s: the input was not refused up front"
    return lines[0]


def _write(tmp_path: Path, name: str, text: str) -> Path:
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


# ------------------------------------------------------------------ a sweep key given twice
TWICE = {
    "grid": """
        base = "circle"
        [grid]
        "params.m_1" = [6.0, 7.0]
        [grid.params]
        m_1 = [8.0]
    """,
    "set": """
        base = "circle"
        [set]
        "params.m_1" = 6.0
        [set.params]
        m_1 = 8.0
    """,
    "zip": """
        base = "circle"
        [zip]
        "params.m_1" = [6.0, 7.0]
        [zip.params]
        m_1 = [8.0, 9.0]
    """,
    "monte_carlo.draws": """
        base = "circle"
        [monte_carlo]
        count = 2
        [monte_carlo.draws]
        "params.m_1" = {dist = "uniform", low = 6.0, high = 8.0}
        [monte_carlo.draws.params]
        m_1 = {dist = "normal", mean = 7.0, std = 0.1}
    """,
}


@pytest.mark.parametrize("table", list(TWICE))
def test_sweep_key_given_twice_is_an_error(table, tmp_path, capsys):
    f = _write(tmp_path, "twice.toml", TWICE[table])
    out = tmp_path / "out"
    _one_line_error(capsys, ["sweep", str(f), "--quiet", "--out", str(out)], out, str(f),
                    f"{table}.params.m_1", "a key may appear once")


def test_tune_set_key_given_twice_is_an_error(tmp_path, capsys):
    f = _write(tmp_path, "t.toml", """
        method = "pid"
        scenarios = ["circle"]
        budget = 20
        [set]
        "params.m_1" = 6.0
        [set.params]
        m_1 = 8.0
        [[parameters]]
        name = "k_p"
        bounds = [1.0, 50.0]
    """)
    out = tmp_path / "out"
    _one_line_error(capsys, ["tune", str(f), "--quiet", "--out", str(out)], out, str(f), "set.params.m_1",
                    "a key may appear once")


# ------------------------------------------------------------------ a plan too big
@pytest.mark.parametrize("text, needles", [
    # three axes of 1000 values: 10^9 runs, crossed
    ("""
        base = "circle"
        [grid]
        "params.m_1" = {start = 1.0, stop = 10.0, num = 1000}
        "params.k_a" = {start = 0.01, stop = 0.02, num = 1000}
        "params.R_a" = {start = 1.0, stop = 3.0, num = 1000}
     """, ["1,000,000,000 runs", "1000 x 1000 x 1000 grid point", f"at most {MAX_RUNS:,}"]),
    # one range of 8 x 10^8 values: refused before its list is built
    ("""
        base = "circle"
        [grid]
        "params.m_1" = {start = 1, stop = 800000000, step = 1}
     """, ["grid.params.m_1", "800,000,000 values", f"at most {MAX_RUNS:,}"]),
    ("""
        base = "circle"
        [grid]
        "params.m_1" = {start = 1.0, stop = 2.0, num = 800000000}
     """, ["grid.params.m_1.num", "800,000,000 values", f"at most {MAX_RUNS:,}"]),
    ("""
        base = "circle"
        [monte_carlo]
        count = 1000000000
        [monte_carlo.draws]
        "params.m_1" = {dist = "uniform", low = 6.0, high = 8.0}
     """, ["monte_carlo.count", "1,000,000,000 draws", f"at most {MAX_RUNS:,}"]),
    # within the limit per axis, over it crossed with the methods
    ("""
        base = "circle"
        methods = "all"
        [grid]
        "params.m_1" = {start = 1.0, stop = 10.0, num = 1000}
        [monte_carlo]
        count = 500
        [monte_carlo.draws]
        "params.k_a" = {dist = "uniform", low = 0.01, high = 0.02}
     """, ["2,000,000 runs", "4 method(s)", "500 draw(s)"]),
])
def test_sweep_plan_too_big_is_refused_before_it_is_built(text, needles, tmp_path, capsys):
    f = _write(tmp_path, "big.toml", text)
    out = tmp_path / "out"
    _one_line_error(capsys, ["sweep", str(f), "--quiet", "--out", str(out)], out, str(f), "max_runs", *needles)


def test_max_runs_is_a_parameter(tmp_path):
    f = _write(tmp_path, "s.toml", """
        base = "circle"
        methods = ["pid", "rstsm-hgo"]
        [grid]
        "params.m_1" = [6.0, 7.0, 8.0]
    """)
    assert plan_size(load_sweep(f)) == 6
    with pytest.raises(SweepError, match=r"the plan has 6 runs .*allowed: at most 5 "):
        load_sweep(f, max_runs=5)
    assert len(expand(load_sweep(f, max_runs=6)).runs) == 6
    with pytest.raises(SweepError, match="at most 4"):
        expand(load_sweep(f), max_runs=4)
    # a cluster raises the limit: a plan of 8 x 10^6 runs is then accepted (counted, not built here)
    big = _write(tmp_path, "big.toml", """
        base = "circle"
        [grid]
        "params.m_1" = {start = 1.0, stop = 10.0, num = 200}
        "params.k_a" = {start = 0.01, stop = 0.02, num = 200}
        "params.R_a" = {start = 1.0, stop = 3.0, num = 200}
    """)
    with pytest.raises(SweepError, match="8,000,000 runs"):
        load_sweep(big)
    assert plan_size(load_sweep(big, max_runs=10**7)) == 8_000_000


TUNE = """
    method = "pid"
    scenarios = ["circle", "eight"]
    budget = {budget}
    [search]
    population = {population}
    [[parameters]]
    name = "{gain}"
    bounds = [1.0, 50.0]
    [validation]
    held_out = []
"""


@pytest.mark.parametrize("population, budget, needles", [
    (10**9, 2 * 10**9, ["search.population", "2,000,000,000 runs per generation", f"at most {MAX_RUNS:,}"]),
    (10, 10**6, ["budget", "2,000,000 runs", "1,000,000 candidates x 2 scenario(s)", f"at most {MAX_RUNS:,}"]),
])
def test_tune_too_big_is_refused(population, budget, needles, tmp_path, capsys):
    f = _write(tmp_path, "t.toml", TUNE.format(budget=budget, population=population, gain="k_p"))
    out = tmp_path / "out"
    _one_line_error(capsys, ["tune", str(f), "--quiet", "--out", str(out)], out, str(f), "max_runs", *needles)


def test_tune_budget_option_too_big_is_refused(tmp_path, capsys):
    f = _write(tmp_path, "t.toml", TUNE.format(budget=10, population=5, gain="k_p"))
    out = tmp_path / "out"
    _one_line_error(capsys, ["tune", str(f), "--quiet", "--budget", "600000", "--out", str(out)], out,
                    "--budget", "1,200,000 runs")
    assert load_tune(f, budget=600_000, max_runs=2_000_000).budget == 600_000   # a raised limit accepts it


# ------------------------------------------------------------------ a run too long for its buffers
def test_run_too_long_is_refused(tmp_path, capsys):
    out = tmp_path / "out"
    _one_line_error(capsys, ["run", "circle", "--quiet", "--set", "duration=1e9", "--out", str(out)], out,
                    "circle.toml", "duration", "1e+12 control steps", f"at most {MAX_CONTROL_STEPS:.3g}", "bytes")


def test_sweep_set_duration_too_long_is_refused(tmp_path, capsys):
    out = tmp_path / "out"
    _one_line_error(capsys, ["sweep", "payload_mass", "--quiet", "--set", "duration=1e9", "--out", str(out)], out,
                    "payload_mass.toml", "--set duration", "control steps", f"at most {MAX_CONTROL_STEPS:.3g}")


def test_tune_duration_too_long_is_refused(tmp_path, capsys):
    out = tmp_path / "out"
    _one_line_error(capsys, ["tune", "pid", "--quiet", "--duration", "1e9", "--out", str(out)], out,
                    "--duration", "control steps", f"at most {MAX_CONTROL_STEPS:.3g}")


def test_the_step_limit_is_far_above_every_shipped_run():
    """The longest shipped run is 40 s at 0.25 ms (paper_conditions' shortest period): 160 000 steps."""
    from mecanum_twin.studies.sweep.spec import shipped_sweeps

    longest = 0.0
    for name in shipped_sweeps():
        for r in expand(load_sweep(name)).runs:
            longest = max(longest, r.group[0] / r.group[1])
    assert longest == pytest.approx(160_000)
    assert MAX_CONTROL_STEPS >= 20 * longest


# ------------------------------------------------------------------ a gain the method does not read
@pytest.mark.parametrize("method, gain, used", [
    ("pid", "c", "k_p, k_d, k_I, alpha_1, alpha_2, eps"),
    ("pid", "hosmo_L", "k_p, k_d, k_I, alpha_1, alpha_2, eps"),
    ("rstsm-hgo", "k_p", "c, k_1, k_2, beta_1, beta_2, eta_delta, gamma, Delta, alpha_1, alpha_2, eps"),
    ("stsm-hosmo", "eps", "c, k_1, k_2, hosmo_L, hosmo_lambda"),
])
def test_tuning_a_gain_the_method_does_not_use_is_refused(method, gain, used, tmp_path, capsys):
    f = _write(tmp_path, "t.toml", TUNE.format(budget=10, population=5, gain=gain).replace('"pid"', f'"{method}"'))
    out = tmp_path / "out"
    _one_line_error(capsys, ["tune", str(f), "--quiet", "--out", str(out)], out, str(f), "parameters[0].name",
                    f"{gain!r} is not used by method {method!r}", f"allowed: {used}")


def test_shipped_tunes_tune_only_gains_their_method_reads():
    from mecanum_twin.data import SCENARIO_DIR
    from mecanum_twin.studies.tune.spec import method_gains

    for p in sorted((SCENARIO_DIR / "tune").glob("*.toml")):
        spec = load_tune(p)
        assert {d.param for d in spec.space.dims} <= set(method_gains(spec.method)), p.name


def test_tune_errors_are_tune_errors(tmp_path):
    f = _write(tmp_path, "t.toml", TUNE.format(budget=10, population=5, gain="c"))
    with pytest.raises(TuneError, match="allowed: k_p"):
        load_tune(f)


# --- logs without voltages, or with commands that disagree (docs/logs.md, "Commands") ------------------------
def _speed_log(tmp_path, name="cmd.csv", twist_off=None):
    import numpy as np

    from mecanum_twin.io.logfile import Log, write_log
    from mecanum_twin.logs.commands import twist_setpoints
    from mecanum_twin.model.params import Params

    t = np.arange(50) * 0.01
    twist = np.column_stack([0.2 * np.sin(t), 0.1 * np.cos(t), 0.3 * t])
    w_cmd = twist_setpoints(Params(), twist)
    if twist_off is not None:
        w_cmd[twist_off, 1] += 1.0
    write_log(tmp_path / name, Log(t, w=w_cmd, w_cmd=w_cmd, twist_cmd=twist))
    return str(tmp_path / name)


def test_replay_of_a_command_log_by_voltages_is_one_line(tmp_path, capsys):
    log = _speed_log(tmp_path)
    _one_line_error(capsys, ["replay", log, "--plant", "ideal", "--inputs", "voltage", "--out", str(tmp_path / "r")],
                    tmp_path / "r", f"{log}: has no voltages (it has wheel-speed commands)",
                    "allowed: --inputs command")


def test_a_driver_period_the_logs_step_is_not_a_multiple_of_is_one_line(tmp_path, capsys):
    log = _speed_log(tmp_path)
    _one_line_error(capsys, ["replay", log, "--plant", "ideal", "--set", "plant_params.drive_period=0.003", "--out",
                             str(tmp_path / "r")], tmp_path / "r",
                    "drive_period 0.003 s does not divide the log's sample interval 0.01 s")
    fit = tmp_path / "fit.toml"
    fit.write_text('plant = "ideal"\n[fit]\n"plant_params.m_1" = { lo = 5.0, hi = 15.0 }\n')
    params = tmp_path / "p.toml"
    params.write_text("[plant_params]\ndrive_period = 0.003\n")
    _one_line_error(capsys, ["identify", log, "--fit", str(fit), "--params", str(params), "--out",
                             str(tmp_path / "i")], tmp_path / "i", "drive_period 0.003 s does not divide")


def test_a_log_whose_command_groups_disagree_is_one_line(tmp_path, capsys):
    log = _speed_log(tmp_path, twist_off=12)
    _one_line_error(capsys, ["replay", log, "--out", str(tmp_path / "r")], tmp_path / "r",
                    f"{log}: row 12", "w_cmd2", "Params() defaults", "allowed: within 0.05 rad/s")


def test_a_log_with_neither_inputs_nor_wheel_motion_is_one_line(tmp_path, capsys):
    (tmp_path / "pose.csv").write_text("t,x,y,theta\n0,0,0,0\n1,1,1,1\n")
    _one_line_error(capsys, ["replay", str(tmp_path / "pose.csv"), "--out", str(tmp_path / "r")], tmp_path / "r",
                    "pose.csv: line 1: neither voltages, commands nor wheel motion")
