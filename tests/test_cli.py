"""The command line: files it writes, determinism, compare, exit statuses, progress bar, console script,
and the README's own-controller example."""
from __future__ import annotations

import csv
import io
import json
import math
import os
import re
import select
import shutil
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest

from mecanum_twin import load_scenario
from mecanum_twin import simulate
from mecanum_twin.cli import main as cli
from mecanum_twin.io import files
from mecanum_twin.cli.main import main
from mecanum_twin.data import SCENARIO_DIR
from mecanum_twin.sim.outputs import TIMING_KEYS, format_table
from mecanum_twin.io.progress import ProgressBar

ROOT = Path(__file__).resolve().parents[1]
CIRCLE = str(ROOT / "scenarios" / "circle.toml")
BASE_COLUMNS = ["t", "x", "y", "theta", "x_d", "y_d", "theta_d", "x_hat", "y_hat", "theta_hat",
                "vx_hat", "vy_hat", "omega_hat", "vx", "vy", "omega", "tau_x", "tau_y", "tau_theta",
                "U1", "U2", "U3", "U4", "w1", "w2", "w3", "w4"]
SURFACE, ADAPTIVE = ["s1", "s2", "s3"], ["c_hat1", "c_hat2", "c_hat3"]
METRIC_KEYS = {"rms_error", "max_error_last_10s", "settling_time_s", "peak_voltage_V", "peak_tau",
               "sim_time_s", "wall_time_s", "realtime_factor", "complete", "method", "plant", "message",
               "scenario"}


def _strict_json(path):
    """json.load that rejects NaN/Infinity (not JSON; other tools choke on them)."""
    def bad(const):
        raise ValueError(f"non-JSON constant {const} in {path}")
    return json.loads(Path(path).read_text(), parse_constant=bad)


def _read_csv(path):
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array(rows[1:], dtype=float)


def _run(tmp_path, *extra, name="out", duration="2"):
    out = tmp_path / name
    rc = main(["run", CIRCLE, "--quiet", "--set", f"duration={duration}", "--out", str(out), *extra])
    return rc, out


# ------------------------------------------------------------------ run
def test_run_writes_documented_files(tmp_path, capsys):
    rc, out = _run(tmp_path)
    stdout = capsys.readouterr().out
    assert rc == 0
    for word in ("rstsm-hgo", "ideal", "RMS error", "last 10 s", "peak voltage", "settling", "real time",
                 "complete"):
        assert word in stdout, word
    m = _strict_json(out / "metrics.json")
    assert METRIC_KEYS <= set(m)
    assert m["complete"] is True and m["message"] == "complete" and m["method"] == "rstsm-hgo"
    assert m["scenario"]["name"] == "circle" and m["scenario"]["duration"] == 2.0
    assert len(m["rms_error"]) == 3 and all(v >= 0 for v in m["rms_error"])

    header, data = _read_csv(out / "timeseries.csv")
    assert header == BASE_COLUMNS + SURFACE + ADAPTIVE
    T = m["scenario"]["control_period"]
    n = round(2.0 / T) + 1                                       # both ends of [0, 2 s]
    assert data.shape == (n, len(header))
    col = {k: data[:, i] for i, k in enumerate(header)}
    np.testing.assert_allclose(col["t"], np.arange(n) * T, rtol=0, atol=1e-12)
    np.testing.assert_allclose(col["x_d"], 0.5 * np.sin(np.pi / 10 * col["t"]), atol=1e-12)   # eq. (25)
    np.testing.assert_allclose(col["c_hat1"][0], 2.42)                                          # c_hat(0) = c
    assert np.isfinite(data).all()


def test_columns_follow_the_controller(tmp_path):
    assert main(["run", CIRCLE, "--quiet", "--method", "pid", "--set", "duration=0.5",
                 "--out", str(tmp_path / "pid")]) == 0
    assert _read_csv(tmp_path / "pid" / "timeseries.csv")[0] == BASE_COLUMNS
    assert main(["run", CIRCLE, "--quiet", "--method", "stsm-hosmo", "--set", "duration=0.5",
                 "--out", str(tmp_path / "stsm")]) == 0
    assert _read_csv(tmp_path / "stsm" / "timeseries.csv")[0] == BASE_COLUMNS + SURFACE


def test_outputs_doc_lists_every_column_and_metric(tmp_path):
    """docs/outputs.md must name each column and metrics.json field the code writes."""
    doc = (ROOT / "docs" / "outputs.md").read_text()
    _, out = _run(tmp_path, duration="0.5")
    header, _ = _read_csv(out / "timeseries.csv")
    names = set(header) | set(_strict_json(out / "metrics.json"))
    missing = sorted(n for n in names if f"`{n}`" not in doc and not re.search(rf"`{re.escape(n.rstrip('0123456789'))}[1-9N]", doc))
    assert not missing, f"not documented in docs/outputs.md: {missing}"


def test_csv_keeps_full_precision(tmp_path):
    """The CSV reads back to the very doubles of the in-memory Result."""
    _, out = _run(tmp_path, "--method", "rstsm-hosmo", duration="1")
    res = simulate(load_scenario(CIRCLE, ["duration=1", "method=rstsm-hosmo"]))
    header, data = _read_csv(out / "timeseries.csv")
    col = {n: data[:, i] for i, n in enumerate(header)}
    np.testing.assert_array_equal(col["x"], res.q[:, 0])
    np.testing.assert_array_equal(col["omega_hat"], res.q_v_hat[:, 2])
    np.testing.assert_array_equal(col["U3"], res.U[:, 2])
    np.testing.assert_array_equal(col["c_hat3"], res.internals["c_hat"][:, 2])


def test_short_run_is_deterministic(tmp_path):
    _run(tmp_path, name="a")
    _run(tmp_path, name="b")
    a, b = (_strict_json(tmp_path / n / "metrics.json") for n in "ab")
    for k in TIMING_KEYS:
        assert k in a
        a.pop(k), b.pop(k)
    assert a == b
    assert (tmp_path / "a" / "timeseries.csv").read_bytes() == (tmp_path / "b" / "timeseries.csv").read_bytes()


def test_default_output_dir_and_shorthands(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["run", CIRCLE, "--quiet", "--method", "pid", "--set", "duration=0.5"]) == 0
    m = _strict_json(tmp_path / "runs" / "circle-pid-ideal" / "metrics.json")
    assert (m["method"], m["plant"]) == ("pid", "ideal")
    # the shorthand wins over --set
    assert main(["run", CIRCLE, "--quiet", "--set", "method=pid", "--method", "stsm-hosmo",
                 "--set", "duration=0.5"]) == 0
    assert (tmp_path / "runs" / "circle-stsm-hosmo-ideal" / "metrics.json").is_file()


def test_undefined_metrics_are_json_null(tmp_path):
    """PID does not settle within 2 s: settling_time_s is NaN in memory and null in the file."""
    _, out = _run(tmp_path, "--method", "pid", duration="1")
    assert _strict_json(out / "metrics.json")["settling_time_s"] is None


def test_diverged_run_writes_files_and_exits_1(tmp_path, capsys):
    # a near-zero armature resistance makes the plant's motors far stronger than the controller thinks
    rc, out = _run(tmp_path, "--set", "plant_params.R_a=1e-6")
    _, err = capsys.readouterr()
    assert rc == 1
    assert "diverged" in err and "Traceback" not in err
    m = _strict_json(out / "metrics.json")
    assert m["complete"] is False and "diverged" in m["message"]
    header, data = _read_csv(out / "timeseries.csv")
    t_stop = float(re.search(r"t = ([0-9.]+) s", m["message"]).group(1))
    assert 0 < t_stop < 2.0 and header[0] == "t"
    assert data[-1, 0] == pytest.approx(t_stop)                 # the file ends where the run stopped


def test_no_temp_files_left_and_failed_write_keeps_old_file(tmp_path, monkeypatch):
    _, out = _run(tmp_path, duration="0.5")
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json", "timeseries.csv"]
    target = tmp_path / "f.txt"
    files.atomic_write(target, "old\n")

    def disk_full(fd):
        raise OSError(28, "No space left on device")
    monkeypatch.setattr(files.os, "fsync", disk_full)          # the write fails after the data went out
    with pytest.raises(OSError):
        files.atomic_write(target, "new\n")
    assert target.read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")] == []


def test_files_helpers(tmp_path):
    assert files.safe_name("circle") == "circle"
    assert files.safe_name("../etc/pass wd") == "etc_pass_wd"          # no separators, no leading dots
    assert files.safe_name("pd+hgo v2.1") == "pd+hgo_v2.1"
    assert files.safe_name("...", "scenario") == "scenario"
    assert files.NAME_RE.fullmatch(files.safe_name("a/b\\c:d*?é"))
    files.atomic_write(tmp_path / "b.bin", b"\x00\xff")
    assert (tmp_path / "b.bin").read_bytes() == b"\x00\xff"
    assert [files.csv_cell(v) for v in (0.1, None, True, np.float64(1 / 3), 'a,"b"', 7)] == \
        ["0.1", "nan", "true", repr(1 / 3), '"a,""b"""', "7"]
    assert files.number_cell(float("nan")) == "-" and files.number_cell(0.012345) == "0.0123"
    with pytest.raises(IsADirectoryError):
        files.check_writable(tmp_path)
    with pytest.raises(FileNotFoundError):
        files.check_writable(tmp_path / "no" / "x.rrd")
    files.check_writable(tmp_path / "x.rrd")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.bin"]       # the probe leaves nothing


# ------------------------------------------------------------------ compare
def test_compare_prints_table_and_writes_files(tmp_path, capsys):
    out = tmp_path / "cmp"
    rc = main(["compare", CIRCLE, "--quiet", "--methods", "pid,rstsm-hgo", "--set", "duration=1",
               "--out", str(out)])
    stdout = capsys.readouterr().out
    assert rc == 0
    lines = stdout.splitlines()
    head = next(i for i, ln in enumerate(lines) if ln.startswith("method"))
    table = lines[head:head + 4]                        # header, rule, two rows
    assert set(table[1]) <= {"-", " "}
    assert [ln.split()[0] for ln in table[2:]] == ["pid", "rstsm-hgo"]
    # aligned: the rule's dash runs are the columns; every cell of every line sits inside one of them
    spans = [(m.start(), m.end()) for m in re.finditer(r"-+", table[1])]
    assert len(spans) >= 10
    for ln in table[:1] + table[2:]:
        ln = ln.ljust(spans[-1][1])
        assert all(ln[a:b].strip() for a, b in spans), ln                      # no empty cell
        gaps = [ln[b:a2] for (_, b), (a2, _) in zip(spans, spans[1:])]
        assert all(g.strip() == "" for g in gaps), ln                           # nothing between columns
    for d in ("pid-ideal", "rstsm-hgo-ideal"):
        assert _strict_json(out / d / "metrics.json")["sim_time_s"] == 1.0
    with open(out / "compare.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [(r["method"], r["plant"], r["complete"]) for r in rows] == [("pid", "ideal", "true"),
                                                                         ("rstsm-hgo", "ideal", "true")]
    rec = _strict_json(out / "compare.json")
    assert [r["dir"] for r in rec["runs"]] == ["pid-ideal", "rstsm-hgo-ideal"]
    assert float(rows[1]["rms_x"]) == rec["runs"][1]["metrics"]["rms_error"][0]


def test_format_table_marks_diverged_runs():
    ok = simulate(load_scenario(CIRCLE, ["duration=0.5"]))
    bad = simulate(load_scenario(CIRCLE, ["duration=2", "plant_params.R_a=1e-6"]))
    text = format_table([ok, bad])
    rows = [ln for ln in text.splitlines() if ln.startswith("rstsm-hgo")]
    assert rows[0].endswith("complete") and rows[1].endswith("DIVERGED")


def test_compare_rejects_bad_lists(capsys):
    for argv, needle in ((["--methods", "pid,lqr"], "--methods"), (["--methods", ","], "--methods"),
                         (["--plants", "ideal,moon"], "--plants")):
        assert main(["compare", CIRCLE, *argv]) == 2
        err = capsys.readouterr().err
        assert needle in err and "allowed" in err and len(err.strip().splitlines()) == 1


def test_compare_rejects_jobs_below_one(capsys):
    assert main(["compare", CIRCLE, "--jobs", "0"]) == 2
    err = capsys.readouterr().err
    assert "--jobs" in err and "at least 1" in err and len(err.strip().splitlines()) == 1


def test_compare_interrupted_keeps_done_runs_and_the_interrupted_one(tmp_path, monkeypatch, capsys):
    """Ctrl-C in the second of three runs: the first is complete, the second is written up to where it was,
    the third never starts; the table has both; exit 130."""
    class CtrlCInSecondRun(ProgressBar):
        def __call__(self, k, n):
            if "(2/3)" in self.label and k >= 300:
                raise KeyboardInterrupt             # what SIGINT raises in the main thread
    monkeypatch.setattr(cli, "ProgressBar", CtrlCInSecondRun)
    out = tmp_path / "cmp"
    rc = main(["compare", CIRCLE, "--methods", "pid,rstsm-hgo,stsm-hosmo", "--set", "duration=1", "--out", str(out),
               "--jobs", "1"])
    stdout, err = capsys.readouterr()
    assert rc == 130, err
    assert "2 runs of 3 (interrupted)" in stdout and "rstsm-hgo on ideal: interrupted at t = 0.2" in err
    assert "Traceback" not in err
    done, cut = (_strict_json(out / d / "metrics.json") for d in ("pid-ideal", "rstsm-hgo-ideal"))
    assert done["complete"] is True and done["sim_time_s"] == 1.0
    assert cut["complete"] is False and cut["status"] == "interrupted"
    t_stop = float(re.fullmatch(r"interrupted at t = ([0-9.]+) s", cut["message"]).group(1))
    assert 0.29 < t_stop <= 0.3 and cut["sim_time_s"] == pytest.approx(t_stop)
    assert not (out / "stsm-hosmo-ideal").exists()
    with open(out / "compare.csv", newline="") as fh:
        assert [(r["method"], r["complete"]) for r in csv.DictReader(fh)] == [("pid", "true"), ("rstsm-hgo", "false")]
    assert [r["dir"] for r in _strict_json(out / "compare.json")["runs"]] == ["pid-ideal", "rstsm-hgo-ideal"]


def test_compare_interrupted_between_runs(tmp_path, monkeypatch, capsys):
    """Ctrl-C outside the loop (while the second run's blocks are built): the finished run and its table stay."""
    class CtrlCAtStart(ProgressBar):
        def __init__(self, label, **kw):
            if "(2/2)" in label:
                raise KeyboardInterrupt
            super().__init__(label, **kw)
    monkeypatch.setattr(cli, "ProgressBar", CtrlCAtStart)
    out = tmp_path / "cmp"
    assert main(["compare", CIRCLE, "--methods", "pid,rstsm-hgo", "--set", "duration=0.3", "--out", str(out),
                 "--jobs", "1"]) == 130
    assert _strict_json(out / "pid-ideal" / "metrics.json")["complete"] is True
    assert [r["dir"] for r in _strict_json(out / "compare.json")["runs"]] == ["pid-ideal"]


def test_compare_on_processes_equals_one_after_another(tmp_path):
    """--jobs 2 spreads the runs over processes; every file but the timing figures is the same as --jobs 1's."""
    outs = {}
    for jobs in ("1", "2"):
        outs[jobs] = tmp_path / jobs
        assert main(["compare", CIRCLE, "--quiet", "--methods", "pid,rstsm-hgo,stsm-hosmo", "--set", "duration=0.5",
                     "--out", str(outs[jobs]), "--jobs", jobs]) == 0
    for d in ("pid-ideal", "rstsm-hgo-ideal", "stsm-hosmo-ideal"):
        a, b = (_strict_json(outs[j] / d / "metrics.json") for j in ("1", "2"))
        assert {k: v for k, v in a.items() if k not in TIMING_KEYS} == {k: v for k, v in b.items() if k not in TIMING_KEYS}
        assert (outs["1"] / d / "timeseries.csv").read_bytes() == (outs["2"] / d / "timeseries.csv").read_bytes()
    rows = [list(csv.DictReader(open(outs[j] / "compare.csv", newline=""))) for j in ("1", "2")]
    assert [r["method"] for r in rows[0]] == [r["method"] for r in rows[1]] == ["pid", "rstsm-hgo", "stsm-hosmo"]


# the command, each batch marking (a file named by its process) that its loop has begun: a signal sent after
# that lands in the loops, whatever the machine's load (the pool's workers are forked with the patch)
_IN_LOOP = """
import os, pathlib, sys
import mecanum_twin.sim.simulate as s
real, marks = s.simulate_batch, pathlib.Path(sys.argv[1])
def marked(scs, keep=None, progress=None, threads=None):
    def in_loop(k, n):
        (marks / str(os.getpid())).touch()
    return real(scs, keep=keep, progress=in_loop, threads=threads)
s.simulate_batch = marked
from mecanum_twin.cli.main import main
sys.exit(main(sys.argv[2:]))
"""


# The Python loop (MECANUM_TWIN_COMPILED=0): the compiled loop runs these minutes-long runs in about a second,
# before a signal can land in them; the command's Ctrl-C handling is the same on both paths, and the compiled
# loop's interrupts are tested in tests/test_chunk_loop.py.
_PYTHON_LOOP = {**os.environ, "MECANUM_TWIN_COMPILED": "0"}


def _sigint_default() -> None:
    """In the child, SIGINT back to its default: a suite started in the background (``nohup ... &``) hands its
    children SIGINT ignored, and Python then installs no KeyboardInterrupt handler (the signal would do nothing)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_compare_on_processes_sigint_keeps_the_running_runs(tmp_path):
    """SIGINT to the command (not to its workers) while two of three long runs are on the workers: those two stop
    where they are and are written marked interrupted; the third never starts; exit 130, no traceback."""
    out, marks = tmp_path / "cmp", tmp_path / "marks"
    marks.mkdir()
    proc = subprocess.Popen([sys.executable, "-c", _IN_LOOP, str(marks), "compare", CIRCLE, "--quiet", "--jobs", "2",
                             "--methods", "pid,rstsm-hgo,stsm-hosmo", "--set", "duration=300", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True, env=_PYTHON_LOOP,
                            preexec_fn=_sigint_default)
    try:
        deadline = time.monotonic() + 120
        while len(list(marks.iterdir())) < 2 and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.1)                               # until both workers are in their loops
        assert proc.poll() is None and len(list(marks.iterdir())) == 2
        proc.send_signal(signal.SIGINT)
        stdout, err = proc.communicate(timeout=120)
    finally:     # the whole process group: a failed run must not leave its 300 s workers behind
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    err = err.decode()
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    for d in ("pid-ideal", "rstsm-hgo-ideal"):
        m = _strict_json(out / d / "metrics.json")
        assert m["complete"] is False and m["status"] == "interrupted" and 0 < m["sim_time_s"] < 300
    assert not (out / "stsm-hosmo-ideal").exists()
    assert [r["dir"] for r in _strict_json(out / "compare.json")["runs"]] == ["pid-ideal", "rstsm-hgo-ideal"]


def test_sigint_writes_the_run_marked_incomplete_and_exits_130(tmp_path):
    """A real SIGINT to the command while its loop runs (the progress bar shows the loop has started)."""
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "mecanum_twin.cli.main", "run", CIRCLE, "--set", "duration=200",
                             "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=_PYTHON_LOOP,
                            preexec_fn=_sigint_default)
    try:
        seen, deadline = b"", time.monotonic() + 120
        while b"%" not in seen and time.monotonic() < deadline and proc.poll() is None:
            if select.select([proc.stderr], [], [], 1.0)[0]:
                seen += os.read(proc.stderr.fileno(), 4096)
        assert b"%" in seen, f"no progress bar: {seen!r}"
        proc.send_signal(signal.SIGINT)
        stdout, err = proc.communicate(timeout=120)
    finally:
        proc.kill()
    err = (seen + err).decode()
    assert proc.returncode == 130, err
    assert "interrupted at t =" in err and "Traceback" not in err
    m = _strict_json(out / "metrics.json")
    assert m["complete"] is False and m["status"] == "interrupted"
    t_stop = float(re.fullmatch(r"interrupted at t = ([0-9.]+) s", m["message"]).group(1))
    assert 0 < t_stop < 200
    header, data = _read_csv(out / "timeseries.csv")
    assert header[0] == "t" and data[-1, 0] == pytest.approx(t_stop, abs=1e-3)   # ends where the run stopped
    assert np.isfinite(data[:, :27]).all()
    assert b"RMS error" in stdout


# ------------------------------------------------------------------ scenarios: shipped names, BOM
def test_shipped_scenario_by_name_from_any_directory(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["run", "circle", "--quiet", "--set", "duration=0.5"]) == 0
    m = _strict_json(tmp_path / "runs" / "circle-rstsm-hgo-ideal" / "metrics.json")
    assert Path(m["scenario"]["source"]) == SCENARIO_DIR / "circle.toml"
    # a file of that name in the working directory wins over the shipped one
    (tmp_path / "circle").write_text('name = "mine"\nduration = 0.2\n')
    assert main(["run", "circle", "--quiet", "--out", "mine"]) == 0
    assert _strict_json(tmp_path / "mine" / "metrics.json")["scenario"]["name"] == "mine"


def test_unknown_scenario_name_lists_the_shipped_ones(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["run", "cirle"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "cirle: file not found" in err
    assert all(n in err for n in ("circle", "eight", "anti_c", "waypoints"))
    assert main(["run", "nowhere/cirle.toml"]) == 2                 # a path is not looked up by name
    assert "shipped" not in capsys.readouterr().err


def test_scenarios_command_lists_each_shipped_file_with_its_description(capsys):
    assert main(["scenarios"]) == 0
    lines = capsys.readouterr().out.splitlines()
    shipped = sorted(SCENARIO_DIR.glob("*.toml"))
    assert len(shipped) >= 7
    for f in shipped:
        desc = tomllib.loads(f.read_text())["description"]
        assert any(ln.split(None, 1) == [f.stem, desc] for ln in lines), f.stem


def test_scenario_file_with_a_byte_order_mark(tmp_path, capsys):
    """Windows editors save UTF-8 with a BOM; TOML has none, tomllib rejects it: the loader drops it."""
    bom = tmp_path / "bom.toml"
    bom.write_bytes(b"\xef\xbb\xbf" + Path(CIRCLE).read_bytes())
    assert load_scenario(bom).raw == load_scenario(CIRCLE).raw
    assert main(["run", str(bom), "--quiet", "--set", "duration=0.2", "--out", str(tmp_path / "o")]) == 0
    bad = tmp_path / "latin1.toml"
    bad.write_bytes('name = "caf\xe9"\n'.encode("latin-1"))
    assert main(["run", str(bad)]) == 2
    assert "not UTF-8" in capsys.readouterr().err


# ------------------------------------------------------------------ optional parts (plant, recording)
def test_mujoco_plant_writes_slip_columns(tmp_path, capsys):
    rc = main(["run", CIRCLE, "--quiet", "--plant", "mujoco", "--set", "duration=0.2", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert rc in (0, 1), err
    header, _ = _read_csv(tmp_path / "timeseries.csv")
    assert header[-4:] == ["slip1", "slip2", "slip3", "slip4"]


def test_view_flag_needs_the_mujoco_plant(capsys):
    assert main(["run", CIRCLE, "--view", "--set", "duration=0.1"]) == 2
    assert "--view" in capsys.readouterr().err


def test_recording_is_written(tmp_path, capsys):
    rrd = tmp_path / "run.rrd"
    rc, _ = _run(tmp_path, "--rrd", str(rrd), duration="0.5")
    assert rc == 0, capsys.readouterr().err
    assert rrd.stat().st_size > 0 and [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


@pytest.mark.parametrize("where", ["/proc/x.rrd", "a directory"])
def test_unwritable_rrd_fails_before_the_run(tmp_path, capsys, where):
    if where == "/proc/x.rrd" and not Path("/proc/self").is_dir():
        pytest.skip("no /proc")
    rrd = where if where.startswith("/") else str(tmp_path)
    t0 = time.perf_counter()
    rc = main(["run", CIRCLE, "--quiet", "--rrd", rrd, "--out", str(tmp_path / "o")])     # a 40 s run
    err = capsys.readouterr().err
    assert rc == 2 and err.startswith(f"mecanum-twin: error: --rrd {rrd}: cannot write")
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not (tmp_path / "o" / "metrics.json").exists() and time.perf_counter() - t0 < 2.0   # nothing ran
    assert main(["compare", CIRCLE, "--quiet", "--methods", "pid", "--rrd", rrd, "--out", str(tmp_path / "c")]) == 2
    assert "--rrd" in capsys.readouterr().err and not (tmp_path / "c" / "pid-ideal").exists()


def test_view_missing_file(tmp_path, capsys):
    assert main(["view", str(tmp_path / "nope.rrd")]) == 2
    assert "nope.rrd" in capsys.readouterr().err


def test_help_and_usage_errors(capsys):
    assert main(["--help"]) == 0
    assert "run" in capsys.readouterr().out
    assert main([]) == 2
    assert main(["run"]) == 2
    err = capsys.readouterr().err
    assert "SCENARIO" in err and "Traceback" not in err


# ------------------------------------------------------------------ progress bar
class _Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_progress_bar_silent_for_short_runs():
    clock, buf = _Clock(), io.StringIO()
    bar = ProgressBar("x", stream=buf, clock=clock)
    for k in range(1, 101):
        clock.t = k * 0.019            # finishes at 1.9 s
        bar(k, 100)
    bar.close()
    assert buf.getvalue() == ""


def test_progress_bar_throttled_single_line():
    clock, buf = _Clock(), io.StringIO()
    bar = ProgressBar("run", stream=buf, clock=clock, tty=True)   # StringIO is no terminal
    n = 10_000
    for k in range(1, n + 1):
        clock.t = k * 5e-4             # 5 s in 10 000 steps
        bar(k, n)
    text = buf.getvalue()
    assert "\n" not in text            # one line, redrawn with \r
    draws = text.count("\r")
    assert 20 <= draws <= 32           # 3 s of drawing at <= 10/s, plus the final 100 %
    assert text.rstrip().endswith("0 s left") and "100.0%" in text.split("\r")[-1]
    bar.close()                        # erased: the summary printed next starts on a clean line
    last = buf.getvalue().split("\r")
    assert last[-1] == "" and last[-2].strip() == "" and len(last[-2]) >= len(last[-3])


# ------------------------------------------------------------------ console script, README
def _console_script():
    exe = shutil.which("mecanum-twin", path=os.pathsep.join([str(Path(sys.executable).parent),
                                                           os.environ.get("PATH", "")]))
    assert exe, "console script mecanum-twin not installed: pip install -e ."
    return exe


def test_console_script(tmp_path):
    exe = _console_script()
    ok = subprocess.run([exe, "run", CIRCLE, "--quiet", "--set", "duration=0.5", "--out", str(tmp_path)],
                        capture_output=True, text=True, timeout=120)
    assert ok.returncode == 0, ok.stderr
    assert "RMS error" in ok.stdout and (tmp_path / "metrics.json").is_file()
    bad = subprocess.run([exe, "run", CIRCLE, "--set", "params.eps=1.5"], capture_output=True, text=True,
                         timeout=120)
    assert bad.returncode == 2
    assert bad.stderr.strip().count("\n") == 0 and "params.eps" in bad.stderr and "Traceback" not in bad.stderr


def test_readme_own_controller_example_runs(tmp_path, monkeypatch):
    """The README's "bring your own controller" code block, run as written (with a short duration)."""
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks, "README.md has no python example"
    code = blocks[0].replace('"duration=40"', '"duration=1"').replace('"scenarios/', f'"{ROOT}/scenarios/')
    assert '"duration=1"' in code
    monkeypatch.chdir(tmp_path)                    # its write_run goes to tmp_path/runs
    ns: dict = {}
    exec(compile(code, "README.md", "exec"), ns)
    res = ns["result"]
    assert res.complete and math.isfinite(res.metrics["rms_error"][0])
    assert "e" in res.internals                      # the user's controller really ran
    header, _ = _read_csv(tmp_path / "runs" / "circle-pd" / "timeseries.csv")
    assert header[-3:] == ["e1", "e2", "e3"]
