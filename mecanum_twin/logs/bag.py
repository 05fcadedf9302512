"""ROS 2 bags (MCAP or sqlite3) into a :class:`~mecanum_twin.io.logfile.Log`, read with ``rosbags`` (the
optional ``ros`` extra; no ROS installation), driven by a small TOML topic map (docs/logs.md, "ROS 2 bags").

Time base: the union of the four voltage streams' stamps, each motor's voltage held from its own last
message (zero-order hold, as the log format holds row ``k`` over ``[t_k, t_{k+1})``), from the first
moment all four have a value to the last voltage message. Outputs (wheel joints, pose, currents) are kept at
their own stamps by default (``[resample] outputs = "stamps"``: their rows join the time base, with the
voltages held there and other outputs empty), so nothing is interpolated; ``outputs = "interpolate"``
instead interpolates each output linearly onto the voltage stamps (empty outside its own first and last
message; the heading unwrapped first).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from mecanum_twin.io.tomlfile import check_choice, check_table, read_toml
from mecanum_twin.io.logfile import (GAP_THRESHOLD_S, GROUPS, POSE_OFFSETS, REQUIRED, Log, LogError, check_values,
    check_metadata, derive_speeds, split_segments, unwrap_heading, write_log)

SECTIONS = ("metadata", "voltage", "current", "joints", "pose", "resample")
SIGNAL_KEYS = ("topic", "field", "index", "scale", "battery")
SOURCE_KEYS = ("topic", "field", "index")
JOINT_KEYS = ("topic", "wheels", "signs", "read", "stamp")
POSE_KEYS = ("topic", "child_frame", "convention", "stamp")
POSE_TYPES = ("geometry_msgs/msg/PoseStamped", "geometry_msgs/msg/PoseWithCovarianceStamped",
              "nav_msgs/msg/Odometry", "tf2_msgs/msg/TFMessage")
STAMPS = ("bag", "header")
OUTPUTS = ("stamps", "interpolate")


# --- the topic map ------------------------------------------------------------------------------------
def _check_source(src, key, v, keys):
    check_table(LogError, src, key, v, keys)
    for k in ("topic", "field"):
        if not isinstance(v.get(k), str) or not v.get(k):
            raise LogError(f"{src}: {key}.{k}: {'missing' if k not in v else repr(v[k])}; allowed: a "
                           f"{'topic name' if k == 'topic' else 'field path such as data or pose.position.x'}")
    if "index" in v and (isinstance(v["index"], bool) or not isinstance(v["index"], int) or v["index"] < 0):
        raise LogError(f"{src}: {key}.index: {v['index']!r}; allowed: an integer >= 0 (an array element)")
    if "scale" in v and (isinstance(v["scale"], bool) or not isinstance(v["scale"], (int, float))
                         or not math.isfinite(v["scale"])):
        raise LogError(f"{src}: {key}.scale: {v['scale']!r}; allowed: a finite number")
    if "battery" in v:
        _check_source(src, f"{key}.battery", v["battery"], SOURCE_KEYS)


def read_topic_map(path) -> dict:
    """The topic map of ``path``, checked: unknown keys, missing entries and bad values are one-line errors."""
    src = str(path)
    m, _ = read_toml(Path(path), LogError, "topic map")
    check_table(LogError, src, "", m, SECTIONS)
    if "voltage" not in m:
        raise LogError(f"{src}: no [voltage] table; required: U1..U4, each {{topic, field}}")
    check_table(LogError, src, "voltage", m["voltage"], REQUIRED[1:])
    for k in REQUIRED[1:]:
        if k not in m["voltage"]:
            raise LogError(f"{src}: voltage.{k}: missing; required: U1, U2, U3, U4, each {{topic, field}}")
        _check_source(src, f"voltage.{k}", m["voltage"][k], SIGNAL_KEYS)
    if "current" in m:
        check_table(LogError, src, "current", m["current"], GROUPS["i"])
        if set(m["current"]) != set(GROUPS["i"]):
            raise LogError(f"{src}: current: {', '.join(sorted(m['current']))}; allowed: all of i1..i4 or none")
        for k, v in m["current"].items():
            _check_source(src, f"current.{k}", v, SIGNAL_KEYS[:-1])
    meta = m.get("metadata", {})
    if not isinstance(meta, dict):
        raise LogError(f"{src}: metadata: expected a table of log metadata keys")
    for k, v in meta.items():
        check_metadata(src, k, v, "[metadata]")
    check_table(LogError, src, "resample", m.get("resample", {}), ("outputs",))
    check_choice(LogError, src, "resample.outputs", m.get("resample", {}).get("outputs", "stamps"), OUTPUTS)
    if "joints" in m:
        _check_joints(src, m["joints"])
    if "pose" in m:
        p = m["pose"]
        check_table(LogError, src, "pose", p, POSE_KEYS)
        if not isinstance(p.get("topic"), str):
            raise LogError(f"{src}: pose.topic: missing; allowed: a PoseStamped, Odometry or /tf topic")
        check_choice(LogError, src, "pose.convention", p.get("convention", "x_axis"), tuple(POSE_OFFSETS))
        check_choice(LogError, src, "pose.stamp", p.get("stamp", "bag"), STAMPS)
        if "child_frame" in p and not isinstance(p["child_frame"], str):
            raise LogError(f"{src}: pose.child_frame: {p['child_frame']!r}; allowed: a frame name")
    return m


def _check_joints(src, j):
    check_table(LogError, src, "joints", j, JOINT_KEYS)
    if not isinstance(j.get("topic"), str):
        raise LogError(f"{src}: joints.topic: missing; allowed: a sensor_msgs/JointState topic")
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
    read = j.get("read", ["position", "velocity"])
    if not isinstance(read, list) or not read or any(r not in ("position", "velocity") for r in read):
        raise LogError(f"{src}: joints.read: {read!r}; allowed: a non-empty list of position, velocity")
    check_choice(LogError, src, "joints.stamp", j.get("stamp", "bag"), STAMPS)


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
    """(stamps, phi (n, 4) or None, w (n, 4) or None): joint name -> wheel column, sign applied. A wheel joint
    that no message names is refused: the wheels are one group, given whole or not at all."""
    wheels, signs = spec["wheels"], spec.get("signs", {})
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
                j, s = wheels[name] - 1, signs.get(name, 1)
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


def bag_to_log(bag_path, topic_map_path) -> Log:
    """Read the bag at ``bag_path`` (a rosbag2 directory or its .mcap/.db3 file) through the topic map at
    ``topic_map_path`` into a :class:`Log` in the paper's conventions. Every problem is a one-line
    :class:`LogError` naming the bag or the map, the topic or key, and what is allowed."""
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise LogError(f"{bag_path}: reading ROS 2 bags needs rosbags: pip install 'mecanum-twin[ros]'") from None
    tmap, src, bag = read_topic_map(topic_map_path), str(topic_map_path), str(bag_path)
    wanted = _wanted_topics(tmap)
    if not Path(bag_path).exists():
        raise LogError(f"{bag}: bag not found")
    try:
        with AnyReader([Path(bag_path)], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
            types = {c.topic: c.msgtype for c in reader.connections}
            for topic, key in wanted.items():
                if topic not in types:
                    raise LogError(f"{bag}: topic {topic!r} ({key} in {src}) not in the bag; topics: "
                                   f"{', '.join(sorted(types)) or 'none'}")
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


def _wanted_topics(tmap) -> dict[str, str]:
    """Topic -> the first topic-map key that names it."""
    wanted: dict[str, str] = {}
    for sect in ("voltage", "current"):
        for k, spec in tmap.get(sect, {}).items():
            wanted.setdefault(spec["topic"], f"{sect}.{k}")
            if "battery" in spec:
                wanted.setdefault(spec["battery"]["topic"], f"{sect}.{k}.battery")
    for sect in ("joints", "pose"):
        if sect in tmap:
            wanted.setdefault(tmap[sect]["topic"], f"{sect}.topic")
    return wanted


def _build_log(bag, src, tmap, types, msgs) -> Log:
    mode = tmap.get("resample", {}).get("outputs", "stamps")
    volts = [_series(src, f"voltage.{k}", tmap["voltage"][k], msgs) for k in REQUIRED[1:]]
    outputs = {}                                    # Log attribute -> (stamps, values)
    if "current" in tmap:
        cur = [_series(src, f"current.{k}", tmap["current"][k], msgs) for k in GROUPS["i"]]
        ns = np.unique(np.concatenate([c[0] for c in cur]))
        outputs["i"] = (ns, np.column_stack([_on_base(ns, c[0], c[1], "stamps") for c in cur]))
    if "joints" in tmap:
        spec = tmap["joints"]
        if types[spec["topic"]] != "sensor_msgs/msg/JointState":
            raise LogError(f"{bag}: {spec['topic']} is {types[spec['topic']]}; allowed for joints: "
                           "sensor_msgs/msg/JointState")
        ns, phi, w = _joint_rows(bag, src, spec, msgs[spec["topic"]])
        outputs.update({k: (ns, v) for k, v in (("phi", phi), ("w", w)) if v is not None})
    if "pose" in tmap:
        spec = tmap["pose"]
        mt = types[spec["topic"]]
        if mt not in POSE_TYPES:
            raise LogError(f"{bag}: {spec['topic']} is {mt}; allowed for pose: {', '.join(POSE_TYPES)}")
        if mt == "tf2_msgs/msg/TFMessage" and "child_frame" not in tmap["pose"]:
            raise LogError(f"{src}: pose.child_frame: missing; required for a /tf topic (e.g. base_link)")
        outputs["pose"] = _pose_rows(bag, spec, mt, msgs[spec["topic"]])
    base = np.unique(np.concatenate([v[0] for v in volts]))
    start, stop = max(v[0].min() for v in volts), base[-1]
    if mode == "stamps":
        base = np.unique(np.concatenate([base] + [o[0] for o in outputs.values()]))
    base = base[(base >= start) & (base <= stop)]
    U = np.column_stack([_held(*_sorted(ns, v), base) for ns, v in volts])
    opt = {k: _on_base(base, ns, v, mode) for k, (ns, v) in outputs.items()}
    meta = {**tmap.get("metadata", {}), "bag": bag, "t_offset": int(base[0]) / 1e9}
    if "pose" in opt:
        meta["pose_convention"] = "paper"
    t = (base - base[0]) / 1e9          # base holds start: never empty
    check_values(bag, {"t": t, **{f"U{j + 1}": U[:, j] for j in range(4)}}, lambda k: f"t = {float(t[k])!r} s")
    derived = "w" not in opt and "phi" in opt
    if derived:
        opt["w"] = derive_speeds(t, opt["phi"], split_segments(t, meta.get("gap_threshold", GAP_THRESHOLD_S)))
    return Log(t, U, metadata=meta, w_derived=derived, **opt)


def convert_bag(bag_path, topic_map_path, out_path) -> Log:
    """``log convert``: the bag through the topic map, written to ``out_path`` as a CSV log (atomically: on
    any error nothing is written). Returns the log."""
    log = bag_to_log(bag_path, topic_map_path)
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
