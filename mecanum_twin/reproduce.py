"""``mecanum-twin reproduce``: the paper's Section 5 experiment matrix on both plants, its claims, a report.

    mecanum-twin reproduce [--out DIR] [--plants ideal,mujoco] [--jobs N] [--quiet] [--duration S] [--set K=V]

Runs the four methods on circle, eight, anti-C (all with disturbance 26) and circle + 50 kg at 20 s, on each
plant, in parallel processes (:func:`mecanum_twin.experiments.run_cases`), plus a few diagnostic variants
that *measure* why the twin and the ideal model differ (the paper's C term removed, a 24 V supply, 24 rollers
per wheel, a 0.25 ms physics step). Writes ``results.csv``, ``results.json``, ``report.md`` (tables, the claims table with
verdicts from :mod:`mecanum_twin.claims`, the ideal-versus-twin section) and PNG figures
(:mod:`mecanum_twin.figures`, matplotlib, an optional extra).

Each case runs in a worker process (:func:`run_one`) which returns its metrics, a few extra figures this
report needs (observer errors, steady-state voltage and chattering, slip, chassis height and tilt) and
decimated series for the figures (plus the full-rate error of circle / circle_load, whose difference is the
load's effect), so that at most about 1 MB per case crosses the process boundary.
"""
from __future__ import annotations

import argparse
import datetime
import math
import os
import platform
import resource
import sys
import time
from pathlib import Path

import numpy as np

from . import outputs
from .experiments import Case, load_case, result_row, run_cases
from .metrics import chattering_index
from .plants import PLANTS
from .progress import ProgressBar
from .scenario import METHODS
from .simulate import build_blocks, simulate
from .machine import cpu_name
from .outputs import csv_cell

PROG = "mecanum-twin"
EXIT_OK, EXIT_INCOMPLETE, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130

SCENARIO_DIR = Path(__file__).resolve().parent.parent / "scenarios"
PATHS = ("circle", "eight", "anti_c", "circle_load")          # scenarios/<path>.toml
PATH_TITLES = {"circle": "circle (25) + (26)", "eight": "eight + (26)", "anti_c": "anti-C + (26)",
               "circle_load": "circle + (26) + 50 kg at 20 s"}
MATRIX_METHODS = tuple(METHODS)                                 # pid, stsm-hosmo, rstsm-hosmo, rstsm-hgo

# A realistic supply for Table 1's motors (k_a = 0.013 N m/A, R_a = 1.9 Ohm: a small 12-24 V gear motor).
# The paper gives none; the default runs have no limit. 24 V is the common mobile-robot battery voltage.
SUPPLY_V = 24.0
FIG_STRIDE = 10              # figure series: one point per 10 control periods (10 ms at the default 1 ms)
WINDOW_S = 10.0              # "last 10 s" and the windows either side of the load step

# Diagnostic variants: (suffix, plants it applies to, paths, overrides). Each changes one thing and the report
# measures the change, to say *why* the twin and the ideal model differ (report: "Ideal model versus ...").
DIAGNOSTICS = (
    ("noC", ("ideal",), PATHS, ("plant_options.ideal.include_C=false",)),
    ("supply24", PLANTS, ("circle",), (f"supply.U_max={SUPPLY_V}",)),
    ("rollers24", ("mujoco",), ("circle",), ("plant_options.mujoco.rollers=24",)),
    ("step0.25ms", ("mujoco",), ("circle",), ("integration_step=0.00025",)),
)
DIAG_TITLES = {
    "noC": "ideal plant without the paper's C term (`plant_options.ideal.include_C=false`)",
    "supply24": f"motor voltages clipped to +-{SUPPLY_V:g} V (`supply.U_max={SUPPLY_V:g}`)",
    "rollers24": "twin with 24 rollers per wheel instead of 10 (`plant_options.mujoco.rollers=24`)",
    "step0.25ms": "twin with a 0.25 ms physics step instead of 1 ms (`integration_step=0.00025`)",
}
LOAD_PAIR = ("circle", "circle_load")   # identical scenarios but for the load: their difference is its effect


# ------------------------------------------------------------------ cases
def build_cases(plants=PLANTS, methods=MATRIX_METHODS, overrides=(), diagnostics=True,
                scenario_dir: Path = SCENARIO_DIR, path_overrides: dict | None = None) -> list[Case]:
    """The matrix (label = path) and, if asked, the diagnostic variants (label = ``path/suffix``).

    ``path_overrides[path]`` (``--duration``), then ``overrides`` (``--set``) apply to every case of that path,
    before the variant's own."""
    po = path_overrides or {}

    def over(p):
        return (*po.get(p, ()), *overrides)

    cases = [Case(str(scenario_dir / f"{p}.toml"), m, pl, over(p), label=p)
             for pl in plants for p in PATHS for m in methods]
    if diagnostics:
        for suffix, dplants, dpaths, extra in DIAGNOSTICS:
            cases += [Case(str(scenario_dir / f"{p}.toml"), m, pl, (*over(p), *extra), label=f"{p}/{suffix}")
                      for pl in plants if pl in dplants for p in dpaths for m in methods]
    return cases


def duration_overrides(path: str, duration: float, scenario_dir: Path = SCENARIO_DIR) -> tuple[str, ...]:
    """``--duration``: the run shortened to ``duration``, its events moved to the same fraction of the run
    (the 50 kg at 20 s of 40 s lands at ``duration / 2``), so a short run still has a load step."""
    from .scenario import load_scenario

    sc = load_scenario(scenario_dir / f"{path}.toml")
    over = [f"duration={duration!r}"]
    if sc.events:
        scale = duration / sc.duration
        over.append("events=[" + ", ".join(f'{{kind="payload", time={ev.time * scale!r}, mass={ev.mass!r}}}'
                                           for ev in sc.events) + "]")
    return tuple(over)


def _cost_order(cases: list[Case]) -> list[int]:
    """Indices, most expensive first (twin before ideal), so the pool's last job is a short one."""
    return sorted(range(len(cases)), key=lambda i: (cases[i].plant != "mujoco", "/" in cases[i].label))


# ------------------------------------------------------------------ one case (worker process)
class _Probe:
    """Samples the twin's chassis height and tilt after every plant step.

    ``simulate`` calls its ``progress`` hook once after each ``plant.step``; using it as a probe reads the
    plant's own measurement (:meth:`MujocoPlant.chassis_height`) without changing the loop."""

    def __init__(self, plant):
        self.plant = plant
        self.height: list[float] = []
        self.tilt: list[float] = []

    def __call__(self, k: int, n: int) -> None:
        self.height.append(self.plant.chassis_height())
        w, x, y, z = self.plant.data.qpos[3:7]
        # angle between the chassis z axis and the vertical: its world-z component is 1 - 2 (x^2 + y^2)
        self.tilt.append(math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (x * x + y * y)))))


def run_one(case: Case) -> dict:
    """Run one case; return its row (metrics + this report's extra figures + figure series for the matrix)."""
    sc = load_case(case)
    plant, observer, controller = build_blocks(sc)
    probe = _Probe(plant) if hasattr(plant, "chassis_height") else None
    res = simulate(sc, plant=plant, observer=observer, controller=controller, progress=probe)
    row = result_row(case, sc, res)
    load_times = [ev.time for ev in sc.events]
    row.update(extra_figures(res, load_times[0] if load_times else None, probe))
    row["voltage_limit_V"] = sc.U_max
    if "/" not in case.label:            # figures use the matrix runs only
        row["series"] = figure_series(res)
        if case.label in LOAD_PAIR:      # full-rate error and c_hat: the load's effect is their difference
            row["load_series"] = {"t": res.t, "e": res.error[:, :2].copy(),
                                  **({"c_hat": res.internals["c_hat"]} if "c_hat" in res.internals else {})}
    return row


def _window(t, a, b):
    return (t >= a - 1e-9) & (t < b - 1e-9)


def _fmax(a) -> float:
    return float(np.max(a)) if np.size(a) else float("nan")


def extra_figures(res, load_time: float | None, probe: _Probe | None = None) -> dict:
    """Figures that the claims and the ideal-versus-twin section need beyond ``metrics.py``'s.

    Position error per sample is the larger of |e_x|, |e_y| (as ``max_error_last_10s`` and the README table)."""
    t, e = res.t, res.error
    out: dict = {}
    if len(t) == 0:
        return out
    t_end = float(t[-1])
    last = t >= t_end - WINDOW_S
    pos = np.max(np.abs(e[:, :2]), axis=1)
    out["pos_max_last_10s"] = _fmax(pos[last])
    if load_time is not None:
        out["load_time_s"] = load_time
    # observer: pose and velocity estimation over the last 10 s, and the reference speed to scale them by
    pe = res.q_hat - res.q
    out["pose_estimation_max_last_10s"] = _fmax(np.max(np.abs(pe[last][:, :2]), axis=1))
    ve = res.q_v[last] - res.qv_hat[last]
    out["velocity_estimation_rms_last_10s"] = np.sqrt(np.mean(ve**2, axis=0)).tolist()
    out["reference_velocity_rms_last_10s"] = np.sqrt(np.mean(res.qd_d[last] ** 2, axis=0)).tolist()
    # voltages: the steady-state demand (last 10 s) against the supply a real robot would have
    U = np.abs(res.U)
    Umax_t = np.max(U, axis=1)
    out["peak_voltage_last_10s_V"] = _fmax(Umax_t[last])
    out["time_above_supply_frac"] = float(np.mean(Umax_t > SUPPLY_V))
    out["time_above_12V_frac"] = float(np.mean(Umax_t > 12.0))
    # chattering in steady state: over the whole run the index is dominated by the initial transient
    dt = float(t[1] - t[0]) if len(t) > 1 else 0.0
    out["chattering_last_10s_V"] = chattering_index(res.U[last], dt) if dt > 0 else 0.0
    # sliding variable: first time every axis is within 10 % of its initial magnitude (scale-free, so the
    # linear surface (14) and the double-power surface (20) can be compared)
    s = res.internals.get("s")
    if s is not None:
        s0 = np.abs(s[0])
        rel = np.max(np.abs(s) / np.where(s0 > 0, s0, np.inf), axis=1)
        idx = np.nonzero(rel <= 0.1)[0]
        out["surface_reaching_time_s"] = float(t[idx[0]]) if len(idx) else float("nan")
    c = res.internals.get("c_hat")
    if c is not None:
        out["c_hat_start"] = c[0].tolist()
        out["c_hat_end"] = c[-1].tolist()
        out["c_hat_abs_max"] = float(np.max(np.abs(c))) if np.all(np.isfinite(c)) else float("inf")
        cl = c[last]
        out["c_hat_ptp_last_10s_rel"] = float(np.max(np.ptp(cl, axis=0) / np.abs(cl).mean(axis=0)))
    # twin only: contact slip and the vertical motion the ideal model does not have
    if res.slip is not None:
        sl = res.slip
        out["slip_median_last_10s"] = float(np.nanmedian(sl[last]))
        out["slip_p99_last_10s"] = float(np.nanpercentile(sl[last], 99))
        out["slip_max"] = float(np.nanmax(sl))
        out["slip_p99"] = float(np.nanpercentile(sl, 99))
    if probe is not None and probe.height:
        h = np.array(probe.height)          # sample k is after step k (t = (k + 1) T)
        tilt = np.array(probe.tilt)
        hl = h[-min(len(h), int(last.sum())):]
        tl = tilt[-len(hl):]
        out["chassis_height_mean_m"] = float(hl.mean())
        out["chassis_height_ptp_last_10s_m"] = float(np.ptp(hl))
        out["tilt_max_last_10s_deg"] = float(np.degrees(tl.max()))
        out["tilt_max_deg"] = float(np.degrees(tilt.max()))
    return out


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
    out = {"t": t[::stride].astype(f32), "q": res.q[::stride].astype(f32), "q_d": res.q_d[::stride].astype(f32),
           "qv_hat": res.qv_hat[::stride].astype(f32), "q_v": res.q_v[::stride].astype(f32),
           "abs_error": np.max(np.abs(_blocks(res.error, stride)), axis=1).astype(f32),
           "abs_pose_est_error": np.max(np.abs(_blocks(res.q_hat - res.q, stride)), axis=1).astype(f32),
           "abs_vel_est_error": np.max(np.abs(_blocks(res.q_v - res.qv_hat, stride)), axis=1).astype(f32)}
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
def add_load_effects(rows: list[dict]) -> None:
    """Give each matrix ``circle_load`` row the load's measured effect, against the same method and plant on
    ``circle`` (the two scenarios are the same but for the payload, and runs are deterministic, so the
    difference of their errors is what the load did; ``load_effect_before_m`` checks that it is 0 before)."""
    by = {(r["label"], r["method"], r["plant"]): r for r in rows}
    for r in rows:
        base = by.get((LOAD_PAIR[0], r["method"], r["plant"]))
        if r["label"] != LOAD_PAIR[1] or base is None or "load_series" not in r or "load_series" not in base \
                or "load_time_s" not in r:
            continue
        a, b = r["load_series"], base["load_series"]
        n = min(len(a["t"]), len(b["t"]))
        t, tl = a["t"][:n], r["load_time_s"]
        w = min(WINDOW_S, tl, float(t[-1]) - tl) if n else 0.0
        if w <= 0:
            continue
        after, before = _window(t, tl, tl + w + 1e-6), _window(t, tl - w, tl)
        d = np.max(np.abs(a["e"][:n] - b["e"][:n]), axis=1)
        r["load_window_s"] = w
        r["load_effect_m"] = _fmax(d[after])
        r["load_effect_before_m"] = _fmax(d[before])
        r["pos_max_after_load_m"] = _fmax(np.max(np.abs(a["e"][:n]), axis=1)[after])
        r["pos_max_same_window_no_load_m"] = _fmax(np.max(np.abs(b["e"][:n]), axis=1)[after])
        if "c_hat" in a and "c_hat" in b:
            ca, cb = a["c_hat"][:n][after], b["c_hat"][:n][after]
            r["c_hat_load_change_rel"] = _fmax(np.abs(ca - cb) / np.abs(cb))


# ------------------------------------------------------------------ results.csv / results.json
FIRST_COLUMNS = ("label", "scenario", "method", "plant", "complete")
SKIP_KEYS = {"series", "load_series", "overrides", "message"}
AXIS_SUFFIX = {3: ("x", "y", "theta"), 4: ("1", "2", "3", "4")}


def _flat(row: dict) -> dict:
    out = {}
    for k, v in row.items():
        if k in SKIP_KEYS:
            continue
        if isinstance(v, (list, tuple)) and len(v) in AXIS_SUFFIX:
            out.update({f"{k}_{s}": x for s, x in zip(AXIS_SUFFIX[len(v)], v)})
        else:
            out[k] = v
    return out


def results_csv(rows: list[dict]) -> str:
    flat = [_flat(r) for r in rows]
    cols = list(FIRST_COLUMNS)
    for f in flat:
        cols += [k for k in f if k not in cols]
    cols.append("message")
    lines = [",".join(cols)]
    for r, f in zip(rows, flat):
        lines.append(",".join(csv_cell(r.get("message") if c == "message" else f.get(c)) for c in cols))
    return "\n".join(lines) + "\n"


def public_row(row: dict) -> dict:
    return {k: v for k, v in row.items() if k not in ("series", "load_series")}


# ------------------------------------------------------------------ report.md
def _md_table(header: list[str], rows: list[list[str]]) -> list[str]:
    esc = [[str(c).replace("|", "\\|") for c in r] for r in rows]
    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)] + ["| " + " | ".join(r) + " |" for r in esc]


def _e(x, unit="") -> str:
    from .claims import fe
    return fe(x, unit)


def _t(x) -> str:
    return "never" if x is None or x != x else f"{x:.3g}"


def _pos(r) -> float:
    return float(r["pos_max_last_10s"]) if r["complete"] else math.inf


def _ratio(a: float, b: float) -> str:
    if not (math.isfinite(a) and math.isfinite(b)) or b <= 0:
        return "n/a"
    return f"{a / b:.3g}"


def _sinc(n: int) -> float:
    """Mean lateral transmission of n rollers per wheel, sin(pi/n)/(pi/n) (docs/fidelity.md, section 1)."""
    return math.sin(math.pi / n) / (math.pi / n)


def _spearman(a, b) -> float:
    ra, rb = np.argsort(np.argsort(a)), np.argsort(np.argsort(b))
    return float(np.corrcoef(ra, rb)[0, 1]) if np.std(ra) > 0 and np.std(rb) > 0 else math.nan


def machine() -> str:
    cpu = cpu_name()
    return f"{cpu}, {os.cpu_count()} cores, {platform.system()}, Python {platform.python_version()}"


class Report:
    """Builds report.md from the rows, the claims' outcomes and the run's metadata."""

    def __init__(self, rows, outcomes, meta, figures, link_prefix=""):
        self.rows, self.outcomes, self.meta, self.figures = rows, outcomes, meta, figures
        self.link = link_prefix
        self.by = {(r["label"], r["method"], r["plant"]): r for r in rows}
        self.plants = meta["plants"]
        self.methods = meta["methods"]
        self.paths = meta["paths"]

    def get(self, label, method, plant):
        return self.by.get((label, method, plant))

    # --------------------------------------------------------------
    def text(self) -> str:
        L: list[str] = []
        m = self.meta
        L += ["# Reproduction of the paper's Section 5 on the ideal model and on the MuJoCo twin", "",
              f"Produced by `{m['command']}` on {m['date']}; machine: {m['machine']}.", "",
              f"Wall time: **{m['wall_s']:.0f} s** in all ({m['n_cases']} runs on {m['jobs']} processes): "
              f"the experiment matrix {m['wall_matrix_s']:.0f} s ({m['n_matrix']} runs), the diagnostic variants "
              f"{m['wall_diag_s']:.0f} s ({m['n_cases'] - m['n_matrix']} runs). {m['load_note']} CPU time "
              f"{m['cpu_s']:.0f} s: about {m['cpu_s'] / m['jobs']:.0f} s of wall time on {m['jobs']} idle cores "
              f"(the matrix alone about {m['cpu_s'] / m['jobs'] * m['n_matrix_cpu_share']:.0f} s).", ""]
        if m["overrides"] or m.get("duration") is not None:
            what = ([f"`--duration {m['duration']:g}`"] if m.get("duration") is not None else []) + \
                   [f"`--set {o}`" for o in m["overrides"]]
            L += [f"**Not the paper's setting: {', '.join(what)} applied to every run.**", ""]
        L += ["Setting: the scenario files `scenarios/{" + ",".join(self.paths) + "}.toml` as shipped (40 s, "
              "control period 1 ms, initial pose off the reference by (0.05 m, -0.05 m, 0.05 rad), disturbance "
              "(26), no supply limit), each method's preset (docs/scenarios.md), each plant's defaults. "
              "How the paper's equations are read: docs/equations.md. Accuracy figure throughout: max over the "
              "last 10 s of the larger of |e_x|, |e_y| [m] (`pos_max_last_10s`), as in the README table.", ""]
        L += self.claims_section()
        L += self.results_section()
        L += self.load_section()
        L += self.physics_section()
        L += self.figures_section()
        L += self.timing_section()
        return "\n".join(L) + "\n"

    # --------------------------------------------------------------
    def claims_section(self) -> list[str]:
        from .claims import CLAIMS, NOT_CHECKED, RULES, twin_breaks, twin_only

        oc = self.outcomes
        L = ["## The paper's claims", "",
             "Each verdict is computed from the measured numbers by the rule named in the table (rules below, "
             "`mecanum_twin/claims.py`); nothing is set by hand.", ""]
        head = ["#", "claim (Section 5)"] + [f"{p}" for p in self.plants]
        L += _md_table(head, [[c.id, c.text] + [oc[p][c.id].verdict for p in self.plants] for c in CLAIMS])
        L += ["", "### Measured figures and why", ""]
        rows = []
        for c in CLAIMS:
            for i, p in enumerate(self.plants):
                o = oc[p][c.id]
                rows.append([c.id if i == 0 else "", c.text if i == 0 else "", p, o.measured, f"**{o.verdict}**", o.why])
        L += _md_table(["#", "claim", "plant", "measured", "verdict", "why"], rows)
        if "ideal" in oc and "mujoco" in oc:
            broken = twin_breaks(oc["ideal"], oc["mujoco"])
            gained = twin_only(oc["ideal"], oc["mujoco"])
            L += ["", "**Where the twin breaks a claim that holds on the ideal model:** " +
                  ("; ".join(f"{k} ({next(c.text for c in CLAIMS if c.id == k)}: {oc['mujoco'][k].verdict} on the twin)"
                             for k in broken) if broken else "none."),
                  "", "**Claims that hold on the twin but not on the ideal model:** " +
                  ("; ".join(f"{k} ({oc['ideal'][k].verdict} on the ideal model)" for k in gained) + " (what the "
                   "twin changes: section *Ideal model versus contact physics*)." if gained else "none.")]
        L += ["", "### Verdict rules", "",
              "A claim made of several comparisons holds if all of them do, does not hold if none does, and holds "
              "only in part otherwise. A claim whose runs are missing is *not measurable*.", ""]
        L += [f"* {v}" for v in RULES.values()]
        L += ["", "Not checked (no measurable statement):", ""] + [f"* {n}" for n in NOT_CHECKED] + [""]
        return L

    # --------------------------------------------------------------
    def results_section(self) -> list[str]:
        L = ["## Results per path", "",
             "max |e| over the last 10 s (x, y [m]; theta [rad]); RMS of the position error norm over the last 10 s; "
             "response = first time the position error is below 10 % of its start, settling = 2 % band "
             "(metrics.py); peak |U| over the run and over the last 10 s; effort = sum over motors of the integral "
             "of |U|; chattering = RMS of U above 5 Hz over the last 10 s; velocity-estimate RMS over the last "
             "10 s (x, y); real-time factor of the loop.", ""]
        head = ["method", "plant", "max e_x", "max e_y", "max e_theta", "RMS pos", "response [s]", "settling [s]",
                "peak U [V] (last 10 s)", "effort [V s]", "chatter [V]", "v-est RMS [m/s]", "RT factor"]
        for path in self.paths:
            rows = []
            for meth in self.methods:
                for pl in self.plants:
                    r = self.get(path, meth, pl)
                    if r is None:
                        continue
                    me = r["max_error_last_10s"]
                    ve = r["velocity_estimation_rms_last_10s"]
                    rows.append([meth, pl + ("" if r["complete"] else " (diverged)"), _e(me[0]), _e(me[1]), _e(me[2]),
                                 _e(r["rms_position_error_last_10s"]), _t(r["response_time_s"]),
                                 _t(r["settling_time_s"]),
                                 f"{r['peak_voltage_V']:.0f} ({r['peak_voltage_last_10s_V']:.0f})",
                                 f"{r['control_effort_Vs']:.0f}", f"{r['chattering_last_10s_V']:.3g}",
                                 f"{math.hypot(ve[0], ve[1]):.1e}", f"{r['realtime_factor']:.1f}"])
            L += [f"### {PATH_TITLES.get(path, path)}", ""] + _md_table(head, rows) + [""]
        return L

    def load_section(self) -> list[str]:
        rows = []
        for meth in self.methods:
            for pl in self.plants:
                r = self.get(LOAD_PAIR[1], meth, pl)
                if r is None or "load_effect_m" not in r:
                    continue
                rows.append([meth, pl, _e(r["pos_max_same_window_no_load_m"]), _e(r["pos_max_after_load_m"]),
                             _e(r["load_effect_m"]), _e(r["load_effect_before_m"]),
                             f"{100 * r['c_hat_load_change_rel']:.2g} %" if "c_hat_load_change_rel" in r else "-"])
        if not rows:
            return []
        w = next(r["load_window_s"] for r in self.rows if "load_window_s" in r)
        t_l = next(r["load_time_s"] for r in self.rows if "load_window_s" in r)
        return ["## The load step (50 kg at 20 s)", "",
                f"`circle_load` against `circle` (the same scenario without the load), over the {w:g} s after the "
                f"step at {t_l:g} s: max position error without and with the load, the load's effect "
                "max |e_load - e_circle|, the same difference before the step (0: the runs are identical until "
                "then), and how far c_hat moves against the no-load run.", ""] + _md_table(
            ["method", "plant", "max e, no load [m]", "max e, load [m]", "load effect [m]", "difference before [m]",
             "c_hat change"], rows) + [""]

    # --------------------------------------------------------------
    def physics_section(self) -> list[str]:
        if not {"ideal", "mujoco"} <= set(self.plants):
            return ["## Ideal model versus contact physics", "", "Needs both plants (`--plants ideal,mujoco`).", ""]
        L = ["## Ideal model versus contact physics", "",
             "Per method and path: the accuracy figure on the twin beside the ideal model's, their ratio, the "
             "ideal model without the paper's C term (`plant_options.ideal.include_C=false`, the same case), and "
             "what the twin has that eq. (2) does not: contact slip (speed of the roller surface over the floor, "
             "per wheel, over the last 10 s), steady-state voltage, vertical motion of the chassis "
             "(`MujocoPlant.chassis_height`, and the tilt of its z axis).", ""]
        head = ["path", "method", "ideal [m]", "twin [m]", "twin / ideal", "ideal, no C [m]", "C removed: change",
                "twin slip median / p99 [mm/s]", "peak U last 10 s ideal / twin [V]", "twin z ptp [um]",
                "twin tilt max [deg]"]
        rows, c_changes, ratios = [], [], []
        for path in self.paths:
            for meth in self.methods:
                i, tw = self.get(path, meth, "ideal"), self.get(path, meth, "mujoco")
                if i is None or tw is None:
                    continue
                nc = self.get(f"{path}/noC", meth, "ideal")
                ei, et = _pos(i), _pos(tw)
                if math.isfinite(ei) and math.isfinite(et) and ei > 0:
                    ratios.append((et / ei, path, meth))
                cc = "-"
                if nc is not None and math.isfinite(ei) and ei > 0:
                    ch = _pos(nc) / ei - 1
                    c_changes.append((abs(ch), path, meth))
                    cc = f"{100 * ch:+.1f} %"
                rows.append([path, meth, _e(ei), _e(et), _ratio(et, ei), _e(_pos(nc)) if nc else "-", cc,
                             f"{1e3 * tw.get('slip_median_last_10s', math.nan):.2g} / "
                             f"{1e3 * tw.get('slip_p99_last_10s', math.nan):.2g}",
                             f"{i['peak_voltage_last_10s_V']:.0f} / {tw['peak_voltage_last_10s_V']:.0f}",
                             f"{1e6 * tw.get('chassis_height_ptp_last_10s_m', math.nan):.1f}",
                             f"{tw.get('tilt_max_last_10s_deg', math.nan):.2g}"])
        L += _md_table(head, rows) + [""]
        L += self.diagnostics_table()
        L += ["### What causes the difference (measured)", ""]
        L += self.causes(c_changes, ratios)
        return L

    def diagnostics_table(self) -> list[str]:
        rows = []
        for meth in self.methods:
            cells = [meth]
            base = self.get("circle", meth, "mujoco")
            for label, pl in (("circle", "ideal"), ("circle", "mujoco"), ("circle/rollers24", "mujoco"),
                              ("circle/step0.25ms", "mujoco"), ("circle/supply24", "ideal"),
                              ("circle/supply24", "mujoco")):
                r = self.get(label, meth, pl)
                cells.append(_e(_pos(r)) if r else "-")
            r24 = self.get("circle/rollers24", meth, "mujoco")
            cells.append(f"{1e3 * base.get('slip_p99_last_10s', math.nan):.2g} / "
                         f"{1e3 * r24.get('slip_p99_last_10s', math.nan):.2g}" if base and r24 else "-")
            rows.append(cells)
        if all(c == "-" for r in rows for c in r[3:]):
            return []
        return ["Diagnostic variants on the circle (one thing changed each; accuracy figure [m]): "
                + "; ".join(f"*{k}*: {v}" for k, v in DIAG_TITLES.items() if k != "noC") + ".", ""] + _md_table(
            ["method", "ideal", "twin", "twin, 24 rollers", "twin, 0.25 ms step", f"ideal, {SUPPLY_V:g} V supply",
             f"twin, {SUPPLY_V:g} V supply", "twin slip p99, 10 / 24 rollers [mm/s]"], rows) + [""]

    def causes(self, c_changes, ratios) -> list[str]:
        from .params import Params

        L = []
        if ratios:
            lo, hi = min(ratios), max(ratios)
            line = (f"* **Size of the gap.** The twin's accuracy figure is {lo[0]:.3g}x ({lo[2]} on {lo[1]}) to "
                    f"{hi[0]:.3g}x ({hi[2]} on {hi[1]}) the ideal model's.")
            pairs = [(_pos(self.get(p, m, "ideal")), r) for r, p, m in ratios]
            rho = _spearman([a for a, _ in pairs], [b for _, b in pairs]) if len(pairs) >= 4 else math.nan
            tw = [_pos(self.get(p, m, "mujoco")) for _, p, m in ratios]
            if rho == rho and rho < -0.5:
                line += (f" The more accurate a case is on the ideal model, the more it loses (Spearman rank "
                         f"correlation of ideal error and ratio {rho:.2f}): the twin's errors, "
                         f"{min(tw):.1e}-{max(tw):.1e} m, form a floor that the contacts set, whatever the method.")
            elif rho == rho:
                line += f" (Spearman rank correlation of ideal error and ratio: {rho:.2f}.)"
            L.append(line)
        if c_changes:
            big = max(c_changes)
            verdict = ("it is not what separates the twin from the ideal model" if not ratios or
                       big[0] < 0.1 * max(abs(r[0] - 1) for r in ratios) else "it accounts for part of the gap")
            L.append(f"* **The paper's C term** (which the twin's physics does not have): removing it changes the "
                     f"ideal model's accuracy figure by at most {100 * big[0]:.2g} % ({big[2]} on {big[1]}); "
                     f"{verdict}.")
        # roller geometry and the physics step, from the circle variants
        parts_r, parts_h = [], []
        for meth in self.methods:
            i, tw = self.get("circle", meth, "ideal"), self.get("circle", meth, "mujoco")
            r24, h = self.get("circle/rollers24", meth, "mujoco"), self.get("circle/step0.25ms", meth, "mujoco")
            if not (i and tw):
                continue
            # share of the gap closed, on a log scale; not apportioned where the gap is under 2x (noise)
            gap = math.log(_pos(tw) / _pos(i)) if _pos(i) > 0 and math.isfinite(_pos(tw)) else math.nan
            for var, acc in ((r24, parts_r), (h, parts_h)):
                if var is not None and math.isfinite(_pos(var)) and _pos(var) > 0:
                    share = math.log(_pos(tw) / _pos(var)) / gap if gap == gap and gap > math.log(2) else math.nan
                    acc.append((meth, _pos(tw) / _pos(var), share))
        def closed(parts):
            return ", ".join(f"{f:.3g}x ({m}" + (f"; {100 * g:.0f} % of its gap)" if g == g else "; gap under 2x)")
                             for m, f, g in parts)

        def share(parts):
            g = [x for *_, x in parts if x == x]
            return float(np.median(g)) if g else math.nan

        if parts_r:
            g = share(parts_r)
            L.append("* **Roller geometry** (24 instead of 10 rollers per wheel: a smoother contact contour and a "
                     "roller direction closer to E's ideal 45 deg). The twin's error on the circle shrinks by "
                     + closed(parts_r) + "; the share is the part of log(twin/ideal) it removes. "
                     + ("Rule: the main cause if it removes at least half of the gap (median): **the roller "
                        "contacts are the main cause**." if g >= 0.5 else
                        "Rule: the main cause if it removes at least half of the gap (median): it removes only "
                        "part." if g == g else "")
                     + f" 24 rollers are still not E's ideal contact (lateral transmission sinc(pi/n): "
                     f"{_sinc(10):.4f} at 10, {_sinc(24):.4f} at 24), so this share is a lower bound for the rollers.")
        if parts_h:
            g = share(parts_h)
            L.append("* **Physics step** (0.25 ms instead of 1 ms; MuJoCo's `discrete` integrator treats the stiff "
                     "motor damping implicitly, which lengthens the time constants at 1 ms, docs/fidelity.md). The "
                     "twin's error changes by " + closed(parts_h) + ". "
                     + ("It removes under a fifth of the gap (median): **the step is not the cause**." if g == g and
                        abs(g) < 0.2 else "It explains part of the gap." if g == g else ""))
        # slip: does the slip level set the error?
        slips = {(r["label"], r["method"]): r for r in self.rows if r["plant"] == "mujoco" and "/" not in r["label"]
                 and "slip_p99_last_10s" in r and r["complete"]}
        if slips:
            vals = [r["slip_p99_last_10s"] for r in slips.values()]
            med = [r["slip_median_last_10s"] for r in slips.values()]
            spread_s = max(vals) / min(vals)
            spread_e = max(max(_pos(slips[(p, m)]) for p in self.paths if (p, m) in slips) /
                           min(_pos(slips[(p, m)]) for p in self.paths if (p, m) in slips)
                           for m in self.methods if any((p, m) in slips for p in self.paths))
            speed = self.get("circle", self.methods[0], "mujoco")
            vref = math.hypot(*speed["reference_velocity_rms_last_10s"][:2]) if speed else math.nan
            follow = ("the slip varies too little across the paths to tell whether it sets the error" if spread_s < 3
                      else "the slip level does not set the error (rule: the slip varies over 3x more than the error)"
                      if spread_s > 3 * spread_e else "the error varies along with the slip")
            L.append(f"* **Wheel slip at the roller contacts.** Over the last 10 s the median slip is "
                     f"{1e3 * min(med):.2g}-{1e3 * max(med):.2g} mm/s and the 99th percentile {1e3 * min(vals):.2g}-"
                     f"{1e3 * max(vals):.2g} mm/s (the circle's reference speed is {1e3 * vref:.0f} mm/s). Across "
                     f"the paths the slip p99 varies {spread_s:.3g}x while each method's twin error varies at most "
                     f"{spread_e:.3g}x: {follow}. (docs/fidelity.md: most of it is the nearly inertia-free "
                     "rollers lagging in their free direction, and raising impratio or enabling MuJoCo's no-slip "
                     "solver changes neither the slip nor the error.)")
        # saturation
        demand = [r["peak_voltage_last_10s_V"] for r in self.rows if "/" not in r["label"]]
        sup = [(r, self.get("circle", r["method"], r["plant"])) for r in self.rows if r["label"] == "circle/supply24"]
        if demand:
            p = Params()
            emf = p.k_a * p.k_b / p.R_a
            line = (f"* **Motor saturation.** Without a limit the runs ask for {min(demand):.0f}-{max(demand):.0f} V "
                    f"in steady state (peak over the last 10 s) on both plants, against a {SUPPLY_V:g} V supply "
                    "a robot with Table 1's motors would have. The demand comes from Table 1 itself: the motor "
                    f"viscous friction k_v = {p.k_v:g} N m s/rad is {p.k_v / (p.k_v + emf):.0%} of the speed "
                    f"damping behind D (back-EMF k_a k_b / R_a = {emf:.2g}), reflected through the {p.r_e:g}:1 gear.")
            if sup:
                errs = ", ".join(f"{r['method']} on {r['plant']} {_e(_pos(r))} m" for r, _ in sup)
                line += (f" Clipped at {SUPPLY_V:g} V, no method tracks the circle on either plant ({errs}). "
                         "Saturation is not what separates the twin from the ideal model (both need the same "
                         "voltages), but every claim above presupposes an unlimited supply.")
            L.append(line)
        zs = [r["chassis_height_ptp_last_10s_m"] for r in self.rows if "chassis_height_ptp_last_10s_m" in r
              and "/" not in r["label"]]
        ts = [r["tilt_max_deg"] for r in self.rows if "tilt_max_deg" in r and "/" not in r["label"]]
        if zs:
            L.append(f"* **Vertical dynamics.** The twin's chassis height varies by {1e6 * min(zs):.1f}-"
                     f"{1e6 * max(zs):.1f} um peak-to-peak over the last 10 s and tilts at most {max(ts):.2g} deg "
                     "over a run (the initial transient included): too small to matter next to the errors above.")
        return L + [""]

    # --------------------------------------------------------------
    def figures_section(self) -> list[str]:
        if not self.figures:
            return ["## Figures", "", "Not drawn (`--no-figures`).", ""]
        L = ["## Figures", "", "Ideal model left, twin right. Errors are block maxima over 10 ms; voltages and "
             "forces are drawn as min/max bands over 10 ms (chattering shows as band width).", ""]
        for f in self.figures:
            L += [f"![{f.stem}]({self.link}{f.name})", ""]
        return L

    def timing_section(self) -> list[str]:
        m = self.meta
        per = {}
        for r in self.rows:
            steps = max(1, round(r["sim_time_s"] / 1e-3)) if r.get("sim_time_s") else 1
            per.setdefault(r["plant"], []).append((r["wall_time_s"], r["wall_time_s"] / steps * 1e6))
        L = ["## Timing", "",
             f"Total wall time {m['wall_s']:.1f} s on {m['jobs']} processes ({m['machine']}); matrix "
             f"{m['wall_matrix_s']:.1f} s, diagnostics {m['wall_diag_s']:.1f} s, figures {m['wall_figures_s']:.1f} s. "
             f"{m['load_note']} CPU time of the command and its processes: {m['cpu_s']:.0f} s, i.e. about "
             f"{m['cpu_s'] / m['jobs']:.0f} s of wall time on {m['jobs']} otherwise idle cores (the matrix alone: "
             f"about {m['cpu_s'] / m['jobs'] * m['n_matrix_cpu_share']:.0f} s).", ""]
        for pl, v in per.items():
            w = [a for a, _ in v]
            us = [b for _, b in v]
            L.append(f"* {pl}: {len(v)} runs, loop wall time {min(w):.1f}-{max(w):.1f} s per run "
                     f"(median {np.median(us):.0f} us per 1 ms control step).")
        L += ["", "What dominates: every run is 40 000 control periods of a Python loop (observer, controller, "
              "voltage map, plant step, logging); on the twin, MuJoCo's step and the contact-slip readout add to "
              "that. The matrix is 32 such runs; the diagnostics re-run the circle (and, for the C term, every "
              "path) with one thing changed. `--no-diagnostics` skips them.", ""]
        return L


# ------------------------------------------------------------------ command line
def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "reproduce", help="run the paper's experiment matrix on both plants; claims table, report, figures",
        description="Run the four methods on circle, eight, anti-C (disturbance 26) and circle + 50 kg at 20 s, on "
                    "each plant, in parallel; write DIR/results.{csv,json}, DIR/report.md (claims with verdicts "
                    "computed from the numbers, ideal model versus twin) and PNG figures (needs matplotlib: "
                    "pip install 'mecanum-twin[report]'). Exit 1 if a run diverged (files still written).")
    p.add_argument("--out", metavar="DIR", default="reproduction", help="output directory (default: reproduction)")
    p.add_argument("--plants", default=",".join(PLANTS), help=f"comma-separated (default: {','.join(PLANTS)})")
    p.add_argument("--methods", default=",".join(MATRIX_METHODS),
                   help="comma-separated subset of the methods (default: all four; claims about a missing one "
                        "are 'not measurable')")
    p.add_argument("--paths", default=",".join(PATHS), help=f"comma-separated subset of {','.join(PATHS)}")
    p.add_argument("--jobs", type=int, default=None, metavar="N", help="worker processes (default: the core count)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key in every run (as for `run`; e.g. duration=5 for a quick look: "
                        "the report then says the setting is not the paper's)")
    p.add_argument("--duration", type=float, metavar="SECONDS",
                   help="shorten every run (the load step moves to the same fraction of the run); for a quick "
                        "look or a test: the report then says the setting is not the paper's")
    p.add_argument("--no-diagnostics", action="store_true",
                   help="skip the diagnostic variants (no C term, 24 V supply, 24 rollers, 0.25 ms step)")
    p.add_argument("--no-figures", action="store_true", help="write no PNGs (matplotlib not needed)")
    p.add_argument("--markdown", metavar="FILE",
                   help="also write the report to FILE, with the figure links relative to FILE")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)
    return p


def _error(msg: str) -> int:
    print(f"{PROG}: error: {msg}", file=sys.stderr)
    return EXIT_USAGE


def _parse_list(option: str, text: str, allowed) -> list[str]:
    items = list(dict.fromkeys(s.strip() for s in text.split(",") if s.strip()))
    bad = [i for i in items if i not in allowed]
    if bad or not items:
        raise ValueError(f"{option}: {'unknown value ' + repr(bad[0]) if bad else 'empty list'}; allowed: a "
                         f"comma-separated subset of {', '.join(allowed)}")
    return [a for a in allowed if a in items]      # the matrix's order, whatever the user's


def _command(args) -> str:
    parts = [PROG, "reproduce", "--out", str(args.out)]
    if args.plants != ",".join(PLANTS):
        parts += ["--plants", args.plants]
    if args.methods != ",".join(MATRIX_METHODS):
        parts += ["--methods", args.methods]
    if args.paths != ",".join(PATHS):
        parts += ["--paths", args.paths]
    if args.duration is not None:
        parts += ["--duration", f"{args.duration:g}"]
    for o in args.overrides:
        parts += ["--set", repr(o) if " " in o else o]
    for flag in ("no_diagnostics", "no_figures"):
        if getattr(args, flag):
            parts.append("--" + flag.replace("_", "-"))
    if args.markdown:
        parts += ["--markdown", args.markdown]
    return " ".join(parts)


def _load_note(load0: float, wall_s: float, cpu_s: float, jobs: int) -> str:
    """Was the machine shared? Measured, not guessed: with ``jobs`` busy processes and nothing else running, the
    wall time is about CPU time / jobs (a little more: the last runs do not fill every core)."""
    ratio = wall_s / (cpu_s / jobs) if cpu_s > 0 else math.nan
    shared = ("Other work shared the cores: the wall time is {r:.2f}x the command's CPU time per process, so the "
              "figures are pessimistic." if ratio > 1.2 else
              "The cores were not noticeably shared: the wall time is {r:.2f}x the command's CPU time per process.")
    return shared.format(r=ratio) + f" (1-min load average just before the command: {load0:.2f}.)"


def run(args) -> int:
    from .scenario import ScenarioError, load_scenario

    try:
        plants = _parse_list("--plants", args.plants, PLANTS)
        methods = _parse_list("--methods", args.methods, MATRIX_METHODS)
        paths = _parse_list("--paths", args.paths, PATHS)
    except ValueError as exc:
        return _error(str(exc))
    if args.jobs is not None and args.jobs < 1:
        return _error(f"--jobs: must be at least 1, got {args.jobs}")
    if not args.no_figures:
        from .figures import MissingMatplotlib, require_matplotlib
        try:
            require_matplotlib()
        except MissingMatplotlib as exc:
            return _error(f"reproduce: {exc}")
    if "mujoco" in plants:
        try:
            import mecanum_twin.plants.mujoco_plant  # noqa: F401, PLC0415
        except ImportError as exc:
            return _error(f"--plants mujoco: cannot import the MuJoCo plant ({exc}); use --plants ideal")
    if args.duration is not None and not (args.duration > 0 and math.isfinite(args.duration)):
        return _error(f"--duration: must be a positive number of seconds, got {args.duration}")
    path_over = {}
    for p in paths:                                   # a bad --set fails now, not in a worker
        f = SCENARIO_DIR / f"{p}.toml"
        if not f.is_file():
            return _error(f"{f}: scenario file not found (reproduce reads the repository's scenarios/)")
        try:
            path_over[p] = duration_overrides(p, args.duration) if args.duration is not None else ()
            load_scenario(f, [*path_over[p], *args.overrides])
        except ScenarioError as exc:
            return _error(str(exc))
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        return _error(f"--out {out}: cannot create: {exc.strerror or exc}")

    jobs = args.jobs or os.cpu_count() or 1
    every = build_cases(plants, methods, tuple(args.overrides), diagnostics=not args.no_diagnostics,
                        path_overrides=path_over)
    cases = [c for c in every if c.label in paths]
    diag = [c for c in every if "/" in c.label and c.label.split("/")[0] in paths]
    total = len(cases) + len(diag)
    load0 = os.getloadavg()[0]
    cpu0 = sum(u.ru_utime + u.ru_stime for u in (resource.getrusage(resource.RUSAGE_SELF),
                                                  resource.getrusage(resource.RUSAGE_CHILDREN)))
    if not args.quiet:
        print(f"reproduce: {len(cases)} runs + {len(diag)} diagnostic runs on {jobs} processes", file=sys.stderr)
    t0 = time.perf_counter()
    bar = None if args.quiet else ProgressBar("reproduce", delay=0.0)
    try:
        rows = _run_batch(cases, jobs, bar, 0, total)
        t1 = time.perf_counter()
        rows += _run_batch(diag, jobs, bar, len(cases), total)
    finally:
        if bar is not None:
            bar.close()
    t2 = time.perf_counter()
    add_load_effects(rows)

    from .claims import evaluate
    outcomes = {pl: evaluate([r for r in rows if r["plant"] == pl and "/" not in r["label"]]) for pl in plants}
    figures: list[Path] = []
    if not args.no_figures:
        from .figures import draw_all
        series = {(r["label"], r["method"], r["plant"]): r["series"] for r in rows if "series" in r}
        load_t = next((r["load_time_s"] for r in rows if r["label"] == LOAD_PAIR[1] and "load_time_s" in r), 20.0)
        figures = draw_all(series, plants, out, load_time=load_t, jobs=jobs)
    t3 = time.perf_counter()
    cpu = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu_s = sum(u.ru_utime + u.ru_stime for u in cpu) - cpu0   # joined pool workers are children
    meta = {"command": _command(args), "date": datetime.datetime.now().strftime("%Y-%m-%d %H:%M"),
            "machine": machine(), "plants": plants, "methods": methods, "paths": paths, "jobs": jobs,
            "overrides": list(args.overrides), "duration": args.duration, "n_cases": total, "n_matrix": len(cases),
            "wall_matrix_s": t1 - t0, "wall_diag_s": t2 - t1, "wall_figures_s": t3 - t2, "wall_s": t3 - t0,
            "cpu_s": cpu_s,
            "load_note": _load_note(load0, t3 - t0, cpu_s, jobs)}
    loop = [r["wall_time_s"] for r in rows]
    meta["n_matrix_cpu_share"] = sum(loop[: len(cases)]) / sum(loop) if sum(loop) > 0 else 1.0
    report = Report(rows, outcomes, meta, figures)
    record = {"meta": meta, "claims": {pl: {k: vars(o) for k, o in oc.items()} for pl, oc in outcomes.items()},
              "rows": [public_row(r) for r in rows]}
    try:
        outputs.atomic_write(out / "results.csv", results_csv([public_row(r) for r in rows]))
        outputs.atomic_write(out / "results.json", outputs.dumps_json(record))
        outputs.atomic_write(out / "report.md", report.text())
        if args.markdown:
            md = Path(args.markdown)
            rel = os.path.relpath(out.resolve(), md.resolve().parent)
            outputs.atomic_write(md, Report(rows, outcomes, meta, figures,
                                            link_prefix="" if rel == "." else rel + "/").text())
    except OSError as exc:
        return _error(f"--out {out}: cannot write: {exc.strerror or exc}")

    _print_summary(outcomes, plants, meta, out, figures, args.markdown)
    bad = [f"{r['label']} {r['method']} {r['plant']}" for r in rows if not r["complete"]]
    if bad:
        print(f"{PROG}: runs that diverged: {'; '.join(bad)} (in the files with \"complete\": false)", file=sys.stderr)
        return EXIT_INCOMPLETE
    return EXIT_OK


def _run_batch(cases, jobs, bar, offset, total) -> list[dict]:
    if not cases:
        return []
    order = _cost_order(cases)
    done = run_cases([cases[i] for i in order], jobs, (lambda k, n: bar(offset + k, total)) if bar else None,
                     fn=run_one)
    rows: list = [None] * len(cases)
    for i, r in zip(order, done):
        rows[i] = r
    return rows


def _print_summary(outcomes, plants, meta, out, figures, markdown) -> None:
    from .claims import CLAIMS

    w = max(len(c.text) for c in CLAIMS)
    print(f"{'claim':<4} {'':<{w}}  " + "  ".join(f"{p:<18}" for p in plants))
    for c in CLAIMS:
        print(f"{c.id:<4} {c.text:<{w}}  " + "  ".join(f"{outcomes[p][c.id].verdict:<18}" for p in plants))
    print(f"wrote {out}/results.csv, results.json, report.md" + (f" and {len(figures)} figures" if figures else "")
          + (f"; {markdown}" if markdown else ""))
    print(f"total wall time {meta['wall_s']:.1f} s (matrix {meta['wall_matrix_s']:.1f} s, diagnostics "
          f"{meta['wall_diag_s']:.1f} s, figures {meta['wall_figures_s']:.1f} s, {meta['jobs']} processes; "
          f"CPU {meta['cpu_s']:.0f} s). {meta['load_note']}")
