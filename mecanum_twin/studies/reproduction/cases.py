"""The paper's Section 5 experiment matrix: which cases run, and what each worker returns.

Cases run in batches on worker processes (:func:`mecanum_twin.sim.runner.run_cases` with
:func:`load_study_case` and :func:`case_row`); each case's :class:`~.rows.CaseRow` holds the run's
metrics, the figures the report needs beyond them (observer errors, steady-state voltage and chattering, slip,
chassis height and tilt) and decimated series for the figures (plus the full-rate error of circle /
circle_load, whose difference is the load's effect), so that at most about 1 MB per case crosses the process
boundary. Diagnostic variants (:data:`VARIANTS`) change one thing each, to *measure* why the twin and the
ideal model differ.

Position error throughout: the larger of |e_x|, |e_y| (:func:`mecanum_twin.sim.metrics.max_xy_error`, the README
and claims figure); "last 10 s": :data:`mecanum_twin.sim.metrics.LAST_WINDOW_S`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mecanum_twin.data import SCENARIO_DIR
from mecanum_twin.sim.runner import Case, load_case
from mecanum_twin.sim.metrics import LAST_WINDOW_S, chattering_index, max_xy_error
from mecanum_twin.plants import PLANTS
from mecanum_twin.blocks.methods import PAPER_METHODS
from mecanum_twin.sim.scenario import METHODS, duration_overrides  # noqa: F401  (duration_overrides lives in scenario.py; reproduce imports it from here)
from mecanum_twin.sim.simulate import simulate
from mecanum_twin.studies.reproduction.rows import CaseRow, Figures, LoadEffect, label_of

PATHS = ("circle", "eight", "anti_c", "circle_load")          # scenarios/<path>.toml
PATH_TITLES = {"circle": "circle (25) + (26)", "eight": "eight + (26)", "anti_c": "anti-C + (26)",
               "circle_load": "circle + (26) + 50 kg at 20 s"}
MATRIX_METHODS = PAPER_METHODS                                  # the paper's presets (methods.PAPER_METHODS): pid, stsm-hosmo, rstsm-hosmo, rstsm-hgo

# A realistic supply for Table 1's motors (k_a = 0.013 N m/A, R_a = 1.9 Ohm: a small 12-24 V gear motor).
# The paper gives none; the default runs have no limit. 24 V is the common mobile-robot battery voltage.
SUPPLY_V = 24.0
SMALL_SUPPLY_V = 12.0        # the smaller common battery (column time_above_12V_frac)
FIG_STRIDE = 10              # figure series: one point per 10 control periods (10 ms at the default 1 ms)
LOAD_WINDOW_S = LAST_WINDOW_S   # the windows either side of the load step: as long as the steady-state one
REACHED = 0.1                # surface_reaching_time_s: every |s_i| within 10 % of its initial magnitude


@dataclass(frozen=True)
class Variant:
    """A diagnostic variant: one thing changed, on some plants and paths."""

    plants: tuple[str, ...]
    paths: tuple[str, ...]
    overrides: tuple[str, ...]    # as for --set, after the case's own
    title: str                    # for the report


VARIANTS: dict[str, Variant] = {
    "noC": Variant(("ideal",), PATHS, ("plant_options.ideal.include_C=false",),
                   "ideal plant without the paper's C term (`plant_options.ideal.include_C=false`)"),
    "supply24": Variant(PLANTS, ("circle",), (f"supply.U_max={SUPPLY_V}",),
                        f"motor voltages clipped to +-{SUPPLY_V:g} V (`supply.U_max={SUPPLY_V:g}`)"),
    "rollers24": Variant(("mujoco",), ("circle",), ("plant_options.mujoco.rollers=24",),
                         "twin with 24 rollers per wheel instead of 10 (`plant_options.mujoco.rollers=24`)"),
    "step0.25ms": Variant(("mujoco",), ("circle",), ("integration_step=0.00025",),
                          "twin with a 0.25 ms physics step instead of 1 ms (`integration_step=0.00025`)"),
}
LOAD_PAIR = ("circle", "circle_load")   # identical scenarios but for the load: their difference is its effect


# ------------------------------------------------------------------ cases
@dataclass(frozen=True)
class StudyCase:
    """One run of the study: a path of the matrix, a method, a plant, and a diagnostic variant or None."""

    path: str
    method: str
    plant: str
    variant: str | None = None
    overrides: tuple[str, ...] = ()    # --duration, --set, then the variant's own

    @property
    def label(self) -> str:
        return label_of(self.path, self.variant)

    @property
    def case(self) -> Case:
        """The case for :func:`mecanum_twin.sim.runner.run_cases`: the shipped scenario file and the overrides."""
        return Case(str(SCENARIO_DIR / f"{self.path}.toml"), self.method, self.plant, self.overrides, self.label)


def build_cases(plants=PLANTS, methods=MATRIX_METHODS, paths=PATHS, overrides=(), diagnostics=True,
                path_overrides: dict | None = None) -> list[StudyCase]:
    """The matrix (``variant=None``) and, if asked, the diagnostic variants, in this order.

    ``path_overrides[path]`` (``--duration``), then ``overrides`` (``--set``) apply to every case of that path,
    before the variant's own."""
    po = path_overrides or {}
    paths = [p for p in PATHS if p in paths]

    def over(p):
        return (*po.get(p, ()), *overrides)

    cases = [StudyCase(p, m, pl, None, over(p)) for pl in plants for p in paths for m in methods]
    if diagnostics:
        for name, v in VARIANTS.items():
            cases += [StudyCase(p, m, pl, name, (*over(p), *v.overrides))
                      for pl in plants if pl in v.plants for p in paths if p in v.paths for m in methods]
    return cases


def cost_order(cases: list[StudyCase]) -> list[int]:
    """Indices, most expensive first (twin before ideal), so the pool's last job is a short one."""
    return sorted(range(len(cases)), key=lambda i: (cases[i].plant != "mujoco", cases[i].variant is not None))


# ------------------------------------------------------------------ one case (worker process)
def load_study_case(case: StudyCase):
    """The scenario of a study case (the loader :func:`mecanum_twin.sim.runner.run_cases` is given)."""
    return load_case(case.case)


def run_one(case: StudyCase) -> CaseRow:
    """Run one case alone."""
    sc = load_study_case(case)
    return case_row(case, sc, simulate(sc))


def case_row(case: StudyCase, sc, res) -> CaseRow:
    """The row of a finished case: its metrics, the study's figures, and the series the figures draw
    (matrix runs only; the full-rate error too for :data:`LOAD_PAIR`)."""
    load_times = [ev.time for ev in sc.events]
    row = CaseRow(path=case.path, method=case.method, plant=case.plant, variant=case.variant,
                  scenario=sc.name, overrides=case.overrides, complete=res.complete, message=res.message,
                  metrics=res.metrics, figures=extra_figures(res, load_times[0] if load_times else None),
                  voltage_limit_V=sc.U_max, engine_time_s=res.engine_time_s)
    if case.variant is None:             # figures use the matrix runs only
        row.series = figure_series(res)
        if case.path in LOAD_PAIR:       # full-rate error and c_hat: the load's effect is their difference
            row.load_series = {"t": res.t, "e": res.error[:, :2].copy(),
                               **({"c_hat": res.internals["c_hat"]} if "c_hat" in res.internals else {})}
    return row


def _window(t, a, b):
    return (t >= a - 1e-9) & (t < b - 1e-9)


def _fmax(a) -> float:
    return float(np.max(a)) if np.size(a) else float("nan")


def max_xy_over(e, mask) -> float:
    """The position error over the samples in ``mask``: :func:`~mecanum_twin.sim.metrics.max_xy_error` of the
    per-axis maxima of |e| there (NaN for an empty window)."""
    e = np.asarray(e)[mask]
    return max_xy_error(np.max(np.abs(e[:, :2]), axis=0)) if len(e) else float("nan")


def extra_figures(res, load_time: float | None) -> Figures:
    """Figures that the claims and the ideal-versus-twin section need beyond ``metrics.py``'s."""
    t = res.t
    if len(t) == 0:
        return Figures()
    f = Figures()
    last = t >= t[-1] - LAST_WINDOW_S       # the window of the streamed metrics (metrics.LAST_WINDOW_S)
    f.pos_max_last_10s = max_xy_error(res.metrics["max_error_last_10s"])
    f.load_time_s = load_time
    # observer: pose and velocity estimation over the last 10 s, and the reference speed to scale them by
    f.pose_estimation_max_last_10s = max_xy_over(res.q_hat - res.q, last)
    ve = res.q_v[last] - res.q_v_hat[last]
    f.velocity_estimation_rms_last_10s = np.sqrt(np.mean(ve**2, axis=0)).tolist()
    f.reference_velocity_rms_last_10s = np.sqrt(np.mean(res.q_v_ref[last] ** 2, axis=0)).tolist()
    # voltages: the steady-state demand (last 10 s) against the supply a real robot would have
    Umax_t = np.max(np.abs(res.U), axis=1)
    f.peak_voltage_last_10s_V = _fmax(Umax_t[last])
    f.time_above_supply_frac = float(np.mean(Umax_t > SUPPLY_V))
    f.time_above_12V_frac = float(np.mean(Umax_t > SMALL_SUPPLY_V))
    # chattering in steady state: over the whole run the index is dominated by the initial transient
    dt = float(t[1] - t[0]) if len(t) > 1 else 0.0
    f.chattering_last_10s_V = chattering_index(res.U[last], dt) if dt > 0 else 0.0
    # sliding variable: first time every axis is within REACHED of its initial magnitude (scale-free, so the
    # linear surface (14) and the double-power surface (20) can be compared)
    s = res.internals.get("s")
    if s is not None:
        s0 = np.abs(s[0])
        rel = np.max(np.abs(s) / np.where(s0 > 0, s0, np.inf), axis=1)
        idx = np.nonzero(rel <= REACHED)[0]
        f.surface_reaching_time_s = float(t[idx[0]]) if len(idx) else float("nan")
    c = res.internals.get("c_hat")
    if c is not None:
        f.c_hat_start = c[0].tolist()
        f.c_hat_end = c[-1].tolist()
        f.c_hat_abs_max = float(np.max(np.abs(c))) if np.all(np.isfinite(c)) else float("inf")
        cl = c[last]
        f.c_hat_ptp_last_10s_rel = float(np.max(np.ptp(cl, axis=0) / np.abs(cl).mean(axis=0)))
    # twin only: contact slip and the vertical motion the ideal model does not have
    if res.slip is not None:
        sl = res.slip
        f.slip_median_last_10s = float(np.nanmedian(sl[last]))
        f.slip_p99_last_10s = float(np.nanpercentile(sl[last], 99))
        f.slip_max = float(np.nanmax(sl))
        f.slip_p99 = float(np.nanpercentile(sl, 99))
    if "chassis_height" in res.diagnostics:
        h = res.diagnostics["chassis_height"][:, 0]          # row k at t = k T, like every series
        tilt = res.diagnostics["chassis_tilt"][:, 0]
        hl, tl = h[last], tilt[last]
        f.chassis_height_mean_m = float(hl.mean())
        f.chassis_height_ptp_last_10s_m = float(np.ptp(hl))
        f.tilt_max_last_10s_deg = float(np.degrees(tl.max()))
        f.tilt_max_deg = float(np.degrees(tilt.max()))
    return f


def _blocks(a: np.ndarray, n: int) -> np.ndarray:
    """(len, ...) -> (ceil(len/n), n, ...), the last block padded with its last row."""
    m = -(-len(a) // n)
    pad = m * n - len(a)
    if pad:
        a = np.concatenate([a, np.repeat(a[-1:], pad, axis=0)])
    return a.reshape(m, n, *a.shape[1:])


def figure_series(res, stride: int = FIG_STRIDE) -> dict:
    """What the figures draw, decimated by ``stride``: smooth signals sampled, the error as the block
    maximum of |e| (a log plot must not miss peaks), chattering signals as block min/max (an envelope)."""
    t = res.t
    if len(t) == 0:
        return {}
    f32 = np.float32
    out = {"t": t[::stride].astype(f32), "q": res.q[::stride].astype(f32), "q_ref": res.q_ref[::stride].astype(f32),
           "q_v_hat": res.q_v_hat[::stride].astype(f32), "q_v": res.q_v[::stride].astype(f32),
           "abs_error": np.max(np.abs(_blocks(res.error, stride)), axis=1).astype(f32),
           "abs_pose_est_error": np.max(np.abs(_blocks(res.q_hat - res.q, stride)), axis=1).astype(f32),
           "abs_vel_est_error": np.max(np.abs(_blocks(res.q_v - res.q_v_hat, stride)), axis=1).astype(f32)}
    env = {"U": res.U, "tau": res.tau, **{k: v for k, v in res.internals.items() if k == "s"}}
    for k, v in env.items():
        b = _blocks(v, stride)
        out[k + "_min"], out[k + "_max"] = b.min(axis=1).astype(f32), b.max(axis=1).astype(f32)
    if "s" in res.internals:
        out["abs_s"] = np.max(np.abs(_blocks(res.internals["s"], stride)), axis=1).astype(f32)
    if "c_hat" in res.internals:
        out["c_hat"] = res.internals["c_hat"][::stride].astype(f32)
    if res.slip is not None:
        out["slip_max"] = np.nanmax(_blocks(res.slip, stride), axis=(1, 2)).astype(f32)
    return out


# ------------------------------------------------------------------ the load step, against the same run without it
def add_load_effects(rows: list[CaseRow]) -> None:
    """Give each matrix ``circle_load`` row its :class:`~.rows.LoadEffect`, against the same method and plant
    on ``circle`` (the two scenarios are the same but for the payload, and runs are deterministic, so the
    difference of their errors is what the load did; ``load_effect_before_m`` checks that it is 0 before)."""
    by = {(r.path, r.method, r.plant): r for r in rows if r.variant is None}
    for r in rows:
        base = by.get((LOAD_PAIR[0], r.method, r.plant))
        if r.variant is not None or r.path != LOAD_PAIR[1] or base is None or r.load_series is None \
                or base.load_series is None or r.figures.load_time_s is None:
            continue
        a, b = r.load_series, base.load_series
        n = min(len(a["t"]), len(b["t"]))
        t, tl = a["t"][:n], r.figures.load_time_s
        w = min(LOAD_WINDOW_S, tl, float(t[-1]) - tl) if n else 0.0
        if w <= 0:
            continue
        after, before = _window(t, tl, tl + w + 1e-6), _window(t, tl - w, tl)
        ea, eb = a["e"][:n], b["e"][:n]
        r.load = LoadEffect(load_window_s=w, load_effect_m=max_xy_over(ea - eb, after),
                            load_effect_before_m=max_xy_over(ea - eb, before),
                            pos_max_after_load_m=max_xy_over(ea, after),
                            pos_max_same_window_no_load_m=max_xy_over(eb, after))
        if "c_hat" in a and "c_hat" in b:
            ca, cb = a["c_hat"][:n][after], b["c_hat"][:n][after]
            r.load.c_hat_load_change_rel = _fmax(np.abs(ca - cb) / np.abs(cb))
