"""ROS bags (ROS 2: MCAP or sqlite3; ROS 1: .bag) into a :class:`~mecanum_twin.io.logfile.Log`, read with
``rosbags``' ``AnyReader`` (the optional ``ros`` extra; no ROS installation), driven by a small TOML topic map
(docs/logs.md, "ROS bags").

Inputs (the log's held groups): motor voltages (``[voltage]``), a body-twist reference (``[reference]``, a
``TwistStamped``), the wheel speeds a ``mecanum_drive_controller`` state reports (``[controller_state]``).
Time base: the union of the input streams' stamps, each stream held from its own last message (zero-order
hold, as the log format holds row ``k`` over ``[t_k, t_{k+1})``), from the first moment every input stream has a
value to the last input message; a map without inputs (encoders and a pose only) takes the union of the
outputs' stamps. Outputs (wheel joints, encoders, pose, currents) are kept at their own stamps by default
(``[resample] outputs = "stamps"``: their rows join the time base, with the inputs held there and other outputs
empty), so nothing is interpolated; ``outputs = "interpolate"`` instead interpolates each output linearly onto
the input stamps (empty outside its own first and last message; the heading unwrapped first).

Frames: a ROS twist is in ``base_link`` (REP 103: ``x`` forward, ``y`` left, ``z`` up), which is the paper's
robot frame ``(x_c, y_c, z)`` (docs/logs.md, "Conventions"): ``vx_cmd, vy_cmd, wz_cmd = linear.x, linear.y,
angular.z``, unchanged. A ROS yaw is the heading of ``x_c``: ``theta = yaw + pi/2`` (``convention = "x_axis"``).
"""
from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from mecanum_twin.io.files import toml_value
from mecanum_twin.io.tomlfile import check_choice, check_table, read_toml
from mecanum_twin.io.logfile import (GAP_THRESHOLD_S, GROUPS, INPUTS, POSE_OFFSETS, Log, LogError, check_groups,
    check_values, check_metadata, derive_speeds, split_segments, unwrap_heading, write_log)

SECTIONS = ("metadata", "voltage", "reference", "controller_state", "current", "joints", "encoders", "pose",
            "resample")
SIGNAL_KEYS = ("topic", "field", "index", "scale", "battery")
SOURCE_KEYS = ("topic", "field", "index")
TICKS_KEYS = ("counts_per_turn", "gear")
JOINT_KEYS = ("topic", "wheels", "signs", "scale", *TICKS_KEYS, "read", "stamp")
ENCODER_KEYS = (*GROUPS["phi"], *TICKS_KEYS)
POSE_KEYS = ("topic", "child_frame", "convention", "stamp")
POSE_TYPES = ("geometry_msgs/msg/PoseStamped", "geometry_msgs/msg/PoseWithCovarianceStamped",
              "nav_msgs/msg/Odometry", "tf2_msgs/msg/TFMessage")
REFERENCE_KEYS = ("topic", "stamp")
REFERENCE_TYPES = ("geometry_msgs/msg/TwistStamped", "geometry_msgs/msg/Twist")
STATE_KEYS = ("topic", "type", "wheels", "reference", "stamp")
STATE_WHEELS = ("w", "w_cmd", "none")     # what the state's wheel speeds are taken as
MECANUM_STATE = "control_msgs/msg/MecanumDriveControllerState"
# The controllers' state messages the maps know, with their definitions: rosbags ships no control_msgs, so they
# are registered in the typestore a bag without its own definitions is read with. MecanumDriveControllerState:
# ros-controls/control_msgs, control_msgs/msg/MecanumDriveControllerState.msg (unchanged since 2023-03, 6.x).
STATE_MSGS = {MECANUM_STATE: """std_msgs/Header header
float64 front_left_wheel_velocity
float64 back_left_wheel_velocity
float64 back_right_wheel_velocity
float64 front_right_wheel_velocity
geometry_msgs/Twist reference_velocity
"""}
# Its wheel fields as eq. (4)'s rows 1..4 (front left, front right, rear right, rear left); the message's own
# order is front left, back left, back right, front right. Its kinematics are eq. (4)'s rows (every wheel
# positive forward), so no sign is flipped.
STATE_WHEEL_FIELDS = ("front_left_wheel_velocity", "front_right_wheel_velocity", "back_right_wheel_velocity",
                      "back_left_wheel_velocity")
STAMPS = ("bag", "header")
OUTPUTS = ("stamps", "interpolate")


# --- the topic map ------------------------------------------------------------------------------------
def _check_number(src, key, v, positive=False):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or (positive and v <= 0):
        raise LogError(f"{src}: {key}: {v!r}; allowed: a finite number{' > 0' if positive else ''}")


def _check_source(src, key, v, keys):
    check_table(LogError, src, key, v, keys)
    for k in ("topic", "field"):
        if not isinstance(v.get(k), str) or not v.get(k):
            raise LogError(f"{src}: {key}.{k}: {'missing' if k not in v else repr(v[k])}; allowed: a "
                           f"{'topic name' if k == 'topic' else 'field path such as data or pose.position.x'}")
    if "index" in v and (isinstance(v["index"], bool) or not isinstance(v["index"], int) or v["index"] < 0):
        raise LogError(f"{src}: {key}.index: {v['index']!r}; allowed: an integer >= 0 (an array element)")
    if "scale" in v:
        _check_number(src, f"{key}.scale", v["scale"])
    if "battery" in v:
        _check_source(src, f"{key}.battery", v["battery"], SOURCE_KEYS)


def _check_topic(src, key, v, what):
    if not isinstance(v.get("topic"), str) or not v["topic"]:
        raise LogError(f"{src}: {key}.topic: missing; allowed: {what}")


def _check_ticks(src, key, v):
    """``counts_per_turn`` (and ``gear``, default 1): ticks to radians, ``2 pi / (counts_per_turn gear)``."""
    if "gear" in v and "counts_per_turn" not in v:
        raise LogError(f"{src}: {key}.gear without {key}.counts_per_turn; allowed: both, or counts_per_turn alone")
    for k in TICKS_KEYS:
        if k in v:
            _check_number(src, f"{key}.{k}", v[k], positive=True)


def ticks_scale(spec) -> float:
    """Radians per count of a ``[joints]`` or ``[encoders]`` table: ``2 pi / (counts_per_turn gear)`` (an
    encoder of ``counts_per_turn`` counts per motor turn behind a ``gear``:1 reduction), 1 without them."""
    if "counts_per_turn" not in spec:
        return 1.0
    return 2.0 * math.pi / (spec["counts_per_turn"] * spec.get("gear", 1.0))


def map_groups(src, tmap) -> dict[str, str]:
    """Log group -> the map's section that gives it (one source per group)."""
    out = {}

    def give(group, where):
        if group in out:
            raise LogError(f"{src}: {group} from both {out[group]} and {where}; allowed: one source per "
                           "group (e.g. joints.read = [\"position\"], or controller_state.wheels = \"none\")")
        out[group] = where

    if "voltage" in tmap:
        give("U", "[voltage]")
    if "reference" in tmap:
        give("twist_cmd", "[reference]")
    st = tmap.get("controller_state")
    if st is not None:
        if st.get("reference", False):
            give("twist_cmd", "controller_state.reference")
        if st.get("wheels", "w") != "none":
            give(st.get("wheels", "w"), f"controller_state (wheels = \"{st.get('wheels', 'w')}\")")
    if "joints" in tmap:
        read = tmap["joints"].get("read", ["position", "velocity"])
        for field, group in (("position", "phi"), ("velocity", "w")):
            if field in read:
                give(group, f"[joints] (read {field})")
    if "encoders" in tmap:
        give("phi", "[encoders]")
    if "current" in tmap:
        give("i", "[current]")
    if "pose" in tmap:
        give("pose", "[pose]")
    return out


def read_topic_map(path) -> dict:
    """The topic map of ``path``, checked: unknown keys, missing entries and bad values are one-line errors."""
    src = str(path)
    m, _ = read_toml(Path(path), LogError, "topic map")
    check_table(LogError, src, "", m, SECTIONS)
    if "voltage" in m:
        check_table(LogError, src, "voltage", m["voltage"], INPUTS["U"])
        for k in INPUTS["U"]:
            if k not in m["voltage"]:
                raise LogError(f"{src}: voltage.{k}: missing; required: U1, U2, U3, U4, each {{topic, field}}")
            _check_source(src, f"voltage.{k}", m["voltage"][k], SIGNAL_KEYS)
    if "current" in m:
        check_table(LogError, src, "current", m["current"], GROUPS["i"])
        if set(m["current"]) != set(GROUPS["i"]):
            raise LogError(f"{src}: current: {', '.join(sorted(m['current']))}; allowed: all of i1..i4 or none")
        for k, v in m["current"].items():
            _check_source(src, f"current.{k}", v, SIGNAL_KEYS[:-1])
    if "encoders" in m:
        e = m["encoders"]
        check_table(LogError, src, "encoders", e, ENCODER_KEYS)
        if any(k not in e for k in GROUPS["phi"]):
            raise LogError(f"{src}: encoders: {', '.join(k for k in GROUPS['phi'] if k in e) or 'no wheel'}; "
                           "allowed: all of phi1..phi4, each {topic, field[, index][, scale]}")
        for k in GROUPS["phi"]:
            _check_source(src, f"encoders.{k}", e[k], SIGNAL_KEYS[:-1])
        _check_ticks(src, "encoders", e)
    meta = m.get("metadata", {})
    if not isinstance(meta, dict):
        raise LogError(f"{src}: metadata: expected a table of log metadata keys")
    for k, v in meta.items():
        check_metadata(src, k, v, "[metadata]")
    check_table(LogError, src, "resample", m.get("resample", {}), ("outputs",))
    check_choice(LogError, src, "resample.outputs", m.get("resample", {}).get("outputs", "stamps"), OUTPUTS)
    if "joints" in m:
        _check_joints(src, m["joints"])
    if "reference" in m:
        r = m["reference"]
        check_table(LogError, src, "reference", r, REFERENCE_KEYS)
        _check_topic(src, "reference", r, "a geometry_msgs/TwistStamped (or Twist) topic")
        check_choice(LogError, src, "reference.stamp", r.get("stamp", "bag"), STAMPS)
    if "controller_state" in m:
        c = m["controller_state"]
        check_table(LogError, src, "controller_state", c, STATE_KEYS)
        _check_topic(src, "controller_state", c, f"a {MECANUM_STATE} topic")
        if c.get("type", MECANUM_STATE) not in STATE_MSGS:
            raise LogError(f"{src}: controller_state.type: unknown state message type {c['type']!r}; allowed: "
                           f"{', '.join(STATE_MSGS)}")
        check_choice(LogError, src, "controller_state.wheels", c.get("wheels", "w"), STATE_WHEELS)
        if not isinstance(c.get("reference", False), bool):
            raise LogError(f"{src}: controller_state.reference: {c['reference']!r}; allowed: true or false")
        check_choice(LogError, src, "controller_state.stamp", c.get("stamp", "bag"), STAMPS)
    if "pose" in m:
        p = m["pose"]
        check_table(LogError, src, "pose", p, POSE_KEYS)
        _check_topic(src, "pose", p, "a PoseStamped, Odometry or /tf topic")
        check_choice(LogError, src, "pose.convention", p.get("convention", "x_axis"), tuple(POSE_OFFSETS))
        check_choice(LogError, src, "pose.stamp", p.get("stamp", "bag"), STAMPS)
        if "child_frame" in p and not isinstance(p["child_frame"], str):
            raise LogError(f"{src}: pose.child_frame: {p['child_frame']!r}; allowed: a frame name")
    check_groups(src, map_groups(src, m))
    return m


def _check_joints(src, j):
    check_table(LogError, src, "joints", j, JOINT_KEYS)
    _check_topic(src, "joints", j, "a sensor_msgs/JointState topic")
    wheels = j.get("wheels")
    if not isinstance(wheels, dict) or sorted(wheels.values()) != [1, 2, 3, 4] or \
            any(isinstance(x, bool) for x in wheels.values()):
        raise LogError(f"{src}: joints.wheels: {wheels!r}; allowed: a table joint name -> wheel 1..4, each "
                       "wheel once (the rows of E, eq. 4)")
    signs = j.get("signs", {})
    check_table(LogError, src, "joints.signs", signs, tuple(wheels))
    for name, s in signs.items():
        if s not in (1, -1) or isinstance(s, bool):
            raise LogError(f"{src}: joints.signs.{name}: {s!r}; allowed: 1 or -1")
    scale = j.get("scale", {})
    check_table(LogError, src, "joints.scale", scale, tuple(wheels))
    for name, f in scale.items():
        _check_number(src, f"joints.scale.{name}", f, positive=True)
    if scale and "counts_per_turn" in j:
        raise LogError(f"{src}: joints.scale and joints.counts_per_turn; allowed: one of them (a factor per joint, "
                       "or counts per turn for all)")
    _check_ticks(src, "joints", j)
    read = j.get("read", ["position", "velocity"])
    if not isinstance(read, list) or not read or any(r not in ("position", "velocity") for r in read):
        raise LogError(f"{src}: joints.read: {read!r}; allowed: a non-empty list of position, velocity")
    check_choice(LogError, src, "joints.stamp", j.get("stamp", "bag"), STAMPS)


def topic_map_skeleton(joints, signs, robot: str = "", source: str = "", geometry: dict | None = None) -> str:
    """A topic map for a ros2_control robot under ``mecanum_drive_controller``: the reference twist, the
    joint states by name (``joints``: the wheel joints as eq. (4)'s rows 1..4, ``signs`` theirs), the
    controller's state (commented: an alternative source of the wheel speeds), a motion-capture pose.
    ``geometry`` (``r``, ``l_1``, ``l_2``) goes to the log's metadata ``params``: the ``E`` its twist maps
    through (docs/logs.md, "Commands")."""
    def key(n):        # a bare key where TOML allows one, else a quoted one
        return n if re.fullmatch(r"[A-Za-z0-9_-]+", n) else toml_value(n)

    wheels = ", ".join(f"{key(n)} = {k + 1}" for k, n in enumerate(joints))
    flip = ", ".join(f"{key(n)} = -1" for n, s in zip(joints, signs) if s < 0)
    origin = f"\n# Its wheels: {source}." if source else ""
    params = f"\nparams = {toml_value(geometry)}   # the geometry the twist maps through, eq. (4)" if geometry else ""
    return f"""# A topic map (docs/logs.md, "ROS bags") for a ros2_control robot under mecanum_drive_controller.{origin}
# The topics are the controller's defaults and common names: edit them to what your robot records.
[metadata]
robot = {toml_value(robot or "robot")}{params}

[reference]                # geometry_msgs/TwistStamped in base_link -> vx_cmd, vy_cmd, wz_cmd (unchanged)
topic = "/mecanum_drive_controller/reference"
stamp = "bag"

[joints]                   # sensor_msgs/JointState by name, in any order -> phi (position), w (velocity)
topic = "/joint_states"
wheels = {{ {wheels} }}
signs = {{ {flip} }}
# counts_per_turn = 4096   # joint states in encoder counts: radians = counts 2 pi / (counts_per_turn gear)
# gear = 1.0

# [controller_state]       # control_msgs/MecanumDriveControllerState: its wheel speeds as w (then drop
# topic = "/mecanum_drive_controller/controller_state"   # "velocity" from joints.read), or as w_cmd
# wheels = "w"

[pose]                     # the motion-capture pose of base_link (or the controller's nav_msgs/Odometry)
topic = "/mocap/base_link/pose"
convention = "x_axis"
"""


# --- messages -----------------------------------------------------------------------------------------
def _field(src, key, msg, path, index):
    v = msg
    for part in path.split("."):
        if not hasattr(v, part):
            names = [f for f in getattr(v, "__dataclass_fields__", {}) if f != "__msgtype__"]
            raise LogError(f"{src}: {key}.field: {path!r}: no field {part!r} in {getattr(v, '__msgtype__', '?')}; "
                           f"fields: {', '.join(names)}")
        v = getattr(v, part)
    if index is not None:
        try:
            v = v[index]
        except (IndexError, TypeError):
            raise LogError(f"{src}: {key}.index: {index} is not an element of {path!r} "
                           f"(length {len(v) if hasattr(v, '__len__') else 'none'})") from None
    try:
        return float(v)
    except (TypeError, ValueError):
        raise LogError(f"{src}: {key}.field: {path!r} is a {type(v).__name__}, not a number (name an array "
                       "element with index)") from None


def _stamp(msg, stamp, t_bag):
    if stamp == "bag":
        return t_bag
    s = msg.header.stamp
    return int(s.sec) * 1_000_000_000 + int(s.nanosec)


def _series(src, key, spec, msgs):
    """(stamps ns, values) of one scalar signal (a PWM duty times its battery voltage when ``battery``)."""
    rows = msgs[spec["topic"]]
    ns = np.array([t for t, _ in rows], np.int64)
    v = np.array([_field(src, key, m, spec["field"], spec.get("index")) for _, m in rows]) * spec.get("scale", 1.0)
    if "battery" in spec:    # battery voltage linearly interpolated onto the duty's stamps, held beyond its ends
        b_ns, b = _series(src, f"{key}.battery", spec["battery"], msgs)
        ref = min(ns.min(), b_ns.min())   # ns from the epoch as floats would be 256 ns apart: interpolate relative
        v = v * np.interp((ns - ref).astype(float), (b_ns - ref).astype(float), b)
    return ns, v


def _yaw(q):
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _pose_rows(bag, spec, msgtype, msgs):
    stamp, child = spec.get("stamp", "bag"), spec.get("child_frame")
    out = []
    for t, m in msgs:
        if msgtype == "tf2_msgs/msg/TFMessage":
            poses = [(_stamp(tr, stamp, t), tr.transform.translation, tr.transform.rotation)
                     for tr in m.transforms if tr.child_frame_id == child]
        else:
            p = m.pose if msgtype == "geometry_msgs/msg/PoseStamped" else m.pose.pose
            poses = [(_stamp(m, stamp, t), p.position, p.orientation)]
        out += [(s, pos.x, pos.y, _yaw(q)) for s, pos, q in poses]
    if not out:
        raise LogError(f"{bag}: pose: no transform with child_frame {child!r} on {spec['topic']}")
    ns, a = _sorted(np.array([r[0] for r in out], np.int64), np.array([r[1:] for r in out]))
    a[:, 2] = unwrap_heading(a[:, 2] + POSE_OFFSETS[spec.get("convention", "x_axis")])
    return ns, a


def _joint_rows(bag, src, spec, msgs):
    """(stamps, phi (n, 4) or None, w (n, 4) or None): joint name -> wheel column, its sign and scale (or the
    ticks' radians per count) applied to position and velocity alike. A wheel joint that no message names is
    refused: the wheels are one group, given whole or not at all."""
    wheels, signs, scale = spec["wheels"], spec.get("signs", {}), spec.get("scale", {})
    factor = {name: signs.get(name, 1) * scale.get(name, ticks_scale(spec)) for name in wheels}
    carried = dict.fromkeys(name for _, m in msgs for name in m.name)
    missing = [name for name in wheels if name not in carried]
    if missing:
        raise LogError(f"{src}: joints.wheels: {', '.join(map(repr, missing))} not in the JointState messages on "
                       f"{spec['topic']} of {bag}; names they carry: {', '.join(carried) or 'none'}")
    read = spec.get("read", ["position", "velocity"])
    ns, pos, vel = [], [], []
    for t, m in msgs:
        ns.append(_stamp(m, spec.get("stamp", "bag"), t))
        p, v = np.full(4, np.nan), np.full(4, np.nan)
        for k, name in enumerate(m.name):
            if name in wheels:
                j, s = wheels[name] - 1, factor[name]
                if k < len(m.position):
                    p[j] = s * m.position[k]
                if k < len(m.velocity):
                    v[j] = s * m.velocity[k]
        pos.append(p)
        vel.append(v)
    pos, vel = np.array(pos).reshape(-1, 4), np.array(vel).reshape(-1, 4)
    phi = pos if "position" in read and np.isfinite(pos).any() else None
    w = vel if "velocity" in read and np.isfinite(vel).any() else None
    names = {j - 1: name for name, j in wheels.items()}
    for field, a in (("position", phi), ("velocity", w)):
        empty = [names[j] for j in range(4) if a is not None and not np.isfinite(a[:, j]).any()]
        if empty:
            raise LogError(f"{src}: joints.wheels: {', '.join(map(repr, empty))}: no {field} in the JointState "
                           f"messages on {spec['topic']} of {bag}, which the other wheels have; allowed: all four "
                           f"wheels' {field} or none (joints.read)")
    if phi is None and w is None:
        raise LogError(f"{bag}: joints: no {' or '.join(read)} of the joints {', '.join(wheels)} on {spec['topic']}")
    return np.array(ns, np.int64), phi, w


def _twist_rows(bag, spec, msgtype, msgs):
    """(stamps, (n, 3) ``vx_cmd, vy_cmd, wz_cmd``) of a ``TwistStamped`` or ``Twist`` reference: ``linear.x,
    linear.y, angular.z`` in base_link, which is the paper's robot frame (module docstring)."""
    if msgtype not in REFERENCE_TYPES:
        raise LogError(f"{bag}: {spec['topic']} is {msgtype}; allowed for reference: {', '.join(REFERENCE_TYPES)}")
    stamp = spec.get("stamp", "bag")
    if stamp == "header" and msgtype == "geometry_msgs/msg/Twist":
        raise LogError(f"{bag}: reference.stamp = \"header\": {spec['topic']} is a Twist, which has no header; "
                       "allowed: stamp = \"bag\"")
    ns = np.array([_stamp(m, stamp, t) for t, m in msgs], np.int64)
    tw = [m.twist if msgtype == "geometry_msgs/msg/TwistStamped" else m for _, m in msgs]
    return ns, np.array([[x.linear.x, x.linear.y, x.angular.z] for x in tw], float).reshape(-1, 3)


def _state_rows(bag, spec, msgtype, msgs):
    """(stamps, wheel speeds (n, 4) as eq. (4)'s rows, reference twist (n, 3)) of a controller's state."""
    want = spec.get("type", MECANUM_STATE)
    if msgtype != want:
        raise LogError(f"{bag}: {spec['topic']} is {msgtype}: unknown state message type for controller_state; "
                       f"allowed: {', '.join(STATE_MSGS)}")
    ns = np.array([_stamp(m, spec.get("stamp", "bag"), t) for t, m in msgs], np.int64)
    w = np.array([[getattr(m, f) for f in STATE_WHEEL_FIELDS] for _, m in msgs], float).reshape(-1, 4)
    ref = [m.reference_velocity for _, m in msgs]
    return ns, w, np.array([[r.linear.x, r.linear.y, r.angular.z] for r in ref], float).reshape(-1, 3)


# --- resampling ---------------------------------------------------------------------------------------
def _sorted(ns, v):
    order = np.argsort(ns, kind="stable")
    return ns[order], v[order]


def _held(ns, v, at):
    """Zero-order hold of ``v`` (sampled at ``ns``, sorted) at times ``at`` (none before ``ns[0]``): the last
    sample at or before."""
    return v[np.maximum(np.searchsorted(ns, at, side="right") - 1, 0)]


def _on_base(base, ns, v, mode):
    """An output series on the time base: at its own stamps (NaN elsewhere) or linearly interpolated."""
    ns, v = _sorted(ns, v)
    v2 = v.reshape(len(v), -1)
    out = np.full((len(base), v2.shape[1]), np.nan)
    if mode == "stamps":
        k = np.minimum(np.searchsorted(base, ns), len(base) - 1)
        on = base[k] == ns                # stamps outside the voltage span are dropped
        out[k[on]] = v2[on]               # a repeated stamp: the last message wins
    else:
        tb, ts = (base - base[0]).astype(float), (ns - base[0]).astype(float)   # relative: see _series
        inside = (tb >= ts[0]) & (tb <= ts[-1])
        for j in range(v2.shape[1]):
            ok = np.isfinite(v2[:, j])
            if ok.any():
                out[inside, j] = np.interp(tb[inside], ts[ok], v2[ok, j])
    return out.reshape((len(base),) + v.shape[1:])


def typestore():
    """ROS 2 Humble's message types with :data:`STATE_MSGS` registered: the types of a bag without its own
    definitions (a ROS 1 bag and an MCAP file carry theirs, which win)."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    for name, text in STATE_MSGS.items():
        store.register(get_types_from_msg(text, name))
    return store


def bag_to_log(bag_path, topic_map_path) -> Log:
    """Read the bag at ``bag_path`` (a rosbag2 directory or its .mcap/.db3 file, or a ROS 1 .bag file) through
    the topic map at ``topic_map_path`` into a :class:`Log` in the paper's conventions. Every problem is a
    one-line :class:`LogError` naming the bag or the map, the topic or key, and what is allowed."""
    try:
        from rosbags.highlevel import AnyReader
    except ImportError:
        raise LogError(f"{bag_path}: reading ROS bags needs rosbags: pip install 'mecanum-twin[ros]'") from None
    tmap, src, bag = read_topic_map(topic_map_path), str(topic_map_path), str(bag_path)
    wanted = _wanted_topics(tmap)
    if not Path(bag_path).exists():
        raise LogError(f"{bag}: bag not found")
    try:
        with AnyReader([Path(bag_path)], default_typestore=typestore()) as reader:
            types = {c.topic: c.msgtype for c in reader.connections}
            for topic, key in wanted.items():
                if topic not in types:
                    raise LogError(f"{bag}: topic {topic!r} ({key} in {src}) not in the bag; topics: "
                                   f"{', '.join(sorted(types)) or 'none'}")
            _check_types(bag, src, tmap, types)
            msgs = {t: [] for t in wanted}
            conns = [c for c in reader.connections if c.topic in wanted]
            for con, t, raw in reader.messages(connections=conns):
                msgs[con.topic].append((t, reader.deserialize(raw, con.msgtype)))
    except LogError:
        raise
    except Exception as exc:     # rosbags' own errors: not a bag, unknown message type, damaged file
        raise LogError(f"{bag}: cannot read the bag: {type(exc).__name__}: {exc}".splitlines()[0]) from None
    for topic, key in wanted.items():
        if not msgs[topic]:
            raise LogError(f"{bag}: topic {topic!r} ({key} in {src}) has no messages")
    return _build_log(bag, src, tmap, types, msgs)


def _check_types(bag, src, tmap, types) -> None:
    """Each section's topic of a type it reads, before any message is read (a type the typestore does not
    know would otherwise fail as an unreadable bag)."""
    allowed = {"joints": ("sensor_msgs/msg/JointState",), "pose": POSE_TYPES, "reference": REFERENCE_TYPES}
    for sect, ok in allowed.items():
        if sect in tmap and types[tmap[sect]["topic"]] not in ok:
            raise LogError(f"{bag}: {tmap[sect]['topic']} is {types[tmap[sect]['topic']]}; allowed for {sect}: "
                           f"{', '.join(ok)}")
    if "controller_state" in tmap:
        spec = tmap["controller_state"]
        got, want = types[spec["topic"]], spec.get("type", MECANUM_STATE)
        if got != want:
            raise LogError(f"{bag}: {spec['topic']} is {got}: unknown state message type for controller_state "
                           f"in {src}; allowed: {want}")
    if "pose" in tmap and types[tmap["pose"]["topic"]] == "tf2_msgs/msg/TFMessage" and \
            "child_frame" not in tmap["pose"]:
        raise LogError(f"{src}: pose.child_frame: missing; required for a /tf topic (e.g. base_link)")


def _wanted_topics(tmap) -> dict[str, str]:
    """Topic -> the first topic-map key that names it."""
    wanted: dict[str, str] = {}
    for sect in ("voltage", "current", "encoders"):
        for k, spec in tmap.get(sect, {}).items():
            if not isinstance(spec, dict):      # encoders' counts_per_turn, gear
                continue
            wanted.setdefault(spec["topic"], f"{sect}.{k}")
            if "battery" in spec:
                wanted.setdefault(spec["battery"]["topic"], f"{sect}.{k}.battery")
    for sect in ("reference", "controller_state", "joints", "pose"):
        if sect in tmap:
            wanted.setdefault(tmap[sect]["topic"], f"{sect}.topic")
    return wanted


def _stacked(streams):
    """Per-wheel (stamps, values) series as one (stamps, (n, k)) series at their union, NaN where a wheel has
    no sample."""
    ns = np.unique(np.concatenate([c[0] for c in streams]))
    return ns, np.column_stack([_on_base(ns, c[0], c[1], "stamps") for c in streams])


def _build_log(bag, src, tmap, types, msgs) -> Log:
    mode = tmap.get("resample", {}).get("outputs", "stamps")
    inputs = {}         # Log input group -> its streams [(stamps, values)], each held from its own last message
    outputs = {}        # Log attribute -> (stamps, values)
    if "voltage" in tmap:
        inputs["U"] = [_series(src, f"voltage.{k}", tmap["voltage"][k], msgs) for k in INPUTS["U"]]
    if "reference" in tmap:
        spec = tmap["reference"]
        inputs["twist_cmd"] = [_twist_rows(bag, spec, types[spec["topic"]], msgs[spec["topic"]])]
    if "controller_state" in tmap:
        spec = tmap["controller_state"]
        ns, w, ref = _state_rows(bag, spec, types[spec["topic"]], msgs[spec["topic"]])
        if spec.get("reference", False):
            inputs["twist_cmd"] = [(ns, ref)]
        wheels = spec.get("wheels", "w")
        if wheels == "w_cmd":
            inputs["w_cmd"] = [(ns, w)]
        elif wheels == "w":
            outputs["w"] = (ns, w)
    for g in ("twist_cmd", "w_cmd"):      # a command message of NaN (no reference that period) is no command
        for k, (ns, v) in enumerate(inputs.get(g, [])):
            ok = np.isfinite(v).all(axis=1)
            if not ok.any():
                raise LogError(f"{bag}: {g}: no finite message on {_input_topic(tmap, g)}")
            inputs[g][k] = (ns[ok], v[ok])
    if "current" in tmap:
        outputs["i"] = _stacked([_series(src, f"current.{k}", tmap["current"][k], msgs) for k in GROUPS["i"]])
    if "encoders" in tmap:
        e = tmap["encoders"]
        ns, phi = _stacked([_series(src, f"encoders.{k}", e[k], msgs) for k in GROUPS["phi"]])
        outputs["phi"] = (ns, phi * ticks_scale(e))
    if "joints" in tmap:
        spec = tmap["joints"]
        ns, phi, w = _joint_rows(bag, src, spec, msgs[spec["topic"]])
        outputs.update({k: (ns, v) for k, v in (("phi", phi), ("w", w)) if v is not None})
    if "pose" in tmap:
        spec = tmap["pose"]
        outputs["pose"] = _pose_rows(bag, spec, types[spec["topic"]], msgs[spec["topic"]])
    streams = [st for group in inputs.values() for st in group]
    if streams:
        base = np.unique(np.concatenate([st[0] for st in streams]))
        start, stop = max(st[0].min() for st in streams), base[-1]
    elif mode == "interpolate":
        raise LogError(f"{src}: resample.outputs = \"interpolate\" without an input ([voltage], [reference] or "
                       "[controller_state]) to interpolate onto; allowed: \"stamps\" for a log of outputs only")
    else:
        base = np.zeros(0, np.int64)
        start, stop = min(o[0].min() for o in outputs.values()), max(o[0].max() for o in outputs.values())
    if mode == "stamps":
        base = np.unique(np.concatenate([base] + [o[0] for o in outputs.values()]))
    base = base[(base >= start) & (base <= stop)]
    held = {g: np.column_stack([_held(*_sorted(ns, v), base).reshape(len(base), -1) for ns, v in group])
            for g, group in inputs.items()}
    opt = {k: _on_base(base, ns, v, mode) for k, (ns, v) in outputs.items()}
    meta = {**tmap.get("metadata", {}), "bag": bag, "t_offset": int(base[0]) / 1e9}
    if "pose" in opt:
        meta["pose_convention"] = "paper"
    t = (base - base[0]) / 1e9          # base holds start: never empty
    check_values(bag, {"t": t, **{c: held[g][:, j] for g in held for j, c in enumerate(INPUTS[g])}},
                 lambda k: f"t = {float(t[k])!r} s")
    derived = "w" not in opt and "phi" in opt
    if derived:
        opt["w"] = derive_speeds(t, opt["phi"], split_segments(t, meta.get("gap_threshold", GAP_THRESHOLD_S)))
    return Log(t, metadata=meta, w_derived=derived, **held, **opt)


def _input_topic(tmap, group) -> str:
    return tmap["reference"]["topic"] if group == "twist_cmd" and "reference" in tmap else \
        tmap["controller_state"]["topic"]


def convert_bag(bag_path, topic_map_path, out_path) -> Log:
    """``log convert``: the bag through the topic map, its two command groups checked against each other
    (:func:`~mecanum_twin.logs.commands.check_commands`), written to ``out_path`` as a CSV log (atomically: on
    any error nothing is written). Returns the log."""
    from mecanum_twin.logs.commands import check_commands

    log = bag_to_log(bag_path, topic_map_path)
    check_commands(str(bag_path), log)
    write_log(out_path, log)
    return log


# --- messages decoded elsewhere (the live twin's session log, mecanum_twin.live) -----------------------
def map_topics(tmap: dict) -> dict[str, str]:
    """The topics a checked topic map reads, each with the first key that names it."""
    return _wanted_topics(tmap)


def messages_to_log(source: str, map_src: str, tmap: dict, types: dict, msgs: dict) -> Log:
    """The log of messages decoded elsewhere, ``msgs = {topic: [(record time ns, message), ...]}`` (every topic of
    :func:`map_topics`, each with at least one message) of ``types = {topic: msgtype}``, through the checked topic
    map ``tmap`` (read from ``map_src``): the rows :func:`bag_to_log` gives for a bag holding those messages."""
    return _build_log(source, map_src, tmap, types, msgs)
