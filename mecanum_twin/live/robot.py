"""``mecanum-twin live fake-robot``: a twin run as the robot (docs/live.md, "The fake robot").

The scenario is run first, closed loop, on a plant of the robot's own parameters (``--params``: hidden from the
twin that watches it) with the faults of :mod:`.faults` injected, and with a real robot's sensors
(:data:`ROBOT_SENSING`); what it would have logged (:func:`mecanum_twin.logs.logout.result_log`) is then
published over Zenoh in the ROS 2 layout of a topic map, on the robot's clock (its start is the wall time at the
first sample; with ``rate`` it runs that many times faster than the wall clock):

* voltages at the control rate (1 kHz by default): a map whose voltage entries name an ``index`` gets one
  ``std_msgs/msg/Float64MultiArray`` per topic (``data[index]`` = U / scale); entries without one get
  ``std_msgs/msg/Float64``;
* the wheel joints at :data:`JOINT_RATE_HZ` as ``sensor_msgs/msg/JointState`` (the map's names and signs);
* the pose at the pose sensor's rate (:data:`ROBOT_SENSING`, 100 Hz) as ``geometry_msgs/msg/PoseStamped`` in
  the map's convention.

Each sample carries ``header.stamp`` (where its type has one) and rmw_zenoh's attachment with the robot's clock,
in either key scheme.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from mecanum_twin.io.logfile import INPUTS, POSE_OFFSETS, Log, LogError
from mecanum_twin.live import keys
from mecanum_twin.live.decode import Decoder, attachment
from mecanum_twin.live.faults import FaultedPlant, read_faults, slipped_encoders
from mecanum_twin.logs.bag import map_topics
from mecanum_twin.logs.logout import result_log
from mecanum_twin.plants import make_plant
from mecanum_twin.sim.scenario import load_scenario, physics_step
from mecanum_twin.sim.simulate import simulate

JOINT_RATE_HZ = 500.0
# a topic map of a robot that publishes its four motor voltages as one array, its wheel joints and a motion-capture
# pose (docs/live.md, "The topic map"): what the tests and the benchmarks stream
EXAMPLE_MAP = """[voltage]
U1 = {topic = "/wheel_voltages", field = "data", index = 0}
U2 = {topic = "/wheel_voltages", field = "data", index = 1}
U3 = {topic = "/wheel_voltages", field = "data", index = 2}
U4 = {topic = "/wheel_voltages", field = "data", index = 3}

[joints]
topic = "/joint_states"
wheels = {wheel_fl = 1, wheel_fr = 2, wheel_rl = 3, wheel_rr = 4}
signs = {wheel_fr = -1}
stamp = "header"

[pose]
topic = "/mocap/pose"
convention = "x_axis"
stamp = "header"
"""
# a real robot's sensors, the [sensing] the fake robot runs with (before the user's --set): a motion-capture pose
# at 100 Hz with 1 mm and 0.1 degree of noise, 4096-count wheel encoders with tachometer speeds 0.05 rad/s noisy
ROBOT_SENSING = ("sensing.sample_period=0.01", "sensing.noise_std=[0.001, 0.001, 0.0017]",
                 "sensing.encoder_counts_per_rev=4096", "sensing.wheel_speed_noise_std=0.05")
FLOAT64 = "std_msgs/msg/Float64"
MULTI = "std_msgs/msg/Float64MultiArray"
JOINT_STATE = "sensor_msgs/msg/JointState"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"


def robot_log(scenario: str, overrides: list[str], faults_path=None) -> tuple[Log, list]:
    """What the robot logs: the scenario's closed-loop run with the robot's sensors and the faults (module doc)."""
    sc = load_scenario(scenario, list(ROBOT_SENSING) + list(overrides))
    faults = read_faults(faults_path, sc.duration, sc.plant) if faults_path else []
    return faulted_log(sc, faults), faults


def faulted_log(sc, faults: list) -> Log:
    """The log of scenario ``sc``'s closed-loop run with ``faults`` (:class:`~mecanum_twin.live.faults.Fault`)
    injected: the plant's (:class:`~mecanum_twin.live.faults.FaultedPlant`) and the encoders' slips."""
    def make(p):
        return make_plant(sc.plant, [p], [sc.disturbance], integration_step=physics_step(sc), **sc.plant_options)
    log = result_log(simulate(sc, plant=FaultedPlant(make, sc.plant_params, faults)))
    phi, w = slipped_encoders(log.t, log.phi, log.w, faults)
    return Log(log.t, log.U, w=w, phi=phi, pose=log.pose, metadata=log.metadata)


@dataclass(frozen=True)
class Layout:
    """Where each signal goes in the map's ROS 2 layout: (topic, msgtype, [(U column, index or None, scale)])."""

    voltage: tuple
    joints: dict | None
    pose: dict | None

    @classmethod
    def of(cls, tmap: dict, src: str) -> "Layout":
        if "current" in tmap:
            raise LogError(f"{src}: current: the fake robot publishes no currents; allowed: a map without [current]")
        if "voltage" not in tmap:
            raise LogError(f"{src}: the fake robot publishes its motor voltages; allowed: a map with [voltage]")
        topics: dict[str, list] = {}
        for j, k in enumerate(INPUTS["U"]):
            spec = tmap["voltage"][k]
            if "battery" in spec or spec["field"] != "data":
                raise LogError(f"{src}: voltage.{k}: the fake robot publishes voltages as field data of "
                               f"{MULTI} (with index) or {FLOAT64} (without); battery is not published")
            topics.setdefault(spec["topic"], []).append((j, spec.get("index"), spec.get("scale", 1.0)))
        volt = []
        for topic, cols in topics.items():
            indexed = {c[1] is not None for c in cols}
            if indexed != {True} and len(cols) > 1:
                raise LogError(f"{src}: voltage: {topic} carries several wheels; each needs an index")
            volt.append((topic, MULTI if indexed == {True} else FLOAT64, tuple(cols)))
        return cls(tuple(volt), tmap.get("joints"), tmap.get("pose"))

    def types(self) -> dict[str, tuple[str, ...]]:
        out = {topic: (t,) for topic, t, _ in self.voltage}
        if self.joints:
            out[self.joints["topic"]] = (JOINT_STATE,)
        if self.pose:
            out[self.pose["topic"]] = (POSE_STAMPED,)
        return out


class Messages:
    """The robot's messages of row ``k`` of its log, serialized: ``due(k)`` -> [(topic, msgtype, CDR bytes)]."""

    def __init__(self, log: Log, layout: Layout, decoder: Decoder, T: float):
        self.log, self.layout, self.ts, self.d = log, layout, decoder.typestore.types, decoder
        self.joint_every = max(1, round(1.0 / (JOINT_RATE_HZ * T)))
        # the pose sensor samples every sample_period (the log holds its sample between)
        self.pose_every = max(1, round(log.metadata.get("sensing", {}).get("sample_period", T) / T))

    def _header(self, ns: int, frame: str = ""):
        t = self.ts["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
        return self.ts["std_msgs/msg/Header"](stamp=t, frame_id=frame)

    def due(self, k: int, ns: int) -> list:
        out, L, ts = [], self.log, self.ts
        for topic, msgtype, cols in self.layout.voltage:
            if msgtype == MULTI:
                data = np.zeros(max(c[1] for c in cols) + 1)
                for j, i, s in cols:
                    data[i] = L.U[k, j] / s
                layout = ts["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0)
                out.append((topic, msgtype, ts[MULTI](layout=layout, data=data)))
            else:
                j, _, s = cols[0]
                out.append((topic, msgtype, ts[FLOAT64](data=float(L.U[k, j] / s))))
        jn = self.layout.joints
        if jn and k % self.joint_every == 0:
            names = sorted(jn["wheels"], key=jn["wheels"].get)
            sign = np.array([jn.get("signs", {}).get(n, 1) for n in names], float)
            out.append((jn["topic"], JOINT_STATE, ts[JOINT_STATE](
                header=self._header(ns), name=names, position=sign * L.phi[k], velocity=sign * L.w[k],
                effort=np.zeros(0))))
        ps = self.layout.pose
        if ps and L.pose is not None and k % self.pose_every == 0:
            x, y, th = L.pose[k]
            yaw = th - POSE_OFFSETS[ps.get("convention", "x_axis")]
            g = "geometry_msgs/msg/"
            pose = ts[g + "Pose"](position=ts[g + "Point"](x=float(x), y=float(y), z=0.0),
                                  orientation=ts[g + "Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2),
                                                                   w=math.cos(yaw / 2)))
            out.append((ps["topic"], POSE_STAMPED, ts[POSE_STAMPED](header=self._header(ns, "odom"), pose=pose)))
        return [(topic, msgtype, self.d.serialize(m, msgtype)) for topic, msgtype, m in out]


def publish(session, log: Log, tmap: dict, src: str, *, scheme: str = "bridge", domain: int = 0,
            rate: float = 1.0, wait_s: float = 10.0, stop=None, on_row=None, on_start=None) -> dict:
    """Publish ``log`` over ``session`` in ``tmap``'s layout (module doc). Waits up to ``wait_s`` for a subscriber
    of every topic before the clock starts (then calls ``on_start(subscribed)``); ``stop()`` true ends early.
    Returns counts."""
    layout = Layout.of(tmap, src)
    missing = set(map_topics(tmap)) - set(layout.types())
    if missing:
        raise LogError(f"{src}: the fake robot cannot publish {sorted(missing)[0]}")
    decoder = Decoder(layout.types())
    T = float(log.t[1] - log.t[0])
    msgs = Messages(log, layout, decoder, T)
    pubs = {topic: session.declare_publisher(keys.key_of(topic, types[0], scheme, domain))
            for topic, types in layout.types().items()}
    until = time.monotonic() + wait_s
    while not all(p.matching_status.matching for p in pubs.values()) and time.monotonic() < until:
        time.sleep(0.01)
    if on_start is not None:
        on_start(all(p.matching_status.matching for p in pubs.values()))
    sent, seq, late = 0, 0, 0
    start_wall, start_mono = time.time_ns(), time.monotonic()
    for k, t in enumerate(log.t):
        if stop is not None and stop():
            break
        due = start_mono + (t - log.t[0]) / rate
        wait = due - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        elif wait < -0.01:
            late += 1
        ns = start_wall + int(round((t - log.t[0]) * 1e9))
        for topic, _, raw in msgs.due(k, ns):
            seq += 1
            pubs[topic].put(raw, attachment=attachment(seq, ns))
            sent += 1
        if on_row is not None:
            on_row(k)
    for p in pubs.values():
        p.undeclare()
    return {"samples": sent, "rows": k + 1, "late_rows": late, "start_ns": start_wall}
