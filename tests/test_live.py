"""The live twin's transport, sources, fake robot and session (mecanum_twin/live, docs/live.md), on localhost: Zenoh
peers on a free port each, multicast scouting off, so no network is needed. The robot's stream is a short
closed-loop run of the fake robot, published faster than real time."""
from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

zenoh = pytest.importorskip("zenoh")
pytest.importorskip("rosbags")

from mecanum_twin.cli.main import main  # noqa: E402
from mecanum_twin.io.logfile import read_log  # noqa: E402
from mecanum_twin.live import keys, transport  # noqa: E402
from mecanum_twin.live.decode import Decoder, attachment, source_time  # noqa: E402
from mecanum_twin.live.faults import Fault, FaultError, read_faults  # noqa: E402
from mecanum_twin.live.robot import EXAMPLE_MAP, Layout, Messages, faulted_log, publish, robot_log  # noqa: E402
from mecanum_twin.logs.bag import convert_bag, read_topic_map  # noqa: E402
from mecanum_twin.model.kinematics import wheel_speeds  # noqa: E402
from mecanum_twin.sim.scenario import load_scenario  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
ONSET = 6.0          # s: the fault's time, after the session's 5 s of calibration
SLIP = f"""[[fault]]
kind = "slip"
time = {ONSET}
wheel = 3
ratio = 0.1
"""


def free_endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    d = tmp_path_factory.mktemp("live")
    (d / "map.toml").write_text(EXAMPLE_MAP)
    (d / "slip.toml").write_text(SLIP)
    return d


@pytest.fixture(scope="module")
def logs(work):
    """The robot's logs: nominal and with the slip (circle_nominal, 7 s)."""
    over = ["duration=7"]
    return {"nominal": robot_log("circle_nominal", over)[0],
            "slip": robot_log("circle_nominal", over, work / "slip.toml")[0]}


def robot_thread(log, work, endpoint, *, scheme="bridge", rate=8.0, extra=None, stop=None):
    """The fake robot publishing ``log`` on ``endpoint`` from a thread; ``extra(session)`` publishes more first;
    ``stop`` (an Event) set ends it early."""
    session = transport.open_session(listen=endpoint)
    out = {}

    def go():
        try:
            if extra is not None:
                extra(session, out)
            out.update(publish(session, log, read_topic_map(work / "map.toml"), "map", scheme=scheme, rate=rate,
                               stop=None if stop is None else stop.is_set))
        finally:
            out["done"] = True
    th = threading.Thread(target=go, daemon=True)
    th.start()
    return th, session, out


def live(work, endpoint, out, *more):
    rc = main(["live", "--connect", endpoint, "--topics", str(work / "map.toml"), "--out", str(out),
               "--timeout", "1", "--wait", "20", *more])
    return rc, json.loads((out / "live.json").read_text())


# ------------------------------------------------------------------ pure pieces
def test_key_schemes_parse_both_ways():
    assert keys.key_of("/joint_states", "sensor_msgs/msg/JointState", "bridge") == "joint_states"
    k = keys.key_of("/robot1/joint_states", "sensor_msgs/msg/JointState", "rmw_zenoh", 3)
    assert k == "3/robot1/joint_states/sensor_msgs::msg::dds_::JointState_/TypeHashNotSupported"
    assert keys.parse_key(k) == ("rmw_zenoh", "/robot1/joint_states", "sensor_msgs/msg/JointState")
    assert keys.parse_key("robot1/joint_states") == ("bridge", "/robot1/joint_states", None)
    # a Jazzy hash instead of Humble's placeholder: the same topic and type
    assert keys.parse_key("0/cmd/std_msgs::msg::dds_::Float64MultiArray_/RIHS01_abc")[1:] == \
        ("/cmd", "std_msgs/msg/Float64MultiArray")


def test_the_docs_topic_map_is_the_example_map():
    text = (ROOT / "docs" / "live.md").read_text()
    block = text.split("```toml\n", 1)[1].split("```", 1)[0]
    assert block == EXAMPLE_MAP


def test_attachment_round_trip_and_refusal():
    assert source_time(attachment(7, 1_765_000_000_123_456_789)) == 1_765_000_000_123_456_789
    assert source_time(b"\x01\x02") is None and source_time(None) is None


def test_decoder_counts_what_it_cannot_use():
    d = Decoder({"/j": ("sensor_msgs/msg/JointState",)})
    raw = d.serialize(d.default("sensor_msgs/msg/JointState"), "sensor_msgs/msg/JointState")
    assert d.decode("/j", None, raw)[0] == "sensor_msgs/msg/JointState"
    assert d.decode("/j", "std_msgs/msg/String", raw) is None
    assert d.decode("/j", None, b"\x00\x01\x00") is None
    assert d.counts[("/j", "wrong_type")] == 1 and d.counts[("/j", "malformed")] == 1 and d.received["/j"] == 3


def test_a_full_queue_counts_what_it_drops_and_the_session_says_so(work, capsys):
    from mecanum_twin.live.session import Options, Session
    from mecanum_twin.live.source import Feed, Sample, Store

    feed = Feed(size=2)
    for k in range(5):
        feed.offer(Sample("/wheel_voltages", "std_msgs/msg/Float64MultiArray", k, None, k, 0))
    assert feed.lost == 3 and len(feed.drain()) == 2
    tmap = read_topic_map(work / "map.toml")
    s = Session(tmap, "map", None, feed, Store(["/wheel_voltages"]), Options(publish=False), name="x")
    s.check_end(time.monotonic())
    assert "3 sample(s) lost" in capsys.readouterr().err and s.ended is None


@pytest.mark.parametrize("text, needle", [
    ('[[fault]]\nkind = "melt"\ntime = 1.0\n', "fault[0].kind: unknown value 'melt'"),
    ('[[fault]]\nkind = "k_a"\ntime = 1.0\nwheel = 5\nfactor = 0.7\n', "fault[0].wheel"),
    ('[[fault]]\nkind = "k_a"\ntime = 1.0\nwheel = 2\n', "fault[0].factor: missing"),
    ('[[fault]]\nkind = "payload"\ntime = 99.0\nmass = 20.0\n', "fault[0].time"),
    ('[faults]\n', "faults: unknown key"),
    ('[[fault]]\nkind = "grip"\ntime = 1.0\nwheel = 1\nmu = 0.05\n', "fault[0].kind: grip needs the twin plant"),
])
def test_bad_faults_files_are_one_line(tmp_path, text, needle):
    p = tmp_path / "f.toml"
    p.write_text(text)
    with pytest.raises(FaultError) as exc:
        read_faults(p, 10.0, "ideal")
    assert needle in str(exc.value) and "\n" not in str(exc.value)


def test_a_grip_fault_slips_its_wheel_on_the_twin_from_its_time():
    """A wheel's rollers at floor friction 0.05 from 0.3 s: the run is the nominal one before (bit for bit) and
    leaves it after; the slipping wheel's speed leaves eq. (4) of the chassis' velocity (the pose's derivative)
    more than the others'."""
    sc = load_scenario("circle_nominal", ["plant=mujoco", "duration=0.8", "sensing.noise_std=[0, 0, 0]",
                                          "sensing.wheel_speed_noise_std=0"])
    nominal = faulted_log(sc, [])
    slip = faulted_log(sc, [Fault("grip", 0.3, 1, 0.05)])
    before, after = nominal.t < 0.3 - 1e-9, nominal.t > 0.5
    assert np.array_equal(nominal.w[before], slip.w[before]) and np.array_equal(nominal.pose[before],
                                                                                 slip.pose[before])

    def slip_of(log):
        return log.w - wheel_speeds(sc.plant_params, log.pose[:, 2], np.gradient(log.pose, log.t, axis=0))
    change = np.sqrt(np.mean((slip_of(slip)[after] - slip_of(nominal)[after]) ** 2, 0))
    assert change[0] > 2 * change[1:].max()


def test_without_zenoh_the_command_says_what_to_install(tmp_path, capsys):
    code = ("import sys; sys.modules['zenoh'] = None; from mecanum_twin.cli.main import main; "
            "sys.exit(main(['live', '--connect', 'tcp/127.0.0.1:7447', '--topics', 'm.toml', '--out', 'o']))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path,
                       env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert p.returncode == 2 and p.stderr.strip().count("\n") == 0
    assert "pip install 'mecanum-twin[live]'" in p.stderr


# ------------------------------------------------------------------ over Zenoh
@pytest.mark.parametrize("scheme", ["bridge", "rmw_zenoh"])
def test_fake_robot_to_live_detects_a_slipping_wheel(work, logs, scheme, tmp_path, capsys):
    """End to end: the fault is detected within 0.5 s of its onset, on the wheel that slips, where the nominal
    stream has no detection; every sample arrives, in the scheme it was sent in."""
    found = {}
    for name in ("nominal", "slip"):
        ep = free_endpoint()
        th, zs, sent = robot_thread(logs[name], work, ep, scheme=scheme)
        rc, doc = live(work, ep, tmp_path / name, "--rrd", str(tmp_path / f"{name}.rrd"))   # the view too
        th.join(10)
        zs.close()
        assert rc == 0 and doc["ended"] == "robot stopped publishing"
        assert doc["samples"]["decoded"] == sent["samples"] and doc["samples"]["lost"] == 0
        assert doc["key_schemes"] == {t: [scheme] for t in ("/wheel_voltages", "/joint_states", "/mocap/pose")}
        found[name] = [d for d in doc["detections"] if ONSET <= d["t"] <= ONSET + 0.5]
        assert doc["prediction"]["forecasts"] >= 6
    assert not found["nominal"]
    assert found["slip"] and "w3" in found["slip"][0]["signals"]
    log = read_log(tmp_path / "slip" / "session.csv")
    assert len(log.t) == len(logs["slip"].t)
    assert np.allclose(log.U, logs["slip"].U, rtol=0, atol=1e-12)
    # the rows taken as they arrived are the session log's rows: fed to a session at once, the same detections
    from mecanum_twin.live.session import Options, Session

    offline = Session(read_topic_map(work / "map.toml"), "map", None, None, None, Options(publish=False), name="x")
    t_ns = np.rint(log.t * 1e9).astype(np.int64)       # the stream's time is from its first row
    for k in range(len(log.t)):
        offline.row(int(t_ns[k]), log.U[k], log.pose[k], log.w[k], log.phi[k])
    got = json.loads((tmp_path / "slip" / "live.json").read_text())["detections"]
    assert [(d.t, d.signals) for d in offline.detections] == [(d["t"], tuple(d["signals"])) for d in got]


def test_wrong_type_and_malformed_payloads_are_counted_not_fatal(work, logs, tmp_path):
    def junk(session, out):
        wrong = session.declare_publisher(keys.key_of("/joint_states", "std_msgs/msg/String", "rmw_zenoh"))
        bad = session.declare_publisher("wheel_voltages")
        deadline = time.monotonic() + 10
        while not (wrong.matching_status.matching and bad.matching_status.matching) and time.monotonic() < deadline:
            time.sleep(0.01)
        for _ in range(3):
            wrong.put(b"\x00\x01\x00\x00\x04\x00\x00\x00abc\x00")
            bad.put(b"\xff\x00")
        time.sleep(0.2)
    ep = free_endpoint()
    th, zs, sent = robot_thread(logs["nominal"], work, ep, scheme="rmw_zenoh", rate=8.0, extra=junk)
    rc, doc = live(work, ep, tmp_path / "s")
    th.join(10)
    zs.close()
    per = doc["samples"]["per_topic"]
    assert rc == 0 and per["/joint_states"]["wrong_type"] == 3 and per["/wheel_voltages"]["malformed"] == 3, doc
    assert doc["samples"]["decoded"] == sent["samples"], (doc["samples"], sent)
    assert (tmp_path / "s" / "session.csv").exists()


def test_a_robot_that_stops_publishing_ends_the_session_with_its_files(work, logs, tmp_path, capsys):
    ep = free_endpoint()
    short = logs["nominal"]
    th, zs, sent = robot_thread(short, work, ep, rate=8.0)
    t0 = time.monotonic()
    rc, doc = live(work, ep, tmp_path / "s", "--rrd", str(tmp_path / "s" / "live.rrd"))
    th.join(10)
    zs.close()
    err = capsys.readouterr().err
    assert rc == 0 and doc["ended"] == "robot stopped publishing" and doc["complete"]
    assert [line for line in err.splitlines() if "stopped publishing" in line] and time.monotonic() - t0 < 30
    assert len(read_log(tmp_path / "s" / "session.csv").t) == len(short.t)
    assert (tmp_path / "s" / "live.rrd").stat().st_size > 10_000       # the view, written whole


def _cli(*args):
    return subprocess.Popen([sys.executable, "-m", "mecanum_twin.cli.main", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env={**os.environ, "PYTHONPATH": str(ROOT)})


def test_ctrl_c_ends_the_session_with_everything_written(work, tmp_path):
    """``live fake-robot`` and ``live`` as the user runs them, each in its own process; Ctrl-C ends both."""
    ep, out = free_endpoint(), tmp_path / "s"
    (tmp_path / "k_a.toml").write_text('[[fault]]\nkind = "k_a"\ntime = 2.0\nwheel = 2\nfactor = 0.7\n')
    robot = _cli("live", "fake-robot", "--scenario", "circle_nominal", "--set", "duration=6", "--topics",
                 str(work / "map.toml"), "--faults", str(tmp_path / "k_a.toml"), "--listen", ep, "--keys", "rmw_zenoh")
    p = _cli("live", "--connect", ep, "--topics", str(work / "map.toml"), "--out", str(out), "--wait", "60")
    try:
        assert "receiving" in p.stdout.readline()       # subscribed
        assert "publishing" in robot.stdout.readline()  # its run is done
        assert "streaming" in robot.stdout.readline()   # it sees the session's subscribers
        time.sleep(1.5)
        p.send_signal(signal.SIGINT)
        robot.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=60)
        _, robot_err = robot.communicate(timeout=60)
    finally:
        for q in (p, robot):
            if q.poll() is None:
                q.kill()
    doc = json.loads((out / "live.json").read_text())
    assert p.returncode == 130, err
    assert robot.returncode == 130 and "interrupted" in robot_err
    assert doc["ended"] == "interrupted" and not doc["complete"] and doc["samples"]["decoded"] > 0
    assert doc["key_schemes"]["/joint_states"] == ["rmw_zenoh"]
    assert len(read_log(out / "session.csv").t) > 100


def test_the_prediction_is_published_back_as_a_path(work, logs, tmp_path):
    paths = []

    def listen(session, out):
        dec = Decoder({"/twin/predicted_path": ("nav_msgs/msg/Path",)})
        out["sub"] = session.declare_subscriber(
            "twin/predicted_path", lambda s: paths.append(dec.decode("/twin/predicted_path", None,
                                                                       s.payload.to_bytes())))
    ep = free_endpoint()
    th, zs, sent = robot_thread(logs["nominal"], work, ep, rate=8.0, extra=listen)
    rc, doc = live(work, ep, tmp_path / "s")
    th.join(10)
    zs.close()
    assert rc == 0 and len(paths) == doc["prediction"]["forecasts"] >= 6
    msgtype, path = paths[0]
    assert msgtype == "nav_msgs/msg/Path" and len(path.poses) == 101 and path.header.frame_id == "odom"


def test_nothing_but_the_transport_imports_zenoh():
    import ast

    pkg = ROOT / "mecanum_twin"
    importers = sorted(str(f.relative_to(pkg)) for f in pkg.rglob("*.py")
                       if any(isinstance(n, (ast.Import, ast.ImportFrom)) and
                              any(a.name.split(".")[0] == "zenoh" for a in n.names) |
                              (isinstance(n, ast.ImportFrom) and (n.module or "").split(".")[0] == "zenoh")
                              for n in ast.walk(ast.parse(f.read_text()))))
    assert importers == ["live/transport.py"]


# ------------------------------------------------------------------ a bag through the real-time source
def test_a_bag_through_the_real_time_source_gives_log_converts_log(work, logs, tmp_path):
    from rosbags.rosbag2 import Writer

    log = logs["nominal"]
    tmap = read_topic_map(work / "map.toml")
    layout = Layout.of(tmap, "map")
    d = Decoder(layout.types())
    msgs = Messages(log, layout, d, float(log.t[1] - log.t[0]))
    t0 = 1_765_000_000_000_000_000
    bag = tmp_path / "bag"
    n = 2000                        # 2 s of the stream
    with Writer(bag, version=9) as w:
        conns = {topic: w.add_connection(topic, types[0], typestore=d.typestore)
                 for topic, types in layout.types().items()}
        for k in range(n):
            ns = t0 + k * 1_000_000
            for topic, _, raw in msgs.due(k, ns):
                w.write(conns[topic], ns, raw)
    convert_bag(bag, work / "map.toml", tmp_path / "convert.csv")
    rc = main(["live", "--bag", str(bag), "--topics", str(work / "map.toml"), "--out", str(tmp_path / "s"),
               "--rate", "4"])
    doc = json.loads((tmp_path / "s" / "live.json").read_text())
    assert rc == 0 and doc["ended"] == "source ended" and doc["samples"]["lost"] == 0
    assert (tmp_path / "s" / "session.csv").read_text() == (tmp_path / "convert.csv").read_text()
