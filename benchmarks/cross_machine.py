"""The same numbers on another machine: compare two result tables cell by cell, and probe numpy's math.

    python benchmarks/cross_machine.py A.csv B.csv [--by plant] [--top 12]
    python benchmarks/cross_machine.py A/results.json B/results.json      # the claims' verdicts as well
    python benchmarks/cross_machine.py A.csv B.csv --spread      # the per-plant spreads claims.SPREAD holds
    python benchmarks/cross_machine.py --probe
    python benchmarks/cross_machine.py --nudge power circle_load rstsm-hosmo ideal     # or cbrt, arctan2

Compare: two ``results.csv`` of ``mecanum-twin reproduce`` (or two ``runs.csv`` of one sweep, or the two
``results.json``) made by the same code on two machines. Rows are matched by their text columns (label,
scenario, method, plant; run, point, draw for a sweep), every numeric column is compared except the timing
ones (``wall_time_s``, ``realtime_factor``). Printed: how many cells differ in any bit, and per metric column
the number of differing cells, the largest relative difference ``|a - b| / max(|a|, |b|)`` and the row where
it is. With ``--by plant`` the same per value of that column. Given two ``results.json``, the claims' verdicts
(and their measured figures) are compared too.

Probe: evaluates the float64 functions the simulation loop and its setup call (sin, cos, exp, cbrt, power with
a non-integer exponent) with numpy on a fixed set of inputs like the loop's and with Python's ``math`` module
(the C library), and counts the results that differ in any bit. numpy 2.x uses the C library for all of them on
a CPU without AVX-512, and Intel's SVML (exp, cbrt, power) on one with it (``X86_V4`` in
``numpy.show_runtime()``): the probe's line for each says which this machine does.
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from collections import defaultdict
from pathlib import Path

TIMING = {"wall_time_s", "realtime_factor"}
OUTCOME = ("complete", "status", "reason", "message")   # text compared cell by cell, not used to match rows


def _num(s: str):
    try:
        return float(s)
    except ValueError:
        return None


def read_table(path: Path) -> tuple[list[str], list[dict]]:
    """Columns and rows of a CSV, or of a ``results.json``'s rows flattened as ``results.csv`` writes them."""
    if path.suffix == ".json":
        rows = []
        for r in json.loads(path.read_text())["rows"]:
            flat = {}
            for k, v in r.items():
                if isinstance(v, list) and len(v) == 3:
                    flat.update({f"{k}_{a}": v[i] for i, a in enumerate("x y theta".split())})
                elif not isinstance(v, (list, dict)):
                    flat[k] = "" if v is None else str(v).lower() if isinstance(v, bool) else repr(v) \
                        if isinstance(v, float) else str(v)
            rows.append(flat)
        return list(rows[0]), rows
    with path.open(newline="") as f:
        rd = csv.DictReader(f)
        return list(rd.fieldnames or []), list(rd)


def split_columns(cols: list[str], rows: list[dict]) -> tuple[list[str], list[str]]:
    """Key columns (text in some row, or an integer-valued run index) and metric columns (numeric, not timing)."""
    keys, metrics = [], []
    for c in cols:
        vals = [r.get(c, "") for r in rows]
        if c in TIMING or c in OUTCOME:
            continue
        if c in ("run", "point", "draw", "seed") or any(v not in ("", None) and _num(v) is None
                                                         and v.lower() not in ("nan", "inf", "-inf") for v in vals):
            keys.append(c)
        else:
            metrics.append(c)
    return keys, metrics


def rel(a: float, b: float) -> float:
    if a == b or (math.isnan(a) and math.isnan(b)):
        return 0.0
    if math.isnan(a) or math.isnan(b) or math.isinf(a) or math.isinf(b):
        return math.inf
    return abs(a - b) / max(abs(a), abs(b))


def compare(a_path: Path, b_path: Path, by: str | None = None) -> dict:
    """Cell-by-cell comparison; returns {"cells", "differ", "columns": {col: (n_differ, max_rel, where)},
    "groups": {value: (cells, differ)}, "keys"}."""
    ca, ra = read_table(a_path)
    cb, rb = read_table(b_path)
    keys, metrics = split_columns(ca, ra)
    metrics = [m for m in metrics if m in cb]
    kb = {tuple(r.get(k, "") for k in keys): r for r in rb}
    out = {"cells": 0, "differ": 0, "columns": {}, "groups": defaultdict(lambda: [0, 0]), "keys": keys,
           "missing": 0, "group_max": defaultdict(dict), "outcomes": []}
    for r in ra:
        key = tuple(r.get(k, "") for k in keys)
        other = kb.get(key)
        if other is None:
            out["missing"] += 1
            continue
        where = "/".join(v for v in (r.get(k, "") for k in keys) if v)
        g = r.get(by, "") if by else ""
        for c in OUTCOME:
            if c in r and r[c] != other.get(c, r[c]):
                out["outcomes"].append(f"{where}: {c} {r[c]!r} -> {other[c]!r}")
        for m in metrics:
            x, y = _num(r.get(m, "")), _num(other.get(m, ""))
            if x is None and y is None:
                continue
            out["cells"] += 1
            out["groups"][g][0] += 1
            d = math.inf if x is None or y is None else rel(x, y)
            same = (x is not None and y is not None and (x == y or (math.isnan(x) and math.isnan(y))))
            n, best, at = out["columns"].get(m, (0, 0.0, ""))
            if not same:
                out["differ"] += 1
                out["groups"][g][1] += 1
                n += 1
                if d > best:
                    best, at = d, where
                gm = out["group_max"][g].get(m, (0.0, ""))
                if d > gm[0]:
                    out["group_max"][g][m] = (d, where)
            out["columns"][m] = (n, best, at)
    return out


def compare_claims(a_path: Path, b_path: Path) -> list[str]:
    a, b = json.loads(a_path.read_text())["claims"], json.loads(b_path.read_text())["claims"]
    lines, same = [], 0
    for plant in a:
        for cid, ca in a[plant].items():
            cb = b.get(plant, {}).get(cid, {})
            if ca.get("verdict") == cb.get("verdict"):
                same += 1
            else:
                lines.append(f"  {cid} {plant}: {ca.get('verdict')} -> {cb.get('verdict')}")
            if ca.get("measured") != cb.get("measured"):
                lines.append(f"  {cid} {plant} measured: {ca.get('measured')} -> {cb.get('measured')}")
    return [f"verdicts: {same} of {sum(len(v) for v in a.values())} the same"] + lines


SPREAD_FIGURES = ("pos_max_last_10s", "response_time_s", "settling_time_s", "chattering_last_10s_V", "c_hat_abs_max",
                  "c_hat_ptp_last_10s_rel", "velocity_estimation_rms_last_10s", "pose_estimation_max_last_10s",
                  "load_effect_m", "pos_max_after_load_m", "pos_max_same_window_no_load_m", "c_hat_load_change_rel")


def round_up(v: float) -> float:
    """``v`` rounded up to one significant digit (0.0056 -> 0.006); 0 stays 0."""
    if v <= 0:
        return 0.0
    unit = 10.0 ** math.floor(math.log10(v))
    return float(f"{math.ceil(v / unit - 1e-9) * unit:.1g}")


def spreads(a_path: Path, b_path: Path) -> dict:
    """Per plant, the largest relative difference of each figure the claims' rules read (x, y, theta columns
    of a vector figure together), rounded up to one digit: what ``claims.SPREAD`` holds."""
    r = compare(a_path, b_path, "plant")
    out = {}
    for plant, gm in sorted(r["group_max"].items()):
        row = {}
        for f in SPREAD_FIGURES:
            v = max((d for m, (d, _) in gm.items() if m == f or m.startswith(f + "_") and m[len(f) + 1:]
                     in ("x", "y", "theta")), default=0.0)
            row[f] = round_up(v)
        out[plant] = row
    return out


def report(a_path: Path, b_path: Path, by: str | None, top: int) -> str:
    r = compare(a_path, b_path, by)
    lines = [f"{a_path} vs {b_path}: rows matched by {', '.join(r['keys'])}"
             + (f" ({r['missing']} rows of A not in B)" if r["missing"] else ""),
             f"{r['differ']} of {r['cells']} cells differ (timing columns excluded)",
             f"runs whose outcome differs: {len(r['outcomes'])}"] + [f"  {o}" for o in r["outcomes"]]
    if by:
        for g, (n, d) in sorted(r["groups"].items()):
            lines.append(f"  {by} = {g}: {d} of {n} cells differ")
    cols = sorted(((m, *v) for m, v in r["columns"].items() if v[0]), key=lambda t: -t[2])
    lines.append(f"{'column':<42} {'differ':>6} {'max rel diff':>12}  where")
    for m, n, best, at in cols[:top] if top else cols:
        lines.append(f"{m:<42} {n:>6} {best:>12.3g}  {at}")
    if by:
        for g, gm in sorted(r["group_max"].items()):
            lines.append(f"largest per column, {by} = {g}:")
            for m, (d, at) in sorted(gm.items(), key=lambda t: -t[1][0])[:top or None]:
                lines.append(f"  {m:<40} {d:>12.3g}  {at}")
    if a_path.suffix == ".json" and b_path.suffix == ".json":
        lines += compare_claims(a_path, b_path)
    return "\n".join(lines)


def probe_inputs():
    """Inputs like the loop's: headings and reference phases (sin, cos), errors of 1e-7..1e-1 m (cbrt, power
    with the RSTSM's exponent 0.6), -lam h of the ETD and HOSMO coefficients (exp), HOSMO gain powers."""
    import numpy as np
    rng = np.random.default_rng(16)
    return {
        "sin": (rng.uniform(-7.0, 7.0, 20000),),
        "cos": (rng.uniform(-7.0, 7.0, 20000),),
        "exp": (-rng.uniform(1e-4, 5.0, 20000),),
        "cbrt": (np.copysign(10.0 ** rng.uniform(-9, -1, 20000), rng.uniform(-1, 1, 20000)),),
        "power": (10.0 ** rng.uniform(-9, 0, 20000), np.full(20000, 0.6)),
    }


def probe() -> str:
    import numpy as np
    from numpy._core._multiarray_umath import __cpu_features__ as feats
    libm = {"sin": math.sin, "cos": math.cos, "exp": math.exp, "cbrt": math.cbrt, "power": math.pow}
    lines = [f"numpy {np.__version__}; AVX512_SKX: {bool(feats.get('AVX512_SKX'))}, "
             f"AVX2: {bool(feats.get('AVX2'))}, FMA3: {bool(feats.get('FMA3'))}"]
    for name, args in probe_inputs().items():
        got = getattr(np, name)(*args)
        ref = np.array([libm[name](*xs) for xs in zip(*args)])
        n = int(np.count_nonzero(got.view(np.int64) != ref.view(np.int64)))
        ulp = np.abs(got.view(np.int64) - ref.view(np.int64)).max()
        lines.append(f"np.{name:<6} vs math.{libm[name].__name__:<5}: {n:>5} of {len(ref)} differ in some bit "
                     f"(max {ulp} ulp)")
    return "\n".join(lines)


def _nudged(x, y):
    import numpy as np
    x, y = np.asarray(x, float), np.array(y, float)
    pick = (np.broadcast_to(x, y.shape).view(np.uint64) * np.uint64(0x9E3779B97F4A7C15) >> np.uint64(58)) == 0
    y[pick] = np.nextafter(y[pick], np.inf)
    return y


def nudge(func: str, scenario: str, method: str, plant: str) -> str:
    import numpy as np

    import mecanum_twin.blocks.controllers as controllers
    from mecanum_twin import load_scenario, simulate_batch

    def run():
        m = simulate_batch([load_scenario(scenario, {"method": method, "plant": plant})])[0].metrics
        return {"pos_max_last_10s": max(m["max_error_last_10s"][:2]),
                "max_error_last_10s_theta": m["max_error_last_10s"][2],
                "rms_position_error_last_10s": m["rms_position_error_last_10s"]}
    base = run()
    if func == "power":      # the RSTSM's [x]^beta, eq. (20): a ** with an array exponent, not a numpy attribute
        orig, where, name = controllers.power_sign, controllers, "power_sign"
        new = lambda x, p: _nudged(x, orig(x, p))   # noqa: E731
    else:
        orig, where, name = getattr(np, func), np, func
        new = (lambda x: _nudged(x, orig(x))) if func == "cbrt" else (lambda y, x: _nudged(y, orig(y, x)))  # noqa: E731
    setattr(where, name, new)
    try:
        moved = run()
    finally:
        setattr(where, name, orig)
    lines = [f"{scenario} {method} {plant}, {func} nudged by one ulp on one result in 64:"]
    for k in base:
        lines.append(f"  {k:<30} {base[k]!r:>24} -> {moved[k]!r:<24} ({rel(base[k], moved[k]):.2g})")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("a", nargs="?", type=Path)
    ap.add_argument("b", nargs="?", type=Path)
    ap.add_argument("--by", help="also count per value of this column (e.g. plant)")
    ap.add_argument("--top", type=int, default=0, help="columns shown (0: all that differ)")
    ap.add_argument("--probe", action="store_true", help="numpy against the C library on fixed inputs")
    ap.add_argument("--spread", action="store_true", help="print the per-plant spreads of the claims' figures")
    ap.add_argument("--nudge", nargs=4, metavar=("FUNC", "SCENARIO", "METHOD", "PLANT"),
                    help="one run with FUNC (power, cbrt or arctan2) rounding some results the other way")
    args = ap.parse_args(argv)
    if args.probe:
        print(probe())
        return 0
    if args.nudge:
        if args.nudge[0] not in ("power", "cbrt", "arctan2"):
            ap.error("--nudge: FUNC is one of power, cbrt, arctan2")
        print(nudge(*args.nudge))
        return 0
    if not (args.a and args.b):
        ap.error("two tables to compare, or --probe")
    if args.spread:
        for plant, row in spreads(args.a, args.b).items():
            print(f'    "{plant}": {{' + ", ".join(f'"{k}": {v:g}' for k, v in row.items()) + "},")
        return 0
    print(report(args.a, args.b, args.by, args.top))
    return 0


if __name__ == "__main__":
    sys.exit(main())
