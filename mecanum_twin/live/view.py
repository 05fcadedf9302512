"""The live session in Rerun (docs/live.md, "The view"), on the timeline ``stream_time`` (s from the session's
first row): the measured robot and the twin in step (``/scene``), the prediction over the horizon from each
restart (``/scene/prediction``), the innovations per signal (``/innovations``), the detector's statistics
(``/detector``: each signal's CUSUM beside its threshold, the window's chi-square beside its own), the detections
as marked events (``/events``, a text log, and a point on the chi-square plot)."""
from __future__ import annotations

import numpy as np
import rerun as rr

from mecanum_twin.recording.sinks import Stream

TIMELINE = "stream_time"
SCENE_RATE_HZ = 50.0       # poses and innovations are logged at most this often; the detector per window
MEASURED, TWIN, PREDICTED, ALARM = (40, 120, 220), (230, 140, 30), (60, 190, 90), (220, 40, 40)


class LiveView:
    """A recording of the session to ``path`` and/or a viewer spawned here."""

    def __init__(self, path=None, spawn: bool = False, connect: str | None = None):
        self.stream = Stream(path, spawn, connect)
        self.rec, self.last = self.stream.rec, -1.0
        self.rec.log("/scene/measured", rr.Points3D([[0, 0, 0]], colors=[MEASURED], radii=[0.03]), static=True)

    def _at(self, t: float) -> None:
        self.rec.set_time(TIMELINE, duration=float(t))

    def row(self, t: float, measured, twin, names, innovation) -> None:
        """One received row: the measured pose (3,) (NaN where not sampled), the twin's (3,), the innovations."""
        if t - self.last < 1.0 / SCENE_RATE_HZ:
            return
        self.last = t
        self._at(t)
        if np.isfinite(measured).all():
            self.rec.log("/scene/measured", rr.Points3D([[measured[0], measured[1], 0.0]], colors=[MEASURED],
                                                         radii=[0.03]))
        self.rec.log("/scene/twin", rr.Points3D([[twin[0], twin[1], 0.0]], colors=[TWIN], radii=[0.025]))
        for name, e in zip(names, innovation):
            if np.isfinite(e):
                self.rec.log(f"/innovations/{name}", rr.Scalars(float(e)))

    def forecast(self, t0: float, pose) -> None:
        """The prediction over the horizon from ``t0``: one path per run of the batch, (B, K, 3)."""
        self._at(t0)
        strips = [np.column_stack([p[:, 0], p[:, 1], np.zeros(len(p))]) for p in np.asarray(pose)]
        self.rec.log("/scene/prediction", rr.LineStrips3D(strips, colors=[PREDICTED] * len(strips), radii=0.01))

    def detector(self, t: float, state: dict) -> None:
        self._at(t)
        for name, gp, gn in zip(state["signals"], state["g_pos"], state["g_neg"]):
            self.rec.log(f"/detector/cusum/{name}", rr.Scalars(max(gp, gn)))
        self.rec.log("/detector/cusum/threshold", rr.Scalars(state["cusum_threshold"]))
        if state["chi2_threshold"]:
            self.rec.log("/detector/chi2/statistic", rr.Scalars(state["chi2"]))
            self.rec.log("/detector/chi2/threshold", rr.Scalars(state["chi2_threshold"]))

    def detection(self, det) -> None:
        self._at(det.t)
        self.rec.log("/events", rr.TextLog(f"{det.kind}: {det.guess} ({', '.join(det.signals)}; "
                                           f"{'+'.join(det.tests)})", level=rr.TextLogLevel.WARN))
        self.rec.log("/detector/chi2/detections", rr.Scalars(det.chi2), rr.SeriesPoints(colors=[ALARM],
                                                                                        marker_sizes=[6]))

    def close(self) -> None:
        self.stream.close()
