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
    (f"[voltage]\n{VOLT}[joint]\ntopic = \"/js\"\n", "map",
     ["joint: unknown key", "allowed: controller_state, current, encoders, joints"]),
    (f"[voltage]\n{VOLT}volts = 3\n", "map", ["voltage.volts: unknown key", "allowed: U1, U2, U3, U4"]),
    (f"[voltage]\n{VOLT.replace('index = 0', 'index = 0, offset = 1')}", "map",
     ["voltage.U1.offset: unknown key", "allowed: battery, field, index, scale, topic"]),
    ("[voltage]\n" + VOLT.split("\n", 1)[1], "map", ["voltage.U1: missing", "required: U1, U2, U3, U4"]),
    ("[pose]\ntopic = \"/x\"\n", "map", ["neither voltages, commands nor wheel motion"]),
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


# --- a ros2_control robot under mecanum_drive_controller ----------------------------------------------
from mecanum_twin.logs.bag import MECANUM_STATE  # noqa: E402
from mecanum_twin.logs.ros2_messages import HARDWARE, HW_SIGN, HW_WHEEL, RS, R  # noqa: E402
from mecanum_twin.logs.ros2_messages import twist as _twist  # noqa: E402
from mecanum_twin.model.params import E_matrix, Params  # noqa: E402

GEOMETRY = Params(r=0.0485, l_1=0.195, l_2=0.2275)


def reference(t):
    """The twist sent at time t [s]: base_link's (x forward, y left, yaw rate), each component its own shape."""
    return np.array([0.2 * math.sin(2 * t) + 0.05, -0.12 * math.cos(3 * t), 0.4 * math.sin(5 * t + 0.3)])


def ros2_control_bag(path, storage, seconds=1.0):
    """The reference at 20 Hz (TwistStamped), the controller's state at 50 Hz (its wheels the speeds the
    reference asks for, front left, back left, back right, front right), /joint_states 2 ms later at 50 Hz in
    hardware order with mirrored right-hand joints, a motion-capture PoseStamped at 100 Hz, the controller's
    odometry at 50 Hz. Returns what was written, in eq. (4)'s order."""
    E = E_matrix(GEOMETRY)
    msgs, refs, states, joints, poses = [], [], [], [], []
    for k in range(int(seconds * 20)):
        ns = T0 + k * 50_000_000
        v = reference(k * 0.05)
        refs.append((ns, v))
        msgs.append(("/mecanum_drive_controller/reference", ns,
                     R["geometry_msgs/msg/TwistStamped"](header=_header(ns, "base_link"), twist=_twist(v))))
    ref_ns = np.array([ns for ns, _ in refs])
    phi = np.zeros(4)
    for k in range(int(seconds * 50)):
        ns = T0 + 1_000_000 + k * 20_000_000
        v = refs[np.searchsorted(ref_ns, ns, side="right") - 1][1]
        w = E @ v                                      # eq. (4)'s rows: FL, FR, RR, RL
        phi = phi + 0.02 * w
        states.append((ns, w, v))
        msgs.append(("/mecanum_drive_controller/controller_state", ns, R[MECANUM_STATE](
            header=_header(ns), front_left_wheel_velocity=w[0], back_left_wheel_velocity=w[3],
            back_right_wheel_velocity=w[2], front_right_wheel_velocity=w[1], reference_velocity=_twist(v))))
        js = R["sensor_msgs/msg/JointState"](header=_header(ns + 2_000_000, ""), name=HARDWARE,
                                             position=HW_SIGN * phi[HW_WHEEL], velocity=HW_SIGN * w[HW_WHEEL],
                                             effort=np.array([], float))
        joints.append((ns + 2_000_000, phi.copy(), w))
        msgs.append(("/joint_states", ns + 2_000_000, js))
        odo = odometry(ns, 0.01 * k, 0.0, 0.02 * k)
        msgs.append(("/mecanum_drive_controller/odometry", ns, odo))
    for k in range(int(seconds * 100)):
        ns = T0 + 500_000 + k * 10_000_000
        x, y, yaw = 0.3 * k / 100, -0.1 * k / 100, math.pi - 0.8 + 0.02 * k     # the yaw passes pi
        poses.append((ns, x, y, yaw))
        msgs.append(("/mocap/base_link/pose", ns, R["geometry_msgs/msg/PoseStamped"](
            header=_header(ns, "world"), pose=_pose(x, y, yaw))))
    with Writer(path, version=9, storage_plugin=storage) as wr:
        conns = {}
        for topic, ns, msg in sorted(msgs, key=lambda m: m[1]):
            if topic not in conns:
                conns[topic] = wr.add_connection(topic, msg.__msgtype__, typestore=RS)
            wr.write(conns[topic], ns, RS.serialize_cdr(msg, msg.__msgtype__))
    return refs, states, joints, poses


def _at(log, stamped):
    """The log's rows at the stamps of ``stamped`` [(ns, ...)] within its span, and those entries. ``t_offset``
    holds the first row's Unix time to about 0.2 us, far below the 0.5 ms between the bag's stamps."""
    t = (np.array([s[0] for s in stamped]) - log.metadata["t_offset"] * 1e9) / 1e9
    keep = (t > log.t[0] - 1e-6) & (t < log.t[-1] + 1e-6)
    idx = np.abs(log.t[None, :] - t[keep, None]).argmin(axis=1)
    np.testing.assert_allclose(log.t[idx], t[keep], rtol=0, atol=1e-6)
    return idx, [s for s, k in zip(stamped, keep) if k]


@pytest.fixture
def robot_files(tmp_path):
    """`mecanum-twin robot` on the ROS 2 Mecanum description of mecanum_twin/robot/example.py, whose wheel geometry is
    GEOMETRY's: robot.toml and the topic-map skeleton robot_topics.toml."""
    from mecanum_twin.cli.main import main
    from mecanum_twin.robot.example import L1, L2, WHEEL, description

    assert (WHEEL["r"], L1, L2) == (GEOMETRY.r, GEOMETRY.l_1, GEOMETRY.l_2)
    urdf = tmp_path / "robot.urdf"
    urdf.write_text(description())
    assert main(["robot", str(urdf), "--out", str(tmp_path / "robot.toml")]) == 0
    return tmp_path / "robot.toml", tmp_path / "robot_topics.toml"


@pytest.mark.parametrize("storage", STORAGES, ids=lambda s: s.name.lower())
def test_a_ros2_control_bag_through_the_urdf_skeleton(tmp_path, robot_files, storage, capsys):
    """The step-by-step of docs/logs.md: robot URDF writes the topic map, log convert reads the bag with it.
    The log's twist is the reference as sent (base_link = the robot frame, unchanged), its wheels eq. (4)'s rows
    with the mirrored joints' signs undone, so that w = E twist at every joint sample; theta = yaw + pi/2."""
    from mecanum_twin.cli.main import main

    refs, states, joints, poses = ros2_control_bag(tmp_path / "bag", storage)
    out = tmp_path / "log.csv"
    assert main(["log", "convert", str(tmp_path / "bag"), "--topics", str(robot_files[1]), "--out", str(out)]) == 0
    log = read_log(out)
    assert log.inputs == "twist" and log.U is None and log.w_cmd is None
    # the twist held from each reference message: at its stamps, exactly the values sent
    rows, kept = _at(log, refs)
    np.testing.assert_array_equal(log.twist_cmd[rows], [v for _, v in kept])
    assert len(kept) == len(refs)
    rows, kept = _at(log, joints)
    np.testing.assert_array_equal(log.w[rows], [w for *_, w in kept])
    np.testing.assert_array_equal(log.phi[rows], [p for _, p, _ in kept])
    np.testing.assert_allclose(log.w[rows], log.twist_cmd[rows] @ E_matrix(GEOMETRY).T, rtol=1e-13, atol=1e-13)
    # forward: all four wheels turn positive; a left strafe: wheels 2 and 4 forward, 1 and 3 back (eq. 4)
    E = E_matrix(GEOMETRY)
    assert (E @ [1, 0, 0] > 0).all() and list(np.sign(E @ [0, 1, 0])) == [-1, 1, -1, 1]
    pr, kept = _at(log, poses)
    np.testing.assert_allclose(log.pose[pr, :2], [(x, y) for _, x, y, _ in kept], rtol=0, atol=1e-15)
    np.testing.assert_allclose(log.pose[pr, 2], [yaw + math.pi / 2 for *_, yaw in kept], rtol=0, atol=1e-12)
    assert np.all(np.diff(log.pose[pr, 2]) > 0)              # unwrapped through pi
    assert log.metadata["robot"] == "lab_mecanum" and log.metadata["params"]["r"] == GEOMETRY.r


CONTROLLER = """
[metadata]
params = { r = 0.0485, l_1 = 0.195, l_2 = 0.2275 }
[controller_state]
topic = "/mecanum_drive_controller/controller_state"
stamp = "header"
"""


@pytest.mark.parametrize("extra, group", [
    ('wheels = "w"\nreference = true\n[joints]\ntopic = "/joint_states"\nread = ["position"]\n'
     'wheels = { front_left_wheel_joint = 1, front_right_wheel_joint = 2, rear_right_wheel_joint = 3, '
     'rear_left_wheel_joint = 4 }\nsigns = { front_right_wheel_joint = -1, rear_right_wheel_joint = -1 }\n', "w"),
    ('wheels = "w_cmd"\nreference = true\n[pose]\ntopic = "/mecanum_drive_controller/odometry"\n', "w_cmd"),
])
def test_the_controller_state(tmp_path, extra, group):
    """The state's wheel speeds (front left, back left, back right, front right) land in eq. (4)'s rows, as the
    measured w or as the setpoints w_cmd; its reference_velocity is the twist (from the same message, so
    the two command groups agree row by row, as convert checks); odometry is a pose."""
    from mecanum_twin.logs.bag import convert_bag

    refs, states, joints, _ = ros2_control_bag(tmp_path / "bag", StoragePlugin.SQLITE3)
    log = convert_bag(tmp_path / "bag", write_map(tmp_path, CONTROLLER + extra), tmp_path / "log.csv")
    rows, kept = _at(log, states)
    np.testing.assert_array_equal(getattr(log, group)[rows], [w for _, w, _ in kept])
    if group == "w":
        np.testing.assert_array_equal(log.twist_cmd[rows], [v for *_, v in kept])
        jr, jk = _at(log, joints)
        np.testing.assert_array_equal(log.phi[jr], [p for _, p, _ in jk])
        assert log.inputs == "twist"
    else:
        assert log.inputs == "wheel_speed" and log.twist_cmd is not None   # both groups, and they agree
        np.testing.assert_allclose(log.pose[rows, 2], 0.02 * np.arange(len(kept)) + math.pi / 2, atol=1e-12)


def test_command_groups_that_disagree_are_refused(tmp_path, capsys):
    """w_cmd from the state and its twist mapped through Table 1's E (no params given): they disagree."""
    from mecanum_twin.cli.main import main

    ros2_control_bag(tmp_path / "bag", StoragePlugin.MCAP)
    text = CONTROLLER.replace("params = { r = 0.0485, l_1 = 0.195, l_2 = 0.2275 }\n", "") + \
        'wheels = "w_cmd"\nreference = true\n'
    out = tmp_path / "never.csv"
    assert main(["log", "convert", str(tmp_path / "bag"), "--topics", str(write_map(tmp_path, text)),
                 "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "mapped through eq. (4)'s E" in err[0] and not out.exists(), err


def test_a_humble_bag_without_definitions_reads_through_the_registered_state(tmp_path):
    """A sqlite3 bag recorded without message definitions (as Humble's rosbag2 records): rosbags does not ship
    control_msgs, the map's reader registers MecanumDriveControllerState's definition."""
    import sqlite3

    from rosbags.highlevel import AnyReader

    _, states, _, _ = ros2_control_bag(tmp_path / "bag", StoragePlugin.SQLITE3, seconds=0.2)
    db = sqlite3.connect(next((tmp_path / "bag").glob("*.db3")))
    db.execute("delete from message_definitions")
    db.commit()
    db.close()
    with pytest.raises(KeyError):            # the types rosbags ships: the state is unknown
        with AnyReader([tmp_path / "bag"], default_typestore=TS) as r:
            con = next(c for c in r.connections if c.msgtype == MECANUM_STATE)
            r.deserialize(next(r.messages(connections=[con]))[2], con.msgtype)
    log = bag_to_log(tmp_path / "bag", write_map(tmp_path, CONTROLLER + 'wheels = "w"\nreference = true\n'))
    rows, kept = _at(log, states)
    np.testing.assert_array_equal(log.w[rows], [w for _, w, _ in kept])


@pytest.mark.parametrize("text, needles", [
    (CONTROLLER + 'type = "control_msgs/msg/SteeringControllerStatus"\n',
     ["controller_state.type: unknown state message type", "allowed: control_msgs/msg/MecanumDriveControllerState"]),
    (CONTROLLER.replace("/mecanum_drive_controller/controller_state", "/joint_states"),
     ["/joint_states is sensor_msgs/msg/JointState: unknown state message type"]),
    (CONTROLLER + '[joints]\ntopic = "/joint_states"\nwheels = { front_left_wheel_joint = 1, '
     'front_right_wheel_joint = 2, rear_right_wheel_joint = 3, rear_left_wheel_joint = 4 }\n',
     ["w from both controller_state", "and [joints] (read velocity)", "one source per group"]),
    (CONTROLLER + 'wheels = "speed"\n', ["controller_state.wheels", "allowed: w, w_cmd, none"]),
    ('[encoders]\nphi1 = { topic = "/e", field = "data", index = 0 }\n', ["encoders: phi1", "all of phi1..phi4"]),
    ('[reference]\ntopic = "/joint_states"\n', ["/joint_states is sensor_msgs/msg/JointState", "allowed for "
                                                "reference: geometry_msgs/msg/TwistStamped"]),
    ('[joints]\ntopic = "/joint_states"\nwheels = { a = 1, b = 2, c = 3, d = 4 }\ngear = 3\n',
     ["joints.gear without joints.counts_per_turn"]),
])
def test_bad_ros2_control_maps_are_one_line(tmp_path, text, needles):
    ros2_control_bag(tmp_path / "bag", StoragePlugin.MCAP, seconds=0.2)
    with pytest.raises(LogError) as err:
        bag_to_log(tmp_path / "bag", write_map(tmp_path, text))
    msg = str(err.value)
    assert "\n" not in msg, msg
    for n in needles:
        assert n in msg, (n, msg)


def test_a_ros1_bag_of_encoder_ticks_and_motion_capture(tmp_path):
    """A course dataset: a ROS 1 bag with only the wheels' encoder ticks (Int32MultiArray in hardware order, the
    right-hand motors mirrored, counted at the motor behind a gearbox) and a motion-capture PoseStamped; ticks
    scaled to radians, 2 pi / (counts_per_turn gear), no input: a log of wheel motion."""
    from rosbags.rosbag1 import Writer as Writer1

    ts1 = get_typestore(Stores.ROS1_NOETIC)
    T1 = ts1.types
    counts, gear = 1024, 19.2
    ticks, poses = [], []
    path = tmp_path / "course.bag"
    with Writer1(path) as w:
        enc = w.add_connection("/encoders", "std_msgs/msg/Int32MultiArray", typestore=ts1)
        moc = w.add_connection("/vrpn/robot/pose", "geometry_msgs/msg/PoseStamped", typestore=ts1)
        lay = T1["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0)
        for k in range(40):                       # 40 Hz for 1 s: FL, FR, RL, RR, the right ones negative forward
            ns = T0 + k * 25_000_000
            raw = np.array([37 * k, -41 * k, 43 * k * k // 10, -29 * k], np.int32)
            ticks.append((ns, raw))
            msg = T1["std_msgs/msg/Int32MultiArray"](layout=lay, data=raw)
            w.write(enc, ns, ts1.serialize_ros1(msg, msg.__msgtype__))
        for k in range(25):
            ns = T0 + 3_000_000 + k * 40_000_000
            poses.append((ns, 0.01 * k, 0.002 * k, 0.05 * k))
            hdr = T1["std_msgs/msg/Header"](seq=k, stamp=T1["builtin_interfaces/msg/Time"](sec=ns // 10**9,
                                            nanosec=ns % 10**9), frame_id="world")
            p = T1["geometry_msgs/msg/Pose"](position=T1["geometry_msgs/msg/Point"](x=0.01 * k, y=0.002 * k, z=0.0),
                                             orientation=T1["geometry_msgs/msg/Quaternion"](
                                                 x=0.0, y=0.0, z=math.sin(0.025 * k), w=math.cos(0.025 * k)))
            msg = T1["geometry_msgs/msg/PoseStamped"](header=hdr, pose=p)
            w.write(moc, ns, ts1.serialize_ros1(msg, msg.__msgtype__))
    text = f"""
[encoders]
counts_per_turn = {counts}
gear = {gear}
phi1 = {{ topic = "/encoders", field = "data", index = 0 }}
phi2 = {{ topic = "/encoders", field = "data", index = 1, scale = -1 }}
phi3 = {{ topic = "/encoders", field = "data", index = 3, scale = -1 }}
phi4 = {{ topic = "/encoders", field = "data", index = 2 }}
[pose]
topic = "/vrpn/robot/pose"
stamp = "header"
"""
    log = convert_bag(path, write_map(tmp_path, text), tmp_path / "log.csv")
    assert log.inputs == "none" and log.U is None and log.w_derived
    rows, kept = _at(log, ticks)
    assert len(kept) == len(ticks)
    want = np.array([raw[[0, 1, 3, 2]] * [1, -1, -1, 1] for _, raw in kept]) * 2 * math.pi / (counts * gear)
    np.testing.assert_allclose(log.phi[rows], want, rtol=1e-15, atol=0)
    assert (log.phi[rows][-1] > 0).all()                    # every wheel forward: the mirrored ones flipped
    pr, kept = _at(log, poses)
    np.testing.assert_allclose(log.pose[pr], [(x, y, yaw + math.pi / 2) for _, x, y, yaw in kept], atol=1e-12)
    back = read_log(tmp_path / "log.csv")
    np.testing.assert_array_equal(back.phi, log.phi)
    assert back.inputs == "none"
    with pytest.raises(LogError, match=r'resample.outputs = "interpolate" without an input'):
        bag_to_log(path, write_map(tmp_path, text + '[resample]\noutputs = "interpolate"\n', "interp.toml"))


@pytest.mark.parametrize("keys, want", [
    ("scale = { a = 2.0, c = 0.5 }\nsigns = { b = -1 }\n", [2.0, -2.0, 1.5, 4.0]),
    ("counts_per_turn = 100\ngear = 2.5\nsigns = { d = -1 }\n", [x * 2 * math.pi / 250 for x in (1, 2, 3, -4)]),
    ("counts_per_turn = 100\n", [x * 2 * math.pi / 100 for x in (1, 2, 3, 4)]),
])
def test_joint_states_in_counts_or_scaled(tmp_path, small_bag, keys, want):
    """A joint's position and velocity times its sign and scale, or 2 pi / (counts_per_turn gear) for all."""
    text = f'[voltage]\n{VOLT}[joints]\ntopic = "/js"\nwheels = {{ a = 1, b = 2, c = 3, d = 4 }}\n{keys}'
    log = bag_to_log(small_bag, write_map(tmp_path, text))
    np.testing.assert_allclose(log.phi, [want] * 5, rtol=1e-15, atol=0)
