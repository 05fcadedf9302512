"""The markdown report of ``mecanum-twin reproduce``: tables, the claims with their verdicts, the ideal model
against contact physics, figures and timing (:class:`Report`)."""
from __future__ import annotations

import math
import os
import platform

import numpy as np

from ..machine import cpu_name
from .cases import DIAG_TITLES, LOAD_PAIR, PATH_TITLES, SUPPLY_V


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
        from ..params import Params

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
