"""Logging one run into a recording stream, in columns (``send_columns``): static drawing and series
styles first, then rows ``k0:k1`` of the run's log as often as they come (a finished run: once; live: per
chunk), then the run's text. The same code serves a finished :class:`~mecanum_twin.sim.simulate.Result` and a
live run, so both give the same recording."""
from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass

import numpy as np
import rerun as rr

from mecanum_twin.model.params import Params
from mecanum_twin.recording.geometry import robot_geometry
from mecanum_twin.recording.panels import LIMIT_COLOR, LOGGED, RUN_COLOR_NAMES, RUN_COLORS, quantities_for

TIMELINE = "sim_time"
ARROW_SECONDS = 2.0      # the velocity arrow is the distance the reference velocity covers in this time [s]
SCENE_RATE_HZ = 100.0    # 3-D poses are logged at most this often; plots keep every control step


def safe_label(label: str) -> str:
    """A run label as one entity-path part (rerun allows fewer characters than a file name)."""
    return re.sub(r"[^A-Za-z0-9_.\-]", "_", label) or "run"


@dataclass(frozen=True)
class RunSpec:
    """What the logger and the layout need to know of a run."""

    label: str       # as shown
    index: int       # colour slot
    plots: tuple[str, ...]   # entities of the quantities it has
    tagged: bool = False     # several runs in the recording: series names carry the label

    @property
    def path(self) -> str:
        return safe_label(self.label)

    @property
    def root(self) -> str:
        return f"/runs/{self.path}"

    @property
    def color(self) -> tuple[int, int, int]:
        return RUN_COLORS[self.index % len(RUN_COLORS)]

    @property
    def color_name(self) -> str:
        return RUN_COLOR_NAMES[self.index % len(RUN_COLOR_NAMES)]

    def series(self, name: str) -> str:
        return f"{name} {self.label}" if self.tagged else name

    @classmethod
    def of(cls, label: str, index: int, keys, tagged: bool = False) -> "RunSpec":
        return cls(label=label, index=index, plots=quantities_for(keys), tagged=tagged)


def _quat_z(a: np.ndarray) -> np.ndarray:
    z = np.zeros_like(a)
    return np.stack([z, z, np.sin(a / 2), np.cos(a / 2)], -1)


def _quat_y(a: np.ndarray) -> np.ndarray:
    z = np.zeros_like(a)
    return np.stack([z, np.sin(a / 2), z, np.cos(a / 2)], -1)


def _lighter(rgb, f: float = 0.5):
    return tuple(int(round(c + f * (255 - c))) for c in rgb)


class RunLogger:
    """Logs one run into a recording stream; :meth:`rows` may be called per chunk (live)."""

    def __init__(self, rec: rr.RecordingStream, spec: RunSpec, params: Params):
        self.rec, self.spec, self.params = rec, spec, params
        self.geo = robot_geometry(params)
        self._last = None    # (t, trail point, wheel speed, wheel angle) of the last row sent: trail, spin go on
        self._limit_logged = False
        self._stride: int | None = None
        self._dz = 0.002 * spec.index   # overlaid runs sit a little apart in z: no z-fighting of decks and trails

    # --- static: geometry, reference path, series styles
    def log_static(self, q_ref: np.ndarray, U_max: float | None = None, duration: float | None = None) -> None:
        rec, spec, root, col = self.rec, self.spec, self.spec.root, self.spec.color
        self.log_geometry()
        ok = np.all(np.isfinite(q_ref[:, :2]), axis=1)
        ref = np.column_stack([q_ref[ok, :2], np.full(ok.sum(), 0.002)])
        rec.log(f"{root}/scene/reference", rr.LineStrips3D([ref], colors=[(200, 200, 200)], radii=0.004), static=True)
        rec.log(f"{root}/scene/trail", rr.LineStrips3D.from_fields(colors=[col], radii=0.006), static=True)
        rec.log(f"{root}/scene/target", rr.Points3D.from_fields(colors=[(255, 255, 255)], radii=0.012), static=True)
        rec.log(f"{root}/scene/cmd_velocity", rr.Arrows3D.from_fields(colors=[(255, 215, 0)], radii=0.006),
                static=True)
        for qty in LOGGED:
            if qty.entity in spec.plots:
                names = [spec.label] if qty.entity == "position_error" and spec.tagged else \
                    [spec.series(c) for c in qty.components]
                rec.log(f"{root}/plots/{qty.entity}", rr.SeriesLines(names=names, colors=[col] * len(names)),
                        static=True)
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
        ghost = (*_lighter(col), 200)
        rec.log(f"{root}/scene/estimate/deck", rr.Boxes3D(
            centers=g.box_centers, half_sizes=g.box_half_sizes * [1.02, 1.02, 1.5], quaternions=g.box_quats,
            colors=[ghost], radii=0.004, fill_mode="majorwireframe"), static=True)
        rec.log(f"{root}/scene/estimate/heading", rr.Arrows3D(
            origins=nose, vectors=heading, colors=[ghost], radii=0.004), static=True)

    def log_voltage_limit(self, U_max: float, t0: float, t1: float) -> None:
        """``±U_max`` as two flat series spanning the run (drawn as lines in the voltage panels)."""
        root = self.spec.root
        self.rec.log(f"{root}/plots/voltage_limit", rr.SeriesLines(
            names=[self.spec.series("+U_max"), self.spec.series("−U_max")], colors=[LIMIT_COLOR] * 2,
            widths=[1.0, 1.0]), static=True)
        self.rec.send_columns(f"{root}/plots/voltage_limit",
                              indexes=[rr.TimeColumn(TIMELINE, duration=[t0, t1])],
                              columns=rr.Scalars.columns(scalars=np.array([[U_max, -U_max]] * 2)))
        self._limit_logged = True

    # --- time series of rows k0:k1
    def rows(self, log: dict, k0: int, k1: int) -> None:
        if k1 <= k0:
            return
        d = {k: np.asarray(v[k0:k1]) for k, v in log.items()}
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

        for qty in LOGGED:
            if qty.key in d:
                rec.send_columns(f"{root}/plots/{qty.entity}", indexes=tcol,
                                 columns=rr.Scalars.columns(scalars=np.asarray(qty.value(d), float)))
        self._last = (t[-1:], pts[-1:], w[-1:], angle[-1:])

    # --- static text at the end
    def finish(self, res, t_end: float) -> None:
        sc = res.scenario
        if sc is not None and sc.plant_params != self.params:   # live without the scenario: fix the drawing
            self.params, self.geo = sc.plant_params, robot_geometry(sc.plant_params)
            self.log_geometry()
        if sc is not None and sc.U_max is not None and not self._limit_logged:
            self.log_voltage_limit(sc.U_max, float(res.t[0]) if len(res.t) else 0.0, t_end)
        self.rec.log(f"{self.spec.root}/info", rr.TextDocument(run_markdown(res, self.spec),
                                                                media_type=rr.MediaType.MARKDOWN), static=True)


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


def run_markdown(res, spec: RunSpec) -> str:
    """The run's scenario, method, parameters and metrics as markdown (the recording explains itself)."""
    from mecanum_twin.sim.scenario import scenario_dict  # noqa: PLC0415

    lines = [f"# {spec.label}: {res.method} on the {res.plant} plant", "",
             f"*{res.message}*; drawn in {spec.color_name}.", ""]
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
