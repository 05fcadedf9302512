"""Compare two output trees of ``benchmarks/numbers.sh`` cell by cell, timing columns left out.

    python benchmarks/same_numbers.py OLD_DIR NEW_DIR

Prints each file that differs (row, column, both values) and exits 1 if any does: "every number unchanged"
is an empty report and exit 0. Compared: every ``*.csv`` under both trees (reproduce's results.csv, the
sweeps' runs.csv and summary.csv) and the ideal-model table (markdown, its dated header line left out).
"""
from __future__ import annotations

import csv
import sys
from pathlib import Path

TIMING = {"wall_time_s", "realtime_factor", "engine_time_s", "cpu_time_s", "wall_s"}


def _rows(path: Path):
    with path.open(newline="") as f:
        return list(csv.reader(f))


def compare_csv(a: Path, b: Path) -> list[str]:
    ra, rb = _rows(a), _rows(b)
    if not ra or not rb or ra[0] != rb[0]:
        return [f"{b}: header differs"]
    head = ra[0]
    out = [f"{b}: {len(ra) - 1} rows, was {len(rb) - 1}"] if len(ra) != len(rb) else []
    for i, (x, y) in enumerate(zip(ra[1:], rb[1:]), 1):
        for col, u, v in zip(head, x, y):
            if col not in TIMING and u != v:
                out.append(f"{b}: row {i} {col}: {u} -> {v}")
    return out


def compare_table(a: Path, b: Path) -> list[str]:
    def body(p):
        return [ln for ln in p.read_text().splitlines() if ln.startswith("|")]
    return [] if body(a) == body(b) else [f"{b}: table rows differ"]


def main(argv=None) -> int:
    old, new = (Path(p) for p in (argv or sys.argv[1:]))
    diffs = []
    for a in sorted(old.rglob("*.csv")):
        b = new / a.relative_to(old)
        diffs += compare_csv(a, b) if b.exists() else [f"{b}: missing"]
    for a in sorted(old.glob("*.md")):
        b = new / a.name
        diffs += compare_table(a, b) if b.exists() else [f"{b}: missing"]
    for d in diffs[:200]:
        print(d)
    print(f"{len(diffs)} difference(s)" if diffs else "every number unchanged")
    return 1 if diffs else 0


if __name__ == "__main__":
    sys.exit(main())
