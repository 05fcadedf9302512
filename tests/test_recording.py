"""Rerun recordings: read the files back and check them against the runs' own arrays."""
from __future__ import annotations

import socket
import subprocess
import time
import uuid
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from rerun.chunk import RrdReader

from mecanum_twin import recording
from mecanum_twin import simulate
from mecanum_twin.sim.metrics import position_error
from mecanum_twin.sim.scenario import build_scenario


@pytest.fixture(autouse=True)
def _isolated_home(tmp_path, monkeypatch):
    """Nothing a test starts (rerun included) may write into the user's config, data or cache dirs."""
    home = tmp_path / "home"
    for var, sub in (("HOME", ""), ("XDG_CONFIG_HOME", ".config"), ("XDG_DATA_HOME", ".local/share"),
                     ("XDG_CACHE_HOME", ".cache")):
        monkeypatch.setenv(var, str(home / sub))


@pytest.fixture(scope="module")
def runs():
    """Short ideal runs: RSTSM-HGO with a supply limit, and PID."""
    rstsm = simulate(build_scenario({"duration": 2.0, "supply": {"U_max": 150.0}}, "rstsm.toml"))
    pid = simulate(build_scenario({"duration": 1.5, "method": "pid"}, "pid.toml"))
    return rstsm, pid


def read(path) -> dict[str, dict]:
    """entity path -> {"static": {column: last value}, column: (N, ...) array sorted by sim_time}."""
    out: dict[str, dict] = {}
    temporal: dict[str, dict[str, list]] = {}
    for chunk in RrdReader(path).store().stream():
        rb = chunk.to_record_batch()
        ent = out.setdefault(chunk.entity_path, {"static": {}})
        cols = [c for c in rb.column_names if not c.startswith("rerun.controls")]
        if chunk.is_static:
            for c in cols:
                ent["static"][c] = rb.column(c).to_pylist()[-1]
        else:
            acc = temporal.setdefault(chunk.entity_path, {})
            for c in cols:
                col = rb.column(c)
                v = col.cast(pa.int64()).to_numpy() if c == "sim_time" else np.array(col.to_pylist(), dtype=float)
                acc.setdefault(c, []).append(v)
    for e, acc in temporal.items():
        t = np.concatenate(acc.pop("sim_time"))
        order = np.argsort(t, kind="stable")
        out[e]["t"] = t[order] * 1e-9
        for c, parts in acc.items():
            v = np.concatenate(parts)
            out[e][c] = v.reshape(len(v), -1)[order]
    return out


def blueprint_views(path) -> dict[str, list[str]]:
    """The saved layout: view name -> its contents queries."""
    reader = RrdReader(path)
    names, queries = {}, {}
    for chunk in reader.stream(store=reader.blueprints()[0]):
        rb = chunk.to_record_batch()
        if "ViewBlueprint:display_name" in rb.column_names:
            names[chunk.entity_path] = rb.column("ViewBlueprint:display_name").to_pylist()[-1][0]
        if "ViewContents:query" in rb.column_names:
            queries[chunk.entity_path.removesuffix("/ViewContents")] = rb.column("ViewContents:query").to_pylist()[-1]
    return {names[v]: queries[v] for v in names}


def blueprint_store(path) -> dict[str, dict]:
    """The saved layout as stored: blueprint entity path -> {component: last value}."""
    reader = RrdReader(path)
    out: dict[str, dict] = {}
    for chunk in reader.stream(store=reader.blueprints()[0]):
        rb = chunk.to_record_batch()
        ent = out.setdefault(chunk.entity_path, {})
        for c in rb.column_names:
            if ":" in c:
                ent[c] = rb.column(c).to_pylist()[-1]
    return out


def test_single_run_holds_the_runs_arrays(runs, tmp_path):
    res = runs[0]
    path = tmp_path / "run.rrd"
    recording.write_recording([res], str(path))
    assert sorted(p.name for p in tmp_path.glob("*.rrd")) == ["run.rrd"] and not list(tmp_path.glob(".*.part"))
    rr_file = RrdReader(path)
    assert [s.application_id for s in rr_file.recordings()] == ["mecanum-twin"]
    assert rr_file.blueprints(), "the default layout is saved in the file"
    d = read(path)
    root = "/runs/rstsm-hgo-ideal"
    n = len(res.t)

    err = d[f"{root}/plots/error"]
    np.testing.assert_allclose(err["t"], res.t, rtol=0, atol=1.5e-9)   # rerun stores whole nanoseconds
    np.testing.assert_array_equal(err["Scalars:scalars"][:, 0], res.q_ref[:, 0] - res.q[:, 0])
    np.testing.assert_array_equal(err["Scalars:scalars"][:, :2], (res.q_ref - res.q)[:, :2])
    for ent, want in (("tau", res.tau), ("voltage", res.U), ("wheel_speed", res.wheel_speed),
                      ("s", res.internals["s"]), ("c_hat", res.internals["c_hat"]),
                      ("observer_velocity", res.q_v - res.q_v_hat)):
        got = d[f"{root}/plots/{ent}"]["Scalars:scalars"]
        assert got.shape == (n, want.shape[1]), ent
        np.testing.assert_array_equal(got, want, err_msg=ent)
    np.testing.assert_allclose(d[f"{root}/plots/observer_position"]["Scalars:scalars"][:, :2],
                               (res.q - res.q_hat)[:, :2], rtol=0, atol=0)
    np.testing.assert_array_equal(d[f"{root}/plots/position_error"]["Scalars:scalars"][:, 0],
                                  position_error(res.error))     # the headline: metrics' one definition
    assert f"{root}/plots/slip" not in d                  # the ideal plant has no contacts

    # supply limit: two flat series spanning the run
    lim = d[f"{root}/plots/voltage_limit"]
    np.testing.assert_array_equal(lim["Scalars:scalars"], [[150.0, -150.0]] * 2)
    np.testing.assert_allclose(lim["t"], [0.0, res.t[-1]])

    # 3-D: the chassis follows q (yaw theta - pi/2, eq. 1), decimated to <= 100 Hz, with the last row
    robot = d[f"{root}/scene/robot"]
    k = np.round(robot["t"] / (res.t[1] - res.t[0])).astype(int)
    assert k[0] == 0 and k[-1] == n - 1 and 0 < np.diff(k).max() <= 10
    np.testing.assert_allclose(robot["Transform3D:translation"][:, :2], res.q[k, :2], atol=1e-6)
    qz, qw = robot["Transform3D:quaternion"][:, 2], robot["Transform3D:quaternion"][:, 3]
    yaw = 2 * np.arctan2(qz, qw)
    np.testing.assert_allclose(np.cos(yaw - (res.q[k, 2] - np.pi / 2)), 1.0, atol=1e-6)
    est = d[f"{root}/scene/estimate"]
    np.testing.assert_allclose(est["Transform3D:translation"][:, :2], res.q_hat[k, :2], atol=1e-6)
    arrow = d[f"{root}/scene/cmd_velocity"]
    np.testing.assert_allclose(arrow["Arrows3D:vectors"][:, :2], res.q_v_ref[k, :2] * recording.ARROW_SECONDS, atol=1e-6)
    ref = np.array(d[f"{root}/scene/reference"]["static"]["LineStrips3D:strips"][0])
    np.testing.assert_allclose(ref[:, :2], res.q_ref[:, :2], atol=1e-6)
    trail = d[f"{root}/scene/trail"]["LineStrips3D:strips"].reshape(-1, 2, 3)
    np.testing.assert_allclose(trail[1:, 0], trail[:-1, 1])   # segments join up into one path
    np.testing.assert_allclose(trail[:, 1, :2], res.q[k, :2], atol=1e-6)

    # wheels spin by the integral of their speed
    for i in range(4):
        quat = d[f"{root}/scene/robot/wheel_{i + 1}"]["Transform3D:quaternion"]
        angle = 2 * np.arctan2(quat[-1, 1], quat[-1, 3])
        want = np.trapezoid(res.wheel_speed[:, i], res.t)
        assert abs(np.angle(np.exp(1j * (angle - want)))) < 1e-5, i
        assert d[f"{root}/scene/robot/wheel_{i + 1}/rollers"]["static"]["Ellipsoids3D:centers"]

    info = d[f"{root}/info"]["static"]["TextDocument:text"][0]
    assert "rstsm-hgo on the ideal plant" in info and "rms_error" in info and "| k_1 |" in info
    assert "cmd_velocity" in d["/about"]["static"]["TextDocument:text"][0]


def test_compare_recording_keeps_runs_apart(runs, tmp_path):
    rstsm, pid = runs
    path = tmp_path / "cmp.rrd"
    recording.write_recording([rstsm, pid], str(path), labels=["RSTSM-HGO", "pid+hgo"])
    d = read(path)
    for root, res in (("/runs/RSTSM-HGO", rstsm), ("/runs/pid_hgo", pid)):
        volt = d[f"{root}/plots/voltage"]
        assert len(volt["t"]) == len(res.t)
        np.testing.assert_array_equal(volt["Scalars:scalars"], res.U)
        assert f"{root}/scene/robot/wheel_4" in d
    assert "/runs/pid_hgo/plots/c_hat" not in d           # PID has no adaptive gain
    assert "/runs/pid_hgo/plots/voltage_limit" not in d   # ... and no supply limit
    views = blueprint_views(path)
    assert views["3D"] == ["/runs/RSTSM-HGO/scene/**", "/runs/pid_hgo/scene/**"]
    for w in "1234":
        assert views[f"U_{w} [V]"] == ["/runs/RSTSM-HGO/plots/voltage", "/runs/pid_hgo/plots/voltage",
                                       "/runs/RSTSM-HGO/plots/voltage_limit", "/runs/pid_hgo/plots/voltage_limit"]
    assert views["ĉ_x"] == ["/runs/RSTSM-HGO/plots/c_hat"]
    assert "slip_1 [m/s]" not in views                   # no twin among the runs
    names = d["/runs/pid_hgo/plots/error"]["static"]["SeriesLines:names"]
    assert names[0] == "e_x pid+hgo"                     # several runs: a hovered line names its run
    assert d["/runs/pid_hgo/plots/position_error"]["static"]["SeriesLines:names"] == ["pid+hgo"]   # the legend
    colors = {r: d[f"/runs/{r}/plots/tau"]["static"]["SeriesLines:colors"] for r in ("RSTSM-HGO", "pid_hgo")}
    assert len(set(colors["pid_hgo"])) == 1 and colors["pid_hgo"] != colors["RSTSM-HGO"]   # one colour per run


def test_default_labels_are_unique(runs, tmp_path):
    path = tmp_path / "twice.rrd"
    recording.write_recording([runs[1], runs[1]], str(path))
    d = read(path)
    assert "/runs/pid-ideal/plots/tau" in d and "/runs/pid-ideal-2/plots/tau" in d


def test_twin_recording_has_slip(tmp_path):
    pytest.importorskip("mecanum_twin.plants.mujoco.plant")
    res = simulate(build_scenario({"duration": 0.5, "plant": "mujoco"}, "twin.toml"))
    path = tmp_path / "twin.rrd"
    recording.write_recording([res], str(path))
    slip = read(path)["/runs/rstsm-hgo-mujoco/plots/slip"]["Scalars:scalars"]
    np.testing.assert_array_equal(slip, res.slip)
    assert blueprint_views(path)["slip_3 [m/s]"] == ["/runs/rstsm-hgo-mujoco/plots/slip"]


def test_failed_write_leaves_no_file(runs, tmp_path, monkeypatch):
    path = tmp_path / "run.rrd"

    def boom(self, *a, **k):
        raise RuntimeError("disk on fire")

    monkeypatch.setattr(recording.RunLogger, "finish", boom)   # after all rows went out
    with pytest.raises(RuntimeError, match="disk on fire"):
        recording.write_recording([runs[0]], str(path))
    assert not path.exists() and not list(tmp_path.glob(".*.part"))

    path.write_bytes(b"an earlier recording")                  # ... and a failed rewrite keeps the old file
    with pytest.raises(RuntimeError):
        recording.write_recording([runs[0]], str(path))
    assert path.read_bytes() == b"an earlier recording"


def test_missing_directory_is_an_oserror(runs, tmp_path):
    with pytest.raises(OSError):
        recording.write_recording([runs[0]], str(tmp_path / "nope" / "run.rrd"))


def test_live_recorder_matches_the_offline_recording(runs, tmp_path, monkeypatch):
    monkeypatch.setattr(recording.live, "LIVE_SEND_INTERVAL_S", 0.0)   # one send per loop chunk
    sc = build_scenario({"duration": 2.0, "supply": {"U_max": 150.0}}, "rstsm.toml")
    live = tmp_path / "live.rrd"
    rec = recording.LiveRecorder("rstsm-hgo-ideal", path=str(live))
    res = simulate(sc, monitors=[rec])
    assert not live.exists()                  # written under a temporary name until finished
    rec.finish(res)
    offline = tmp_path / "offline.rrd"
    recording.write_recording([res], str(offline))
    a, b = read(live), read(offline)
    root = "/runs/rstsm-hgo-ideal"
    np.testing.assert_array_equal(a[f"{root}/plots/error"]["Scalars:scalars"], b[f"{root}/plots/error"]["Scalars:scalars"])
    # chunk boundaries add scene rows; where both have a row, spin angle and trail agree
    for ent, col in (("scene/robot/wheel_2", "Transform3D:quaternion"), ("scene/trail", "LineStrips3D:strips")):
        ta, tb = a[f"{root}/{ent}"]["t"], b[f"{root}/{ent}"]["t"]
        common, ia, ib = np.intersect1d(ta, tb, return_indices=True)
        assert len(common) == len(tb)
        va, vb = a[f"{root}/{ent}"][col][ia], b[f"{root}/{ent}"][col][ib]
        if ent == "scene/trail":       # a live segment may start at a chunk's last row: compare the end points
            va, vb = va[:, 3:], vb[:, 3:]
        np.testing.assert_allclose(va, vb, atol=1e-5, err_msg=ent)
    trail = a[f"{root}/scene/trail"]["LineStrips3D:strips"].reshape(-1, 2, 3)
    np.testing.assert_allclose(trail[1:, 0], trail[:-1, 1])   # continues across chunks
    assert "rms_error" in a[f"{root}/info"]["static"]["TextDocument:text"][0]
    assert f"{root}/plots/voltage_limit" in a
    # the recorder learnt of the supply limit only at the end; the layout, sent at the start, shows it
    assert len(RrdReader(live).blueprints()) == 1
    assert blueprint_views(live)["U_2 [V]"] == [f"{root}/plots/voltage", f"{root}/plots/voltage_limit"]
    assert not list(tmp_path.glob(".*.part"))


def test_live_recorder_discards_an_interrupted_run(tmp_path):
    path = tmp_path / "live.rrd"
    sc = build_scenario({"duration": 0.5}, "t.toml")

    class Stop(Exception):
        pass

    def stop(k, n):
        if k == 300:
            raise Stop

    with pytest.raises(Stop), recording.LiveRecorder("x", path=str(path)) as rec:
        simulate(sc, monitors=[rec], progress=stop)
    assert not path.exists() and not list(tmp_path.glob(".*.part"))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_connect_streams_to_a_running_viewer(runs, tmp_path):
    """--connect: a headless ``rerun --save`` server stands in for a viewer on another machine."""
    import rerun_cli

    port, got = _free_port(), tmp_path / "received.rrd"
    server = subprocess.Popen([str(Path(rerun_cli.__file__).parent / "rerun"), "--port", str(port), "--save", str(got)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 20
        while True:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=0.5).close()
                break
            except OSError:
                assert time.monotonic() < deadline, "rerun server did not start"
                time.sleep(0.1)
        recording.write_recording([runs[1]], None, connect=f"127.0.0.1:{port}")
        rows = 0
        while rows < len(runs[1].t) and time.monotonic() < deadline:
            time.sleep(0.2)
            if got.is_file() and got.stat().st_size:
                with pytest.warns(Warning):          # a live --save file has no footer yet
                    reader = RrdReader(got)
                rows = sum(c.num_rows for c in reader.stream()
                           if c.entity_path == "/runs/pid-ideal/plots/tau" and not c.is_static)
        assert rows == len(runs[1].t)
    finally:
        server.terminate()
        server.wait(timeout=10)


def test_headless_spawn_does_not_open_a_viewer(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(recording.sinks.sys, "platform", "linux")

    def no_spawn(*a, **k):
        raise AssertionError("tried to spawn a viewer without a display")

    monkeypatch.setattr(recording.sinks.rr, "spawn", no_spawn)
    res = simulate(build_scenario({"duration": 0.3}, "t.toml"))
    recording.write_recording([res], str(tmp_path / "a.rrd"), spawn=True)
    assert (tmp_path / "a.rrd").is_file()
    assert "no display" in capsys.readouterr().err


def test_view_without_display_or_file(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(recording.sinks.sys, "platform", "linux")
    monkeypatch.setattr(recording.sinks.subprocess, "call", lambda *a, **k: pytest.fail("started a viewer"))
    f = tmp_path / "a.rrd"
    f.write_bytes(b"")
    assert recording.view(str(f)) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "rerun a.rrd" in err[0] and "--web-viewer" in err[0]
    assert recording.view(str(tmp_path / "missing.rrd")) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_geometry_follows_params():
    from mecanum_twin.model.params import Params

    p = Params().replace(l_1=0.3, r=0.06)
    g = recording.robot_geometry(p)
    assert g.base_height == pytest.approx(0.06)
    pos = np.array([w.position for w in g.wheels])
    np.testing.assert_allclose(pos, [[0.3, 0.35, 0], [0.3, -0.35, 0], [-0.3, -0.35, 0], [-0.3, 0.35, 0]])
    assert all(len(w.roller_centers) > 0 for w in g.wheels)
    # rollers lie on the wheel's rim: their centres at a common distance from the axle
    d = np.hypot(g.wheels[0].roller_centers[:, 0], g.wheels[0].roller_centers[:, 2])
    assert np.ptp(d) < 1e-9 and 0.5 * 0.06 < d[0] < 0.06


def test_compare_of_four_runs_is_laid_out_to_be_read(runs, tmp_path):
    """The layout a 4-run compare opens with (docs/img/compare4.png): the position error of every run top left
    with the one legend, in a corner above the data; elsewhere one panel per component, short titles, no legend."""
    from mecanum_twin.sim.metrics import LAST_WINDOW_S
    from mecanum_twin.recording import layout

    rstsm, pid = runs
    labels = ["rstsm-hgo-ideal", "pid-ideal", "rstsm-hgo-mujoco", "pid-mujoco"]
    path = tmp_path / "four.rrd"
    recording.write_recording([rstsm, pid, rstsm, pid], str(path), labels=labels)
    bp, data = blueprint_store(path), read(path)

    def node(ref: str) -> dict:
        return bp["/" + ref]

    def title(ref: str) -> str:
        return node(ref)["ViewBlueprint:display_name"][0]

    root = node("container/" + str(uuid.UUID(bytes=bytes(bp["/viewport"]["ViewportBlueprint:root_container"][0]))))
    HORIZONTAL, VERTICAL, TABS = 2, 3, 1
    assert root["ContainerBlueprint:container_kind"] == [HORIZONTAL]
    left, right = (node(c) for c in root["ContainerBlueprint:contents"])
    assert left["ContainerBlueprint:container_kind"] == [VERTICAL]
    headline = left["ContainerBlueprint:contents"][0]                      # top left: where the eye lands
    assert title(headline) == layout.HEADLINE_TITLE
    assert bp[f"/{headline}/ViewContents"]["ViewContents:query"] == [f"/runs/{lab}/plots/position_error"
                                                                     for lab in labels]
    legend = bp[f"/{headline}/PlotLegend"]
    assert legend["PlotLegend:visible"] == [True] and legend["PlotLegend:corner"] == [2]   # 2: RightTop
    window = bp[f"/{headline}/VisibleTimeRanges"]["VisibleTimeRanges:ranges"][0]["range"]
    assert window == {"start": -round(LAST_WINDOW_S * 1e9), "end": 0}            # the 10 s before the cursor
    lo, hi = bp[f"/{headline}/ScalarAxis"]["ScalarAxis:range"][0]
    peak = 0.0
    for lab in labels:                     # what the headline shows when the viewer opens (cursor at the end)
        e = data[f"/runs/{lab}/plots/position_error"]
        peak = max(peak, e["Scalars:scalars"][e["t"] >= e["t"][-1] - LAST_WINDOW_S].max())
    assert lo == 0.0 and 1.5 * peak <= hi <= 3 * peak     # the data below two thirds: the legend has the top

    # right: tabs, opened on the tracking error, one panel per component
    assert right["ContainerBlueprint:container_kind"] == [TABS]
    tabs = right["ContainerBlueprint:contents"]
    assert right["ContainerBlueprint:active_tab"] == [tabs[0]]
    assert node(tabs[0])["ContainerBlueprint:display_name"] == ["e"]
    e_views = node(tabs[0])["ContainerBlueprint:contents"]
    assert [title(v) for v in e_views] == ["e_x [m]", "e_y [m]", "e_θ [rad]"]
    for i, v in enumerate(e_views):        # every run's line of component i, the others hidden
        for lab in labels:
            over = [c for k, c in bp.items() if k.startswith(f"/{v}/ViewContents/overrides/runs/{lab}/plots/error/")
                    and "SeriesLines:visible_series" in c]
            assert [c["SeriesLines:visible_series"] for c in over] == [[j == i for j in range(3)]]

    series_views = [k[1:] for k, c in bp.items() if c.get("ViewBlueprint:class_identifier") == ["TimeSeries"]]
    assert len(series_views) > 20 and headline in series_views
    for v in series_views:
        if v != headline:
            assert bp[f"/{v}/PlotLegend"]["PlotLegend:visible"] == [False], title(v)
            assert len(title(v)) <= layout.TITLE_CHARS, title(v)
    assert len(layout.HEADLINE_TITLE) <= 2 * layout.TITLE_CHARS           # the headline is twice as wide


def test_view_gives_the_viewer_room_for_a_large_file(tmp_path, monkeypatch):
    """`rerun FILE` with its default 1 GiB server limit fails on a 40 s 4-run compare (60 MB on disk)."""
    monkeypatch.setenv("DISPLAY", ":99")
    monkeypatch.setattr(recording.sinks.sys, "platform", "linux")
    calls = []
    monkeypatch.setattr(recording.sinks.subprocess, "call", lambda cmd, **k: calls.append(cmd) or 0)
    f = tmp_path / "a.rrd"
    f.write_bytes(b"")
    assert recording.view(str(f)) == 0
    (cmd,) = calls
    assert cmd[1:3] == ["-m", "rerun"] and cmd[-1] == str(f)
    assert cmd[cmd.index("--server-memory-limit") + 1] == recording.sinks.VIEW_SERVER_MEMORY


def test_replay_recording_shows_the_errors_the_paths_and_no_legend(tmp_path):
    """``replay --rrd``: per signal the error predicted − logged of each plant (its own panel, beside the
    overlaid values), the logged and predicted paths whole in the 3-D view, no panel with a legend; opened on
    the wheel-speed errors."""
    from mecanum_twin.cli.main import main
    from mecanum_twin.logs.replay import log_params, predict
    from mecanum_twin.logs.run import run_to_log
    from mecanum_twin.recording.replay import write_replay_recording

    assert main(["run", "circle", "--quiet", "--set", "duration=1", "--out", str(tmp_path / "run")]) == 0
    log = run_to_log(tmp_path / "run")
    heavy = predict(log, "ideal", log_params(log).replace(payload_mass=5.0), segment_s=0.5)   # errors well above 0
    preds = {"ideal": predict(log, "ideal", segment_s=0.5), "heavy": heavy}
    path = tmp_path / "replay.rrd"
    write_replay_recording(path, log, preds, heavy.piece_of)
    data, bp = read(path), blueprint_store(path)
    for name, pred in preds.items():
        for signal, have, got in [(f"w{j + 1}", log.w[:, j], pred.w[0][:, j]) for j in range(4)] + \
                                 [(c, log.pose[:, j], pred.pose[0][:, j]) for j, c in enumerate(("x", "y", "theta"))]:
            e = data[f"/errors/{signal}/{name}"]
            np.testing.assert_allclose(e["t"], log.t, rtol=0, atol=1.5e-9)
            np.testing.assert_array_equal(np.ravel(e["Scalars:scalars"]), got - have)
            assert data[f"/plots/{signal}/{name}"]["Scalars:scalars"].size == len(log.t)
    assert np.abs(data["/errors/w1/heavy"]["Scalars:scalars"]).max() > 1e-3
    for name, pose in (("logged", log.pose), ("ideal", preds["ideal"].pose[0]), ("heavy", heavy.pose[0])):
        strips = np.array(data[f"/scene/{name}/path"]["static"]["LineStrips3D:strips"])   # the whole path, static
        assert strips.shape == (len(log.t) - len(heavy.pieces), 2, 3)       # not joined across a restart
        np.testing.assert_allclose(strips[0, :, :2], pose[:2, :2], rtol=1e-6)     # float32 points
        assert f"/scene/{name}/trail" in data
    views = {k[1:]: c for k, c in bp.items() if c.get("ViewBlueprint:class_identifier") == ["TimeSeries"]}
    titles = sorted(c["ViewBlueprint:display_name"][0] for c in views.values())
    assert titles == sorted([f"{d}{s} [{u}]" for d in ("", "Δ") for s, u in
                             [(f"ω_{j}", "rad/s") for j in range(1, 5)] + [("x", "m"), ("y", "m"), ("θ", "rad")]])
    for v in views:
        assert bp[f"/{v}/PlotLegend"]["PlotLegend:visible"] == [False]
    tabs = next(c for c in bp.values() if c.get("ContainerBlueprint:container_kind") == [1])        # 1: Tabs
    assert tabs["ContainerBlueprint:active_tab"] == tabs["ContainerBlueprint:contents"][:1]
    names = [bp["/" + c]["ContainerBlueprint:display_name"][0] for c in tabs["ContainerBlueprint:contents"]]
    assert names == ["Δω", "Δx,y,θ", "ω", "x,y,θ"]
