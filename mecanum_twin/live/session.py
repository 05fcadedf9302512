"""``mecanum-twin live``: one session beside a robot (docs/live.md).

The source's samples are drained every :data:`TICK_S` into the :class:`~mecanum_twin.live.source.Store`; the
rows a log of them gives (:meth:`Store.log`, the rows ``log convert`` gives) are taken in time order once every
output (pose, wheel speeds) has a sample at or after them, or the newest voltage sample is :data:`LAG_S` past
them (an output that stopped), so outputs arriving after the voltages of their time still join their row.
Each row drives the twin in step (:class:`~mecanum_twin.live.predict.Tracker`, restarted every segment); at each restart the prediction ahead (:class:`~mecanum_twin.live.predict.Horizon`) is computed,
shown, published back (``nav_msgs/Path``) and, a horizon later, scored against the measured pose; the innovations
(measured minus the tracker's, per signal) go to the detector (:class:`~mecanum_twin.live.detect.Detector`),
calibrated on the session's first ``calibrate_s`` seconds unless noise levels are given.

The session ends on Ctrl-C, on a robot that stops publishing (a one-line notice after ``timeout_s``), when a
played bag ends, or after ``duration_s`` of stream; in every case its files are written: the session log
(``session.csv``, the log format) and ``live.json``.
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mecanum_twin.io.errors import warn
from mecanum_twin.io.files import atomic_write
from mecanum_twin.io.logfile import POSE_OFFSETS, LogError, write_log
from mecanum_twin.live import keys
from mecanum_twin.live.detect import FALSE_ALARMS_PER_HOUR, WINDOW_S, Detector, calibrate
from mecanum_twin.live.predict import HORIZON_S, SEGMENT_S, SIGNALS, Horizon, Tracker, wheel_null

TICK_S = 0.05          # the session drains its source this often
LAG_S = 0.5            # a row waits for the outputs of its time at most until the voltages are this far past it
MARGIN_S = 0.25        # the rows of a tick are built from the samples of this much before the last row taken
PATH_TOPIC = "/twin/predicted_path"


@dataclass
class Options:
    plant: str = "ideal"
    params: object = None                  # Params of the twin
    scenario: object = None                # the robot's Scenario: closed-loop prediction
    segment_s: float = SEGMENT_S
    horizon_s: float = HORIZON_S
    false_alarms_per_hour: float = FALSE_ALARMS_PER_HOUR
    window_s: float = WINDOW_S
    calibrate_s: float = 5.0
    noise: dict | None = None              # per-sample sd of each signal's innovation (no calibration)
    timeout_s: float = 3.0                 # a robot silent this long has stopped publishing
    wait_s: float = 30.0                   # the first sample's wait
    duration_s: float | None = None
    domain: int = 0
    publish: bool = True


def _pct(a, qs=(50, 99)) -> dict:
    a = np.asarray(a, float)
    if not a.size:
        return {f"p{q}": None for q in qs} | {"n": 0}
    return {f"p{q}": float(np.percentile(a, q)) for q in qs} | {"max": float(a.max()), "n": int(a.size)}


@dataclass
class Stats:
    decode_ns: list = field(default_factory=list)      # receive-and-decode, per sample
    age_ns: list = field(default_factory=list)         # arrival - source time (rmw_zenoh's attachment)
    offset_ns: list = field(default_factory=list)      # arrival - header.stamp
    predict_s: list = field(default_factory=list)
    predict_cpu_s: list = field(default_factory=list)
    horizon_err: list = field(default_factory=list)    # |predicted - measured| position a horizon ahead [m]
    skipped_rows: int = 0                              # rows too close to the one before for the tracker's step


class Session:
    def __init__(self, tmap: dict, map_src: str, decoder, feed, store, opts: Options, *, name: str,
                 zsession=None, view=None, source_done=None, schemes=None):
        self.tmap, self.map_src, self.name = tmap, map_src, name
        self.decoder, self.feed, self.store, self.o = decoder, feed, store, opts
        self.attach(zsession=zsession, view=view, source_done=source_done, schemes=schemes)
        self.stats = Stats()
        self.tracker = Tracker(opts.plant, opts.params, segment_s=opts.segment_s)
        self.horizon = Horizon(opts.plant, opts.params, horizon_s=opts.horizon_s, scenario=opts.scenario)
        self.null = wheel_null(self.tracker.params[0])
        self.detector = None if opts.noise is None else Detector(
            SIGNALS, noise=opts.noise, window_s=opts.window_s, false_alarms_per_hour=opts.false_alarms_per_hour,
            wheel_null=self.null)
        self.calibration, self.cal_rows, self.cal_error = None, ([], []), None
        self.t0_ns = self.done_ns = None
        self.detections, self.pending, self.forecasts = [], [], 0
        self.rows = 0
        self.ended, self.lost_told, self.publisher, self.row_problem = None, 0, None, None
        self.warm_s = None
        self.offset = POSE_OFFSETS[tmap["pose"].get("convention", "x_axis")] if "pose" in tmap else 0.0

    def attach(self, *, zsession=None, view=None, source_done=None, schemes=None) -> None:
        """The source's session, the view, the source's end and its key schemes, once the source is open."""
        self.zsession, self.view, self.source_done = zsession, view, source_done
        self.schemes = {} if schemes is None else schemes    # topic -> the key schemes it arrived in

    def warm(self) -> float:
        """Build the twin's plants and load their kernels now, on a throwaway tracker and one prediction from
        rest: the first rows and the first prediction must not hold up the source's thread (the loads keep
        Python's lock). Returns the seconds it took."""
        t0 = time.perf_counter()
        pose, w, U = np.array([0.0, 0.0, math.pi / 2]), np.zeros(4), np.zeros(4)
        tracker = Tracker(self.o.plant, self.o.params, segment_s=self.o.segment_s)
        for k in range(3):
            tracker.update(k * 1e-3, U, pose, w)
        tracker.close()
        self.horizon.predict(0.0, pose, w, U)
        return time.perf_counter() - t0

    # ------------------------------------------------------------------ the loop
    def run(self) -> str:
        """Run until the session ends (module doc); returns why."""
        start = time.monotonic()
        try:
            while self.ended is None:
                time.sleep(TICK_S)
                self.tick()
                self.check_end(start)
        except KeyboardInterrupt:
            self.ended = "interrupted"
        return self.ended

    def check_end(self, start: float) -> None:
        now, last = time.monotonic(), self.feed.last_arrival
        if self.source_done is not None and self.source_done.is_set() and self.feed.queue.empty():
            self.ended = "source ended"
        elif last is None and now - start > self.o.wait_s:
            warn(f"live: no sample from the robot in {self.o.wait_s:g} s; ending the session (its files are written)")
            self.ended = "no sample"
        elif last is not None and now - last > self.o.timeout_s:
            warn(f"live: the robot stopped publishing ({self.o.timeout_s:g} s without a sample); ending the "
                 "session, its files are written")
            self.ended = "robot stopped publishing"
        elif self.o.duration_s is not None and self.t0_ns is not None and \
                (self.done_ns - self.t0_ns) / 1e9 >= self.o.duration_s:
            self.ended = "duration"
        if self.feed.lost > self.lost_told:
            warn(f"live: the session fell behind: {self.feed.lost} sample(s) lost so far (the queue was full)")
            self.lost_told = self.feed.lost

    def tick(self, final: bool = False) -> None:
        samples = self.feed.drain()
        for s in samples:
            self.stats.decode_ns.append(s.decode_ns)
            if s.sourced:
                self.stats.age_ns.append(s.arrived_ns - s.record_ns)
            header = getattr(s.msg, "header", None)
            if header is not None and s.live:
                self.stats.offset_ns.append(s.arrived_ns - (header.stamp.sec * 1_000_000_000 + header.stamp.nanosec))
        self.store.add(samples)
        if not samples and not final or not self.store.complete():
            return
        since = None if self.done_ns is None else self.done_ns - int(MARGIN_S * 1e9)
        try:
            log, start_ns = self.store.log(self.name, self.map_src, self.tmap, since, with_start=True)
        except LogError as exc:          # said once per problem: the twin waits, the samples are kept
            if str(exc) != self.row_problem:
                self.row_problem = str(exc)
                warn(f"live: the twin is waiting: {exc}")
            return
        self.row_problem = None
        t_ns = start_ns + np.rint(log.t * 1e9).astype(np.int64)    # exact: t_offset is a float of 1e9 s
        last_u = t_ns[-1]
        if not final:     # every output's newest sample at or after the row, or the voltages LAG_S past it
            newest = [t_ns[np.flatnonzero(np.isfinite(a[:, 0]))[-1]] for a in (log.pose, log.w)
                      if a is not None and np.isfinite(a[:, 0]).any()]
            last_u = max(min([last_u, *newest]), last_u - int(LAG_S * 1e9))
        take = np.flatnonzero((t_ns > (self.done_ns if self.done_ns is not None else -1)) & (t_ns <= last_u))
        pose = log.pose if log.pose is not None else np.full((len(t_ns), 3), np.nan)
        w = log.w if log.w is not None else np.full((len(t_ns), 4), np.nan)
        phi = log.phi if log.phi is not None else np.full((len(t_ns), 4), np.nan)
        for k in take:
            self.row(int(t_ns[k]), log.U[k], pose[k], w[k], phi[k])

    # ------------------------------------------------------------------ one row
    def row(self, t_ns: int, U, pose, w, phi=None) -> None:
        """One row at ``t_ns`` (its record time, ns): the stream's time is from the first row."""
        if self.t0_ns is None:
            self.t0_ns = t_ns
        self.done_ns = t_ns
        t = (t_ns - self.t0_ns) / 1e9
        try:
            step = self.tracker.update(t, U, pose, w, phi)
        except ValueError:
            self.stats.skipped_rows += 1
            return
        self.rows += 1
        e = step.innovation(pose, w)     # theta wrapped: headings unwrapped apart (each tick's rows) differ by turns
        if step.restarted:
            self.predict(t, U)
        self.score(t, pose)
        if self.view is not None:
            self.view.row(t, pose, step.pose[0], SIGNALS, e)
        self.detect(t, e)

    def predict(self, t: float, U) -> None:
        fc = self.horizon.predict(t, self.tracker.pose, self.tracker.w, U)
        self.forecasts += 1
        self.stats.predict_s.append(fc.wall_s)
        self.stats.predict_cpu_s.append(fc.cpu_s)
        self.pending.append((fc.t[-1], fc.pose[0, -1, :2].copy()))
        if self.view is not None:
            self.view.forecast(t, fc.pose)
        if self.o.publish and self.zsession is not None:
            self.publish(fc)

    def score(self, t: float, pose) -> None:
        """The prediction a horizon ahead against the first measured pose at or after its end."""
        if not np.isfinite(pose[:2]).all():
            return
        while self.pending and self.pending[0][0] <= t + 1e-9:
            _, p = self.pending.pop(0)
            self.stats.horizon_err.append(float(np.hypot(*(pose[:2] - p))))

    def detect(self, t: float, e) -> None:
        if self.detector is None:
            if self.cal_error is not None:
                return
            if t < self.o.calibrate_s:
                self.cal_rows[0].append(t)
                self.cal_rows[1].append(e)
                return
            try:
                self.calibration = calibrate(SIGNALS, np.array(self.cal_rows[0]), np.array(self.cal_rows[1]),
                                             window_s=self.o.window_s, group_s=self.o.segment_s)
            except ValueError as exc:
                self.cal_error = str(exc)
                warn(f"live: the detector is off: {exc}")
                return
            self.detector = Detector(SIGNALS, window_s=self.o.window_s, calibration=self.calibration,
                                     false_alarms_per_hour=self.o.false_alarms_per_hour, wheel_null=self.null)
        windows = self.detector.windows
        for det in self.detector.update(t, e):
            self.detections.append(det)
            print(f"live: t = {det.t:.2f} s: {det.kind}: {det.guess} (signals {', '.join(det.signals)})", flush=True)
            if self.view is not None:
                self.view.detection(det)
        if self.view is not None and self.detector.windows != windows:
            self.view.detector(t, self.detector.state())

    # ------------------------------------------------------------------ the prediction published back
    def publish(self, fc) -> None:
        ts = self.decoder.typestore.types
        if self.publisher is None:
            seen = {s for v in self.schemes.values() for s in v}
            scheme = "rmw_zenoh" if seen == {"rmw_zenoh"} else "bridge"
            self.path_key = keys.key_of(PATH_TOPIC, "nav_msgs/msg/Path", scheme, self.o.domain)
            self.publisher = self.zsession.declare_publisher(self.path_key)

        def header(t):
            ns = self.t0_ns + int(round(t * 1e9))
            return ts["std_msgs/msg/Header"](stamp=ts["builtin_interfaces/msg/Time"](
                sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000), frame_id="odom")
        g = "geometry_msgs/msg/"
        poses = []
        for t, (x, y, th) in zip(fc.t, fc.pose[0]):
            yaw = th - self.offset
            poses.append(ts[g + "PoseStamped"](header=header(t), pose=ts[g + "Pose"](
                position=ts[g + "Point"](x=float(x), y=float(y), z=0.0),
                orientation=ts[g + "Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)))))
        msg = ts["nav_msgs/msg/Path"](header=header(fc.t0), poses=poses)
        self.publisher.put(self.decoder.serialize(msg, "nav_msgs/msg/Path"))

    # ------------------------------------------------------------------ the end
    def finish(self, out: Path) -> dict:
        """Take the remaining rows, write ``session.csv`` and ``live.json`` in ``out``; returns live.json's dict."""
        try:
            self.tick(final=True)
        except KeyboardInterrupt:
            self.ended = "interrupted"
        log_note = None
        try:
            log = self.store.log(self.name, self.map_src, self.tmap)
            write_log(out / "session.csv", log)
        except LogError as exc:
            log_note = str(exc)
            warn(f"live: no session log: {exc}")
        d = self.decoder
        doc = {
            "complete": self.ended not in ("interrupted",),
            "ended": self.ended,
            "session_log": None if log_note else "session.csv",
            "session_log_problem": log_note,
            "samples": {
                "received": sum(d.received.values()),
                "decoded": self.store.count,
                "lost": self.feed.lost,
                "per_topic": {t: {"received": d.received[t], "decoded": len(self.store.msgs[t]),
                                  "wrong_type": d.counts[(t, "wrong_type")],
                                  "malformed": d.counts[(t, "malformed")]} for t in d.expected},
                "wrong_type": sum(v for (t, r), v in d.counts.items() if r == "wrong_type"),
                "malformed": sum(v for (t, r), v in d.counts.items() if r == "malformed"),
            },
            "key_schemes": {t: sorted(v) for t, v in self.schemes.items()},
            "latency_ms": {
                "receive_and_decode": _pct(np.array(self.stats.decode_ns) / 1e6),
                "source_to_arrival": _pct(np.array(self.stats.age_ns) / 1e6),
            },
            "clock_offset_ms": _pct(np.array(self.stats.offset_ns) / 1e6, (5, 50, 95)),
            "typestore_warm_s": d.warm_s,
            "twin_warm_s": self.warm_s,
            "rows": self.rows,
            "rows_skipped": self.stats.skipped_rows,
            "stream_s": None if self.t0_ns is None else (self.done_ns - self.t0_ns) / 1e9,
            "prediction": {"plant": self.o.plant, "mode": self.horizon.mode, "segment_s": self.o.segment_s,
                           "horizon_s": self.o.horizon_s, "forecasts": self.forecasts,
                           "compute_ms": _pct(np.array(self.stats.predict_s) * 1e3),
                           "compute_cpu_ms": _pct(np.array(self.stats.predict_cpu_s) * 1e3),
                           "position_error_at_horizon_m": _pct(self.stats.horizon_err, (50, 95))},
            "detector": {
                "false_alarms_per_hour": self.o.false_alarms_per_hour,
                "calibration": None if self.calibration is None else self.calibration.as_dict(),
                "calibrate_s": None if self.o.noise is not None else self.o.calibrate_s,
                "noise": self.o.noise,
                "off": self.cal_error,
                "state": None if self.detector is None else self.detector.state(),
            },
            "detections": [det.as_dict() for det in self.detections],
        }
        atomic_write(out / "live.json", json.dumps(doc, indent=2, default=float) + "\n")
        return doc

    def close(self) -> None:
        self.tracker.close()
        self.horizon.close()
        if self.view is not None:
            self.view.close()
