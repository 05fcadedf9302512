"""The live twin's sources, the same shape as a log: the robot's topics decoded into messages, each with its
record time, then into the rows ``log convert`` gives (:func:`mecanum_twin.logs.bag.messages_to_log`, one topic
map format for bags and live streams).

* :class:`ZenohSource`: the robot's stream over Zenoh, in either key scheme (:mod:`.keys`);
* :class:`BagSource`: a ROS 2 bag played in real time (or ``rate`` times faster) into the same decoder, with the
  bag's record times, so everything live can be run from a file.

Both put every decoded sample on a :class:`Feed`, a bounded queue the session drains; a full queue drops the
sample and counts it (``lost``), and the session reports it when it happens and in ``live.json``: never silent.
:class:`Store` keeps every drained sample for the session log; the twin in step reads the rows it gives, each
signal's newest value held (:class:`~mecanum_twin.live.predict.Tracker`).
"""
from __future__ import annotations

import queue
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from mecanum_twin.io.logfile import LogError
from mecanum_twin.live import keys
from mecanum_twin.live.decode import Decoder, source_time
from mecanum_twin.logs.bag import POSE_TYPES, map_topics, messages_to_log

QUEUE_SAMPLES = 200_000     # the feed holds this many samples (about 2 minutes of a 1.6 kHz stream)
VOLTAGE_TYPE = "std_msgs/msg/Float64MultiArray"   # a voltage or command topic's type when the key names none


@dataclass(frozen=True)
class Sample:
    topic: str
    msgtype: str
    record_ns: int       # the sample's record time (module doc of .decode)
    msg: object
    arrived_ns: int      # time.time_ns() when it arrived here
    decode_ns: int       # perf_counter_ns spent from its arrival to the decoded message
    live: bool = True    # received over the transport (False: played from a bag, arrival times are the player's)
    sourced: bool = False    # record_ns is the publisher's source timestamp (rmw_zenoh's attachment)


def expected_types(tmap: dict, given: dict[str, str] | None = None) -> dict[str, tuple[str, ...]]:
    """The message types allowed on each topic of the map: ``given`` (``--type TOPIC=TYPE``) where named, else
    JointState for joints, the pose types for the pose (PoseStamped assumed where the key names none), and
    Float64MultiArray for voltage, current and battery topics."""
    out = {}
    for topic, key in map_topics(tmap).items():
        if key.startswith("joints"):
            out[topic] = ("sensor_msgs/msg/JointState",)
        elif key.startswith("pose"):
            out[topic] = POSE_TYPES
        else:
            out[topic] = (VOLTAGE_TYPE,)
    for topic, msgtype in (given or {}).items():
        if topic not in out:
            raise LogError(f"--type {topic}={msgtype}: {topic!r} is not a topic of the map; topics: "
                           f"{', '.join(out)}")
        out[topic] = (msgtype,)
    return out


class Feed:
    """The bounded queue from a source's thread to the session; ``lost`` counts the samples it could not hold."""

    def __init__(self, size: int = QUEUE_SAMPLES):
        self.queue: queue.Queue = queue.Queue(maxsize=size)
        self.lost = 0
        self.last_arrival = None          # time.monotonic() of the last sample offered, decoded or not

    def offer(self, sample: Sample | None) -> None:
        self.last_arrival = time.monotonic()
        if sample is None:
            return
        try:
            self.queue.put_nowait(sample)
        except queue.Full:
            self.lost += 1

    def drain(self, most: int | None = None) -> list[Sample]:
        out = []
        while most is None or len(out) < most:
            try:
                out.append(self.queue.get_nowait())
            except queue.Empty:
                break
        return out


def _decoded(decoder: Decoder, feed: Feed, topic: str, msgtype, raw: bytes, record_ns, arrived_ns, t0,
             live: bool = True) -> None:
    got = decoder.decode(topic, msgtype, raw)
    feed.offer(None if got is None else
               Sample(topic, got[0], arrived_ns if record_ns is None else record_ns, got[1], arrived_ns,
                      time.perf_counter_ns() - t0, live, live and record_ns is not None))


class ZenohSource:
    """The topics of ``decoder.expected`` received over ``session`` in both key schemes, onto ``feed``."""

    def __init__(self, session, decoder: Decoder, feed: Feed, domain: int = 0):
        self.decoder, self.feed, self.done = decoder, feed, threading.Event()
        self.schemes: dict[str, set] = {}
        # zenoh calls back on its own threads: a sample is either taken whole (counted and on the feed) before
        # close() returns, or not at all, so the session's counts agree with what it holds
        self.idle = threading.Condition()
        self.busy, self.closed = 0, False
        self.subscribers = [session.declare_subscriber(k, self._on_sample)
                            for topic in decoder.expected for k in keys.subscriptions(topic, domain)]

    def _on_sample(self, sample) -> None:
        with self.idle:
            if self.closed:
                return
            self.busy += 1
        try:
            self._take(sample)
        finally:
            with self.idle:
                self.busy -= 1
                self.idle.notify_all()

    def _take(self, sample) -> None:
        t0, arrived = time.perf_counter_ns(), time.time_ns()
        scheme, topic, msgtype = keys.parse_key(str(sample.key_expr))
        if topic not in self.decoder.expected:
            return
        self.schemes.setdefault(topic, set()).add(scheme)
        att = sample.attachment
        _decoded(self.decoder, self.feed, topic, msgtype, sample.payload.to_bytes(),
                 source_time(None if att is None else att.to_bytes()), arrived, t0)

    def close(self, wait_s: float = 5.0) -> None:
        """Take no more samples: the subscribers undeclared, the samples being taken finished (``wait_s`` at most)."""
        with self.idle:
            self.closed = True
        for s in self.subscribers:
            s.undeclare()
        with self.idle:
            self.idle.wait_for(lambda: self.busy == 0, timeout=wait_s)


class BagSource:
    """The bag at ``path`` played into ``decoder`` in real time (``rate`` times faster), on a thread; ``done``
    is set when the bag has been played through."""

    def __init__(self, path, decoder: Decoder, feed: Feed, rate: float = 1.0):
        from rosbags.highlevel import AnyReader

        if not Path(path).exists():
            raise LogError(f"{path}: bag not found")
        self.decoder, self.feed, self.rate, self.done = decoder, feed, rate, threading.Event()
        self.stop = threading.Event()
        try:
            self.reader = AnyReader([Path(path)])
            self.reader.open()
        except Exception as exc:  # noqa: BLE001  (rosbags' errors: not a bag, damaged file)
            raise LogError(f"{path}: cannot read the bag: {type(exc).__name__}: {exc}".splitlines()[0]) from None
        self.types = {c.topic: c.msgtype for c in self.reader.connections}
        missing = [t for t in decoder.expected if t not in self.types]
        if missing:
            raise LogError(f"{path}: topic {missing[0]!r} of the map not in the bag; topics: "
                           f"{', '.join(sorted(self.types)) or 'none'}")
        decoder.expected.update({t: (self.types[t],) for t in decoder.expected})   # a bag names its types
        decoder.warm()
        self.thread = threading.Thread(target=self._play, name="bag-player", daemon=True)
        self.thread.start()

    def _play(self) -> None:
        conns = [c for c in self.reader.connections if c.topic in self.decoder.expected]
        start = first = None
        try:
            for con, t, raw in self.reader.messages(connections=conns):
                if self.stop.is_set():
                    break
                if first is None:
                    start, first = time.monotonic(), t
                wait = start + (t - first) / 1e9 / self.rate - time.monotonic()
                if wait > 0:
                    time.sleep(wait)
                _decoded(self.decoder, self.feed, con.topic, con.msgtype, bytes(raw), t, time.time_ns(),
                         time.perf_counter_ns(), live=False)
        finally:
            self.reader.close()
            self.done.set()

    def close(self) -> None:
        self.stop.set()
        self.thread.join(timeout=5)


class Store:
    """Every drained sample by topic, in arrival order (the session log)."""

    def __init__(self, topics):
        self.msgs: dict[str, list] = {t: [] for t in topics}
        self.types: dict[str, str] = {}
        self.count = 0

    def add(self, samples: list[Sample]) -> None:
        for s in samples:
            self.msgs[s.topic].append((s.record_ns, s.msg))
            self.types.setdefault(s.topic, s.msgtype)
        self.count += len(samples)

    def complete(self) -> bool:
        """Whether every topic has a message (a log can be built)."""
        return all(self.msgs.values())

    def log(self, name: str, map_src: str, tmap: dict, since_ns: int | None = None, with_start: bool = False):
        """The rows of the samples so far (those recorded at or after ``since_ns``) through the map: a
        :class:`~mecanum_twin.io.logfile.Log`, or a one-line :class:`LogError`. ``with_start``: also the record
        time [ns] of its first row, exactly (the log's ``t_offset`` is a float of about 1e9 s: 0.2 us apart), the
        first moment every voltage signal has a value (:func:`mecanum_twin.logs.bag.bag_to_log`'s time base)."""
        msgs = self.msgs if since_ns is None else {t: _since(rows, since_ns) for t, rows in self.msgs.items()}
        empty = [t for t, rows in msgs.items() if not rows]
        if empty:
            raise LogError(f"{name}: topic {empty[0]!r} has no messages")
        log = messages_to_log(name, map_src, tmap, self.types, msgs)
        if not with_start:
            return log
        return log, max(min(r[0] for r in msgs[spec["topic"]]) for spec in tmap["voltage"].values())


def _since(rows: list, since_ns: int) -> list:
    """The rows recorded at or after ``since_ns``: the tail of the arrival order from the first such row, searched
    from the end (a window is short beside the session)."""
    k = len(rows)
    while k > 0 and rows[k - 1][0] >= since_ns:
        k -= 1
    return rows[k:]
