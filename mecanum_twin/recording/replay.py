"""A Rerun recording of a replay (``mecanum-twin replay --rrd``): the logged pose as a ghost robot with its
trail beside each plant's predicted robot and trail in one 3-D view, and one panel per wheel with the logged
and predicted wheel speeds (and one per motor current where the log has currents). The robot is drawn with
:func:`~mecanum_twin.recording.geometry.robot_geometry` and :class:`~mecanum_twin.recording.logger.RunLogger`'s
deck, the file written through :class:`~mecanum_twin.recording.sinks.Stream` (atomically)."""
from __future__ import annotations

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from mecanum_twin.recording.geometry import robot_geometry
from mecanum_twin.recording.layout import scene_eye
from mecanum_twin.recording.logger import TIMELINE, _lighter, _quat_z
from mecanum_twin.recording.panels import RUN_COLORS
from mecanum_twin.recording.sinks import Stream

LOGGED_COLOR = (200, 200, 200)


def _pose_columns(rec, path, t, q, z):
    ok = np.isfinite(q).all(1)
    t, q = t[ok], q[ok]
    if not len(t):
        return
    rec.send_columns(path, indexes=[rr.TimeColumn(TIMELINE, duration=t)], columns=rr.Transform3D.columns(
        translation=np.column_stack([q[:, :2], np.full(len(t), z)]), quaternion=_quat_z(q[:, 2] - np.pi / 2)))


def _trail(rec, path, t, q, z, color, piece=None):
    ok = np.isfinite(q).all(1)
    t, q = t[ok], q[ok]
    if len(t) < 2:
        return
    rec.log(path, rr.LineStrips3D.from_fields(colors=[color], radii=0.005), static=True)
    pts = np.column_stack([q[:, :2], np.full(len(t), z)])
    keep = slice(None) if piece is None else np.diff(piece[ok]) == 0     # no segment across a restart
    rec.send_columns(path, indexes=[rr.TimeColumn(TIMELINE, duration=t[1:][keep])],
                     columns=rr.LineStrips3D.columns(strips=np.stack([pts[:-1], pts[1:]], 1)[keep]))


def _series(rec, path, t, v, name, color):
    ok = np.isfinite(v)
    rec.log(path, rr.SeriesLines(names=[name], colors=[color]), static=True)
    if ok.any():
        rec.send_columns(path, indexes=[rr.TimeColumn(TIMELINE, duration=t[ok])],
                         columns=rr.Scalars.columns(scalars=v[ok]))


def write_replay_recording(path, log, preds: dict, piece=None) -> None:
    """Write the recording of ``preds`` ({plant: Prediction}) against ``log`` to ``path``. ``piece``: the piece
    number of each row (N,), where the trails are not joined across a change (rows replayed apart, as the
    validation pieces of ``identify``); None: one trail over all rows."""
    stream = Stream(path, False, None)
    try:
        rec = stream.rec
        t = log.t
        params = next(iter(preds.values())).params[0]
        g = robot_geometry(params)
        z = g.base_height
        entities = [("logged", LOGGED_COLOR, log.pose, True)]
        entities += [(name, RUN_COLORS[k], pr.pose[0], False) for k, (name, pr) in enumerate(preds.items())]
        for name, col, pose, ghost in entities:
            if pose is None:
                continue
            root = f"/scene/{name}"
            rec.log(f"{root}/robot/deck", rr.Boxes3D(
                centers=g.box_centers, half_sizes=g.box_half_sizes * ([1.02, 1.02, 1.5] if ghost else 1.0),
                quaternions=g.box_quats, colors=[(*_lighter(col), 200) if ghost else col],
                radii=0.004, fill_mode="majorwireframe" if ghost else "solid"), static=True)
            _pose_columns(rec, f"{root}/robot", t, pose, z)
            _trail(rec, f"{root}/trail", t, pose, 0.004, col, piece)
        panels = [("w", "ω", "rad/s", log.w, {n: pr.w[0] for n, pr in preds.items()})]
        if log.i is not None:
            panels.append(("i", "i", "A", log.i, {n: pr.i[0] for n, pr in preds.items()}))
        views = []
        for key, sym, unit, have, got in panels:
            for j in range(4):
                base = f"/plots/{key}{j + 1}"
                if have is not None:
                    _series(rec, f"{base}/logged", t, have[:, j], "logged", LOGGED_COLOR)
                for k, (name, v) in enumerate(got.items()):
                    _series(rec, f"{base}/{name}", t, v[:, j], name, RUN_COLORS[k])
                views.append(rrb.TimeSeriesView(name=f"{sym}_{j + 1} [{unit}]", origin=base))
        trail_range = rrb.VisibleTimeRanges(timeline=TIMELINE, start=rrb.TimeRangeBoundary.infinite(),
                                            end=rrb.TimeRangeBoundary.cursor_relative())
        xy = np.concatenate([p[:, :2] for *_, p, _ in entities if p is not None])
        xy = xy[np.isfinite(xy).all(1)]
        lo, hi = (xy.min(0), xy.max(0)) if len(xy) else (np.zeros(2), np.zeros(2))
        scene = rrb.Spatial3DView(name="3D: logged (ghost) and predicted", origin="/scene",
                                  overrides={f"/scene/{n}/trail": trail_range for n, *_ in entities},
                                  line_grid=rrb.LineGrid3D(visible=True, spacing=0.1),
                                  eye_controls=scene_eye((lo + hi) / 2, float(np.max(hi - lo))))
        rec.send_blueprint(rrb.Blueprint(rrb.Horizontal(scene, rrb.Grid(*views)), collapse_panels=True),
                           make_active=True, make_default=True)
        stream.close()
    except BaseException:
        stream.abort()
        raise
