"""The markdown report of ``mecanum-twin reproduce``: tables, the claims with their verdicts, the ideal model
against contact physics (its conclusions: :mod:`.causes`), figures and timing (:class:`Report`)."""
from __future__ import annotations

import math

import numpy as np

from mecanum_twin.sim.metrics import LAST_WINDOW_S
from mecanum_twin.studies.reproduction import causes
from mecanum_twin.studies.reproduction.cases import LOAD_PAIR, PATH_TITLES, SUPPLY_V, VARIANTS
from mecanum_twin.studies.reproduction.claims import fe as _e
from mecanum_twin.studies.reproduction.rows import CaseRow, Meta

W = f"{LAST_WINDOW_S:g} s"


def md_table(header: list[str], rows: list[list[str]]) -> list[str]:
    esc = [[str(c).replace("|", "\\|") for c in r] for r in rows]
    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)] + ["| " + " | ".join(r) + " |" for r in esc]


def _t(x) -> str:
    return "never" if x is None or x != x else f"{x:.3g}"


def _nan(x) -> float:
    """A figure the run may not have (None) as NaN, for a table cell."""
    return math.nan if x is None else x


def _ratio(a: float, b: float) -> str:
    if not (math.isfinite(a) and math.isfinite(b)) or b <= 0:
        return "n/a"
    return f"{a / b:.3g}"


class Report:
    """Builds report.md from the rows, the claims' outcomes and the run's metadata."""

    def __init__(self, rows: list[CaseRow], outcomes, meta: Meta, figures, link_prefix="", conditions=()):
        self.rows, self.outcomes, self.meta, self.figures = rows, outcomes, meta, figures
        self.conditions = list(conditions)   # (markdown, heat-map paths) per sweep of the unstated conditions
        self.link = link_prefix
        self.lookup = causes.Rows(rows)
        self.plants, self.methods, self.paths = meta.plants, meta.methods, meta.paths

    def get(self, path, method, plant, variant=None) -> CaseRow | None:
        return self.lookup.get(path, method, plant, variant)

    # --------------------------------------------------------------
    def conditions_section(self) -> list[str]:
        """Where the claims hold over sweeps of what the paper leaves unstated (``--conditions``)."""
        L: list[str] = []
        for md, figs in self.conditions:
            L += [md.replace("\n## ", "\n### ").replace("## ", "### ", 1) if md.startswith("## ") else md, ""]
            L += [f"![{f.stem}]({self.link}conditions/{f.parent.name}/{f.name})" for f in figs]
            if figs:
                L.append("")
        if L:
            L = ["## Where the claims hold under the conditions the paper leaves unstated", "",
                 "Produced from finished sweeps (`mecanum-twin sweep paper_conditions` and "
                 "`paper_conditions_twin`, then `mecanum-twin reproduce --conditions DIR`), judged by the same "
                 "rules as the table above (docs/sweeps.md).", ""] + L
        return L

    def text(self) -> str:
        L: list[str] = []
        m = self.meta
        ver = ", ".join(f"{k} {v}" for k, v in m.versions.items())
        L += ["# Reproduction of the paper's Section 5 on the ideal model and on the MuJoCo twin", "",
              f"Produced by `{m.command}` on {m.date}; machine: {m.machine}" + (f"; {ver}." if ver else "."), "",
              f"Wall time: **{m.wall_s:.0f} s** in all ({m.n_matrix} runs of the matrix and "
              f"{m.n_cases - m.n_matrix} diagnostic runs, in batches on {m.jobs} processes: {m.wall_runs_s:.0f} s; "
              f"figures {m.wall_figures_s:.0f} s). {m.floor_note()} {m.load_note} CPU time "
              f"{m.cpu_s:.0f} s: about {m.cpu_s / m.jobs:.0f} s of wall time on {m.jobs} idle cores "
              f"(the matrix alone about {m.cpu_s / m.jobs * m.n_matrix_cpu_share:.0f} s).", ""]
        if m.overrides or m.duration is not None:
            what = ([f"`--duration {m.duration:g}`"] if m.duration is not None else []) + \
                   [f"`--set {o}`" for o in m.overrides]
            L += [f"**Not the paper's setting: {', '.join(what)} applied to every run.**", ""]
        L += ["Setting: the scenario files `scenarios/{" + ",".join(self.paths) + "}.toml` as shipped (40 s, "
              "control period 1 ms, initial pose off the reference by (0.05 m, -0.05 m, 0.05 rad), disturbance "
              "(26), no supply limit), each method's preset (docs/scenarios.md), each plant's defaults. "
              "How the paper's equations are read: docs/equations.md. Accuracy figure throughout: max over the "
              f"last {W} of the larger of |e_x|, |e_y| [m] (`pos_max_last_10s`), as in the README table.", ""]
        L += self.claims_section()
        L += self.conditions_section()
        L += self.results_section()
        L += self.load_section()
        L += self.physics_section()
        L += self.figures_section()
        L += self.timing_section()
        return "\n".join(L) + "\n"

    # --------------------------------------------------------------
    def claims_section(self) -> list[str]:
        from mecanum_twin.studies.reproduction.claims import CLAIMS, NOT_CHECKED, RULES, twin_breaks, twin_only

        oc = self.outcomes
        L = ["## The paper's claims", "",
             "Each verdict is computed from the measured numbers by the rule named in the table (rules below, "
             "`mecanum_twin/studies/reproduction/claims.py`); nothing is set by hand.", ""]
        head = ["#", "claim (Section 5)"] + [f"{p}" for p in self.plants]
        L += md_table(head, [[c.id, c.text] + [oc[p][c.id].verdict for p in self.plants] for c in CLAIMS])
        L += ["", "### Measured figures and why", ""]
        rows = []
        for c in CLAIMS:
            for i, p in enumerate(self.plants):
                o = oc[p][c.id]
                rows.append([c.id if i == 0 else "", c.text if i == 0 else "", p, o.measured, f"**{o.verdict}**", o.why])
        L += md_table(["#", "claim", "plant", "measured", "verdict", "why"], rows)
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
             f"max |e| over the last {W} (x, y [m]; theta [rad]); RMS of the position error norm over the last "
             f"{W}; response = first time the position error is below 10 % of its start, settling = 2 % band "
             f"(metrics.py); peak |U| over the run and over the last {W}; effort = sum over motors of the "
             f"integral of |U|; chattering = RMS of U above 5 Hz over the last {W}; velocity-estimate RMS over "
             f"the last {W} (x, y); real-time factor of the loop.", ""]
        head = ["method", "plant", "max e_x", "max e_y", "max e_theta", "RMS pos", "response [s]", "settling [s]",
                f"peak U [V] (last {W})", "effort [V s]", "chatter [V]", "v-est RMS [m/s]", "RT factor"]
        for path in self.paths:
            rows = []
            for meth in self.methods:
                for pl in self.plants:
                    r = self.get(path, meth, pl)
                    if r is None:
                        continue
                    m, f = r.metrics, r.figures
                    me, ve = m["max_error_last_10s"], f.velocity_estimation_rms_last_10s
                    rows.append([meth, pl + ("" if r.complete else " (diverged)"), _e(me[0]), _e(me[1]), _e(me[2]),
                                 _e(m["rms_position_error_last_10s"]), _t(m["response_time_s"]),
                                 _t(m["settling_time_s"]),
                                 f"{m['peak_voltage_V']:.0f} ({f.peak_voltage_last_10s_V:.0f})",
                                 f"{m['control_effort_Vs']:.0f}", f"{f.chattering_last_10s_V:.3g}",
                                 f"{math.hypot(ve[0], ve[1]):.1e}", f"{m['realtime_factor']:.1f}"])
            L += [f"### {PATH_TITLES.get(path, path)}", ""] + md_table(head, rows) + [""]
        return L

    def load_section(self) -> list[str]:
        rows = []
        for meth in self.methods:
            for pl in self.plants:
                r = self.get(LOAD_PAIR[1], meth, pl)
                if r is None or r.load is None:
                    continue
                ld = r.load
                rows.append([meth, pl, _e(ld.pos_max_same_window_no_load_m), _e(ld.pos_max_after_load_m),
                             _e(ld.load_effect_m), _e(ld.load_effect_before_m),
                             f"{100 * ld.c_hat_load_change_rel:.2g} %" if ld.c_hat_load_change_rel is not None
                             else "-"])
        if not rows:
            return []
        first = next(r for r in self.rows if r.load is not None)
        w, t_l = first.load.load_window_s, first.figures.load_time_s
        return ["## The load step (50 kg at 20 s)", "",
                f"`circle_load` against `circle` (the same scenario without the load), over the {w:g} s after the "
                f"step at {t_l:g} s: max position error without and with the load, the load's effect "
                "max |e_load - e_circle|, the same difference before the step (0: the runs are identical until "
                "then), and how far c_hat moves against the no-load run.", ""] + md_table(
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
             f"per wheel, over the last {W}), steady-state voltage, vertical motion of the chassis "
             "(`MujocoPlant.chassis_height`, and the tilt of its z axis).", ""]
        head = ["path", "method", "ideal [m]", "twin [m]", "twin / ideal", "ideal, no C [m]", "C removed: change",
                "twin slip median / p99 [mm/s]", f"peak U last {W} ideal / twin [V]", "twin z ptp [um]",
                "twin tilt max [deg]"]
        rows = []
        for path in self.paths:
            for meth in self.methods:
                i, tw = self.get(path, meth, "ideal"), self.get(path, meth, "mujoco")
                if i is None or tw is None:
                    continue
                nc = self.get(path, meth, "ideal", "noC")
                ei, et = i.accuracy, tw.accuracy
                cc = "-"
                if nc is not None and math.isfinite(ei) and ei > 0:
                    cc = f"{100 * (nc.accuracy / ei - 1):+.1f} %"
                f = tw.figures
                rows.append([path, meth, _e(ei), _e(et), _ratio(et, ei), _e(nc.accuracy) if nc else "-", cc,
                             f"{1e3 * _nan(f.slip_median_last_10s):.2g} / {1e3 * _nan(f.slip_p99_last_10s):.2g}",
                             f"{i.figures.peak_voltage_last_10s_V:.0f} / {f.peak_voltage_last_10s_V:.0f}",
                             f"{1e6 * _nan(f.chassis_height_ptp_last_10s_m):.1f}",
                             f"{_nan(f.tilt_max_last_10s_deg):.2g}"])
        L += md_table(head, rows) + [""]
        L += self.diagnostics_table()
        L += ["### What causes the difference (measured)", ""]
        L += causes.causes(self.rows, self.paths, self.methods)
        L += ["Each conclusion above is computed by these rules (`mecanum_twin/studies/reproduction/causes.py`):", ""]
        L += [f"* {r}" for r in causes.RULES.values()] + [""]
        return L

    def diagnostics_table(self) -> list[str]:
        rows = []
        for meth in self.methods:
            cells = [meth]
            base = self.get("circle", meth, "mujoco")
            for variant, pl in ((None, "ideal"), (None, "mujoco"), ("rollers24", "mujoco"),
                                ("step0.25ms", "mujoco"), ("supply24", "ideal"), ("supply24", "mujoco")):
                r = self.get("circle", meth, pl, variant)
                cells.append(_e(r.accuracy) if r else "-")
            r24 = self.get("circle", meth, "mujoco", "rollers24")
            cells.append(f"{1e3 * _nan(base.figures.slip_p99_last_10s):.2g} / "
                         f"{1e3 * _nan(r24.figures.slip_p99_last_10s):.2g}" if base and r24 else "-")
            rows.append(cells)
        if all(c == "-" for r in rows for c in r[3:]):
            return []
        return ["Diagnostic variants on the circle (one thing changed each; accuracy figure [m]): "
                + "; ".join(f"*{k}*: {v.title}" for k, v in VARIANTS.items() if k != "noC") + ".", ""] + md_table(
            ["method", "ideal", "twin", "twin, 24 rollers", "twin, 0.25 ms step", f"ideal, {SUPPLY_V:g} V supply",
             f"twin, {SUPPLY_V:g} V supply", "twin slip p99, 10 / 24 rollers [mm/s]"], rows) + [""]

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
        per, longest = {}, 1        # longest run, in 1 ms control periods
        for r in self.rows:
            sim, wall = r.metrics.get("sim_time_s"), r.metrics["wall_time_s"]
            steps = max(1, round(sim / 1e-3)) if sim else 1
            longest = max(longest, steps)
            per.setdefault(r.plant, []).append((wall, wall / steps * 1e6))
        L = ["## Timing", "",
             f"Total wall time {m.wall_s:.1f} s on {m.jobs} processes ({m.machine}); runs "
             f"{m.wall_runs_s:.1f} s, figures {m.wall_figures_s:.1f} s. {m.floor_note()} "
             f"{m.load_note} CPU time of the command and its processes: {m.cpu_s:.0f} s, i.e. about "
             f"{m.cpu_s / m.jobs:.0f} s of wall time on {m.jobs} otherwise idle cores (the matrix alone: "
             f"about {m.cpu_s / m.jobs * m.n_matrix_cpu_share:.0f} s).", ""]
        for pl, v in per.items():
            w = [a for a, _ in v]
            us = [b for _, b in v]
            L.append(f"* {pl}: {len(v)} runs, loop wall time {min(w):.1f}-{max(w):.1f} s per run "
                     f"(median {np.median(us):.0f} us per 1 ms control step).")
        n_steps = format(longest, ",").replace(",", " ")
        L += ["", f"What dominates: every run is up to {n_steps} control periods of a Python loop (observer, "
              "controller, voltage map, plant step, logging); on the twin, MuJoCo's step and the contact-slip "
              f"readout add to that. The matrix is {m.n_matrix} such runs; the diagnostics re-run the circle (and, "
              "for the C term, every path) with one thing changed. `--no-diagnostics` skips them.", ""]
        return L
