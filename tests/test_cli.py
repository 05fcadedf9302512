"""The command line: files it writes, determinism, compare, exit statuses, progress bar, console script,
and the README's own-controller example."""
from __future__ import annotations

import csv
import importlib.util
import io
import json
import math
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mecanum_twin import load_scenario, simulate
from mecanum_twin.cli import main
from mecanum_twin.outputs import TIMING_KEYS, atomic_write, format_table
from mecanum_twin.progress import ProgressBar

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


def test_no_temp_files_left_and_failed_write_keeps_old_file(tmp_path):
    _, out = _run(tmp_path, duration="0.5")
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json", "timeseries.csv"]
    target = tmp_path / "f.txt"
    atomic_write(target, "old\n")
    with pytest.raises(TypeError):
        atomic_write(target, None)          # the write itself fails half-way
    assert target.read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")] == []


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


def test_recording_or_a_plain_message(tmp_path, capsys):
    rrd = tmp_path / "run.rrd"
    rc, _ = _run(tmp_path, "--rrd", str(rrd), duration="0.5")
    err = capsys.readouterr().err
    if importlib.util.find_spec("mecanum_twin.recording") is None:
        assert rc == 2 and "--rrd" in err and "not available" in err and not rrd.exists()
    else:
        assert rc == 0, err
        assert rrd.stat().st_size > 0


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
    bar = ProgressBar("run", stream=buf, clock=clock)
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
