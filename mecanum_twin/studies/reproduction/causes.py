"""Why the twin and the ideal model differ, measured: the report's "What causes the difference" bullets.

Each conclusion is computed from the rows by a rule whose threshold lives in :data:`RULES` (and is printed
in the report beside the claims' rules), never written into a sentence by hand. The diagnostic variants
(:data:`~.cases.VARIANTS`) each change one thing; a variant's *share of the gap* is the part of
log(twin / ideal) that it removes on the circle.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mecanum_twin.sim.metrics import LAST_WINDOW_S
from mecanum_twin.studies.reproduction.cases import SUPPLY_V
from mecanum_twin.studies.reproduction.claims import SQRT10, fe
from mecanum_twin.studies.reproduction.rows import CaseRow

W = f"{LAST_WINDOW_S:g} s"


@dataclass(frozen=True)
class Rule:
    value: float
    text: str       # the rule in words; ``{v}`` is the value

    def __str__(self) -> str:
        return self.text.format(v=self.value)


RULES: dict[str, Rule] = {
    "rank_cases": Rule(4, "**Size of the gap**: a rank correlation needs at least {v:g} cases with both plants."),
    "floor": Rule(-0.5, "**Size of the gap**: the twin's errors form a floor the contacts set if the Spearman "
                        "rank correlation of the ideal model's error and the twin/ideal ratio is below {v:g} "
                        "(the more accurate a case is on the ideal model, the more it loses)."),
    "c_term": Rule(0.1, "**C term**: not what separates the twin from the ideal model if removing it changes the "
                        "ideal model's accuracy figure by less than {v:g} x the largest |twin/ideal - 1|; else "
                        "it accounts for part of the gap."),
    "gap": Rule(2.0, "**Share of the gap** (roller geometry, physics step): apportioned only where the twin's "
                     "error is over {v:g}x the ideal model's (below that the gap is within noise)."),
    "main": Rule(0.5, "**Share of the gap**: a variant's change is the main cause if it removes at least {v:g} of "
                      "the gap (median over the methods)."),
    "not_cause": Rule(0.2, "**Share of the gap**: a variant's change is not the cause if it removes less than "
                           "{v:g} of the gap (median of the absolute share); between the two, part of it."),
    "slip_spread": Rule(3.0, "**Slip**: its level cannot tell whether it sets the error if the slip p99 varies "
                             "less than {v:g}x across the paths."),
    "slip_error": Rule(3.0, "**Slip**: its level does not set the error if the slip p99 varies over {v:g}x more "
                            "across the paths than each method's twin error does; else the error varies along "
                            "with the slip."),
    "tracks": Rule(SQRT10, "**Saturation**: a run clipped at the supply still tracks if its accuracy "
                                    "figure is within {v:.3g}x (half a decade) of the same run without a limit."),
    "same_U": Rule(0.1, "**Saturation**: both plants need the same voltages if the twin's steady-state peak "
                        "voltage is within {v:.0%} of the ideal model's in every case."),
    "vertical": Rule(1.0, "**Vertical dynamics**: negligible if the chassis height's largest peak-to-peak "
                          "variation is below {v:g}x the smallest twin accuracy figure (it is smaller than every "
                          "error it could explain)."),
}


def _v(key: str) -> float:
    return RULES[key].value


def sinc_transmission(n: int) -> float:
    """Mean lateral transmission of n rollers per wheel, sin(pi/n)/(pi/n) (docs/fidelity.md, section 1)."""
    return math.sin(math.pi / n) / (math.pi / n)


def spearman(a, b) -> float:
    ra, rb = np.argsort(np.argsort(a)), np.argsort(np.argsort(b))
    return float(np.corrcoef(ra, rb)[0, 1]) if np.std(ra) > 0 and np.std(rb) > 0 else math.nan


class Rows:
    """The rows looked up by (path, method, plant, variant)."""

    def __init__(self, rows: list[CaseRow]):
        self.rows = rows
        self.by = {(r.path, r.method, r.plant, r.variant): r for r in rows}

    def get(self, path, method, plant, variant=None) -> CaseRow | None:
        return self.by.get((path, method, plant, variant))


def gaps(rows: Rows, paths, methods) -> list[tuple[float, str, str]]:
    """(twin / ideal accuracy figure, path, method) for every case run on both plants, both finite."""
    out = []
    for path in paths:
        for meth in methods:
            i, tw = rows.get(path, meth, "ideal"), rows.get(path, meth, "mujoco")
            if i is None or tw is None:
                continue
            if math.isfinite(i.accuracy) and math.isfinite(tw.accuracy) and i.accuracy > 0:
                out.append((tw.accuracy / i.accuracy, path, meth))
    return out


def c_term_changes(rows: Rows, paths, methods) -> list[tuple[float, str, str]]:
    """(|relative change| of the ideal model's accuracy figure without C, path, method)."""
    out = []
    for path in paths:
        for meth in methods:
            i, nc = rows.get(path, meth, "ideal"), rows.get(path, meth, "ideal", "noC")
            if i is not None and nc is not None and math.isfinite(i.accuracy) and i.accuracy > 0:
                out.append((abs(nc.accuracy / i.accuracy - 1), path, meth))
    return out


def _share_verdict(g: float) -> str:
    if g != g:
        return ""
    if g >= _v("main"):
        return "it is **the main cause**."
    if abs(g) < _v("not_cause"):
        return "it is **not the cause**."
    return "it removes only part."


def causes(rows: list[CaseRow], paths, methods) -> list[str]:
    """The markdown bullets of "What causes the difference (measured)"."""
    from mecanum_twin.model.params import Params

    R = Rows(rows)
    L = []
    ratios = gaps(R, paths, methods)
    if ratios:
        lo, hi = min(ratios), max(ratios)
        line = (f"* **Size of the gap.** The twin's accuracy figure is {lo[0]:.3g}x ({lo[2]} on {lo[1]}) to "
                f"{hi[0]:.3g}x ({hi[2]} on {hi[1]}) the ideal model's.")
        ideal = [R.get(p, m, "ideal").accuracy for _, p, m in ratios]
        rho = spearman(ideal, [r for r, _, _ in ratios]) if len(ratios) >= _v("rank_cases") else math.nan
        tw = [R.get(p, m, "mujoco").accuracy for _, p, m in ratios]
        if rho == rho and rho < _v("floor"):
            line += (f" The more accurate a case is on the ideal model, the more it loses (Spearman rank "
                     f"correlation of ideal error and ratio {rho:.2f}): the twin's errors, "
                     f"{min(tw):.1e}-{max(tw):.1e} m, form a floor that the contacts set, whatever the method.")
        elif rho == rho:
            line += f" (Spearman rank correlation of ideal error and ratio: {rho:.2f}.)"
        L.append(line)
    c_changes = c_term_changes(R, paths, methods)
    if c_changes:
        big = max(c_changes)
        verdict = ("it is not what separates the twin from the ideal model" if not ratios or
                   big[0] < _v("c_term") * max(abs(r[0] - 1) for r in ratios) else "it accounts for part of the gap")
        L.append(f"* **The paper's C term** (which the twin's physics does not have): removing it changes the "
                 f"ideal model's accuracy figure by at most {100 * big[0]:.2g} % ({big[2]} on {big[1]}); "
                 f"{verdict}.")
    L += _variant_shares(R, methods)
    L += _slip(R, paths, methods)
    L += _saturation(R, Params())
    L += _vertical(R)
    return L + [""]


def _variant_shares(R: Rows, methods) -> list[str]:
    """Roller geometry and the physics step, from the circle variants."""
    parts = {"rollers24": [], "step0.25ms": []}
    for meth in methods:
        i, tw = R.get("circle", meth, "ideal"), R.get("circle", meth, "mujoco")
        if not (i and tw):
            continue
        gap = math.log(tw.accuracy / i.accuracy) if i.accuracy > 0 and math.isfinite(tw.accuracy) else math.nan
        for variant, acc in parts.items():
            var = R.get("circle", meth, "mujoco", variant)
            if var is not None and math.isfinite(var.accuracy) and var.accuracy > 0:
                share = (math.log(tw.accuracy / var.accuracy) / gap
                         if gap == gap and gap > math.log(_v("gap")) else math.nan)
                acc.append((meth, tw.accuracy / var.accuracy, share))

    def closed(ps):
        return ", ".join(f"{f:.3g}x ({m}" + (f"; {100 * g:.0f} % of its gap)" if g == g else
                                            f"; gap under {_v('gap'):g}x)") for m, f, g in ps)

    def median_share(ps):
        g = [x for *_, x in ps if x == x]
        return float(np.median(g)) if g else math.nan

    L = []
    if parts["rollers24"]:
        g = median_share(parts["rollers24"])
        L.append("* **Roller geometry** (24 instead of 10 rollers per wheel: a smoother contact contour and a "
                 "roller direction closer to E's ideal 45 deg). The twin's error on the circle shrinks by "
                 + closed(parts["rollers24"]) + "; the share is the part of log(twin/ideal) it removes. "
                 + (f"Median share {100 * g:.0f} %: {_share_verdict(g)}" if g == g else "")
                 + f" 24 rollers are still not E's ideal contact (lateral transmission sinc(pi/n): "
                 f"{sinc_transmission(10):.4f} at 10, {sinc_transmission(24):.4f} at 24), so this share is a "
                 "lower bound for the rollers.")
    if parts["step0.25ms"]:
        g = median_share(parts["step0.25ms"])
        L.append("* **Physics step** (0.25 ms instead of 1 ms; MuJoCo's `discrete` integrator treats the stiff "
                 "motor damping implicitly, which lengthens the time constants at 1 ms, docs/fidelity.md). The "
                 "twin's error changes by " + closed(parts["step0.25ms"]) + "."
                 + (f" Median share {100 * g:.0f} %: {_share_verdict(g)}" if g == g else ""))
    return L


def _slip(R: Rows, paths, methods) -> list[str]:
    """Does the slip level set the error?"""
    slips = {(r.path, r.method): r for r in R.rows if r.plant == "mujoco" and r.variant is None
             and r.figures.slip_p99_last_10s is not None and r.complete}
    if not slips:
        return []
    vals = [r.figures.slip_p99_last_10s for r in slips.values()]
    med = [r.figures.slip_median_last_10s for r in slips.values()]
    spread_s = max(vals) / min(vals)
    spread_e = max(max(slips[(p, m)].accuracy for p in paths if (p, m) in slips) /
                   min(slips[(p, m)].accuracy for p in paths if (p, m) in slips)
                   for m in methods if any((p, m) in slips for p in paths))
    speed = R.get("circle", methods[0], "mujoco")
    vref = math.hypot(*speed.figures.reference_velocity_rms_last_10s[:2]) if speed else math.nan
    follow = ("the slip varies too little across the paths to tell whether it sets the error"
              if spread_s < _v("slip_spread") else
              f"the slip level does not set the error (rule: the slip varies over {_v('slip_error'):g}x more "
              "than the error)" if spread_s > _v("slip_error") * spread_e else "the error varies along with the slip")
    return [f"* **Wheel slip at the roller contacts.** Over the last {W} the median slip is "
            f"{1e3 * min(med):.2g}-{1e3 * max(med):.2g} mm/s and the 99th percentile {1e3 * min(vals):.2g}-"
            f"{1e3 * max(vals):.2g} mm/s (the circle's reference speed is {1e3 * vref:.0f} mm/s). Across "
            f"the paths the slip p99 varies {spread_s:.3g}x while each method's twin error varies at most "
            f"{spread_e:.3g}x: {follow}. (docs/fidelity.md: most of it is the nearly inertia-free "
            "rollers lagging in their free direction, and raising impratio or enabling MuJoCo's no-slip "
            "solver changes neither the slip nor the error.)"]


def _saturation(R: Rows, p) -> list[str]:
    matrix = [r for r in R.rows if r.variant is None]
    demand = [r.figures.peak_voltage_last_10s_V for r in matrix]
    if not demand:
        return []
    emf = p.k_a * p.k_b / p.R_a
    line = (f"* **Motor saturation.** Without a limit the runs ask for {min(demand):.0f}-{max(demand):.0f} V "
            f"in steady state (peak over the last {W}) on both plants, against a {SUPPLY_V:g} V supply "
            "a robot with Table 1's motors would have. The demand comes from Table 1 itself: the motor "
            f"viscous friction k_v = {p.k_v:g} N m s/rad is {p.k_v / (p.k_v + emf):.0%} of the speed "
            f"damping behind D (back-EMF k_a k_b / R_a = {emf:.2g}), reflected through the {p.r_e:g}:1 gear.")
    sup = [(r, R.get(r.path, r.method, r.plant)) for r in R.rows if r.path == "circle" and r.variant == "supply24"]
    if sup:
        errs = ", ".join(f"{r.method} on {r.plant} {fe(r.accuracy)} m" for r, _ in sup)
        tracks = [r for r, base in sup if base is not None and math.isfinite(r.accuracy)
                  and r.accuracy <= _v("tracks") * base.accuracy]
        plants = sorted({r.plant for r, _ in sup})
        where = "either plant" if len(plants) == 2 else f"the {plants[0]} plant"
        line += (f" Clipped at {SUPPLY_V:g} V, " +
                 (f"no method tracks the circle on {where} ({errs})." if not tracks else
                  f"{len(tracks)} of {len(sup)} runs still track the circle ({errs})."))
        pairs = [(R.get(r.path, r.method, "ideal"), r) for r in matrix if r.plant == "mujoco"]
        dev = [abs(t.figures.peak_voltage_last_10s_V / i.figures.peak_voltage_last_10s_V - 1)
               for i, t in pairs if i is not None and i.figures.peak_voltage_last_10s_V]
        if dev:
            same = max(dev) < _v("same_U")
            line += (f" The twin's steady-state voltages are within {max(dev):.1%} of the ideal model's: "
                     + ("saturation is not what separates the twin from the ideal model (both need the same "
                        "voltages), but" if same else "the plants need different voltages, and") +
                     " every claim above presupposes an unlimited supply.")
        else:
            line += " Every claim above presupposes an unlimited supply."
    L = [line]
    return L


def _vertical(R: Rows) -> list[str]:
    matrix = [r for r in R.rows if r.variant is None]
    zs = [r.figures.chassis_height_ptp_last_10s_m for r in matrix if r.figures.chassis_height_ptp_last_10s_m
          is not None]
    ts = [r.figures.tilt_max_deg for r in matrix if r.figures.tilt_max_deg is not None]
    if not zs:
        return []
    tw = [r.accuracy for r in matrix if r.plant == "mujoco" and math.isfinite(r.accuracy)]
    ratio = max(zs) / min(tw) if tw and min(tw) > 0 else math.nan
    verdict = ("no twin error to compare it with" if ratio != ratio else
               f"its largest variation is {ratio:.2g}x the smallest twin error above: " +
               ("too small to matter next to the errors" if ratio < _v("vertical") else "not negligible next to them"))
    return [f"* **Vertical dynamics.** The twin's chassis height varies by {1e6 * min(zs):.1f}-"
            f"{1e6 * max(zs):.1f} um peak-to-peak over the last {W} and tilts at most {max(ts):.2g} deg "
            f"over a run (the initial transient included): {verdict}."]
