"""The claims of the paper's Section 5 (and its conclusions) as measurable statements with explicit verdicts.

Each :class:`Claim` has the paper's statement, the rule that turns measured numbers into a verdict, and an
``evaluate(runs)`` that applies the rule to one plant's runs. Nothing here is tuned to a result: the
thresholds are the rule's, stated in :data:`RULES` and printed in the report, and a claim that the
experiment cannot measure (a method or a path not run, a run too short) is "not measurable", not a pass.

Verdicts: ``holds``, ``holds only in part``, ``does not hold``, ``not measurable``. A claim made of several
comparisons (e.g. "PID responds fastest" = faster than each of three others) holds if all of them do,
does not hold if none does, and holds only in part otherwise.

Near the threshold: the same code gives the same bits on one machine but not across CPU families
(docs/outputs.md, "The same numbers on another machine"): the figures move by up to 0.6 % (ideal model) and
6 % (twin) between two machines, the twin's pose-estimate error by 30 % (:data:`SPREAD`, measured). Each rule
records the comparisons its verdict rests on (:meth:`Runs.compared`, naming the figures on each side); where
one is decided by less than :data:`SAFETY` times the spread of its two sides, the verdict is kept and its
``why`` says that it may differ on another machine. No verdict depends on it.

The accuracy figure is the one of the README table: :func:`mecanum_twin.sim.metrics.max_xy_error` of
``max_error_last_10s``, the maximum over the last 10 s of the larger of |e_x|, |e_y| [m]
(:attr:`~.rows.CaseRow.accuracy`, column ``pos_max_last_10s``); a run that diverged counts as infinitely bad.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

from mecanum_twin.blocks.methods import PRESETS
from mecanum_twin.sim.metrics import LAST_WINDOW_S
from mecanum_twin.studies.reproduction.cases import LOAD_WINDOW_S
from mecanum_twin.studies.reproduction.rows import CaseRow, LoadEffect
from mecanum_twin.studies.reproduction.spread import read_spread

HOLDS, PART, NOT, NA = "holds", "holds only in part", "does not hold", "not measurable"
SQRT10 = math.sqrt(10.0)      # half a decade: a value "is ~1e-k" if it rounds to 1e-k on a log axis
W, WL = f"{LAST_WINDOW_S:g} s", f"{LOAD_WINDOW_S:g} s"    # the steady-state window, the load-step window

# The rules' thresholds: each is used by its rule's code below and printed in its text (RULES).
ORDER_HOLDS, ORDER_PART = 0.5, 1.0   # ~1e-k: decades between the measured value and 1e-k
SLIGHT = 10.0            # "slightly better", "slight chattering": a ratio above 1 and at most this
C_HAT_BOUND = 10.0       # c_hat bounded: max |c_hat| <= this x max c(0)
C_HAT_SETTLED = 0.01     # c_hat converged: peak-to-peak over the last window <= this x its mean
OBS_VELOCITY = 0.05      # observer: velocity-estimate RMS <= this x the reference velocity's RMS
OBS_POSE_M = 1e-3        # observer: pose-estimate error <= this [m]
ADAPT = 0.01             # c_hat adjusts: it moves by at least this share of its value
# The largest relative difference of each figure between two CPU families, same code, over all rows of
# `reproduce`, rounded up to one digit, per plant: measured by the benchmark harness into the shipped spread file
# (:mod:`mecanum_twin.studies.reproduction.spread`, docs/outputs.md).
SPREAD = read_spread()
SAFETY = 2.0             # near the threshold: decided by less than this x the two sides' spreads together
SPREAD_FLOOR = 1e-3      # the least spread assumed for a figure (one that did not move between the two machines)

RULES = {
    "order": f"**~1e-k m**: d = |log10(measured) + k| decades; holds if d <= {ORDER_HOLDS:g} (the value rounds to "
             f"1e-k on a log axis, i.e. within a factor sqrt(10) = {SQRT10:.3g}), holds only in part if d <= "
             f"{ORDER_PART:g}, else does not hold.",
    "slightly": f"**A slightly better than B**: r = error(B) / error(A); holds if 1 < r <= {SLIGHT:g} (better, by "
                f"less than an order of magnitude), holds only in part if r > {SLIGHT:g} (better, but not slightly), "
                "else does not hold.",
    "faster": "**response / settling**: `response_time_s` (first time the position error norm is below 10 % of its "
              "initial value) and `settling_time_s` (2 % band) of metrics.py, on the circle; a run that never "
              "settles or responds counts as infinitely slow. One comparison per competitor.",
    "paths": "**tracks poorly / well on eight and anti-C** (one comparison per method and path): *poorly* if its "
             "error there is more than sqrt(10) times its circle error, or it diverged; *well* if it completes "
             "within sqrt(10) of its circle error and beats both PID and STSM-HOSMO there.",
    "chatter": "**slight chattering** (Fig. 7): chattering index (RMS of the voltages above 5 Hz, metrics.py) over "
               "the last " + W + " (over the whole run the initial transient dominates it) of RSTSM-HOSMO over STSM-HOSMO "
               f"(same observer, only the surface differs); holds if 1 < ratio <= {SLIGHT:g}, holds only in part if > {SLIGHT:g} "
               "(more than slight), does not hold if <= 1 (it chatters less).",
    "reach": "**the system converges faster** (Fig. 7): `settling_time_s` (2 % band of the position error) of "
             "RSTSM-HOSMO < STSM-HOSMO's (same observer, only the surface differs). The sliding variables themselves "
             "are not compared: (20) raises the errors to the power 0.6, so its s decays differently for the same error.",
    "chat": "**c_hat converges, bounded** (Fig. 8), per RSTSM method on the circle: bounded = finite and "
            f"max |c_hat| <= {C_HAT_BOUND:g} max c(0); converged = peak-to-peak over the last {W} <= "
            f"{100 * C_HAT_SETTLED:g} % of its mean, per axis.",
    "observer": "**observers estimate** (Fig. 9), HGO (in RSTSM-HGO) and HOSMO (in RSTSM-HOSMO) on the circle: "
                f"velocity-estimate RMS error over the last {W} <= {100 * OBS_VELOCITY:g} % of the reference velocity's "
                f"RMS (translation and rotation each) and pose-estimate error <= {1e3 * OBS_POSE_M:g} mm.",
    "load": "**load step** (Figs. 11-12), against the same method on `circle` (the same scenario without the load; "
            "runs are deterministic, so the difference of the two errors is the load's effect): effect = max over "
            f"the {WL} after the step of |e_load - e_circle| (x or y). *Hardest, next*: effect(STSM-HOSMO) > "
            f"effect(PID) > effect(each RSTSM). *Barely change*: per RSTSM method, max error in those {WL} with "
            "the load <= sqrt(10) x without it (its accuracy stays within half a decade).",
    "adapt": "**c_hat adjusts to the load** (Fig. 13), per RSTSM method: c_hat with the load differs from c_hat "
             f"without it (the `circle` run) by >= {100 * ADAPT:g} % of its value within the {WL} after the step (a visible change "
             "on the figure's scale).",
}


@dataclass
class Outcome:
    verdict: str
    measured: str      # the figures the verdict was computed from
    why: str           # one sentence


@dataclass
class Claim:
    id: str
    text: str          # what the paper says, and where
    rule: str          # key of RULES
    evaluate: Callable[["Runs"], Outcome]


class Runs:
    """One plant's matrix rows (diagnostic variants left out), looked up by (path, method)."""

    def __init__(self, rows: list[CaseRow]):
        self.by = {(r.path, r.method): r for r in rows if r.variant is None}
        plants = {r.plant for r in rows}
        self.spread = SPREAD[plants.pop()] if len(plants) == 1 and plants <= set(SPREAD) else \
            {k: max(s.get(k, 0.0) for s in SPREAD.values()) for k in SPREAD["mujoco"]}
        self.comparisons: list[tuple[str, float, float, float]] = []   # the claim being evaluated

    def compared(self, what: str, a: float, b: float, fig_a: str | None, fig_b: str | None = None) -> None:
        """Record that the verdict compares ``a`` (the figure ``fig_a``) with ``b`` (the figure ``fig_b``, or a
        threshold: None), and how close they may come from machine to machine (:func:`near`)."""
        tol = sum(max(self.spread.get(f, max(self.spread.values())), SPREAD_FLOOR) for f in (fig_a, fig_b) if f)
        self.comparisons.append((what, float(a), float(b), SAFETY * tol))

    def row(self, path: str, method: str) -> CaseRow:
        r = self.by.get((path, method))
        if r is None:
            raise _Missing(f"{method} on {path} not run")
        return r

    def figure(self, path: str, method: str, name: str):
        """A :class:`~.rows.Figures` field of the run."""
        v = getattr(self.row(path, method).figures, name)
        if v is None:
            raise _Missing(f"{method} on {path}: no {name}")
        return v

    def metric(self, path: str, method: str, key: str):
        """A ``metrics.py`` figure of the run (NaN where it is undefined)."""
        m = self.row(path, method).metrics
        if key not in m:
            raise _Missing(f"{method} on {path}: no {key}")
        return float("nan") if m[key] is None else m[key]

    def load(self, method: str) -> "LoadEffect":
        """The load step's effect on the method's ``circle_load`` run."""
        r = self.row("circle_load", method)
        if r.load is None:
            raise _Missing(f"{method} on circle_load: no load effect")
        return r.load

    def error(self, path: str, method: str) -> float:
        """Accuracy figure [m]; inf for a diverged run."""
        return self.row(path, method).accuracy

    def slow(self, path: str, method: str, key: str) -> float:
        """A time figure where 'never' (NaN/None) and a diverged run count as infinitely slow."""
        v = self.metric(path, method, key)
        return math.inf if (v != v or not self.row(path, method).complete) else float(v)


class _Missing(Exception):
    pass


def margin(a: float, b: float) -> float:
    """How far ``a`` is from ``b``, as ``|a/b - 1|`` of the larger over the smaller (inf if not both finite and
    positive: a diverged run, a zero, a never)."""
    if not (a > 0 and b > 0 and math.isfinite(a) and math.isfinite(b)):
        return math.inf
    return max(a, b) / min(a, b) - 1.0


def near(comparisons) -> list[str]:
    """The recorded comparisons ``(what, a, b, tolerance)`` decided by less than their tolerance, as text."""
    return [f"{what} ({a:.3g} vs {b:.3g}: {100 * margin(a, b):.2g} % apart, within {100 * tol:.2g} %)"
            for what, a, b, tol in comparisons if margin(a, b) < tol]


def with_near_note(oc: "Outcome", comparisons) -> "Outcome":
    """``oc`` with a note in its ``why`` when a comparison it rests on is near its threshold (verdict unchanged)."""
    close = near(comparisons)
    if not close or oc.verdict == NA:
        return oc
    return Outcome(oc.verdict, oc.measured, f"{oc.why} Near the threshold, so the verdict may differ on another "
                   f"machine (docs/outputs.md): {'; '.join(close)}.")


def combine(checks: list[bool]) -> str:
    if not checks:
        return NA
    return HOLDS if all(checks) else NOT if not any(checks) else PART


def fe(x: float, unit: str = "") -> str:
    """A figure for the table: 1.2e-03 m, 'diverged' for inf, 'never' for NaN."""
    if x is None or x != x:
        return "never"
    if math.isinf(x):
        return "diverged"
    return f"{x:.1e}{(' ' + unit) if unit else ''}"


def ft(x: float) -> str:
    return "never" if (x is None or x != x or math.isinf(x)) else f"{x:.3g} s"


SHORT = {name: p.label for name, p in PRESETS.items()}    # display names, from the presets' one declaration


# ------------------------------------------------------------------ rule implementations
def order_of(method: str, k: int, path: str = "circle"):
    def ev(runs: Runs) -> Outcome:
        e = runs.error(path, method)
        if math.isinf(e):
            return Outcome(NOT, "diverged", f"{SHORT[method]} diverged on the {path}.")
        d = abs(math.log10(e) + k)
        for dd in (ORDER_HOLDS, ORDER_PART):
            for sign in (-1, 1):
                runs.compared(f"{SHORT[method]} against 1e-{k} m x 10^{sign * dd:g}", e, 10.0 ** (-k + sign * dd),
                              "pos_max_last_10s")
        verdict = HOLDS if d <= ORDER_HOLDS else PART if d <= ORDER_PART else NOT
        side = "better" if math.log10(e) < -k else "worse"
        why = (f"{fe(e)} m is 10^{math.log10(e):.1f}: within half a decade of 1e-{k}." if verdict == HOLDS else
               f"{fe(e)} m is {10 ** d:.3g}x {side} than 1e-{k} m ({d:.2f} decades).")
        return Outcome(verdict, f"{fe(e)} m", why)
    return ev


def slightly_better(a: str, b: str, paths=("circle",)):
    def ev(runs: Runs) -> Outcome:
        parts, verdicts = [], []
        for p in paths:
            ea, eb = runs.error(p, a), runs.error(p, b)
            r = eb / ea if ea > 0 else math.inf
            on = "" if len(paths) == 1 else " on " + p
            runs.compared(f"{SHORT[a]} against {SHORT[b]}{on}", ea, eb, "pos_max_last_10s", "pos_max_last_10s")
            runs.compared(f"{SHORT[a]} x {SLIGHT:g} against {SHORT[b]}{on}", SLIGHT * ea, eb, "pos_max_last_10s",
                          "pos_max_last_10s")
            verdicts.append(HOLDS if 1 < r <= SLIGHT else PART if r > SLIGHT else NOT)
            parts.append((p, ea, eb, r))
        verdict = verdicts[0] if len(set(verdicts)) == 1 else PART
        meas = "; ".join(f"{'' if len(paths) == 1 else p + ': '}{fe(ea)} vs {fe(eb)} m (x{r:.3g})"
                         for p, ea, eb, r in parts)
        if len(paths) == 1:
            _, ea, eb, r = parts[0]
            why = (f"{SHORT[a]} is {r:.3g}x more accurate than {SHORT[b]}." if r > 1 else
                   f"{SHORT[a]} is {1 / r:.3g}x less accurate than {SHORT[b]}.")
        else:
            won = [p for (p, *_), v in zip(parts, verdicts) if v != NOT]
            why = f"{SHORT[a]} is more accurate on {len(won)} of {len(paths)} paths" + (
                f" ({', '.join(won)})." if won else ".")
        return Outcome(verdict, meas, why)
    return ev


def time_compare(subject: str, others: tuple, key: str, faster: bool):
    """``subject``'s time figure smaller (faster=True) or larger than each of ``others``'."""
    def ev(runs: Runs) -> Outcome:
        ts = runs.slow("circle", subject, key)
        checks, meas = [], [f"{SHORT[subject]} {ft(ts)}"]
        for o in others:
            to = runs.slow("circle", o, key)
            runs.compared(f"{key} of {SHORT[subject]} against {SHORT[o]}", ts, to, key, key)
            checks.append(ts < to if faster else ts > to)
            meas.append(f"{SHORT[o]} {ft(to)}")
        verdict = combine(checks)
        word = "faster" if faster else "slower"
        beaten = [SHORT[o] for o, c in zip(others, checks) if c]
        rest = [SHORT[o] for o, c in zip(others, checks) if not c]
        why = (f"{SHORT[subject]} is {word} than all of them." if not rest else
               f"{SHORT[subject]} is not {word} than any of them." if not beaten else f"{SHORT[subject]} is {word} than {', '.join(beaten)}, not than {', '.join(rest)}.")
        return Outcome(verdict, "; ".join(meas), why)
    return ev


def group_faster(subjects: tuple, other: str, key: str):
    def ev(runs: Runs) -> Outcome:
        to = runs.slow("circle", other, key)
        checks = [runs.slow("circle", s, key) < to for s in subjects]
        for s in subjects:
            runs.compared(f"{key} of {SHORT[s]} against {SHORT[other]}", runs.slow("circle", s, key), to, key, key)
        meas = "; ".join([f"{SHORT[s]} {ft(runs.slow('circle', s, key))}" for s in subjects] + [f"{SHORT[other]} {ft(to)}"])
        ok = [SHORT[s] for s, c in zip(subjects, checks) if c]
        why = f"{', '.join(ok) if ok else 'Neither'} {'responds' if len(ok) == 1 else 'respond'} faster than {SHORT[other]}."
        return Outcome(combine(checks), meas, why)
    return ev


OTHER_PATHS = ("eight", "anti_c")


def track_poorly(methods=("pid", "stsm-hosmo")):
    def ev(runs: Runs) -> Outcome:
        checks, meas, bad = [], [], []
        for m in methods:
            ec = runs.error("circle", m)
            for p in OTHER_PATHS:
                ep = runs.error(p, m)
                ok = math.isinf(ep) or ep > SQRT10 * ec
                runs.compared(f"{SHORT[m]} on {p} against sqrt(10) x its circle error", ep, SQRT10 * ec,
                              "pos_max_last_10s", "pos_max_last_10s")
                checks.append(ok)
                meas.append(f"{SHORT[m]} {p} {fe(ep)} (circle {fe(ec)})")
                if ok:
                    bad.append(f"{SHORT[m]} on {p}")
        why = (f"Worse than on the circle by more than sqrt(10): {', '.join(bad)}." if bad else
               "Neither tracks the eight or the anti-C much worse than the circle.")
        return Outcome(combine(checks), "; ".join(meas), why)
    return ev


def track_well(methods=("rstsm-hosmo", "rstsm-hgo")):
    def ev(runs: Runs) -> Outcome:
        checks, meas, fails = [], [], []
        for m in methods:
            ec = runs.error("circle", m)
            for p in OTHER_PATHS:
                ep = runs.error(p, m)
                rivals = min(runs.error(p, "pid"), runs.error(p, "stsm-hosmo"))
                holds_acc = ep <= SQRT10 * ec
                beats = ep < rivals
                runs.compared(f"{SHORT[m]} on {p} against sqrt(10) x its circle error", ep, SQRT10 * ec,
                              "pos_max_last_10s", "pos_max_last_10s")
                runs.compared(f"{SHORT[m]} on {p} against the better of PID/STSM-HOSMO", ep, rivals,
                              "pos_max_last_10s", "pos_max_last_10s")
                checks.append(holds_acc and beats)
                meas.append(f"{SHORT[m]} {p} {fe(ep)} (circle {fe(ec)})")
                if not holds_acc:
                    fails.append(f"{SHORT[m]} on {p} loses more than sqrt(10) against its circle accuracy")
                elif not beats:
                    fails.append(f"{SHORT[m]} on {p} does not beat the better of PID/STSM-HOSMO ({fe(rivals)} m)")
        why = ("Both keep their circle accuracy and beat PID and STSM-HOSMO on both paths." if not fails
               else "; ".join(fails) + ".")
        return Outcome(combine(checks), "; ".join(meas), why)
    return ev


def chattering_slight(runs: Runs) -> Outcome:
    cr = runs.figure("circle", "rstsm-hosmo", "chattering_last_10s_V")
    cs = runs.figure("circle", "stsm-hosmo", "chattering_last_10s_V")
    r = cr / cs if cs > 0 else math.inf
    for what, b in (("STSM-HOSMO's", cs), (f"{SLIGHT:g} x STSM-HOSMO's", SLIGHT * cs)):
        runs.compared(f"RSTSM-HOSMO's chattering against {what}", cr, b, "chattering_last_10s_V",
                      "chattering_last_10s_V")
    verdict = HOLDS if 1 < r <= SLIGHT else PART if r > SLIGHT else NOT
    why = (f"The double-power surface chatters {r:.3g}x as much as the linear one." if r > 1 else
           f"The double-power surface chatters less ({r:.3g}x the linear surface's).")
    return Outcome(verdict, f"RSTSM-HOSMO {cr:.3g} V, STSM-HOSMO {cs:.3g} V (x{r:.3g})", why)


def system_faster(runs: Runs) -> Outcome:
    tr = runs.slow("circle", "rstsm-hosmo", "settling_time_s")
    ts = runs.slow("circle", "stsm-hosmo", "settling_time_s")
    ok = tr < ts
    runs.compared("settling time of RSTSM-HOSMO against STSM-HOSMO", tr, ts, "settling_time_s", "settling_time_s")
    why = (f"The error settles {ts / tr:.3g}x sooner with the double-power surface." if ok and math.isfinite(ts)
           else "The error settles sooner with the double-power surface (STSM-HOSMO never settles)." if ok
           else "The error does not settle sooner with the double-power surface.")
    return Outcome(HOLDS if ok else NOT, f"settling RSTSM-HOSMO {ft(tr)}, STSM-HOSMO {ft(ts)}", why)


def chat_converges(path: str = "circle"):
    def ev(runs: Runs) -> Outcome:
        checks, meas, notes = [], [], []
        for m in ("rstsm-hosmo", "rstsm-hgo"):
            amax = runs.figure(path, m, "c_hat_abs_max")
            c0 = max(runs.figure(path, m, "c_hat_start"))
            ptp = runs.figure(path, m, "c_hat_ptp_last_10s_rel")
            bounded = math.isfinite(amax) and amax <= C_HAT_BOUND * c0
            conv = ptp <= C_HAT_SETTLED
            runs.compared(f"{SHORT[m]}'s max |c_hat| against {C_HAT_BOUND:g} c(0)", amax, C_HAT_BOUND * c0,
                          "c_hat_abs_max")
            runs.compared(f"{SHORT[m]}'s last-window c_hat ptp against {100 * C_HAT_SETTLED:g} %", ptp, C_HAT_SETTLED,
                          "c_hat_ptp_last_10s_rel")
            checks.append(bounded and conv)
            meas.append(f"{SHORT[m]}: max |c_hat| {amax:.3g} (c(0) {c0:.3g}), last-{W.replace(' ', '-')} ptp "
                        f"{100 * ptp:.2g} %")
            if not bounded:
                notes.append(f"{SHORT[m]} grows beyond {C_HAT_BOUND:g}x c(0)")
            if not conv:
                notes.append(f"{SHORT[m]} still varies by {100 * ptp:.2g} % over the last {W}")
        why = "; ".join(notes) + "." if notes else \
            f"c_hat stays bounded and settles to within {100 * C_HAT_SETTLED:g} % over the last {W}."
        return Outcome(combine(checks), "; ".join(meas), why)
    return ev


def observers_estimate(runs: Runs) -> Outcome:
    checks, meas, notes = [], [], []
    for m, name in (("rstsm-hgo", "HGO"), ("rstsm-hosmo", "HOSMO")):
        ve = runs.figure("circle", m, "velocity_estimation_rms_last_10s")
        vr = runs.figure("circle", m, "reference_velocity_rms_last_10s")
        pe = runs.figure("circle", m, "pose_estimation_max_last_10s")
        lin = math.hypot(ve[0], ve[1]) / math.hypot(vr[0], vr[1])
        rot = ve[2] / vr[2] if vr[2] > 0 else math.inf
        ok = lin <= OBS_VELOCITY and rot <= OBS_VELOCITY and pe <= OBS_POSE_M
        v, pose = "velocity_estimation_rms_last_10s", "pose_estimation_max_last_10s"
        for what, x, bound, fig in (("translation velocity error", lin, OBS_VELOCITY, v),
                                    ("rotation velocity error", rot, OBS_VELOCITY, v), ("pose error", pe, OBS_POSE_M, pose)):
            runs.compared(f"{name} {what} against {bound:g}", x, bound, fig)
        checks.append(ok)
        meas.append(f"{name}: velocity error {100 * lin:.2g} % / {100 * rot:.2g} % (translation / rotation), "
                    f"pose {fe(pe)} m")
        if not ok:
            notes.append(f"{name} misses the {100 * OBS_VELOCITY:g} % / {1e3 * OBS_POSE_M:g} mm bounds")
    why = "; ".join(notes) + "." if notes else \
        f"Both estimate velocity within {100 * OBS_VELOCITY:g} % and pose within {1e3 * OBS_POSE_M:g} mm."
    return Outcome(combine(checks), "; ".join(meas), why)


def _effect(runs: Runs, m: str) -> float:
    if not runs.row("circle_load", m).complete:
        return math.inf
    return float(runs.load(m).load_effect_m)


def load_ranking(runs: Runs) -> Outcome:
    h = {m: _effect(runs, m) for m in ("stsm-hosmo", "pid", "rstsm-hosmo", "rstsm-hgo")}
    checks = [h["stsm-hosmo"] > h["pid"], h["pid"] > h["rstsm-hosmo"], h["pid"] > h["rstsm-hgo"]]
    for a, b in (("stsm-hosmo", "pid"), ("pid", "rstsm-hosmo"), ("pid", "rstsm-hgo")):
        runs.compared(f"load effect on {SHORT[a]} against {SHORT[b]}", h[a], h[b], "load_effect_m", "load_effect_m")
    rank = sorted(h, key=lambda m: -h[m])
    meas = "effect: " + ", ".join(f"{SHORT[m]} {fe(h[m])}" for m in rank) + " m"
    why = "Ranked by the load's effect: " + " > ".join(SHORT[m] for m in rank) + "."
    return Outcome(combine(checks), meas, why)


def load_barely(runs: Runs) -> Outcome:
    checks, meas = [], []
    for m in ("rstsm-hosmo", "rstsm-hgo"):
        a, b = runs.load(m).pos_max_after_load_m, runs.load(m).pos_max_same_window_no_load_m
        r = a / b if b > 0 else math.inf
        checks.append(runs.row("circle_load", m).complete and r <= SQRT10)
        runs.compared(f"{SHORT[m]} with the load against sqrt(10) x without", a, SQRT10 * b, "pos_max_after_load_m",
                      "pos_max_same_window_no_load_m")
        meas.append(f"{SHORT[m]} {fe(b)} without, {fe(a)} m with the load (x{r:.3g})")
    changed = [SHORT[m] for m, c in zip(("rstsm-hosmo", "rstsm-hgo"), checks) if not c]
    why = ("Both keep their accuracy within half a decade after the step." if not changed else
           f"{', '.join(changed)} loses more than half a decade of accuracy after the step.")
    return Outcome(combine(checks), "; ".join(meas), why)


def chat_adapts(runs: Runs) -> Outcome:
    checks, meas = [], []
    for m in ("rstsm-hosmo", "rstsm-hgo"):
        rel = runs.load(m).c_hat_load_change_rel
        if rel is None:
            raise _Missing(f"{m} on circle_load: no c_hat change")
        checks.append(rel >= ADAPT)
        runs.compared(f"{SHORT[m]}'s c_hat change against {100 * ADAPT:g} %", rel, ADAPT, "c_hat_load_change_rel")
        meas.append(f"{SHORT[m]}: c_hat moves {100 * rel:.2g} % against the no-load run")
    ok = [SHORT[m] for m, c in zip(("rstsm-hosmo", "rstsm-hgo"), checks) if c]
    why = (f"{', '.join(ok)}: c_hat moves by at least {100 * ADAPT:g} % after the step." if ok else
           f"c_hat moves by less than {100 * ADAPT:g} % after the step: the adaptive law barely sees the load.")
    return Outcome(combine(checks), "; ".join(meas), why)


# ------------------------------------------------------------------ the claims
CLAIMS: tuple[Claim, ...] = (
    Claim("A1", "Circle: PID accuracy ~1e-3 m", "order", order_of("pid", 3)),
    Claim("A2", "Circle: STSM-HOSMO accuracy ~1e-3 m", "order", order_of("stsm-hosmo", 3)),
    Claim("A3", "Circle: STSM-HOSMO slightly better than PID", "slightly", slightly_better("stsm-hosmo", "pid")),
    Claim("A4", "Circle: RSTSM-HOSMO accuracy ~1e-5 m", "order", order_of("rstsm-hosmo", 5)),
    Claim("A5", "Circle: RSTSM-HGO accuracy ~1e-6 m", "order", order_of("rstsm-hgo", 6)),
    Claim("A6", "Circle: RSTSM-HGO slightly better than RSTSM-HOSMO", "slightly",
          slightly_better("rstsm-hgo", "rstsm-hosmo")),
    Claim("R1", "Fig. 6: PID has the fastest response", "faster",
          time_compare("pid", ("stsm-hosmo", "rstsm-hosmo", "rstsm-hgo"), "response_time_s", True)),
    Claim("R2", "Fig. 6: PID takes longest to settle", "faster",
          time_compare("pid", ("stsm-hosmo", "rstsm-hosmo", "rstsm-hgo"), "settling_time_s", False)),
    Claim("R3", "Fig. 6: RSTSM-HOSMO and RSTSM-HGO respond faster than STSM-HOSMO", "faster",
          group_faster(("rstsm-hosmo", "rstsm-hgo"), "stsm-hosmo", "response_time_s")),
    Claim("P1", "Figs. 4-5: PID and STSM-HOSMO track the eight and anti-C poorly or deviate", "paths", track_poorly()),
    Claim("P2", "Figs. 3-5: RSTSM-HOSMO and RSTSM-HGO track every path well", "paths", track_well()),
    Claim("S1", "Fig. 7: the improved (double-power) surface shows slight chattering", "chatter", chattering_slight),
    Claim("S2", "Fig. 7: ... but the system converges faster", "reach", system_faster),
    Claim("C1", "Fig. 8: c_hat converges to a value, bounded", "chat", chat_converges()),
    Claim("O1", "Fig. 9: both observers estimate the robot's state", "observer", observers_estimate),
    Claim("L1", "Figs. 11-12: 50 kg at 20 s hits STSM-HOSMO hardest, PID next", "load", load_ranking),
    Claim("L2", "Figs. 11-12: RSTSM-HOSMO and RSTSM-HGO barely change under the load", "load", load_barely),
    Claim("L3", "Fig. 13: c_hat adjusts to the load", "adapt", chat_adapts),
    Claim("K1", "Conclusions: the HGO gives better accuracy than the HOSMO (RSTSM, every path)", "slightly",
          slightly_better("rstsm-hgo", "rstsm-hosmo", ("circle", "eight", "anti_c", "circle_load"))),
)

NOT_CHECKED = (
    "Fig. 10: \"with robust adaptive control the adjustment frequency is meticulous\": no measurable statement "
    "(the voltages and their chattering index are in the tables and figures).",
    "Section 5: \"the high-gain observer has a simple structure and is easier to program\": not a property of "
    "the closed loop.",
    "Section 5: RSTSM-HGO's robustness \"benefits from the adaptive law\": a cause, not an outcome; the "
    "circle_load and c_hat claims (L1-L3) measure the outcome.",
)


def evaluate(rows: list[CaseRow]) -> dict[str, Outcome]:
    """Every claim on one plant's rows (its matrix rows; diagnostic variants are left out)."""
    runs = Runs(rows)
    out = {}
    for c in CLAIMS:
        runs.comparisons = []
        try:
            out[c.id] = with_near_note(c.evaluate(runs), runs.comparisons)
        except (_Missing, KeyError, TypeError, ValueError, ZeroDivisionError) as exc:
            out[c.id] = Outcome(NA, "", f"Not measurable in this run: {exc}.")
    return out


def twin_breaks(ideal: dict[str, Outcome], twin: dict[str, Outcome]) -> list[str]:
    """Claim ids that hold (fully) on the ideal model and not on the twin."""
    return [k for k in ideal if ideal[k].verdict == HOLDS and k in twin and twin[k].verdict in (PART, NOT)]


def twin_only(ideal: dict[str, Outcome], twin: dict[str, Outcome]) -> list[str]:
    """Claim ids that hold on the twin but not on the ideal model."""
    return [k for k in ideal if ideal[k].verdict in (PART, NOT) and k in twin and twin[k].verdict == HOLDS]
