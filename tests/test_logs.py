"""The CSV log format (docs/logs.md): write -> read is exact, the conventions (speeds from angles, heading
unwrap, gaps, pose convention, absolute times) and every bad input's one-line error."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from mecanum_twin.logs import GAP_THRESHOLD_S, MAX_VOLTAGE_V, Log, LogError, read_log, write_log
from mecanum_twin.io.logfile import METADATA, log_text, toml_value
from mecanum_twin.io.tomlfile import InputError

HEADER = "t,U1,U2,U3,U4"
DOC = Path(__file__).resolve().parents[1] / "docs" / "logs.md"


def _doc_block(lang):
    text = DOC.read_text()
    return text.split(f"```{lang}\n", 1)[1].split("```", 1)[0]


def test_the_docs_example_reads_as_documented(tmp_path):
    log = read_log(_write(tmp_path, _doc_block("csv")))
    assert log.metadata["robot"] == "lab-mecanum-2" and log.w_derived
    assert np.isnan(log.pose[1]).all()
    np.testing.assert_allclose(log.pose[[0, 2, 4], 2], np.pi / 2)        # x_axis: theta = psi + pi/2
    np.testing.assert_allclose(log.w[:, 0], np.gradient(log.phi[:, 0], log.t, edge_order=2))


def test_the_docs_metadata_table_is_the_declaration():
    section = DOC.read_text().split("### Metadata", 1)[1].split("###", 1)[0]
    keys = [line.split("|")[1].strip().strip("`") for line in section.splitlines()
            if line.startswith("| `")]
    assert keys == list(METADATA)


def _full_log(n=40, seed=0):
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(1e-3, 2e-2, n)) - 0.1   # irregular; not starting at 0
    return Log(t, rng.normal(0, 5, (n, 4)), w=rng.normal(0, 50, (n, 4)), phi=rng.normal(0, 3, (n, 4)),
               pose=rng.normal(0, 1, (n, 3)) * [1, 1, 0.5], i=rng.normal(0, 2, (n, 4)),
               payload_mass=np.full(n, 1.5),
               metadata={"robot": "lab bot", "notes": 'quote " comma , newline \n tab \t é', "voltage_source":
                         "measured", "seed": 7, "control_period": 0.001, "params": {"m_1": 7.2, "k_a": 1.3e-2},
                         "events": [{"t": 1.0, "payload_mass": 2.0}, {"t": 2.5, "kind": "push"}],
                         "disturbance": {"kind": "eq26", "scale": 1e-300}})


def _write(tmp_path, text, name="log.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


def _one_line_error(path, *needles):
    with pytest.raises(LogError) as err:
        read_log(path)
    msg = str(err.value)
    assert isinstance(err.value, InputError)
    assert "\n" not in msg, msg
    assert str(path) in msg, msg
    for n in needles:
        assert n in msg, (n, msg)
    return msg


def test_round_trip_is_exact(tmp_path):
    log = _full_log()
    log.pose[5, 2] = np.nan            # an output not sampled at that row
    write_log(tmp_path / "a.csv", log)
    back = read_log(tmp_path / "a.csv")
    for name in ("t", "U", "w", "phi", "i", "payload_mass"):
        np.testing.assert_array_equal(getattr(back, name), getattr(log, name))
    np.testing.assert_array_equal(back.pose, log.pose)     # NaN where NaN, same bits elsewhere
    assert back.metadata == log.metadata
    write_log(tmp_path / "b.csv", back)
    assert (tmp_path / "b.csv").read_text() == (tmp_path / "a.csv").read_text()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]     # no temp file left


def test_extreme_doubles_round_trip(tmp_path):
    rng = np.random.default_rng(1)
    bits = rng.integers(0, 2**63, 400, dtype=np.int64).view(np.float64)
    w = bits[np.isfinite(bits)][:200].reshape(50, 4)
    log = Log(np.arange(50) * 1e-3, np.full((50, 4), 5e-324), w=w)
    write_log(tmp_path / "x.csv", log)
    back = read_log(tmp_path / "x.csv")
    assert back.w.tobytes() == log.w.tobytes() and back.U.tobytes() == log.U.tobytes()


def test_careful_path_reads_the_same_doubles(tmp_path):
    """A file with an empty cell is read cell by cell (not through numpy's fast reader): same doubles."""
    log = _full_log(seed=3)
    write_log(tmp_path / "a.csv", log)
    lines = (tmp_path / "a.csv").read_text().splitlines()
    k = next(n for n, line in enumerate(lines) if line.startswith("t,")) + 1
    lines[k] = lines[k].rsplit(",", 1)[0] + ","          # the first row's payload_mass not sampled
    (tmp_path / "b.csv").write_text("\n".join(lines) + "\n")
    back = read_log(tmp_path / "b.csv")
    assert np.isnan(back.payload_mass[0])
    np.testing.assert_array_equal(back.payload_mass[1:], log.payload_mass[1:])
    for name in ("t", "U", "w", "phi", "pose", "i"):
        assert getattr(back, name).tobytes() == getattr(log, name).tobytes()


def test_toml_value_round_trips():
    import tomllib
    v = {"a": [1, 2.5, -0.0, 1e-5, True], "b c": {"d": "x\x7fy\"z\\"}, "e": float("inf")}
    assert tomllib.loads("k = " + toml_value(v))["k"] == v


def test_speeds_derived_from_angles_on_irregular_times(tmp_path):
    t = np.array([0.0, 0.01, 0.013, 0.03, 0.031, 0.05, 0.08])
    a, b, c = 0.3, [2.0, -1.0, 0.5, 4.0], [10.0, 3.0, -7.0, 0.0]
    phi = a + np.outer(t, b) + np.outer(t**2, c)
    body = "\n".join(",".join(map(repr, [float(tk), 1, 2, 3, 4, *p.tolist()])) for tk, p in zip(t, phi))
    log = read_log(_write(tmp_path, f"{HEADER},phi1,phi2,phi3,phi4\n{body}\n"))
    assert log.w_derived
    np.testing.assert_allclose(log.w, np.array(b) + 2 * np.outer(t, c), rtol=0, atol=1e-9)
    write_log(tmp_path / "again.csv", log)   # the derived speeds are not written; reading derives them again
    assert "w1" not in (tmp_path / "again.csv").read_text().splitlines()[0]
    np.testing.assert_array_equal(read_log(tmp_path / "again.csv").w, log.w)


def test_speeds_skip_rows_without_an_angle(tmp_path):
    text = f"{HEADER},phi1,phi2,phi3,phi4\n0,0,0,0,0,0,0,0,0\n0.1,0,0,0,0,,1,1,1\n0.2,0,0,0,0,2,2,2,2\n"
    log = read_log(_write(tmp_path, text))
    assert math.isnan(log.w[1, 0]) and log.w[0, 0] == pytest.approx(10.0) and log.w[2, 0] == pytest.approx(10.0)
    np.testing.assert_allclose(log.w[:, 1], [10.0, 10.0, 10.0])


def test_wrapped_heading_is_unwrapped(tmp_path):
    theta = np.array([3.0, 3.1, -3.1, -3.0, 3.1])      # crosses +pi, then back
    rows = "\n".join(f"{0.1 * k!r},0,0,0,0,0,0,{th!r}" for k, th in enumerate(theta.tolist()))
    log = read_log(_write(tmp_path, f"{HEADER},x,y,theta\n{rows}\n"))
    np.testing.assert_allclose(log.pose[:, 2], [3.0, 3.1, 2 * np.pi - 3.1, 2 * np.pi - 3.0, 3.1], atol=1e-12)
    np.testing.assert_array_equal(log.pose[:, 2], np.unwrap(theta))


def test_pose_convention_x_axis_is_turned_into_the_papers(tmp_path):
    text = f'# pose_convention = "x_axis"\n{HEADER},x,y,theta\n0,0,0,0,0,1,2,0.0\n0.1,0,0,0,0,1,2,0.5\n'
    log = read_log(_write(tmp_path, text))
    np.testing.assert_array_equal(log.pose[:, 2], [np.pi / 2, 0.5 + np.pi / 2])
    np.testing.assert_array_equal(log.pose[:, :2], [[1, 2], [1, 2]])
    assert log.metadata["pose_convention"] == "paper"
    write_log(tmp_path / "b.csv", log)
    np.testing.assert_array_equal(read_log(tmp_path / "b.csv").pose, log.pose)   # not turned twice


def test_gap_splits_into_segments(tmp_path):
    t = [0.0, 0.1, 0.2, 0.2 + GAP_THRESHOLD_S + 0.01, 0.9, 5.0, 5.1]
    body = "".join(f"{x!r},1,1,1,1\n" for x in t)
    p = _write(tmp_path, f"{HEADER}\n{body}")
    assert read_log(p).segments == ((0, 3), (3, 5), (5, 7))
    assert read_log(p, gap_threshold=1.0).segments == ((0, 5), (5, 7))
    assert read_log(p, gap_threshold=1.0).metadata["gap_threshold"] == 1.0
    p2 = _write(tmp_path, f"# gap_threshold = 10\n{HEADER}\n{body}", "g.csv")
    assert read_log(p2).segments == ((0, 7),)
    seg = read_log(p).slice(3, 5)
    assert seg.segments == ((0, 2),) and list(seg.t) == [t[3], t[4]]


def test_speeds_are_not_differenced_across_a_gap(tmp_path):
    t = [0.0, 0.1, 0.2, 5.0, 5.1, 5.2, 9.0]
    phi = [0.0, 1.0, 2.0, 100.0, 99.0, 98.0, 0.0]          # +10 rad/s, a gap, -10 rad/s, a lone sample
    body = "".join(f"{a!r},0,0,0,0,{b!r},{b!r},{b!r},{b!r}\n" for a, b in zip(t, phi))
    log = read_log(_write(tmp_path, f"{HEADER},phi1,phi2,phi3,phi4\n{body}"))
    np.testing.assert_allclose(log.w[:6, 0], [10, 10, 10, -10, -10, -10], atol=1e-9)
    assert np.isnan(log.w[6]).all()


def test_absolute_time_is_shifted_and_kept(tmp_path):
    t0 = 1_765_000_000.125
    p = _write(tmp_path, f"{HEADER}\n{t0!r},1,1,1,1\n{t0 + 0.01!r},1,1,1,1\n{t0 + 0.02!r},1,1,1,1\n")
    log = read_log(p)
    assert log.t[0] == 0.0 and log.metadata["t_offset"] == t0
    np.testing.assert_allclose(log.t, [0, 0.01, 0.02], atol=1e-6)
    write_log(tmp_path / "b.csv", log)
    back = read_log(tmp_path / "b.csv")
    np.testing.assert_array_equal(back.t, log.t)
    assert back.metadata["t_offset"] == t0


def test_irregular_times_and_empty_optional_cells(tmp_path):
    text = f"{HEADER},w1,w2,w3,w4\n0,1,2,3,4,,,,\n0.013,1,2,3,4,1,2,3,4\n0.5,-1,-2,-3,-4,nan,1,1,1\n"
    log = read_log(_write(tmp_path, text))
    assert np.isnan(log.w[0]).all() and np.isnan(log.w[2, 0]) and log.w[2, 1] == 1.0
    np.testing.assert_array_equal(log.U[2], [-1, -2, -3, -4])


def test_metadata_and_ignored_columns(tmp_path):
    text = ('# robot = "r1"\n#\n# voltage_source = "commanded"\n# ignore_columns = ["battery"]\n'
            f"{HEADER},battery\n0,1,1,1,1,12.1\n1,1,1,1,1,full\n")
    log = read_log(_write(tmp_path, text))
    assert log.metadata == {"robot": "r1", "voltage_source": "commanded", "ignore_columns": ["battery"]}
    assert set(log.columns()) == {"t", "U1", "U2", "U3", "U4"}


@pytest.mark.parametrize("text, needles", [
    (f"{HEADER}\n0,1,1,1,1\n0.1,1,1,1,1\n0.1,1,1,1,1\n", ["line 4", "t = 0.1", "strictly increasing"]),
    (f"{HEADER}\n0,1,1,1,1\n0.2,1,1,1,1\n0.1,1,1,1,1\n", ["line 4", "strictly increasing"]),
    (f"{HEADER}\n0,1,1,1,1\n0.1,1,,1,1\n", ["line 3", "U2", "empty", "finite number in every row"]),
    (f"{HEADER}\n0,1,1,1,1\n0.1,1,1,nan,1\n", ["line 3", "U3", "finite number in every row"]),
    (f"{HEADER}\n0,1,1,1,1\nnan,1,1,1,1\n", ["line 3", "column t", "finite number"]),
    ("U1,U2,U3,U4\n1,1,1,1\n1,1,1,1\n", ["line 1", "no column t", "required: t, U1"]),
    ("t,U1,U2,U4\n0,1,1,1\n1,1,1,1\n", ["line 1", "no column U3", "required"]),
    (f"{HEADER}\n0,1,1,1,1\n0.1,1,1,1\n", ["line 3", "4 cells", "allowed: 5"]),
    (f"{HEADER},speed\n0,1,1,1,1,1\n0.1,1,1,1,1,1\n", ["line 1", "unknown column 'speed'", "allowed: t, U1",
                                                       "ignore_columns"]),
    (f"{HEADER}\n0,1,1,1,1\n0.1,1,1001,1,1\n", ["line 3", "U2", "1001", f"|U| <= {MAX_VOLTAGE_V:g} V"]),
    (f"{HEADER}\n0,1,1,1,1\n", ["1 sample", "at least 2 rows"]),
    (f"{HEADER}\n", ["0 samples", "at least 2 rows"]),
    ("", ["no header row", "t, U1"]),
    (f"{HEADER}\n0,1,1,1,1\n0.1,1,1,1,abc\n", ["line 3", "U4", "'abc' is not a number"]),
    (f"{HEADER},w1,w2\n0,1,1,1,1,1,1\n0.1,1,1,1,1,1,1\n", ["line 1", "w1, w2 without w3, w4", "all of w1"]),
    (f"{HEADER},U1\n0,1,1,1,1,1\n1,1,1,1,1,1\n", ["line 1", "'U1' appears twice"]),
    (f"{HEADER},w1,w2,w3,w4\n0,1,1,1,1,1,1,1,1\n0.1,1,1,1,1,1,inf,1,1\n", ["line 3", "w2", "finite number"]),
    (f"{HEADER},payload_mass\n0,1,1,1,1,1\n0.1,1,1,1,1,-2\n", ["line 3", "payload_mass", ">= 0"]),
    (f"# robot = r1\n{HEADER}\n0,1,1,1,1\n1,1,1,1,1\n", ["line 1", "not `# key = value` with a TOML value"]),
    (f'# robto = "r1"\n{HEADER}\n0,1,1,1,1\n1,1,1,1,1\n', ["line 1", "unknown metadata key 'robto'",
                                                           "allowed: robot, notes"]),
    (f'#\n# voltage_source = "guessed"\n{HEADER}\n0,1,1,1,1\n1,1,1,1,1\n',
     ["line 2", "voltage_source", "'guessed'", "allowed: measured, commanded"]),
    (f'# pose_convention = "z"\n{HEADER}\n0,1,1,1,1\n1,1,1,1,1\n', ["line 1", "allowed: paper, x_axis"]),
    (f"# gap_threshold = -1\n{HEADER}\n0,1,1,1,1\n1,1,1,1,1\n", ["line 1", "gap_threshold", "> 0"]),
    (f'# seed = "7"\n{HEADER}\n0,1,1,1,1\n1,1,1,1,1\n', ["line 1", "seed", "expected int"]),
    (f'# robot = "a"\n# robot = "b"\n{HEADER}\n0,1,1,1,1\n1,1,1,1,1\n', ["line 2", "given twice"]),
])
def test_bad_input_is_one_line(tmp_path, text, needles):
    _one_line_error(_write(tmp_path, text), *needles)


def test_windows_files_read(tmp_path):
    p = tmp_path / "win.csv"
    p.write_bytes(b'\xef\xbb\xbf# robot = "w"\r\nt,U1,U2,U3,U4\r\n0,1,2,3,4\r\n0.5,1,2,3,4\r\n')
    log = read_log(p)
    assert log.metadata == {"robot": "w"} and list(log.t) == [0.0, 0.5]


def test_unreadable_files(tmp_path):
    _one_line_error(tmp_path / "missing.csv", "log not found")
    p = tmp_path / "bin.csv"
    p.write_bytes(b"t,U1\n\xff\xfe\n")
    _one_line_error(p, "not UTF-8")


def test_gap_threshold_option_is_checked(tmp_path):
    p = _write(tmp_path, f"{HEADER}\n0,1,1,1,1\n1,1,1,1,1\n")
    with pytest.raises(LogError, match="gap_threshold option.*> 0"):
        read_log(p, gap_threshold=0.0)


def test_log_objects_are_checked():
    with pytest.raises(LogError, match=r"row 2: t = 0.1 after t = 0.2"):
        Log([0.0, 0.2, 0.1], np.zeros((3, 4)))
    with pytest.raises(LogError, match=r"U has shape \(3, 3\)"):
        Log([0.0, 0.1, 0.2], np.zeros((3, 3)))
    with pytest.raises(LogError, match="unknown metadata key"):
        Log([0.0, 0.1], np.zeros((2, 4)), metadata={"colour": "red"})


def test_a_failed_write_leaves_the_old_file(tmp_path, monkeypatch):
    log = _full_log()
    p = tmp_path / "a.csv"
    p.write_text("old\n")
    import mecanum_twin.io.files as files

    def boom(*a, **k):
        raise OSError("disk full")
    monkeypatch.setattr(files.os, "replace", boom)
    with pytest.raises(OSError):
        write_log(p, log)
    assert p.read_text() == "old\n" and sorted(x.name for x in tmp_path.iterdir()) == ["a.csv"]


def test_bags_without_rosbags_name_the_extra(tmp_path, monkeypatch):
    import sys

    from mecanum_twin.logs import bag_to_log
    monkeypatch.setitem(sys.modules, "rosbags.highlevel", None)      # as if rosbags were not installed
    with pytest.raises(LogError, match=r"needs rosbags: pip install 'mecanum-twin\[ros\]'"):
        bag_to_log(tmp_path / "bag", tmp_path / "map.toml")


def test_a_twin_run_as_a_log(tmp_path, capsys):
    """A run directory (the CLI's own output) read as a log: the same doubles, its provenance, and wheel
    speeds that are the documented rows of E applied to the logged velocity."""
    from mecanum_twin.cli.main import main
    from mecanum_twin.model.kinematics import wheel_speeds
    from mecanum_twin.logs.run import run_to_log
    from mecanum_twin.model.params import Params

    run = tmp_path / "run"
    assert main(["run", "circle_load", "--set", "duration=0.3", "--set", "seed=3", "--set",
                 'events=[{kind="payload", time=0.1, mass=2.0}]', "--plant", "ideal", "--out", str(run),
                 "--quiet"]) == 0
    capsys.readouterr()
    log = run_to_log(run)
    ts = np.loadtxt(run / "timeseries.csv", delimiter=",", skiprows=1)
    head = (run / "timeseries.csv").read_text().split("\n", 1)[0].split(",")
    col = {h: ts[:, k] for k, h in enumerate(head)}
    np.testing.assert_array_equal(log.t, col["t"])
    np.testing.assert_array_equal(log.U, np.column_stack([col[f"U{j}"] for j in range(1, 5)]))
    np.testing.assert_array_equal(log.pose, np.column_stack([col["x"], col["y"], col["theta"]]))
    q_v = np.column_stack([col["vx"], col["vy"], col["omega"]])
    np.testing.assert_allclose(log.w, wheel_speeds(Params(), log.pose[:, 2], q_v), rtol=1e-12, atol=1e-9)
    m = log.metadata
    assert (m["scenario"], m["plant"], m["method"], m["seed"]) == ("circle_load", "ideal", "rstsm-hgo", 3)
    assert m["events"] == [{"kind": "payload", "time": 0.1, "mass": 2.0}] and m["disturbance"]["kind"]
    assert m["params"]["k_a"] == Params().k_a and m["control_period"] == 0.001
    write_log(tmp_path / "log.csv", log)
    back = read_log(tmp_path / "log.csv")
    assert back.metadata == log.metadata and back.w.tobytes() == log.w.tobytes()


def test_a_run_directory_without_a_timeseries(tmp_path):
    from mecanum_twin.logs.run import run_to_log
    with pytest.raises(LogError, match=r"timeseries.csv: not found; allowed: a run directory"):
        run_to_log(tmp_path)
    (tmp_path / "timeseries.csv").write_text("t,x\n0,1\n1,2\n")
    with pytest.raises(LogError, match=r"timeseries.csv: no column U1, U2, U3, U4, w1"):
        run_to_log(tmp_path)


def test_the_docs_wheel_table_is_E_and_the_twins_layout():
    import re

    from mecanum_twin.model.params import E_matrix, Params
    from mecanum_twin.plants.mujoco.model import WHEEL_CORNERS
    section = DOC.read_text().split("### Conventions", 1)[1].split("###", 1)[0]
    rows = [line.split("|")[1:5] for line in section.splitlines() if re.match(r"\| [1-4] \|", line)]
    assert [int(r[0]) for r in rows] == [1, 2, 3, 4]
    p = Params()
    for (_, pos, _, row), E_row, corner in zip(rows, E_matrix(p) * p.r, WHEEL_CORNERS):
        sx, sy = re.fullmatch(r" `\(([+-])l_1, ([+-])l_2\)` ", pos).groups()
        assert [float(sx + "1"), float(sy + "1")] == list(corner)
        terms = re.fullmatch(r" `v_x ([+-]) v_y ([+-]) a omega` ", row).groups()
        a = p.l_1 + p.l_2
        np.testing.assert_allclose(E_row, [1.0, float(terms[0] + "1"), float(terms[1] + "1") * a], rtol=1e-15)


# --- inputs: voltages, command groups, encoder-only ---------------------------------------------------
def _command_log(n=30, seed=1, **groups):
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.01
    return Log(t, w=rng.normal(0, 5, (n, 4)), metadata={"robot": "ros bot"}, **groups)


@pytest.mark.parametrize("groups, inputs, kinds, command, both", [
    (("U",), "voltage", ("voltage",), None, False),
    (("w_cmd",), "wheel_speed", ("wheel_speed",), "wheel_speed", False),
    (("twist_cmd",), "twist", ("twist",), "twist", False),
    (("U", "twist_cmd"), "voltage", ("voltage", "twist"), "twist", True),
    (("w_cmd", "twist_cmd"), "wheel_speed", ("wheel_speed", "twist"), "wheel_speed", False),
    ((), "none", (), None, False),
])
def test_a_log_says_what_drives_it_and_round_trips(tmp_path, groups, inputs, kinds, command, both):
    rng = np.random.default_rng(2)
    width = {"U": 4, "w_cmd": 4, "twist_cmd": 3}
    log = _command_log(**{g: rng.normal(0, 2, (30, width[g])) for g in groups})
    assert (log.inputs, log.input_kinds, log.command, log.voltage_and_command) == (inputs, kinds, command, both)
    write_log(tmp_path / "c.csv", log)
    back = read_log(tmp_path / "c.csv")
    assert (back.inputs, back.input_kinds) == (inputs, kinds)
    for name in ("t", "U", "w_cmd", "twist_cmd", "w"):
        a, b = getattr(back, name), getattr(log, name)
        assert (a is None) == (b is None)
        if a is not None:
            np.testing.assert_array_equal(a, b)
    header = (tmp_path / "c.csv").read_text().splitlines()[1].split(",")
    assert ("w_cmd1" in header) == ("w_cmd" in groups) and ("vx_cmd" in header) == ("twist_cmd" in groups)


def test_a_voltage_logs_text_has_no_command_columns():
    text = log_text(_full_log())
    assert next(line for line in text.splitlines() if not line.startswith("#")) == ("t,U1,U2,U3,U4,w1,w2,w3,w4,phi1,phi2,phi3,phi4,x,y,theta,i1,i2,i3,i4,"
                                      "payload_mass")


def test_an_encoder_only_log_from_angles(tmp_path):
    p = _write(tmp_path, "t,phi1,phi2,phi3,phi4\n0,0,0,0,0\n0.1,1,1,1,1\n0.2,2,2,2,2\n")
    log = read_log(p)
    assert log.inputs == "none" and log.U is None and log.w_derived
    np.testing.assert_allclose(log.w, 10.0)


@pytest.mark.parametrize("text, needles", [
    ("t,x,y,theta\n0,0,0,0\n1,1,1,1\n", ["line 1", "neither voltages, commands nor wheel motion", "w_cmd1..w_cmd4",
                                          "vx_cmd, vy_cmd, wz_cmd"]),
    ("t,w_cmd1,w_cmd2,w_cmd3\n0,1,1,1\n1,1,1,1\n", ["line 1", "no column w_cmd4", "all of w_cmd1"]),
    ("t,vx_cmd,vy_cmd,wz_cmd\n0,1,1,1\n0.1,1,,1\n", ["line 3", "vy_cmd", "empty", "finite number in every row"]),
    ("t,w_cmd1,w_cmd2,w_cmd3,w_cmd4\n0,1,1,1,1\n0.1,1,1,nan,1\n", ["line 3", "w_cmd3", "finite number"]),
])
def test_bad_command_logs_are_one_line(tmp_path, text, needles):
    _one_line_error(_write(tmp_path, text), *needles)


def test_a_log_object_without_inputs_or_wheel_motion_is_refused():
    with pytest.raises(LogError, match="neither voltages, commands nor wheel motion"):
        Log(np.arange(3.0), pose=np.zeros((3, 3)))


def test_a_twist_maps_through_E_with_the_logs_geometry():
    from mecanum_twin.logs.commands import command_geometry, wheel_setpoints

    twist = np.array([[0.3, -0.2, 0.5], [0.0, 0.1, -1.0]])
    log = Log([0.0, 0.1], twist_cmd=twist, metadata={"params": {"r": 0.04, "l_1": 0.2, "l_2": 0.1}})
    assert command_geometry(log)[1] == "the log's params"
    vx, vy, wz = twist.T
    a = 0.2 + 0.1                        # eq. (4)'s rows: r omega_i = v_x -+ v_y -+ a omega (docs/logs.md)
    want = np.column_stack([vx - vy - a * wz, vx + vy + a * wz, vx - vy + a * wz, vx + vy - a * wz]) / 0.04
    np.testing.assert_allclose(wheel_setpoints(log), want, rtol=1e-15)
    bare = Log([0.0, 0.1], twist_cmd=twist)
    from mecanum_twin.model.params import Params

    p, b = Params(), Params().l_1 + Params().l_2
    assert command_geometry(bare)[1] == "Params() defaults"
    want = np.column_stack([vx - vy - b * wz, vx + vy + b * wz, vx - vy + b * wz, vx + vy - b * wz]) / p.r
    np.testing.assert_allclose(wheel_setpoints(bare), want, rtol=1e-15)


def test_two_command_groups_must_agree():
    from mecanum_twin.logs.commands import COMMAND_ATOL_RAD_S, check_commands, twist_setpoints
    from mecanum_twin.model.params import Params

    rng = np.random.default_rng(3)
    twist = rng.normal(0, 0.3, (20, 3))
    w_cmd = twist_setpoints(Params(), twist)
    check_commands("ok.csv", Log(np.arange(20) * 0.01, w_cmd=w_cmd * (1 + 0.04), twist_cmd=twist))
    off = w_cmd.copy()
    off[7, 2] += 2 * COMMAND_ATOL_RAD_S + 0.05 * abs(off[7, 2]) * 1.01
    with pytest.raises(LogError) as err:
        check_commands("bad.csv", Log(np.arange(20) * 0.01, w_cmd=off, twist_cmd=twist))
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith("bad.csv: row 7") and "w_cmd3" in msg and "Params() defaults" in msg
    # the geometry is the log's: the same setpoints disagree with a twist of another robot's E
    with pytest.raises(LogError, match="from the log's params"):
        check_commands("geo.csv", Log(np.arange(20) * 0.01, w_cmd=w_cmd, twist_cmd=twist,
                                      metadata={"params": {"l_1": 0.3}}))
