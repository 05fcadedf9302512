"""ROS 2 bags into the log format (mecanum_twin/logs/bag.py): small bags written with rosbags' own writer in
both storage formats, read back through a topic map and compared with the values written."""
from __future__ import annotations

import math

import numpy as np
import pytest

rosbags = pytest.importorskip("rosbags")
from rosbags.rosbag2 import StoragePlugin, Writer  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from mecanum_twin.logs import LogError, bag_to_log, convert_bag, read_log, write_log  # noqa: E402
from mecanum_twin.logs.bag import read_topic_map  # noqa: E402

TS = get_typestore(Stores.ROS2_HUMBLE)
T = TS.types
T0 = 1_765_000_000_000_000_000          # ns, a Unix time
STORAGES = [StoragePlugin.SQLITE3, StoragePlugin.MCAP]


def _stamp(ns):
    return T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)


def _header(ns, frame="odom"):
    return T["std_msgs/msg/Header"](stamp=_stamp(ns), frame_id=frame)


def _quat(yaw):
    return T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))


def _pose(x, y, yaw):
    return T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=x, y=y, z=0.0), orientation=_quat(yaw))


def float64(v):
    return T["std_msgs/msg/Float64"](data=float(v))


def multiarray(values):
    layout = T["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0)
    return T["std_msgs/msg/Float64MultiArray"](layout=layout, data=np.asarray(values, float))


def joint_state(ns, names, pos, vel):
    return T["sensor_msgs/msg/JointState"](header=_header(ns, ""), name=list(names), position=np.asarray(pos, float),
                                           velocity=np.asarray(vel, float), effort=np.array([], float))


def odometry(ns, x, y, yaw):
    cov = np.zeros(36)
    twist = T["geometry_msgs/msg/Twist"](linear=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                                         angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0))
    pose = T["geometry_msgs/msg/PoseWithCovariance"](pose=_pose(x, y, yaw), covariance=cov)
    return T["nav_msgs/msg/Odometry"](header=_header(ns), child_frame_id="base_link", pose=pose,
                                      twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=cov))


def pose_stamped(ns, x, y, yaw):
    return T["geometry_msgs/msg/PoseStamped"](header=_header(ns), pose=_pose(x, y, yaw))


def tf(ns, frames):
    """A TFMessage with one transform per (child, x, y, yaw)."""
    trs = [T["geometry_msgs/msg/TransformStamped"](
        header=_header(ns), child_frame_id=child,
        transform=T["geometry_msgs/msg/Transform"](translation=T["geometry_msgs/msg/Vector3"](x=x, y=y, z=0.0),
                                                   rotation=_quat(yaw))) for child, x, y, yaw in frames]
    return T["tf2_msgs/msg/TFMessage"](transforms=trs)


def write_bag(path, storage, messages):
    """``messages``: (topic, ns, msg) in any order; one connection per topic."""
    with Writer(path, version=9, storage_plugin=storage) as w:
        conns = {}
        for topic, ns, msg in sorted(messages, key=lambda m: m[1]):
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msg.__msgtype__, typestore=TS)
            w.write(conns[topic], ns, TS.serialize_cdr(msg, msg.__msgtype__))
    return path


def write_map(tmp_path, text, name="map.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


MAP_A = """
[metadata]
robot = "bag bot"
voltage_source = "commanded"

[voltage]
U1 = { topic = "/motors/voltage", field = "data", index = 0 }
U2 = { topic = "/motors/voltage", field = "data", index = 1, scale = -1.0 }
U3 = { topic = "/motors/voltage", field = "data", index = 2 }
U4 = { topic = "/motors/voltage", field = "data", index = 3 }

[current]
i1 = { topic = "/motors/current", field = "data", index = 3 }
i2 = { topic = "/motors/current", field = "data", index = 2 }
i3 = { topic = "/motors/current", field = "data", index = 1 }
i4 = { topic = "/motors/current", field = "data", index = 0 }

[joints]
topic = "/joint_states"
wheels = { fl = 1, fr = 2, rr = 3, rl = 4 }
signs = { fr = -1 }
stamp = "header"

[pose]
topic = "/odom"
"""


def _bag_a(path, storage):
    """Voltages at 100 Hz, joints at 50 Hz (3 ms later, header stamps), odometry at 20 Hz, yaw through pi."""
    msgs, volts, joints, poses = [], [], [], []
    for k in range(50):
        ns = T0 + k * 10_000_000
        u = [0.1 * k, 1.0 + k, -2.0, 3.0 * (k % 3)]
        volts.append((ns, u))
        msgs.append(("/motors/voltage", ns, multiarray(u)))
        msgs.append(("/motors/current", ns + 2_000_000, multiarray([k, 2 * k, 3 * k, 4 * k])))
    names = ["rl", "extra", "fr", "fl", "rr"]             # shuffled, one joint not mapped
    for k in range(25):
        ns = T0 + 3_000_000 + k * 20_000_000
        pos = [10 * k + j for j in range(5)]
        vel = [k - j for j in range(5)]
        joints.append((ns, pos, vel))
        msgs.append(("/joint_states", ns + 500_000, joint_state(ns, names, pos, vel)))   # bag time != stamp
    for k in range(10):
        ns = T0 + 1_000_000 + k * 50_000_000
        yaw = math.pi - 0.5 + 0.2 * k
        poses.append((ns, 0.1 * k, -0.2 * k, yaw))
        msgs.append(("/odom", ns, odometry(ns, 0.1 * k, -0.2 * k, yaw)))
    write_bag(path, storage, msgs)
    return volts, joints, poses


@pytest.mark.parametrize("storage", STORAGES, ids=lambda s: s.name.lower())
def test_bag_outputs_at_their_own_stamps(tmp_path, storage):
    volts, joints, poses = _bag_a(tmp_path / "bag", storage)
    log = bag_to_log(tmp_path / "bag", write_map(tmp_path, MAP_A))
    assert log.metadata["robot"] == "bag bot" and log.metadata["t_offset"] == T0 / 1e9
    assert log.metadata["pose_convention"] == "paper"
    currents = {ns + 2_000_000: [4 * k, 3 * k, 2 * k, k] for k, (ns, _) in enumerate(volts)}
    stamps = sorted({ns for ns, _ in volts} | {ns for ns, *_ in joints} | {ns for ns, *_ in poses} | set(currents))
    stamps = [s for s in stamps if s <= volts[-1][0]]
    np.testing.assert_array_equal(log.t, [(s - T0) / 1e9 for s in stamps])
    v_ns = np.array([ns for ns, _ in volts])
    for row, s in enumerate(stamps):           # each motor's voltage held from its last message
        u = volts[np.searchsorted(v_ns, s, side="right") - 1][1]
        np.testing.assert_array_equal(log.U[row], [u[0], -u[1], u[2], u[3]])
    # joints: wheel j is the joint named for it; fr negated; the header stamp is the row's time
    names = ["rl", "extra", "fr", "fl", "rr"]
    col = [names.index(n) for n in ("fl", "fr", "rr", "rl")]
    sign = np.array([1, -1, 1, 1])
    for ns, pos, vel in joints:
        if ns > volts[-1][0]:
            continue
        row = stamps.index(ns)
        np.testing.assert_array_equal(log.phi[row], sign * np.array(pos)[col])
        np.testing.assert_array_equal(log.w[row], sign * np.array(vel)[col])
    assert not log.w_derived
    for row, s in enumerate(stamps):
        np.testing.assert_array_equal(log.i[row], currents.get(s, [np.nan] * 4))
    assert np.isnan(log.w[stamps.index(volts[1][0])]).all()     # a voltage-only row has no wheel sample
    # pose: ROS yaw is the x axis's heading, so theta = yaw + pi/2, unwrapped through +pi
    got = np.array([log.pose[stamps.index(ns)] for ns, *_ in poses])
    np.testing.assert_allclose(got[:, :2], [[x, y] for _, x, y, _ in poses], rtol=0, atol=1e-15)
    np.testing.assert_allclose(got[:, 2], [yaw + math.pi / 2 for *_, yaw in poses], rtol=0, atol=1e-12)
    assert np.all(np.diff(got[:, 2]) > 0)
    write_log(tmp_path / "log.csv", log)      # what `log convert` writes reads back exactly
    back = read_log(tmp_path / "log.csv")
    for name in ("t", "U", "w", "phi", "pose", "i"):
        np.testing.assert_array_equal(getattr(back, name), getattr(log, name))
    assert back.metadata == log.metadata


MAP_B = """
[voltage]
U1 = { topic = "/duty1", field = "data", battery = { topic = "/battery", field = "data" } }
U2 = { topic = "/u2", field = "data" }
U3 = { topic = "/u3", field = "data" }
U4 = { topic = "/u4", field = "data" }

[joints]
topic = "/joint_states"
wheels = { a = 1, b = 2, c = 3, d = 4 }
read = ["position"]

[pose]
topic = "/tf"
child_frame = "base_link"
convention = "paper"

[resample]
outputs = "interpolate"
"""


@pytest.mark.parametrize("storage", STORAGES, ids=lambda s: s.name.lower())
def test_bag_pwm_times_battery_tf_and_interpolation(tmp_path, storage):
    msgs = []
    for k in range(20):             # four motors on their own topics, slightly staggered
        ns = T0 + k * 10_000_000
        msgs += [("/duty1", ns, float64(0.05 * k)), ("/u2", ns + 1_000, float64(k)),
                 ("/u3", ns + 2_000, float64(-k)), ("/u4", ns + 3_000, float64(2 * k))]
    msgs += [("/battery", T0 - 5_000_000, float64(12.0)), ("/battery", T0 + 95_000_000, float64(11.0))]
    for k in range(5):              # angles quadratic in time: speeds are derived from them
        ns = T0 + k * 40_000_000
        t = k * 0.04
        msgs.append(("/joint_states", ns, joint_state(ns, "abcd", [t * t, 2 * t, -t, 1.0], [])))
        msgs.append(("/tf", ns, tf(ns, [("wheel", 9.0, 9.0, 0.0), ("base_link", t, 2 * t, 0.5 * t)])))
    write_bag(tmp_path / "bag", storage, msgs)
    log = bag_to_log(tmp_path / "bag", write_map(tmp_path, MAP_B))
    base = sorted({T0 + k * 10_000_000 + d for k in range(20) for d in (0, 1_000, 2_000, 3_000)})
    base = [s for s in base if s >= T0 + 3_000]              # from when all four motors have a value
    np.testing.assert_array_equal(log.t, [(s - base[0]) / 1e9 for s in base])
    tb = np.array(base) - T0
    k1 = (tb // 10_000_000)                                  # the duty message each row holds
    battery = np.interp(tb[:].astype(float) - (tb % 10_000_000), [-5e6, 95e6], [12.0, 11.0])
    np.testing.assert_allclose(log.U[:, 0], 0.05 * k1 * battery, rtol=1e-15)
    held = [np.where(tb % 10_000_000 >= d, k1, k1 - 1) for d in (1_000, 2_000, 3_000)]   # each motor's last
    np.testing.assert_array_equal(log.U[:, 1:], np.column_stack([held[0], -held[1], 2 * held[2]]))
    # interpolated onto the voltage stamps, empty after the last joint/tf message (160 ms)
    t = tb / 1e9
    inside = tb <= 160_000_000
    np.testing.assert_allclose(log.pose[inside, 0], t[inside], rtol=0, atol=1e-15)
    np.testing.assert_allclose(log.pose[inside, 2], 0.5 * t[inside], rtol=0, atol=1e-15)
    assert np.isnan(log.pose[~inside]).all() and np.isnan(log.phi[~inside]).all()
    assert log.w_derived
    np.testing.assert_allclose(log.phi[inside, 1], 2 * t[inside], rtol=0, atol=1e-15)


def test_pose_stamped_topic(tmp_path):
    msgs = [("/u", T0 + k * 10_000_000, multiarray([1, 2, 3, 4])) for k in range(5)]
    msgs += [("/p", T0 + k * 10_000_000, pose_stamped(T0, 1.0, 2.0, 0.25)) for k in range(5)]
    write_bag(tmp_path / "bag", StoragePlugin.MCAP, msgs)
    volt = "".join(f'U{j} = {{ topic = "/u", field = "data", index = {j - 1} }}\n' for j in range(1, 5))
    log = bag_to_log(tmp_path / "bag", write_map(tmp_path, f'[voltage]\n{volt}[pose]\ntopic = "/p"\n'))
    np.testing.assert_allclose(log.pose, [[1.0, 2.0, 0.25 + math.pi / 2]] * 5, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(log.U, [[1, 2, 3, 4]] * 5)


VOLT = "".join(f'U{j} = {{ topic = "/u", field = "data", index = {j - 1} }}\n' for j in range(1, 5))


@pytest.fixture
def small_bag(tmp_path):
    msgs = [("/u", T0 + k * 10_000_000, multiarray([1, 2, 3, 4])) for k in range(5)]
    msgs += [("/js", T0 + k * 10_000_000, joint_state(T0, "abcd", [1, 2, 3, 4], [])) for k in range(5)]
    return write_bag(tmp_path / "bag", StoragePlugin.SQLITE3, msgs)


@pytest.mark.parametrize("text, where, needles", [
    (f"[voltage]\n{VOLT}[pose]\ntopic = \"/odom\"\n", "bag", ["topic '/odom'", "pose.topic", "not in the bag",
                                                              "topics: /js, /u"]),
    (f"[voltage]\n{VOLT.replace('/u', '/v', 1)}", "bag", ["topic '/v'", "voltage.U1", "not in the bag"]),
    (f"[voltage]\n{VOLT}[joint]\ntopic = \"/js\"\n", "map", ["joint: unknown key", "allowed: current, joints"]),
    (f"[voltage]\n{VOLT}volts = 3\n", "map", ["voltage.volts: unknown key", "allowed: U1, U2, U3, U4"]),
    (f"[voltage]\n{VOLT.replace('index = 0', 'index = 0, offset = 1')}", "map",
     ["voltage.U1.offset: unknown key", "allowed: battery, field, index, scale, topic"]),
    ("[voltage]\n" + VOLT.split("\n", 1)[1], "map", ["voltage.U1: missing", "required: U1, U2, U3, U4"]),
    ("[pose]\ntopic = \"/x\"\n", "map", ["no [voltage] table"]),
    ("[voltage]\n" + VOLT.replace('field = "data"', 'field = "dat"', 1), "map",
     ["voltage.U1.field", "no field 'dat'", "std_msgs/msg/Float64MultiArray", "fields: layout, data"]),
    (f"[voltage]\n{VOLT.replace('index = 3', 'index = 9')}", "map", ["voltage.U4.index: 9", "length 4"]),
    (f"[voltage]\n{VOLT}[pose]\ntopic = \"/js\"\n", "bag", ["/js is sensor_msgs/msg/JointState",
                                                           "allowed for pose: geometry_msgs/msg/PoseStamped"]),
    (f"[voltage]\n{VOLT}[joints]\ntopic = \"/js\"\nwheels = {{ a = 1, b = 2, c = 3 }}\n", "map",
     ["joints.wheels", "each wheel once"]),
    (f"[voltage]\n{VOLT}[joints]\ntopic = \"/js\"\nwheels = {{ a = 1, b = 2, c = 3, d = 4 }}\nread = [\"velocity\"]\n",
     "bag", ["joints: no velocity", "on /js"]),
    (f"[voltage]\n{VOLT}[metadata]\nrobut = \"x\"\n", "map", ["[metadata]", "unknown metadata key 'robut'"]),
    (f"[voltage]\n{VOLT}[resample]\noutputs = \"spline\"\n", "map",
     ["resample.outputs", "allowed: stamps, interpolate"]),
    (f"[voltage\n{VOLT}", "map", ["not valid TOML"]),
])
def test_bad_topic_maps_and_bags_are_one_line(tmp_path, small_bag, text, where, needles):
    m = write_map(tmp_path, text)
    with pytest.raises(LogError) as err:
        bag_to_log(small_bag, m)
    msg = str(err.value)
    assert "\n" not in msg, msg
    assert str(small_bag if where == "bag" else m) in msg, msg
    for n in needles:
        assert n in msg, (n, msg)


def test_missing_bag_and_map(tmp_path, small_bag):
    with pytest.raises(LogError, match="bag not found"):
        bag_to_log(tmp_path / "nope", write_map(tmp_path, f"[voltage]\n{VOLT}"))
    with pytest.raises(LogError, match="topic map not found"):
        bag_to_log(small_bag, tmp_path / "nope.toml")
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "metadata.yaml").write_text("not: a bag\n")
    with pytest.raises(LogError, match="cannot read the bag"):
        bag_to_log(tmp_path / "junk", write_map(tmp_path, f"[voltage]\n{VOLT}"))


def test_topic_map_reads_alone(tmp_path):
    m = read_topic_map(write_map(tmp_path, MAP_A))
    assert m["joints"]["signs"] == {"fr": -1} and m["voltage"]["U2"]["scale"] == -1.0


def test_tf_frames(tmp_path):
    msgs = [("/u", T0 + k * 10_000_000, multiarray([1, 2, 3, 4])) for k in range(3)]
    msgs += [("/tf", T0 + k * 10_000_000, tf(T0, [("odom", 0.0, 0.0, 0.0)])) for k in range(3)]
    bag = write_bag(tmp_path / "bag", StoragePlugin.MCAP, msgs)
    with pytest.raises(LogError, match=r"pose.child_frame: missing; required for a /tf topic"):
        bag_to_log(bag, write_map(tmp_path, f'[voltage]\n{VOLT}[pose]\ntopic = "/tf"\n'))
    with pytest.raises(LogError, match=r"bag: pose: no transform with child_frame 'base_link' on /tf"):
        bag_to_log(bag, write_map(tmp_path, f'[voltage]\n{VOLT}[pose]\ntopic = "/tf"\nchild_frame = "base_link"\n'))
    log = bag_to_log(bag, write_map(tmp_path, f'[voltage]\n{VOLT}[pose]\ntopic = "/tf"\nchild_frame = "odom"\n'
                                              'convention = "paper"\n'))
    np.testing.assert_array_equal(log.pose, np.zeros((3, 3)))


def test_partial_current_map_is_refused(tmp_path, small_bag):
    text = f'[voltage]\n{VOLT}[current]\ni1 = {{ topic = "/u", field = "data", index = 0 }}\n'
    with pytest.raises(LogError, match=r"map.toml: current: i1; allowed: all of i1..i4 or none"):
        bag_to_log(small_bag, write_map(tmp_path, text))


def test_the_docs_topic_map_reads(tmp_path):
    from pathlib import Path
    doc = (Path(__file__).resolve().parents[1] / "docs" / "logs.md").read_text()
    m = read_topic_map(write_map(tmp_path, doc.split("```toml\n", 1)[1].split("```", 1)[0]))
    assert m["joints"]["wheels"]["rear_left_wheel_joint"] == 4 and "battery" in m["voltage"]["U4"]


def test_bag_values_are_checked_like_a_logs(tmp_path):
    msgs = [("/u", T0 + k * 10_000_000, multiarray([1, 2, 3, 1500.0 * (k == 2)])) for k in range(4)]
    bag = write_bag(tmp_path / "bag", StoragePlugin.SQLITE3, msgs)
    with pytest.raises(LogError, match=r"bag: t = 0.02 s: column U4 = 1500.0 V; allowed: \|U\| <= 1000 V"):
        bag_to_log(bag, write_map(tmp_path, f"[voltage]\n{VOLT}"))
    one = write_bag(tmp_path / "one", StoragePlugin.MCAP, msgs[:1])
    with pytest.raises(LogError, match=r"one: 1 sample; allowed: at least 2 rows"):
        bag_to_log(one, write_map(tmp_path, f"[voltage]\n{VOLT}"))


def test_convert_writes_nothing_on_error(tmp_path, small_bag):
    out = tmp_path / "out.csv"
    with pytest.raises(LogError, match="not in the bag"):
        convert_bag(small_bag, write_map(tmp_path, f'[voltage]\n{VOLT}[pose]\ntopic = "/odom"\n'), out)
    assert not out.exists()
    log = convert_bag(small_bag, write_map(tmp_path, f"[voltage]\n{VOLT}"), out)
    np.testing.assert_array_equal(read_log(out).U, log.U)


def test_log_convert_command(tmp_path, small_bag, capsys):
    from mecanum_twin.cli.main import main

    out = tmp_path / "log.csv"
    topics = write_map(tmp_path, f"[voltage]\n{VOLT}")
    assert main(["log", "convert", str(small_bag), "--topics", str(topics), "--out", str(out)]) == 0
    np.testing.assert_array_equal(read_log(out).U, bag_to_log(small_bag, topics).U)
    bad = write_map(tmp_path, f'[voltage]\n{VOLT}[pose]\ntopic = "/odom"\n', "bad.toml")
    out2 = tmp_path / "never.csv"
    assert main(["log", "convert", str(small_bag), "--topics", str(bad), "--out", str(out2)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not in the bag" in err[0] and not out2.exists()


def test_a_wheel_joint_the_messages_never_carry_is_refused(tmp_path, small_bag, capsys):
    """The wheels are one group, given whole or not at all: a topic map naming a joint that no JointState
    message carries is refused in one line (exit 2) naming the joint, the map and the names carried."""
    from mecanum_twin.cli.main import main

    topics = write_map(tmp_path, f'[voltage]\n{VOLT}[joints]\ntopic = "/js"\nwheels = {{ a = 1, b = 2, c = 3, e = 4 }}\n')
    out = tmp_path / "never.csv"
    assert main(["log", "convert", str(small_bag), "--topics", str(topics), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and not out.exists(), err
    for needle in (str(topics), "joints.wheels: 'e' not in the JointState messages on /js",
                   "names they carry: a, b, c, d"):
        assert needle in err[0], (needle, err[0])


def test_a_wheel_joint_without_the_others_velocity_is_refused(tmp_path):
    msgs = [("/u", T0 + k * 10_000_000, multiarray([1, 2, 3, 4])) for k in range(5)]
    msgs += [("/js", T0 + k * 10_000_000, joint_state(T0, "abcd", [1, 2, 3, 4], [5, 6, 7])) for k in range(5)]
    bag = write_bag(tmp_path / "bag", StoragePlugin.MCAP, msgs)
    topics = write_map(tmp_path, f'[voltage]\n{VOLT}[joints]\ntopic = "/js"\nwheels = {{ a = 1, b = 2, c = 3, d = 4 }}\n')
    with pytest.raises(LogError, match=r"map.toml: joints.wheels: 'd': no velocity in the JointState messages on /js"):
        bag_to_log(bag, topics)
