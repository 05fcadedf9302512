"""How far the same code's figures move between two machines: two result tables compared cell by cell, and the
per-plant spread of the figures the claims' rules read (:data:`SPREAD`, from :data:`SPREAD_FILE`).

Two ``results.csv`` of ``mecanum-twin reproduce`` (or two ``runs.csv`` of one sweep, or two ``results.json``)
made by the same code on two machines: rows are matched by their text columns (label, scenario, method, plant;
run, point, draw for a sweep), every numeric column is compared except the timing ones. The spread file is
written by ``python -m benchmarks study cross_machine A/results.csv B/results.csv --spread`` (docs/outputs.md,
"The same numbers on another machine") and shipped with the package: the claims read it.
"""
from __future__ import annotations

import csv
import json
import math
from collections import defaultdict
from pathlib import Path

from mecanum_twin.data import DATA_DIR

SPREAD_FILE = DATA_DIR / "spread.json"
TIMING = {"wall_time_s", "realtime_factor"}
OUTCOME = ("complete", "status", "reason", "message")   # text compared cell by cell, not used to match rows
# the figures the claims' rules compare (Runs.compared); a vector figure's x, y, theta columns count together
SPREAD_FIGURES = ("pos_max_last_10s", "response_time_s", "settling_time_s", "chattering_last_10s_V", "c_hat_abs_max",
                  "c_hat_ptp_last_10s_rel", "velocity_estimation_rms_last_10s", "pose_estimation_max_last_10s",
                  "load_effect_m", "pos_max_after_load_m", "pos_max_same_window_no_load_m", "c_hat_load_change_rel")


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
    """``|a - b| / max(|a|, |b|)``; 0 for equal values (NaN equals NaN), inf where only one is finite."""
    if a == b or (math.isnan(a) and math.isnan(b)):
        return 0.0
    if math.isnan(a) or math.isnan(b) or math.isinf(a) or math.isinf(b):
        return math.inf
    return abs(a - b) / max(abs(a), abs(b))


def compare(a_path: Path, b_path: Path, by: str | None = None) -> dict:
    """Cell-by-cell comparison; returns {"cells", "differ", "columns": {col: (n_differ, max_rel, where)},
    "groups": {value of ``by``: [cells, differ]}, "group_max": {value: {col: (max_rel, where)}}, "keys",
    "missing" (rows of A not in B), "outcomes" (runs whose outcome text differs)}."""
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
    """Two ``results.json``: how many claims' verdicts are the same, and each one (or its figures) that moved."""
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


def round_up(v: float) -> float:
    """``v`` rounded up to one significant digit (0.0056 -> 0.006); 0 stays 0."""
    if v <= 0:
        return 0.0
    unit = 10.0 ** math.floor(math.log10(v))
    return float(f"{math.ceil(v / unit - 1e-9) * unit:.1g}")


def spreads(a_path: Path, b_path: Path) -> dict:
    """Per plant, the largest relative difference of each of :data:`SPREAD_FIGURES` (x, y, theta columns of a
    vector figure together), rounded up to one digit: what :data:`SPREAD_FILE` holds."""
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


def write_spread(path: Path, spread: dict, sources: list[str], command: str) -> None:
    """The spread file: the per-plant spreads, the two tables they were measured from and the command."""
    path.write_text(json.dumps({"command": command, "sources": sources, "spread": spread}, indent=1) + "\n")


def read_spread(path: Path = SPREAD_FILE) -> dict[str, dict[str, float]]:
    return json.loads(path.read_text())["spread"]
