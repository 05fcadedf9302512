"""Rerun recordings of runs: a 3-D view of the robot beside the time-series panels, on one timeline in
simulation seconds, with a saved default layout and the scenario, parameters and metrics as text.

One recording (application id ``mecanum-twin``) holds one or more runs, each under its own label::

    /runs/<label>/scene/...   3-D: robot (chassis + spinning wheels), estimate (observer ghost), trail,
                              reference (static path), target (q_d), cmd_velocity (arrow)
    /runs/<label>/plots/...   time series: error, tau, voltage, voltage_limit, wheel_speed, s, c_hat,
                              observer_position, observer_velocity, slip
    /runs/<label>/info        markdown: scenario, method, parameters, metrics
    /about                    markdown: what each panel shows

A finished :class:`~mecanum_twin.simulate.Result` and a live run (:class:`LiveRecorder`, fed by the loop's
monitor hook) go through the same column logger, so both give the same recording. docs/recording.md.
"""
from __future__ import annotations

import atexit
import dataclasses
import functools
import os
import re
import subprocess
import sys
import time
import uuid
import weakref
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from .metrics import tracking_error
from .params import Params

APP_ID = "mecanum-twin"
TIMELINE = "sim_time"
ARROW_SECONDS = 2.0      # the velocity arrow is the distance the reference velocity covers in this time [s]
SCENE_RATE_HZ = 100.0    # 3-D poses are logged at most this often; plots keep every control step
LIVE_SEND_INTERVAL_S = 0.2   # live: coalesce the loop's 100-step chunks into one send per this much wall time
DEFAULT_GRPC_PORT = 9876

RUN_COLORS = [(31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189), (140, 86, 75)]
AXIS_COLORS = [(228, 26, 28), (77, 175, 74), (55, 126, 184)]                  # x, y, theta
WHEEL_COLORS = [(31, 119, 180), (255, 127, 14), (44, 160, 44), (148, 103, 189)]


# ------------------------------------------------------------------ geometry (shared with the MJCF model)
@dataclass(frozen=True)
class WheelGeometry:
    """One wheel in the chassis frame; hub and rollers in the wheel frame (which spins about its +y)."""

    position: np.ndarray        # (3,) wheel centre
    hub_radius: float
    hub_length: float
    hub_quat: np.ndarray        # (4,) xyzw: the cylinder's +z onto the axle
    roller_centers: np.ndarray  # (n, 3)
    roller_half_sizes: np.ndarray   # (n, 3) ellipsoid semi-axes
    roller_quats: np.ndarray    # (n, 4) xyzw


@dataclass(frozen=True)
class RobotGeometry:
    """What the 3-D view draws. The chassis frame is the paper's robot frame ``(x_c, y_c, z)`` at axle height."""

    base_height: float          # chassis frame above the floor [m]
    wheel_radius: float         # r: the spin marker's length
    box_centers: np.ndarray     # (m, 3) chassis boxes
    box_half_sizes: np.ndarray  # (m, 3)
    box_quats: np.ndarray       # (m, 4) xyzw
    wheels: tuple[WheelGeometry, ...]

    @property
    def deck_top(self) -> float:
        return float(np.max(self.box_centers[:, 2] + self.box_half_sizes[:, 2]))


def _xyzw(q_wxyz) -> np.ndarray:
    return np.asarray(q_wxyz, float)[[1, 2, 3, 0]]


@functools.lru_cache(maxsize=16)
def robot_geometry(params: Params) -> RobotGeometry:
    """Chassis boxes, wheel hubs and rollers read off the twin's compiled MJCF model (mecanum_twin.plants.mujoco.model), so the
    ideal plant and the MuJoCo twin are drawn alike and exactly as the twin simulates them."""
    import mujoco  # noqa: PLC0415  (heavy; only when a recording is made)

    from .plants.mujoco.model import build_robot_spec  # noqa: PLC0415

    m = build_robot_spec(params).compile()
    chassis = m.body("chassis").id
    box, cyl = mujoco.mjtGeom.mjGEOM_BOX, mujoco.mjtGeom.mjGEOM_CYLINDER
    boxes = [g for g in range(m.ngeom) if m.geom_bodyid[g] == chassis and m.geom_type[g] == box]
    wheels = []
    for i in range(1, 5):
        b = m.body(f"wheel{i}").id
        hub = next(g for g in range(m.ngeom) if m.geom_bodyid[g] == b and m.geom_type[g] == cyl)
        centers, halves, quats = [], [], []
        for rb in (k for k in range(m.nbody) if m.body_parentid[k] == b):
            for g in (g for g in range(m.ngeom) if m.geom_bodyid[g] == rb):
                c, q = np.zeros(3), np.zeros(4)
                mujoco.mju_rotVecQuat(c, m.geom_pos[g], m.body_quat[rb])
                mujoco.mju_mulQuat(q, m.body_quat[rb], m.geom_quat[g])
                centers.append(m.body_pos[rb] + c)
                halves.append(m.geom_size[g].copy())
                quats.append(_xyzw(q))
        wheels.append(WheelGeometry(
            position=m.body_pos[b].copy(), hub_radius=float(m.geom_size[hub][0]),
            hub_length=2 * float(m.geom_size[hub][1]), hub_quat=_xyzw(m.geom_quat[hub]),
            roller_centers=np.array(centers).reshape(-1, 3), roller_half_sizes=np.array(halves).reshape(-1, 3),
            roller_quats=np.array(quats).reshape(-1, 4)))
    return RobotGeometry(
        base_height=float(m.body_pos[chassis][2]), wheel_radius=params.r,
        box_centers=m.geom_pos[boxes].copy(), box_half_sizes=m.geom_size[boxes].copy(),
        box_quats=np.array([_xyzw(m.geom_quat[g]) for g in boxes]).reshape(-1, 4), wheels=tuple(wheels))


# ------------------------------------------------------------------ what a run's arrays become
def _quat_z(a: np.ndarray) -> np.ndarray:
    z = np.zeros_like(a)
    return np.stack([z, z, np.sin(a / 2), np.cos(a / 2)], -1)


def _quat_y(a: np.ndarray) -> np.ndarray:
    z = np.zeros_like(a)
    return np.stack([z, np.sin(a / 2), z, np.cos(a / 2)], -1)


XYT = ("x", "y", "θ")
WHEELS = ("1", "2", "3", "4")
# (entity, panel title, series name prefixes, log key needed, value function of the row slice)
PLOTS = [
    ("error", "tracking error e = q_d − q [m, rad]", [f"e_{a}" for a in XYT], "q",
     lambda d: tracking_error(d["q_ref"], d["q"])),
    ("tau", "generalized force τ [N, N m]", [f"τ_{a}" for a in XYT], "tau", lambda d: d["tau"]),
    ("voltage", "motor voltage U [V]", [f"U_{w}" for w in WHEELS], "U", lambda d: d["U"]),
    ("wheel_speed", "wheel speed [rad/s]", [f"ω_{w}" for w in WHEELS], "wheel_speed", lambda d: d["wheel_speed"]),
    ("s", "sliding variable s", [f"s_{a}" for a in XYT], "s", lambda d: d["s"]),
    ("c_hat", "adaptive gain ĉ", [f"ĉ_{a}" for a in XYT], "c_hat", lambda d: d["c_hat"]),
    ("observer_position", "observer error q − q̂ [m, rad]", [f"{a}−{a}̂" for a in XYT], "q_hat",
     lambda d: tracking_error(d["q"], d["q_hat"])),
    ("observer_velocity", "observer error q̇ − q̇̂ [m/s, rad/s]", [f"v{a}−v̂{a}" for a in XYT], "q_v_hat",
     lambda d: d["q_v"] - d["q_v_hat"]),
    ("slip", "wheel contact slip [m/s]", [f"slip_{w}" for w in WHEELS], "slip", lambda d: d["slip"]),
]
LOG_KEYS = ("t", "q", "q_ref", "q_v_ref", "q_hat", "q_v_hat", "q_v", "tau", "U", "wheel_speed", "s", "c_hat", "slip")


def result_log(res) -> dict[str, np.ndarray]:
    """A :class:`Result`'s arrays under the monitor hook's ``log`` keys (what the logger consumes)."""
    d = {k: getattr(res, k) for k in LOG_KEYS[:10]}
    d.update(res.internals)
    if res.slip is not None:
        d["slip"] = res.slip
    return d


def _safe(label: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.\-]", "_", label) or "run"


def _shade(rgb, run_index: int):
    """Per-run variant of a component colour: runs after the first are lighter, then darker, ..."""
    f = [0.0, 0.5, -0.5, 0.25, -0.25][run_index % 5]
    target = 255 if f > 0 else 0
    return tuple(int(round(c + abs(f) * (target - c))) for c in rgb)


@dataclass
class _RunSpec:
    """What the layout needs to know of a run."""

    label: str       # as shown
    path: str        # entity-path-safe label
    index: int       # colour slot
    plots: tuple[str, ...]
    tagged: bool = False     # series names carry the label (recordings of several runs)

    def series(self, name: str) -> str:
        return f"{name} {self.label}" if self.tagged else name

    @property
    def root(self) -> str:
        return f"/runs/{self.path}"

    @property
    def color(self):
        return RUN_COLORS[self.index % len(RUN_COLORS)]


def _plots_for(keys) -> tuple[str, ...]:
    return tuple(p[0] for p in PLOTS if p[3] in keys)


class _RunLogger:
    """Logs one run into a recording stream, in columns; ``rows`` may be called per chunk (live)."""

    def __init__(self, rec: rr.RecordingStream, spec: _RunSpec, params: Params):
        self.rec, self.spec, self.params = rec, spec, params
        self.geo = robot_geometry(params)
        self._last = None    # (t, trail point, wheel speed, wheel angle) of the last row sent: trail, spin go on
        self._limit_logged = False
        self._stride: int | None = None
        self._dz = 0.002 * spec.index   # overlaid runs sit a little apart in z: no z-fighting of decks and trails

    # --- static: geometry, reference path, series styles
    def log_static(self, q_d: np.ndarray, U_max: float | None = None, duration: float | None = None) -> None:
        rec, root, col = self.rec, self.spec.root, self.spec.color
        self.log_geometry()
        ok = np.all(np.isfinite(q_d[:, :2]), axis=1)
        ref = np.column_stack([q_d[ok, :2], np.full(ok.sum(), 0.002)])
        rec.log(f"{root}/scene/reference", rr.LineStrips3D([ref], colors=[(200, 200, 200)], radii=0.004), static=True)
        rec.log(f"{root}/scene/trail", rr.LineStrips3D.from_fields(colors=[col], radii=0.006), static=True)
        rec.log(f"{root}/scene/target", rr.Points3D.from_fields(colors=[(255, 255, 255)], radii=0.012), static=True)
        rec.log(f"{root}/scene/cmd_velocity", rr.Arrows3D.from_fields(colors=[(255, 215, 0)], radii=0.006),
                static=True)
        for name, _, series, _, _ in PLOTS:
            if name in self.spec.plots:
                colors = AXIS_COLORS if len(series) == 3 else WHEEL_COLORS
                rec.log(f"{root}/plots/{name}", rr.SeriesLines(
                    names=[self.spec.series(s) for s in series],
                    colors=[_shade(c, self.spec.index) for c in colors]), static=True)
        if U_max is not None and duration is not None:
            self.log_voltage_limit(U_max, 0.0, duration)

    def log_geometry(self) -> None:
        rec, root, g = self.rec, self.spec.root, self.geo
        col = self.spec.color
        rec.log(f"{root}/scene/robot/deck", rr.Boxes3D(
            centers=g.box_centers, half_sizes=g.box_half_sizes, quaternions=g.box_quats, colors=[col],
            fill_mode="solid"), static=True)
        nose = [[0.0, 0.0, g.deck_top + 0.002]]
        heading = [[0.0, 0.8 * float(g.box_half_sizes[0, 1]), 0.0]]     # +y_c: the paper's heading theta
        rec.log(f"{root}/scene/robot/heading", rr.Arrows3D(origins=nose, vectors=heading, colors=[(255, 255, 255)],
                                                           radii=0.006), static=True)
        for i, w in enumerate(g.wheels, start=1):
            base = f"{root}/scene/robot/wheel_{i}"
            rec.log(f"{base}/hub", rr.Cylinders3D(lengths=[w.hub_length], radii=[w.hub_radius],
                                                  quaternions=[w.hub_quat], colors=[(170, 170, 170)],
                                                  fill_mode="solid"), static=True)
            roller_colors = [(40, 40, 40)] * len(w.roller_centers)
            if roller_colors:
                roller_colors[0] = (230, 230, 230)      # one light roller: the spin shows even when blurred
            rec.log(f"{base}/rollers", rr.Ellipsoids3D(
                centers=w.roller_centers, half_sizes=w.roller_half_sizes, quaternions=w.roller_quats,
                colors=roller_colors, fill_mode="solid"), static=True)
            y = 0.5 * w.hub_length + 0.002                                 # spokes on both hub faces
            spokes = [[[0, s, 0], [0, s, -g.wheel_radius]] for s in (y, -y)]
            rec.log(f"{base}/spoke", rr.LineStrips3D(spokes, colors=[(255, 215, 0)], radii=0.004), static=True)
        rec.log(f"{root}/scene/estimate/deck", rr.Boxes3D(
            centers=g.box_centers, half_sizes=g.box_half_sizes * [1.02, 1.02, 1.5], quaternions=g.box_quats,
            colors=[(*_shade(col, 1), 200)], radii=0.004, fill_mode="majorwireframe"), static=True)
        rec.log(f"{root}/scene/estimate/heading", rr.Arrows3D(
            origins=nose, vectors=heading, colors=[(*_shade(col, 1), 200)], radii=0.004), static=True)

    def log_voltage_limit(self, U_max: float, t0: float, t1: float) -> None:
        """``±U_max`` as two flat series spanning the run (drawn as lines in the voltage panel)."""
        root = self.spec.root
        self.rec.log(f"{root}/plots/voltage_limit", rr.SeriesLines(
            names=[self.spec.series("+U_max"), self.spec.series("−U_max")], colors=[(200, 0, 0)] * 2,
            widths=[1.0, 1.0]), static=True)
        self.rec.send_columns(f"{root}/plots/voltage_limit",
                              indexes=[rr.TimeColumn(TIMELINE, duration=[t0, t1])],
                              columns=rr.Scalars.columns(scalars=np.array([[U_max, -U_max]] * 2)))
        self._limit_logged = True

    # --- time series of rows k0:k1
    def rows(self, log: dict, k0: int, k1: int) -> None:
        if k1 <= k0:
            return
        d = {k: np.asarray(v[k0:k1]) for k, v in log.items() if k in LOG_KEYS}
        rec, root, g = self.rec, self.spec.root, self.geo
        t = d["t"]
        tcol = [rr.TimeColumn(TIMELINE, duration=t)]
        q = d["q"]
        if self._stride is None:
            T = float(log["t"][1] - log["t"][0]) if len(log["t"]) > 1 else 1.0
            self._stride = max(1, int(round(1.0 / (SCENE_RATE_HZ * T))))

        # wheel spin angle: trapezoidal integral of the wheel speed, continued across chunks
        w = d["wheel_speed"]
        if self._last is None:
            t_prev, w_prev, a_prev = t[:1], w[:1], np.zeros((1, 4))
        else:
            t_prev, w_prev, a_prev = self._last[0], self._last[2], self._last[3]
        tt = np.concatenate([t_prev, t])
        ww = np.concatenate([w_prev, w])
        angle = a_prev + np.cumsum(0.5 * (ww[1:] + ww[:-1]) * np.diff(tt)[:, None], axis=0)

        # the 3-D scene at <= SCENE_RATE_HZ (the viewer's frame rate, not the control rate), always with the
        # chunk's last row; the wheel angle above was integrated at the full rate first
        sel = np.arange(k0, k1) % self._stride == 0
        sel[-1] = True
        ts, qs, ang = t[sel], q[sel], angle[sel]
        ns = len(ts)
        scol = [rr.TimeColumn(TIMELINE, duration=ts)]
        pos = np.column_stack([qs[:, :2], np.full(ns, g.base_height + self._dz)])
        rec.send_columns(f"{root}/scene/robot", indexes=scol,
                         columns=rr.Transform3D.columns(translation=pos, quaternion=_quat_z(qs[:, 2] - np.pi / 2)))
        for i, wg in enumerate(g.wheels):
            rec.send_columns(f"{root}/scene/robot/wheel_{i + 1}", indexes=scol, columns=rr.Transform3D.columns(
                translation=np.broadcast_to(wg.position, (ns, 3)), quaternion=_quat_y(ang[:, i])))
        qh = d["q_hat"][sel]
        rec.send_columns(f"{root}/scene/estimate", indexes=scol, columns=rr.Transform3D.columns(
            translation=np.column_stack([qh[:, :2], np.full(ns, g.base_height + self._dz)]),
            quaternion=_quat_z(qh[:, 2] - np.pi / 2)))

        # trail: one segment per row, from the previous pose (the view shows all segments up to the cursor)
        pts = np.column_stack([qs[:, :2], np.full(ns, 0.004 + self._dz)])
        prev = np.concatenate([pts[:1] if self._last is None else self._last[1], pts[:-1]])
        rec.send_columns(f"{root}/scene/trail", indexes=scol,
                         columns=rr.LineStrips3D.columns(strips=np.stack([prev, pts], 1)))
        qd = d["q_ref"][sel]
        rec.send_columns(f"{root}/scene/target", indexes=scol, columns=rr.Points3D.columns(   # above the deck
            positions=np.column_stack([qd[:, :2], np.full(ns, g.base_height + g.deck_top + 0.02)])))
        v = d["q_v_ref"][sel]
        rec.send_columns(f"{root}/scene/cmd_velocity", indexes=scol, columns=rr.Arrows3D.columns(
            origins=np.column_stack([qs[:, :2], np.full(ns, g.base_height + g.deck_top + 0.01)]),
            vectors=np.column_stack([v[:, :2] * ARROW_SECONDS, np.zeros(ns)])))

        for name, _, _, key, fn in PLOTS:
            if key in d:
                rec.send_columns(f"{root}/plots/{name}", indexes=tcol,
                                 columns=rr.Scalars.columns(scalars=np.asarray(fn(d), float)))
        self._last = (t[-1:], pts[-1:], w[-1:], angle[-1:])

    # --- static text at the end
    def finish(self, res, t_end: float) -> None:
        sc = res.scenario
        if sc is not None and sc.plant_params != self.params:   # live without the scenario: fix the drawing
            self.params, self.geo = sc.plant_params, robot_geometry(sc.plant_params)
            self.log_geometry()
        if sc is not None and sc.U_max is not None and not self._limit_logged:
            self.log_voltage_limit(sc.U_max, float(res.t[0]) if len(res.t) else 0.0, t_end)
        self.rec.log(f"{self.spec.root}/info", rr.TextDocument(run_markdown(res, self.spec.label),
                                                                media_type=rr.MediaType.MARKDOWN), static=True)


# ------------------------------------------------------------------ text
def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


def run_markdown(res, label: str) -> str:
    """The run's scenario, method, parameters and metrics as markdown (the recording explains itself)."""
    from .scenario import scenario_dict  # noqa: PLC0415

    lines = [f"# {label}: {res.method} on the {res.plant} plant", "", f"*{res.message}*", ""]
    sc = res.scenario
    if sc is not None:
        s = scenario_dict(sc)
        lines += ["## Scenario", "", "| key | value |", "|---|---|"]
        for k in ("name", "source", "plant", "method", "controller", "controller_options", "observer",
                  "observer_options", "duration", "control_period", "integration_step", "seed", "U_max", "q0", "q_v0"):
            lines.append(f"| {k} | {_fmt(s[k])} |")
        lines.append(f"| trajectory | {_fmt(s['raw'].get('trajectory', {'kind': 'circle'}))} |")
        lines.append(f"| disturbance | {_fmt(s['raw'].get('disturbance', {'kind': 'sinusoidal'}))} |")
    lines += ["", "## Metrics", "", "| metric | value |", "|---|---|"]
    lines += [f"| {k} | {_fmt(v)} |" for k, v in res.metrics.items()]
    if sc is not None:
        nominal, truth = dataclasses.asdict(sc.params), dataclasses.asdict(sc.plant_params)
        lines += ["", "## Parameters", "", "Nominal (observer, controller); the plant's value where it differs.", "",
                  "| parameter | nominal | plant |", "|---|---|---|"]
        lines += [f"| {k} | {_fmt(v)} | {_fmt(truth[k]) if truth[k] != v else ''} |" for k, v in nominal.items()]
    return "\n".join(lines) + "\n"


ABOUT = f"""# mecanum-twin recording

Scrub the **sim_time** timeline; every run is overlaid in the 3-D view and in the plots (legend: `<series> <run>`).

**3-D view** (Z up, grid lines every 0.1 m), per run in its colour:
- the robot: chassis deck, hubs and rollers from the MuJoCo twin's model; the wheels turn by the integral of
  the logged wheel speed (one light roller and a yellow spoke per wheel show the spin); the white arrow on the
  deck is the robot's `y_c` axis, whose heading is the paper's θ;
- **estimate**: the observer's pose estimate q̂ as an outlined ghost;
- **reference**: the desired path (grey); **target**: the desired position q_d(t) (white dot, drawn above the deck);
- **trail**: the path travelled up to the cursor;
- **cmd_velocity** (yellow arrow, from the robot's centre): the reference velocity q̇_d (x, y), drawn as the
  distance it covers in {ARROW_SECONDS:g} s. It is the velocity the controller is asked to track; the force it
  actually commands is τ (panel).

**Plots**: tracking error e = q_d − q (θ wrapped); generalized force τ; the four motor voltages U with the
supply limit ±U_max (red) when the scenario sets one; wheel speeds; the sliding variables s and (RSTSM) the
adaptive gains ĉ; the observer's position and velocity estimation errors; on the MuJoCo twin, each wheel's
contact slip speed.

Each run's **info** tab lists its scenario, parameters and metrics.
"""


# ------------------------------------------------------------------ layout
def blueprint(specs: list[_RunSpec], center=(0.0, 0.0), extent: float = 1.0) -> rrb.Blueprint:
    """3-D view (left, above the text tabs) beside a grid of time-series panels (right)."""
    trail_range = rrb.VisibleTimeRanges(timeline=TIMELINE, start=rrb.TimeRangeBoundary.infinite(),
                                        end=rrb.TimeRangeBoundary.cursor_relative())
    cx, cy = center
    e = max(extent, 0.6)
    view3d = rrb.Spatial3DView(
        name="3D", origin="/", contents=[f"{s.root}/scene/**" for s in specs],
        overrides={f"{s.root}/scene/trail": trail_range for s in specs},
        line_grid=rrb.LineGrid3D(visible=True, spacing=0.1),
        eye_controls=rrb.EyeControls3D(position=(cx - 0.8 * e, cy - 1.7 * e, 1.4 * e),
                                       look_target=(cx, cy, 0.0), eye_up=(0.0, 0.0, 1.0)))
    texts = rrb.Tabs(rrb.TextDocumentView(name="about", origin="/about"),
                     *[rrb.TextDocumentView(name=f"info {s.label}", origin=f"{s.root}/info") for s in specs])
    panels = []
    for name, title, _, _, _ in PLOTS:
        contents = [f"{s.root}/plots/{name}" for s in specs if name in s.plots]
        if name == "voltage":   # listed even where no limit is (yet) known: a live run learns it only at the end
            contents += [f"{s.root}/plots/voltage_limit" for s in specs]
        if contents:
            panels.append(rrb.TimeSeriesView(name=title, origin="/", contents=contents,
                                             plot_legend=rrb.PlotLegend(corner="RightTop", visible=True)))
    return rrb.Blueprint(
        rrb.Horizontal(rrb.Vertical(view3d, texts, row_shares=[3, 1]), rrb.Grid(*panels, grid_columns=2),
                       column_shares=[1, 1]),
        rrb.BlueprintPanel(state="collapsed"), rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed", timeline=TIMELINE, play_state="following"))   # opens on the last frame


def _view_box(q_d: np.ndarray):
    xy = q_d[np.all(np.isfinite(q_d[:, :2]), axis=1), :2]
    if len(xy) == 0:
        return (0.0, 0.0), 1.0
    lo, hi = xy.min(0), xy.max(0)
    return tuple(float(c) for c in (lo + hi) / 2), float(np.max(hi - lo) / 2 + 0.4)


# ------------------------------------------------------------------ sinks and the atomic file
def has_display() -> bool:
    """A viewer window can open: always on macOS/Windows; on Linux/BSD only with X11 or Wayland."""
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def _grpc_url(addr: str) -> str:
    """``host:port`` (or a full ``rerun+http://host:port/proxy`` URL) of a running viewer."""
    if "://" in addr:
        return addr
    return f"rerun+http://{addr}/proxy"


class _Stream:
    """A dedicated recording stream and its sinks; a file is written under a temporary name in the same
    directory and moved onto ``path`` only by :meth:`close` (an interrupted run leaves no truncated file)."""

    def __init__(self, path: str | os.PathLike | None, spawn: bool, connect: str | None):
        self.path, self.tmp = (Path(path) if path is not None else None), None
        self.rec = rr.RecordingStream(APP_ID, recording_id=uuid.uuid4())
        sinks = []
        if self.path is not None:
            if not self.path.parent.is_dir():
                raise FileNotFoundError(2, "no such directory", str(self.path.parent))
            self.tmp = str(self.path.parent / f".{self.path.name}.{uuid.uuid4().hex[:8]}.part")
            sinks.append(rr.FileSink(self.tmp))
        urls = []
        if spawn:
            if has_display():
                rr.spawn(port=DEFAULT_GRPC_PORT, connect=False, recording=self.rec)   # (checks that rec is enabled)
                urls.append(_grpc_url(f"127.0.0.1:{DEFAULT_GRPC_PORT}"))
            else:
                print("mecanum-twin: --spawn: no display (DISPLAY/WAYLAND_DISPLAY unset), not opening a viewer; "
                      "use --connect HOST:PORT to stream to a viewer elsewhere", file=sys.stderr)
        if connect is not None and _grpc_url(connect) not in urls:
            urls.append(_grpc_url(connect))
        sinks += [rr.GrpcSink(u) for u in urls]
        self.active = bool(sinks)
        if self.active:
            self.rec.set_sinks(*sinks)

    def close(self) -> None:
        """Flush and close every sink, then move the file into place."""
        self.rec.flush()
        self.rec.disconnect()
        if self.tmp is not None:
            os.replace(self.tmp, self.path)
            self.tmp = None

    def abort(self) -> None:
        try:
            self.rec.disconnect()
        finally:
            if self.tmp is not None:
                Path(self.tmp).unlink(missing_ok=True)
                self.tmp = None


def _unique_labels(labels: list[str]) -> list[str]:
    seen: dict[str, int] = {}
    out = []
    for lab in labels:
        n = seen.get(_safe(lab), 0)
        seen[_safe(lab)] = n + 1
        out.append(lab if n == 0 else f"{lab}-{n + 1}")
    return out


def _spec_of(label: str, index: int, keys, tagged: bool = False) -> _RunSpec:
    return _RunSpec(label=label, path=_safe(label), index=index, plots=_plots_for(keys), tagged=tagged)


# ------------------------------------------------------------------ public API
def write_recording(results: list, path: str | None, *, labels: list[str] | None = None, spawn: bool = False,
                    connect: str | None = None) -> None:
    """Write the runs into one recording at ``path`` (atomically) and/or stream it to a viewer.

    ``labels`` name the runs (default ``<method>-<plant>``); each run lives under ``/runs/<label>``.
    """
    if not results:
        raise ValueError("write_recording: no results")
    if labels is None:
        labels = [f"{r.method}-{r.plant}" for r in results]
    if len(labels) != len(results):
        raise ValueError(f"write_recording: {len(labels)} labels for {len(results)} results")
    if path is None and not spawn and connect is None:
        raise ValueError("write_recording: give a path, spawn=True or connect=ADDR")
    labels = _unique_labels(list(labels))
    logs = [result_log(r) for r in results]
    specs = [_spec_of(lab, i, d.keys(), len(results) > 1) for i, (lab, d) in enumerate(zip(labels, logs))]
    stream = _Stream(path, spawn, connect)
    try:
        rec = stream.rec
        center, extent = _view_box(results[0].q_ref)
        rec.send_blueprint(blueprint(specs, center, extent), make_active=True, make_default=True)
        rec.log("/about", rr.TextDocument(ABOUT, media_type=rr.MediaType.MARKDOWN), static=True)
        for res, d, spec in zip(results, logs, specs):
            sc = res.scenario
            logger = _RunLogger(rec, spec, sc.plant_params if sc is not None else Params())
            logger.log_static(res.q_ref, sc.U_max if sc is not None else None, float(res.t[-1]) if len(res.t) else 0.0)
            logger.rows(d, 0, len(res.t))
            logger.finish(res, float(res.t[-1]) if len(res.t) else 0.0)
        stream.close()
    except BaseException:
        stream.abort()
        raise


_LIVE: "weakref.WeakSet[LiveRecorder]" = weakref.WeakSet()


@atexit.register
def _close_unfinished() -> None:
    """At exit, recorders never finished (Ctrl-C, or a caller that skipped ``finish``): viewers get the rows
    seen so far, half-written files are dropped."""
    for r in list(_LIVE):
        if not r._done and r._logger is not None:
            try:
                r._send()
            except Exception:  # noqa: BLE001  (exiting anyway: closing the sinks matters more)
                pass
        r.abort()


class LiveRecorder:
    """Monitor for ``simulate(..., monitors=[rec])``: streams the run to a viewer (and/or a file) while it goes.

    Rows are sent with ``send_columns`` as the loop reports them, coalesced to one send per
    :data:`LIVE_SEND_INTERVAL_S` of wall time. Call :meth:`finish` with the result to log the run's text and
    close the stream; ``with LiveRecorder(...) as rec:`` discards a half-written file if the run raises.
    ``scenario`` (optional) lets the drawing use its parameters and supply limit from the first chunk; without
    it the default ``Params`` are drawn until :meth:`finish` corrects them.
    """

    def __init__(self, label: str, *, spawn: bool = False, connect: str | None = None, path: str | None = None,
                 scenario=None):
        self.label, self.scenario = label, scenario
        self._stream = _Stream(path, spawn, connect)
        self._logger: _RunLogger | None = None
        self._log, self._sent, self._pending, self._t_send = None, 0, 0, 0.0
        self._done = False
        _LIVE.add(self)

    def on_chunk(self, log: dict, k0: int, k1: int) -> None:
        if self._done or not self._stream.active:
            return
        self._log, self._pending = log, k1
        if self._logger is None:
            self._start(log)
        if time.perf_counter() - self._t_send >= LIVE_SEND_INTERVAL_S:
            self._send()

    def _start(self, log: dict) -> None:
        sc = self.scenario
        spec = _spec_of(self.label, 0, log.keys())
        rec = self._stream.rec
        center, extent = _view_box(log["q_ref"])   # the loop samples the whole reference before the first step
        rec.send_blueprint(blueprint([spec], center, extent), make_active=True, make_default=True)
        rec.log("/about", rr.TextDocument(ABOUT, media_type=rr.MediaType.MARKDOWN), static=True)
        self._logger = _RunLogger(rec, spec, sc.plant_params if sc is not None else Params())
        if sc is not None:
            self._logger.log_static(log["q_ref"], sc.U_max, sc.duration)
        else:
            self._logger.log_static(log["q_ref"])

    def _send(self) -> None:
        if self._pending > self._sent:
            self._logger.rows(self._log, self._sent, self._pending)
            self._sent = self._pending
        self._t_send = time.perf_counter()

    def finish(self, result) -> None:
        """Send the last rows and the run's text (scenario, parameters, metrics), then close the stream."""
        if self._done:
            return
        try:
            if self._stream.active:
                if self._logger is None:      # no chunk seen (e.g. a zero-length run): log from the result
                    self.on_chunk(result_log(result), 0, len(result.t))
                self._send()
                self._logger.finish(result, float(result.t[-1]) if len(result.t) else 0.0)
            self._stream.close()
        except BaseException:
            self._stream.abort()
            raise
        finally:
            self._done = True

    def abort(self) -> None:
        """Stop without finishing: close the sinks and delete the unfinished file (never ``path`` itself)."""
        if not self._done:
            self._done = True
            self._stream.abort()

    def __enter__(self) -> "LiveRecorder":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            self.abort()


def view(path: str) -> int:
    """Open a recording in the Rerun viewer; 1 (with a one-line hint) when there is no display, 2 if no file."""
    p = Path(path)
    if not p.is_file():
        print(f"{path}: no such recording file", file=sys.stderr)
        return 2
    if not has_display():
        print(f"no display to open a viewer here (DISPLAY/WAYLAND_DISPLAY unset): copy {p.name} to a machine with "
              f"one and run `rerun {p.name}`, or `rerun --web-viewer {p.name}` for the browser viewer",
              file=sys.stderr)
        return 1
    return subprocess.call([sys.executable, "-m", "rerun", str(p)])
