"""The live session in Rerun (docs/live.md, "The view"), on the timeline ``stream_time`` (s from the session's
first row): the measured robot and the twin in step (``/scene``), the prediction over the horizon from each
restart (``/scene/prediction``), the innovations per signal (``/innovations``), the detector's statistics
(``/detector``: each signal's CUSUM beside its threshold, the window's chi-square beside its own), the detections
as marked events (``/events``, a text log, and a point on the chi-square plot).

The layout (:func:`blueprint`, sent at the first pose, where the scene's camera then looks), sized as
:mod:`mecanum_twin.recording.layout`'s for a 1600x900 screen, the side panels collapsed, opening on the newest
frame:

    +-----------------------------+---------------------------------------+
    | 3D: measured and twin (the  | innovations of the pose [m, rad]      |
    |  last TRAIL_S s), the       | innovations of the wheels [rad/s]     |
    |  prediction over the horizon| CUSUM per signal, its threshold h     |
    +-----------------------------+ chi-square, its threshold, detections |
    | events (detections)         |                                       |
    +-----------------------------+---------------------------------------+
"""
from __future__ import annotations

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from mecanum_twin.recording.layout import scene_eye
from mecanum_twin.recording.sinks import Stream

TIMELINE = "stream_time"
SCENE_RATE_HZ = 50.0       # poses and innovations are logged at most this often; the detector per window
MEASURED, TWIN, PREDICTED, ALARM = (40, 120, 220), (230, 140, 30), (60, 190, 90), (220, 40, 40)
TRAIL_S = 5.0              # the scene shows the measured and the twin's poses of this many seconds before the cursor
SCENE_EXTENT_M = 1.0       # the camera sees this far around the first pose


def _series(name: str, origin: str) -> rrb.TimeSeriesView:
    return rrb.TimeSeriesView(name=name, origin=origin, plot_legend=rrb.PlotLegend(corner="LeftTop"))


def blueprint(center) -> rrb.Blueprint:
    """The layout of the module doc, the scene's camera on ``center`` (x, y)."""
    trail = rrb.VisibleTimeRanges(timeline=TIMELINE, start=rrb.TimeRangeBoundary.cursor_relative(seconds=-TRAIL_S),
                                  end=rrb.TimeRangeBoundary.cursor_relative())
    scene = rrb.Spatial3DView(name="measured, twin, prediction", origin="/scene",
                              overrides={"/scene/measured": trail, "/scene/twin": trail},
                              line_grid=rrb.LineGrid3D(visible=True, spacing=0.1),
                              eye_controls=scene_eye(center, SCENE_EXTENT_M))
    plots = rrb.Vertical(
        rrb.TimeSeriesView(name="innovations: pose [m, rad]", origin="/innovations",
                           contents=[f"/innovations/{s}" for s in ("x", "y", "theta")],
                           plot_legend=rrb.PlotLegend(corner="LeftTop")),
        rrb.TimeSeriesView(name="innovations: wheels [rad/s]", origin="/innovations",
                           contents=[f"/innovations/w{i}" for i in range(1, 5)],
                           plot_legend=rrb.PlotLegend(corner="LeftTop")),
        _series("CUSUM per signal, threshold h", "/detector/cusum"),
        _series("chi-square, threshold, detections", "/detector/chi2"))
    return rrb.Blueprint(
        rrb.Horizontal(rrb.Vertical(scene, rrb.TextLogView(name="detections", origin="/events"), row_shares=[3, 1]),
                       plots, column_shares=[2, 3]),
        rrb.BlueprintPanel(state="collapsed"), rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed", timeline=TIMELINE, play_state="following"))


class LiveView:
    """A recording of the session to ``path`` and/or a viewer spawned here."""

    def __init__(self, path=None, spawn: bool = False, connect: str | None = None):
        self.stream = Stream(path, spawn, connect)
        self.rec, self.last, self.laid_out = self.stream.rec, -1.0, False

    def _at(self, t: float) -> None:
        self.rec.set_time(TIMELINE, duration=float(t))

    def row(self, t: float, measured, twin, names, innovation) -> None:
        """One received row: the measured pose (3,) (NaN where not sampled), the twin's (3,), the innovations."""
        if t - self.last < 1.0 / SCENE_RATE_HZ:
            return
        self.last = t
        self._at(t)
        if np.isfinite(measured).all():
            if not self.laid_out:
                self.rec.send_blueprint(blueprint(measured[:2]), make_active=True, make_default=True)
                self.laid_out = True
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
