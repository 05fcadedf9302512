"""A Rerun recording of a replay (``mecanum-twin replay --rrd``).

Left, the 3-D view: the logged pose as a ghost robot beside each plant's predicted robot, each with its whole
path (thin, light) and its trail up to the time cursor; below it the colour key and what the panels show.
Right, tabs opened on the errors: for each signal group (wheel speeds ω, pose x, y, θ, and the motor currents i
where the log has them) a tab Δ of the errors predicted − logged of each plant, one panel per signal, where a
difference that the overlay of the values hides is read off; then a tab of the values, logged and predicted
overlaid. No panel has a legend (it would cover the data): every line has its source's colour, which the key
names. The robot is drawn
with :func:`~mecanum_twin.recording.geometry.robot_geometry` and
:class:`~mecanum_twin.recording.logger.RunLogger`'s deck, the file written through
:class:`~mecanum_twin.recording.sinks.Stream` (atomically)."""
from __future__ import annotations

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from mecanum_twin.recording.geometry import robot_geometry
from mecanum_twin.recording.layout import scene_eye
from mecanum_twin.recording.logger import TIMELINE, _lighter, _quat_z
from mecanum_twin.recording.panels import RUN_COLOR_NAMES, RUN_COLORS
from mecanum_twin.recording.sinks import Stream

LOGGED_COLOR = (200, 200, 200)
PATH_Z, TRAIL_Z = 0.002, 0.004     # [m] above the floor: the whole path under the trail


def _pose_columns(rec, path, t, q, z):
    ok = np.isfinite(q).all(1)
    t, q = t[ok], q[ok]
    if not len(t):
        return
    rec.send_columns(path, indexes=[rr.TimeColumn(TIMELINE, duration=t)], columns=rr.Transform3D.columns(
        translation=np.column_stack([q[:, :2], np.full(len(t), z)]), quaternion=_quat_z(q[:, 2] - np.pi / 2)))


def _path(q, z, piece):
    """The finite rows of ``q`` and the segments joining each to the next finite row, none across a restart:
    (finite-row mask (N,), kept-segment mask (n - 1,), segments (kept, 2, 3))."""
    ok = np.isfinite(q).all(1)
    pts = np.column_stack([q[ok, :2], np.full(int(ok.sum()), z)])
    keep = np.ones(max(len(pts) - 1, 0), bool) if piece is None else np.diff(piece[ok]) == 0
    return ok, keep, np.stack([pts[:-1], pts[1:]], 1)[keep] if len(pts) > 1 else np.zeros((0, 2, 3))


def _trail(rec, path, t, q, z, color, piece=None):
    """The path travelled up to the cursor: one segment per pair of joined rows, at the later row's time."""
    ok, keep, seg = _path(q, z, piece)
    if not len(seg):
        return
    rec.log(path, rr.LineStrips3D.from_fields(colors=[color], radii=0.005), static=True)
    rec.send_columns(path, indexes=[rr.TimeColumn(TIMELINE, duration=t[ok][1:][keep])],
                     columns=rr.LineStrips3D.columns(strips=seg))


def _whole_path(rec, path, q, z, color, piece=None):
    """The whole path at once (static), so the logged and predicted paths are compared at any cursor."""
    seg = _path(q, z, piece)[2]
    if len(seg):
        rec.log(path, rr.LineStrips3D(seg, colors=[_lighter(color, 0.3)], radii=0.002), static=True)


def _series(rec, path, t, v, name, color):
    ok = np.isfinite(v)
    rec.log(path, rr.SeriesLines(names=[name], colors=[color]), static=True)
    if ok.any():
        rec.send_columns(path, indexes=[rr.TimeColumn(TIMELINE, duration=t[ok])],
                         columns=rr.Scalars.columns(scalars=v[ok]))


def _groups(log, preds: dict) -> list[tuple]:
    """(tab, [(signal, title symbol, unit, logged (N,), {plant: predicted (N,)})]) for each group the log has."""
    out = []
    if log.w is not None:
        out.append(("ω", [(f"w{j + 1}", f"ω_{j + 1}", "rad/s", log.w[:, j], {n: p.w[0][:, j] for n, p in preds.items()})
                          for j in range(4)]))
    if log.pose is not None:
        out.append(("x,y,θ", [(s, sym, unit, log.pose[:, j], {n: p.pose[0][:, j] for n, p in preds.items()})
                             for j, (s, sym, unit) in enumerate((("x", "x", "m"), ("y", "y", "m"),
                                                                 ("theta", "θ", "rad")))]))
    if log.i is not None:
        out.append(("i", [(f"i{j + 1}", f"i_{j + 1}", "A", log.i[:, j], {n: p.i[0][:, j] for n, p in preds.items()
                                                                            if p.i is not None})
                          for j in range(4)]))
    return out


def _plain(name: str, origin: str) -> rrb.TimeSeriesView:
    return rrb.TimeSeriesView(name=name, origin=origin, plot_legend=rrb.PlotLegend(visible=False))


def _signal_views(rec, t, group) -> tuple[list, list]:
    """The group's panels, each signal's values (logged and predicted overlaid, under ``/plots/<signal>``) and
    its error per plant (under ``/errors/<signal>``): (error views, value views)."""
    errors, values = [], []
    for signal, sym, unit, have, got in group:
        _series(rec, f"/plots/{signal}/logged", t, have, "logged", LOGGED_COLOR)
        for k, (name, v) in enumerate(got.items()):
            _series(rec, f"/plots/{signal}/{name}", t, v, name, RUN_COLORS[k])
            _series(rec, f"/errors/{signal}/{name}", t, v - have, f"{name} − logged", RUN_COLORS[k])
        errors.append(_plain(f"Δ{sym} [{unit}]", f"/errors/{signal}"))
        values.append(_plain(f"{sym} [{unit}]", f"/plots/{signal}"))
    return errors, values


def _tab(views: list, name: str):
    """Four panels as a 2x2 grid, three stacked."""
    return rrb.Grid(*views, grid_columns=2, name=name) if len(views) == 4 else rrb.Vertical(*views, name=name)


def _key(preds: dict) -> str:
    return ", ".join(["logged grey"] + [f"{n} {RUN_COLOR_NAMES[k]}" for k, n in enumerate(preds)])


def about_markdown(preds: dict) -> str:
    """The colour key and what the panels show."""
    return f"""Colours: **{_key(preds)}**.

**3D** (Z up, grid lines every 0.1 m): the logged pose as an outlined ghost robot, each prediction as a solid
robot; each with its whole path (thin) and its trail up to the time cursor (scrub the **sim_time** timeline).

**Tabs** (right): **Δ**, the error predicted − logged of each prediction per signal (wheel speeds ω, pose
x, y, θ, motor currents i); then the signals themselves, logged and predicted overlaid."""


def write_replay_recording(path, log, preds: dict, piece=None) -> None:
    """Write the recording of ``preds`` ({plant: Prediction}) against ``log`` to ``path``. ``piece``: the piece
    number of each row (N,), where the paths are not joined across a change (rows replayed apart, as the
    validation pieces of ``identify``); None: one path over all rows."""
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
            _trail(rec, f"{root}/trail", t, pose, TRAIL_Z, col, piece)
            _whole_path(rec, f"{root}/path", pose, PATH_Z, col, piece)
        rec.log("/about", rr.TextDocument(about_markdown(preds), media_type=rr.MediaType.MARKDOWN), static=True)
        groups = [(tab, _signal_views(rec, t, group)) for tab, group in _groups(log, preds)]
        tabs = [_tab(err, f"Δ{tab}") for tab, (err, _) in groups] + [_tab(val, tab) for tab, (_, val) in groups]
        trail_range = rrb.VisibleTimeRanges(timeline=TIMELINE, start=rrb.TimeRangeBoundary.infinite(),
                                            end=rrb.TimeRangeBoundary.cursor_relative())
        xy = np.concatenate([p[:, :2] for *_, p, _ in entities if p is not None])
        xy = xy[np.isfinite(xy).all(1)]
        lo, hi = (xy.min(0), xy.max(0)) if len(xy) else (np.zeros(2), np.zeros(2))
        scene = rrb.Spatial3DView(name="3D", origin="/scene",
                                  overrides={f"/scene/{n}/trail": trail_range for n, *_ in entities},
                                  line_grid=rrb.LineGrid3D(visible=True, spacing=0.1),
                                  eye_controls=scene_eye((lo + hi) / 2, float(np.max(hi - lo))))
        left = rrb.Vertical(scene, rrb.TextDocumentView(name="about", origin="/about"), row_shares=[4, 1])
        rec.send_blueprint(rrb.Blueprint(
            rrb.Horizontal(left, rrb.Tabs(*tabs, active_tab=0), column_shares=[2, 3]),
            rrb.BlueprintPanel(state="collapsed"), rrb.SelectionPanel(state="collapsed"),
            rrb.TimePanel(state="collapsed", timeline=TIMELINE, play_state="following")),   # opens on the last frame
            make_active=True, make_default=True)
        stream.close()
    except BaseException:
        stream.abort()
        raise
