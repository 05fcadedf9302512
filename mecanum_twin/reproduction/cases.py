"""The paper's Section 5 experiment matrix: which cases run, and what each worker returns.

Each case runs in a worker process (:func:`run_one`) which returns its metrics, a few extra figures the
report needs (observer errors, steady-state voltage and chattering, slip, chassis height and tilt) and
decimated series for the figures (plus the full-rate error of circle / circle_load, whose difference is the
load's effect), so that at most about 1 MB per case crosses the process boundary. Diagnostic variants change
one thing each, to *measure* why the twin and the ideal model differ.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..experiments import Case, load_case, result_row
from ..metrics import chattering_index
from ..plants import PLANTS
from ..scenario import METHODS
from ..files import csv_cell
from ..simulate import build_blocks, simulate


from ..data import SCENARIO_DIR  # noqa: E402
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
    from ..scenario import load_scenario

    sc = load_scenario(scenario_dir / f"{path}.toml")
    over = [f"duration={duration!r}"]
    if sc.events:
        scale = duration / sc.duration
        over.append("events=[" + ", ".join(f'{{kind="payload", time={ev.time * scale!r}, mass={ev.mass!r}}}'
                                           for ev in sc.events) + "]")
    return tuple(over)


def cost_order(cases: list[Case]) -> list[int]:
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
    ve = res.q_v[last] - res.q_v_hat[last]
    out["velocity_estimation_rms_last_10s"] = np.sqrt(np.mean(ve**2, axis=0)).tolist()
    out["reference_velocity_rms_last_10s"] = np.sqrt(np.mean(res.q_v_ref[last] ** 2, axis=0)).tolist()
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
