"""The saved layout (blueprint) and the text that explains it.

Sized for a 1600x900 screen at 2x scaling (800x450 points; docs/recording.md shows it). The eye lands on the
tracking error:

    +------------------------------+--------------------------------------------+
    | |e| over the last 10 s       | tabs: e | 3D | τ | U | ω | s, ĉ | q−q̂ | slip |
    |  (runs overlaid, legend:     |   e: e_x, e_y, e_θ stacked                 |
    |   the run key, top right)    |   each quantity: one panel per component   |
    +------------------------------+   (runs overlaid, no legend)               |
    | tabs: about | <run> info ... |                                            |
    +------------------------------+--------------------------------------------+

Every line of a run has the run's colour (as its robot in the 3-D view), so one legend, the headline's,
names them all; with a single run no legend is needed. Titles are one symbol and a unit.
"""
from __future__ import annotations

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from mecanum_twin.sim.metrics import LAST_WINDOW_S, position_error, tracking_error
from mecanum_twin.recording.logger import ARROW_SECONDS, TIMELINE, RunSpec
from mecanum_twin.recording.panels import QUANTITIES

HEADLINE_TITLE = f"|e| [m], last {LAST_WINDOW_S:g} s"
TITLE_CHARS = 14        # fits beside a panel's buttons in a 200-point-wide grid cell (docs/img/compare4-2x.png)
LEGEND_CORNER = "RightTop"
LEGEND_HEADROOM = 1.8   # the headline's y range is this times its peak: the legend sits above the data


def error_peak(results) -> float | None:
    """Largest position error over each run's last window (what the headline shows when the viewer opens)."""
    peaks = []
    for r in results:
        if len(r.t):
            last = r.t >= r.t[-1] - LAST_WINDOW_S
            e = position_error(tracking_error(r.q_ref[last], r.q[last]))
            if np.all(np.isfinite(e)):
                peaks.append(float(e.max()))
    return max(peaks) if peaks and max(peaks) > 0 else None


def headline_view(specs: list[RunSpec], peak: float | None) -> rrb.TimeSeriesView:
    """The position error of every run over the window before the cursor, with the legend that names the
    runs; its y range leaves room above the data for that legend."""
    several = len(specs) > 1
    axis = rrb.ScalarAxis(range=(0.0, LEGEND_HEADROOM * peak)) if several and peak else None
    return rrb.TimeSeriesView(
        name=HEADLINE_TITLE, origin="/", contents=[f"{s.root}/plots/position_error" for s in specs],
        time_ranges=rrb.VisibleTimeRange(TIMELINE,
                                         start=rrb.TimeRangeBoundary.cursor_relative(seconds=-LAST_WINDOW_S),
                                         end=rrb.TimeRangeBoundary.cursor_relative()),
        axis_y=axis, plot_legend=rrb.PlotLegend(corner=LEGEND_CORNER, visible=several))


def component_view(qty, i: int, specs: list[RunSpec]) -> rrb.TimeSeriesView:
    """Component ``i`` of ``qty`` for every run that has it, the other components hidden, no legend."""
    have = [s for s in specs if qty.entity in s.plots]
    paths = [f"{s.root}/plots/{qty.entity}" for s in have]
    only_i = rr.SeriesLines.from_fields(visible_series=[j == i for j in range(len(qty.components))])
    contents = list(paths)
    if qty.entity == "voltage":   # listed even where no limit is (yet) known: a live run learns it only at the end
        contents += [f"{s.root}/plots/voltage_limit" for s in specs]
    return rrb.TimeSeriesView(name=qty.title(i), origin="/", contents=contents, overrides={p: only_i for p in paths},
                              plot_legend=rrb.PlotLegend(visible=False))


def scene_eye(center, extent: float) -> rrb.EyeControls3D:
    """The 3D view's eye: behind and above the path's centre, far enough to see a path of ``extent`` [m]."""
    cx, cy = center
    e = max(extent, 0.6)
    return rrb.EyeControls3D(position=(cx - 0.8 * e, cy - 1.7 * e, 1.4 * e), look_target=(cx, cy, 0.0),
                             eye_up=(0.0, 0.0, 1.0))


def scene_view(specs: list[RunSpec], center, extent: float) -> rrb.Spatial3DView:
    trail_range = rrb.VisibleTimeRanges(timeline=TIMELINE, start=rrb.TimeRangeBoundary.infinite(),
                                        end=rrb.TimeRangeBoundary.cursor_relative())
    return rrb.Spatial3DView(
        name="3D", origin="/", contents=[f"{s.root}/scene/**" for s in specs],
        overrides={f"{s.root}/scene/trail": trail_range for s in specs},
        line_grid=rrb.LineGrid3D(visible=True, spacing=0.1), eye_controls=scene_eye(center, extent))


def blueprint(specs: list[RunSpec], center=(0.0, 0.0), extent: float = 1.0, peak: float | None = None) -> rrb.Blueprint:
    """The layout of the module docstring. ``center``/``extent``: the reference path's box (the 3-D camera);
    ``peak``: :func:`error_peak` of the runs, when known (the headline's y range)."""
    tabs: dict[str, list] = {}     # tab name -> its quantities (in QUANTITIES order)
    for qty in QUANTITIES:
        if any(qty.entity in s.plots for s in specs):
            tabs.setdefault(qty.tab, []).append(qty)
    containers = []
    for name, qtys in tabs.items():
        n = len(qtys[0].components)
        panels = [component_view(q, i, specs) for i in range(n) for q in qtys]   # row i: component i of each
        if len(qtys) > 1 or n > 3:     # side by side (one column per quantity), or 2x2 for the four wheels
            containers.append(rrb.Grid(*panels, grid_columns=len(qtys) if len(qtys) > 1 else 2, name=name))
        else:
            containers.append(rrb.Vertical(*panels, name=name))
        if qtys[0].entity == "error":  # the robot right after the tracking error
            containers.append(scene_view(specs, center, extent))
    texts = rrb.Tabs(rrb.TextDocumentView(name="about", origin="/about"),
                     *[rrb.TextDocumentView(name=s.label, origin=f"{s.root}/info") for s in specs])
    return rrb.Blueprint(
        rrb.Horizontal(rrb.Vertical(headline_view(specs, peak), texts, row_shares=[3, 1]),
                       rrb.Tabs(*containers, active_tab=0 if len(specs) > 1 else 1),   # several: e; one: 3D
                       column_shares=[1, 1]),
        rrb.BlueprintPanel(state="collapsed"), rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed", timeline=TIMELINE, play_state="following"))   # opens on the last frame


def view_box(q_ref: np.ndarray):
    """Centre and half-size of the reference path's x-y box, with a margin (where the 3-D camera looks)."""
    xy = q_ref[np.all(np.isfinite(q_ref[:, :2]), axis=1), :2]
    if len(xy) == 0:
        return (0.0, 0.0), 1.0
    lo, hi = xy.min(0), xy.max(0)
    return tuple(float(c) for c in (lo + hi) / 2), float(np.max(hi - lo) / 2 + 0.4)


def about_markdown(specs: list[RunSpec]) -> str:
    """What the layout shows, and which colour is which run (first: the text panel is small)."""
    runs = ", ".join(f"**{s.color_name}** `{s.label}`" for s in specs)
    tabs: dict[str, list[str]] = {}
    for q in QUANTITIES:
        tabs.setdefault(q.tab, []).append(q.about)
    panels = "\n".join(f"- **{t}**: {'; '.join(a)};" for t, a in tabs.items())
    return f"""{"Runs" if len(specs) > 1 else "Run"}: {runs}. Every line and robot of a run has its colour.
Scrub the **sim_time** timeline (bottom).

**{HEADLINE_TITLE}** (left): the position error |e| = ‖(e_x, e_y)‖ of every run over the {LAST_WINDOW_S:g} s
before the time cursor (the window of the metrics' last-10-s figures). With several runs its y range is fixed
to leave room for the legend; double-click the plot to fit it to the data.

**Tabs** (right), one panel per component, the runs overlaid (hover a line for its name):
{panels}
- **3D** (Z up, grid lines every 0.1 m): the robot (chassis deck, hubs and rollers from the MuJoCo twin's
  model; the wheels turn by the integral of the logged wheel speed, one light roller and a yellow spoke per
  wheel show the spin; the white arrow on the deck is the robot's `y_c` axis, whose heading is the paper's θ);
  **estimate**, the observer's pose estimate q̂ as an outlined ghost; **reference**, the desired path (grey);
  **target**, q_d(t) (white dot above the deck); **trail**, the path travelled up to the cursor;
  **cmd_velocity** (yellow arrow), the reference velocity q̇_d (x, y) drawn as the distance it covers in
  {ARROW_SECONDS:g} s (the velocity the controller is asked to track; the force it commands is τ).

Each run's tab beside this one lists its scenario, parameters and metrics.
"""
