"""What a finished sweep found, computed from its runs alone (no per-sweep text): per method and plant, how many
runs completed, diverged or raised; for the failed runs, which varied keys separate them from the complete
ones; the complete runs far off their method's median; how the accuracy figure moves with each varied key over
the complete runs (rank correlation); and the best and worst grid point (or Monte Carlo draw) on that figure.

It reads the runs as ``runs.csv`` holds them, so the findings a sweep writes (``sweep.json``'s ``findings``,
``findings.md``) are those this module computes later from the directory:

    python -m mecanum_twin.studies.sweep.findings DIR            # print DIR's findings.md text
    python -m mecanum_twin.studies.sweep.findings DIR --write    # (re)write DIR/findings.md and sweep.json's entry

A key *separates* the failed runs from the complete ones when their ranges (min-max) do not overlap, and
*barely overlaps* when at most :data:`BARELY` of the group's runs lie in the common range. Derived motor
figures (:data:`DERIVED`: ``k_a/R_a``, the wheel torque per volt over r_e (``Params.motor_gain``), and
``k_a*k_b/R_a``, the back-EMF part of ``Params.motor_damping``) are examined as keys of their own where the
sweep varies their inputs.
"""
from __future__ import annotations

import csv
import io
import json
import math
import sys
from pathlib import Path

from scipy.stats import spearmanr

FIGURE = ("max_xy_error", "max|e|", "m", "larger of |e_x|, |e_y| over the last 10 s")   # the README's accuracy
BARELY = 0.2            # share of a group's runs in the common range up to which two ranges "barely overlap"
MIN_TREND_RUNS = 4      # complete runs a group needs for its rank correlations
STRONG = 0.5            # |rank correlation| from which the paragraph names a trend
OUTLIER = 10.0          # a complete run whose figure is over this many times its group's median is "far off"
MAX_LISTED = 30         # failed runs listed one by one in findings.md

# Derived figures: (name suffix, the keys' suffixes, function). Looked for under each prefix the sweep varies
# (``plant_params.`` and ``params.``); a derived figure is examined only when the sweep varies all its inputs.
DERIVED = (
    ("k_a/R_a", ("k_a", "R_a"), lambda ka, ra: ka / ra),                       # Params.motor_gain / r_e
    ("k_a*k_b/R_a", ("k_a", "k_b", "R_a"), lambda ka, kb, ra: ka * kb / ra),   # Params.motor_damping / r_e^2 - k_v
)
_PREFIXES = ("plant_params.", "params.")


# ------------------------------------------------------------------ reading the runs
def parse_cell(s: str):
    """A runs.csv cell back as the value :func:`mecanum_twin.io.files.csv_cell` wrote (floats by ``repr``, so
    exactly): int, float (``nan`` included), a JSON list, or the text."""
    if s.startswith("["):
        try:
            return json.loads(s)
        except ValueError:
            return s
    for kind in (int, float):
        try:
            return kind(s)
        except ValueError:
            pass
    return s


def table_from_csv(text: str) -> tuple[list[str], list[dict]]:
    reader = csv.reader(io.StringIO(text))
    head = next(reader, [])
    return head, [dict(zip(head, (parse_cell(c) for c in row))) for row in reader if row]


def varied_keys(head: list[str]) -> list[str]:
    """runs.csv's varied-key columns: those between ``plant`` and ``seed``."""
    return head[head.index("plant") + 1: head.index("seed")] if "plant" in head and "seed" in head else []


# ------------------------------------------------------------------ the analysis
def _num(v) -> float | None:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    return float(v)


def _scalar_columns(rows: list[dict], keys: list[str]) -> dict[str, list]:
    """Each varied key as one number per run: a scalar as it is, a vector whose entries are all equal as that
    entry, other vectors one column per entry (``key[i]``); then the :data:`DERIVED` figures; text keys dropped."""
    cols: dict[str, list] = {}
    for k in keys:
        vals = [r.get(k) for r in rows]
        if all(_num(v) is not None for v in vals):
            cols[k] = [float(v) for v in vals]
        elif vals and all(isinstance(v, list) and v and all(_num(x) is not None for x in v) for v in vals):
            if all(len(set(v)) == 1 for v in vals):
                cols[k] = [float(v[0]) for v in vals]
            elif len({len(v) for v in vals}) == 1:
                for i in range(len(vals[0])):
                    cols[f"{k}[{i}]"] = [float(v[i]) for v in vals]
    for prefix in _PREFIXES:
        for name, parts, fn in DERIVED:
            inputs = [prefix + p for p in parts]
            if all(k in cols for k in inputs):
                cols[prefix + name] = [fn(*xs) for xs in zip(*(cols[k] for k in inputs))]
    return cols


def separation(rows: list[dict], keys: list[str]) -> list[dict]:
    """Per varied key (and derived figure), the range over the failed runs against the range over the complete
    ones, the runs inside the common range, and a flag (``separates``, ``barely overlaps`` or empty); sorted
    from the best separating key. Empty when the group has no failed or no complete run."""
    bad = [r["status"] != "complete" for r in rows]
    if all(bad) or not any(bad):
        return []
    out = []
    for k, vals in _scalar_columns(rows, keys).items():
        f = [v for v, b in zip(vals, bad) if b]
        c = [v for v, b in zip(vals, bad) if not b]
        if min(vals) == max(vals):
            continue                                   # constant within the group: says nothing
        lo, hi = max(min(f), min(c)), min(max(f), max(c))
        inside = sum(lo <= v <= hi for v in vals) if lo <= hi else 0
        flag = "separates" if inside == 0 else "barely overlaps" if inside <= BARELY * len(vals) else ""
        side = "high" if sum(f) / len(f) > sum(c) / len(c) else "low"
        out.append({"key": k, "failed": [min(f), max(f)], "complete": [min(c), max(c)], "in_common_range": inside,
                    "runs": len(vals), "failed_side": side, "flag": flag})
    out.sort(key=lambda s: (s["in_common_range"], s["key"]))
    return out


def rank_correlation(xs: list[float], ys: list[float]) -> float:
    """Spearman's rank correlation (``scipy.stats.spearmanr``); nan when either is constant."""
    if len(set(xs)) < 2 or len(set(ys)) < 2:
        return math.nan
    return float(spearmanr(xs, ys).statistic)


def trends(rows: list[dict], keys: list[str]) -> list[dict]:
    """Over the complete runs (at least :data:`MIN_TREND_RUNS`), the rank correlation of :data:`FIGURE` with
    each varied key (and derived figure), ``rho``, and with the key's distance from its median over all the runs,
    ``rho_mid`` (a U-shaped dependence: worst at both ends, as for a model mismatch either way); strongest first."""
    ok = [r for r in rows if _fig(r) is not None]
    if len(ok) < MIN_TREND_RUNS:
        return []
    figs = [_fig(r) for r in ok]
    mids = {k: _median(v) for k, v in _scalar_columns(rows, keys).items()}      # over all the group's runs
    out = []
    for k, vals in _scalar_columns(ok, keys).items():
        mid = mids[k]
        rho, rho_mid = rank_correlation(vals, figs), rank_correlation([abs(v - mid) for v in vals], figs)
        if not math.isnan(rho):
            out.append({"key": k, "rho": rho, "rho_mid": None if math.isnan(rho_mid) else rho_mid, "mid": mid})
    out.sort(key=lambda t: (-_strength(t), t["key"]))
    return out


def _strength(t: dict) -> float:
    return max(abs(t["rho"]), 0.0 if t["rho_mid"] is None else abs(t["rho_mid"]))


def _fig(r: dict) -> float | None:
    v = _num(r.get(FIGURE[0]))
    return v if r["status"] == "complete" and v is not None and math.isfinite(v) else None


def _point_values(runs: list[dict], keys: list[str]) -> dict:
    """The varied keys constant over a point's runs (its grid values)."""
    return {k: runs[0].get(k) for k in keys if all(r.get(k) == runs[0].get(k) for r in runs)}


def extremes(rows: list[dict], keys: list[str]) -> dict:
    """Best and worst on :data:`FIGURE`: per grid point (the mean over its complete runs) when the group has
    several points, else per run (a Monte Carlo sweep of one point: the best and worst draw)."""
    points: dict[int, list[dict]] = {}
    for r in rows:
        points.setdefault(r["point"], []).append(r)
    if len(points) > 1:
        cands = []
        for p, runs in points.items():
            figs = [x for x in map(_fig, runs) if x is not None]
            if figs:
                cands.append({"point": p, "values": _point_values(runs, keys), "mean": sum(figs) / len(figs),
                              "complete": len(figs), "runs": len(runs)})
        per, score = "point", "mean"
    else:
        cands = [{"run": r["run"], "draw": r["draw"], "values": {k: r.get(k) for k in keys}, "value": _fig(r)}
                 for r in rows if _fig(r) is not None]
        per, score = "run", "value"
    if not cands:
        return {"per": per}
    return {"per": per, "best": min(cands, key=lambda c: c[score]), "worst": max(cands, key=lambda c: c[score])}


def _median(xs: list[float]) -> float | None:
    if not xs:
        return None
    a, n = sorted(xs), len(xs)
    return a[n // 2] if n % 2 else (a[n // 2 - 1] + a[n // 2]) / 2


def findings(head: list[str], rows: list[dict], meta: dict | None = None) -> dict:
    """The findings of a sweep's runs (runs.csv's header and rows, cells parsed by :func:`parse_cell`);
    ``meta`` is sweep.json (name, planned runs, machine, sessions). What ``sweep.json``'s ``findings`` holds."""
    meta = meta or {}
    keys = varied_keys(head)
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["method"], r["plant"]), []).append(r)
    out = []
    for (method, plant), rs in groups.items():
        counts: dict[str, int] = {}
        for r in rs:
            counts[r["status"]] = counts.get(r["status"], 0) + 1
        figs = [x for x in map(_fig, rs) if x is not None]
        failed = [r for r in rs if r["status"] != "complete"]
        med = _median(figs)
        far = [r for r in rs if _fig(r) is not None and med and _fig(r) > OUTLIER * med]
        out.append({"method": method, "plant": plant, "runs": len(rs), "counts": counts,
                    "mean": sum(figs) / len(figs) if figs else None, "median": med,
                    "separation": separation(rs, keys), "trends": trends(rs, keys), **extremes(rs, keys),
                    "failed_runs": [{"run": r["run"], "point": r["point"], "draw": r["draw"], "status": r["status"],
                                     "reason": r.get("reason", ""), "values": {k: r.get(k) for k in keys}}
                                    for r in failed],
                    "far_off_runs": [{"run": r["run"], "point": r["point"], "draw": r["draw"], "value": _fig(r),
                                      "values": {k: r.get(k) for k in keys}} for r in far]})
    sweep = meta.get("sweep", {})
    sessions = meta.get("sessions") or [{}]
    res = {"sweep": sweep.get("name", ""), "runs": meta.get("runs", len(rows)), "runs_done": len(rows),
           "figure": FIGURE[0], "varied": keys, "groups": out, "machine": meta.get("machine", {}),
           "started": sessions[0].get("started", "")}
    res["text"] = paragraph(res)
    return res


# ------------------------------------------------------------------ words
def g(v) -> str:
    if isinstance(v, float):
        return "-" if math.isnan(v) else f"{v:.3g}"
    if isinstance(v, list):
        return "[" + ", ".join(g(x) for x in v) + "]"
    return str(v)


def _range(r: list) -> str:
    return g(r[0]) if r[0] == r[1] else f"{g(r[0])}-{g(r[1])}"


def _m(v) -> str:
    return "-" if v is None else f"{g(v)} m"


def _rho(v: float | None) -> str:
    return "-" if v is None else f"{v:+.2f}"


def _label(grp: dict, plants: int) -> str:
    return grp["method"] if plants == 1 else f"{grp['method']} ({grp['plant']})"


def _counts(grp: dict) -> str:
    c = grp["counts"]
    parts = [f"{c.get('complete', 0)} of {grp['runs']} complete"]
    parts += [f"{n} {k}" for k, n in sorted(c.items()) if k != "complete"]
    return ", ".join(parts)


def _values(v: dict) -> str:
    return ", ".join(f"{k} = {g(x)}" for k, x in v.items()) if v else "the only point"


def _extreme(grp: dict) -> str:
    if "best" not in grp:
        return "no complete run"
    b, w = grp["best"], grp["worst"]
    if grp["per"] == "point":
        return (f"best point {b['point']} ({_values(b['values'])}: mean {g(b['mean'])} m), worst point "
                f"{w['point']} ({_values(w['values'])}: mean {g(w['mean'])} m)")
    return f"best run {b['run']} (draw {b['draw']}: {g(b['value'])} m), worst run {w['run']} (draw {w['draw']}: " \
           f"{g(w['value'])} m)"


def _why(grp: dict) -> str:
    sep = grp["separation"]
    if not sep:
        return ""
    flagged = [s for s in sep if s["flag"]]
    if not flagged:
        s = sep[0]
        return (f"; no varied key separates the failed runs from the complete ones (closest: {s['key']}, "
                f"{s['in_common_range']} of {s['runs']} runs in the common range)")
    named, parts = set(), []
    for s in flagged:
        base = s["key"].split("[")[0]               # a vector's entries: the first flagged one speaks for it
        if base in named or len(parts) == 3:
            continue
        named.add(base)
        parts.append(f"{s['key']} {s['failed_side']} ({_range(s['failed'])} against {_range(s['complete'])} for "
                     f"the complete runs; {s['flag']}" + (f", {s['in_common_range']} of {s['runs']} runs in the "
                                                          "common range" if s["in_common_range"] else "") + ")")
    return "; the failed runs have " + "; ".join(parts)


def _far(grp: dict) -> str:
    far = grp["far_off_runs"]
    if not far:
        return ""
    v = [r["value"] for r in far]
    runs = ", ".join(str(r["run"]) for r in far[:8]) + (", ..." if len(far) > 8 else "")
    return (f"; {len(far)} complete run{'s' if len(far) > 1 else ''} over {OUTLIER:g}x the median "
            f"({_range([min(v), max(v)])} m: run{'s' if len(far) > 1 else ''} {runs})")


def _trend(grp: dict) -> str:
    named, parts = set(), []
    for t in grp["trends"]:
        base = t["key"].split("[")[0]
        if _strength(t) < STRONG or base in named or len(parts) == 2:
            continue
        named.add(base)
        if abs(t["rho"]) >= _strength(t):
            parts.append(f"{'rises' if t['rho'] > 0 else 'falls'} with {t['key']} (rank correlation {t['rho']:+.2f})")
        else:
            parts.append(f"{'rises' if t['rho_mid'] > 0 else 'falls'} with the distance of {t['key']} from "
                         f"{g(t['mid'])} (rank correlation {t['rho_mid']:+.2f}; with {t['key']} itself "
                         f"{t['rho']:+.2f})")
    return f"; it {' and '.join(parts)}" if parts else ""


def group_sentences(f: dict) -> list[str]:
    plants = len({grp["plant"] for grp in f["groups"]})
    return [f"{_label(grp, plants)}: {_counts(grp)}{_why(grp)}; {FIGURE[1]} over the complete runs "
            f"median {_m(grp['median'])}, mean {_m(grp['mean'])}{_far(grp)}{_trend(grp)}; {_extreme(grp)}."
            for grp in f["groups"]]


def paragraph(f: dict) -> str:
    """One paragraph: what the sweep's summary prints at its end."""
    done = f"{f['runs_done']} runs" + (f" of {f['runs']}" if f["runs_done"] != f["runs"] else "")
    if not f["groups"]:
        return f"Findings of sweep {f['sweep']}: no run finished ({done})."
    return (f"Findings of sweep {f['sweep']} ({done}; {FIGURE[1]} = {FIGURE[3]} [{FIGURE[2]}]): "
            + " ".join(group_sentences(f)))


def incomplete_message(f: dict, where: str = "findings.md") -> str:
    """The line for a sweep with failed runs: ``9 of 50 pid runs diverged: see findings.md``; empty when every
    run completed."""
    plants = len({grp["plant"] for grp in f["groups"]})
    parts = [f"{n} of {grp['runs']} {_label(grp, plants)} runs {k}" for grp in f["groups"]
             for k, n in sorted(grp["counts"].items()) if k != "complete"]
    return f"{'; '.join(parts)}: see {where}" if parts else ""


def _table(head: list[str], rows: list[list]) -> list[str]:
    return ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)] + ["| " + " | ".join(map(str, r)) + " |"
                                                                      for r in rows]


def _md_separation(f: dict, plants: int) -> list[str]:
    out = []
    for grp in f["groups"]:
        if grp["separation"]:
            out += ["", f"## {_label(grp, plants)}: failed against complete runs", ""]
            out += _table(["key", "failed runs", "complete runs", "runs in the common range", "flag"],
                          [[f"`{s['key']}`", _range(s["failed"]), _range(s["complete"]),
                            f"{s['in_common_range']} of {s['runs']}", s["flag"]] for s in grp["separation"]])
    return out


def _md_trends(f: dict) -> list[str]:
    trend = [grp for grp in f["groups"] if grp["trends"]]
    if not trend:
        return []
    keys = list(dict.fromkeys(t["key"] for grp in trend for t in grp["trends"]))
    rows = []
    for grp in trend:
        rho = {t["key"]: t for t in grp["trends"]}
        rows.append([grp["method"], grp["plant"], *(f"{rho[k]['rho']:+.2f} / {_rho(rho[k]['rho_mid'])}"
                                                    if k in rho else "" for k in keys)])
    return ["", f"## How {FIGURE[1]} moves with the varied keys", "",
            "Rank correlation over the complete runs with each key, and (after the slash) with the key's distance "
            "from its median.", "", *_table(["method", "plant", *(f"`{k}`" for k in keys)], rows)]


def _md_runs(f: dict) -> list[str]:
    out = []
    far = [(grp, r) for grp in f["groups"] for r in grp["far_off_runs"]]
    if far:
        out += ["", f"## Complete runs far off ({len(far)}: {FIGURE[1]} over {OUTLIER:g}x their method's median)",
                ""]
        out += _table(["run", "method", "plant", "point", "draw", f"`{FIGURE[0]}` [m]", "varied keys"],
                      [[r["run"], grp["method"], grp["plant"], r["point"], r["draw"], g(r["value"]),
                        _values(r["values"])] for grp, r in far[:MAX_LISTED]])
    failed = [(grp, r) for grp in f["groups"] for r in grp["failed_runs"]]
    if failed:
        out += ["", f"## Failed runs ({len(failed)})", ""]
        out += _table(["run", "method", "plant", "point", "draw", "status", "varied keys", "reason"],
                      [[r["run"], grp["method"], grp["plant"], r["point"], r["draw"], r["status"],
                        _values(r["values"]), str(r["reason"]).replace("|", "/")] for grp, r in failed[:MAX_LISTED]])
    if len(far) > MAX_LISTED or len(failed) > MAX_LISTED:
        out += ["", "(the first runs of each list: all of them are in runs.csv)"]
    return out


def markdown(f: dict) -> str:
    """findings.md: the paragraph as a list, the key ranges of each group with failed runs, the trends, the
    complete runs far off, the failed runs."""
    m = f.get("machine", {})
    plants = len({grp["plant"] for grp in f["groups"]})
    lines = [f"# Findings: sweep `{f['sweep']}`", "",
             f"Computed from runs.csv by `mecanum_twin.studies.sweep.findings` ({f['runs_done']} of {f['runs']} runs; "
             f"{FIGURE[0]} = {FIGURE[3]} [{FIGURE[2]}], over the complete runs). Sweep started {f['started'] or '?'}"
             f" on {m.get('cpu', '?')}, {m.get('cores', '?')} cores.", ""]
    lines += [f"* {s}" for s in group_sentences(f)]
    lines += _md_separation(f, plants) + _md_trends(f) + _md_runs(f)
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------ a sweep directory
def from_dir(out: str | Path) -> dict:
    """The findings of the sweep in ``out`` (its runs.csv and sweep.json), as the sweep itself computed them."""
    out = Path(out)
    head, rows = table_from_csv((out / "runs.csv").read_text(encoding="utf-8"))
    try:
        meta = json.loads((out / "sweep.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        meta = {}
    return findings(head, rows, meta)


def main(argv: list[str] | None = None) -> int:
    import argparse

    from mecanum_twin.io.files import atomic_write, dumps_json

    p = argparse.ArgumentParser(prog="python -m mecanum_twin.studies.sweep.findings",
                                description="print (or --write) the findings of a finished sweep directory")
    p.add_argument("dir", metavar="DIR", help="a sweep's output directory (runs.csv, sweep.json)")
    p.add_argument("--write", action="store_true", help="write DIR/findings.md and sweep.json's findings entry")
    a = p.parse_args(argv)
    out = Path(a.dir)
    if not (out / "runs.csv").is_file():
        print(f"{p.prog}: {out}: no runs.csv (not a sweep directory)", file=sys.stderr)
        return 2
    f = from_dir(out)
    md = markdown(f)
    print(md, end="")
    if a.write:
        atomic_write(out / "findings.md", md)
        try:
            meta = json.loads((out / "sweep.json").read_text(encoding="utf-8"))
            meta["findings"] = f
            atomic_write(out / "sweep.json", dumps_json(meta))
        except (OSError, ValueError):
            pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
