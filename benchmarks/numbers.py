"""Every number the docs print, from the code at a given checkout, into one directory, and two such directories
compared cell by cell (timing columns left out): "every number unchanged" is an empty comparison.

    python -m benchmarks numbers OUT_DIR [CHECKOUT]        # CHECKOUT: the tree whose package runs (default: this)
    python -m benchmarks numbers OLD_DIR NEW_DIR --compare

Written: reproduce's results.csv, the shipped sweeps' runs.csv and summary.csv, and the README's ideal-model
table (the checkout's own harness, or its ``benchmarks/ideal_table.py`` where it predates the harness); each
command's output beside it (``*.log``), a failing one named in ``status``. Compared: every ``*.csv`` under
both trees and the tables' rows of every ``*.md`` (a dated header line left out); exit 1 if any differs.
"""
from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

from benchmarks.report import ROOT

TIMING = {"wall_time_s", "realtime_factor", "engine_time_s", "cpu_time_s", "wall_s"}
SWEEPS = ("payload_mass", "mass_mc", "eps_noise", "paper_conditions", "paper_conditions_twin")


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


def compare_trees(old: Path, new: Path) -> list[str]:
    diffs = []
    for a in sorted(old.rglob("*.csv")):
        b = new / a.relative_to(old)
        diffs += compare_csv(a, b) if b.exists() else [f"{b}: missing"]
    for a in sorted(old.glob("*.md")):
        b = new / a.name
        diffs += compare_table(a, b) if b.exists() else [f"{b}: missing"]
    return diffs


def _step(out: Path, name: str, argv: list[str], cwd: Path, env: dict, rep) -> None:
    rep.line(f"{name}: {' '.join(argv[1:])}")
    with (out / f"{name}.log").open("w") as log:
        rc = subprocess.run(argv, cwd=cwd, env=env, stdout=log, stderr=subprocess.STDOUT).returncode
    if rc != 0:
        with (out / "status").open("a") as st:
            st.write(f"{name} exit {rc}\n")
        rep.line(f"  exit {rc} (see {out / (name + '.log')})")


def write_numbers(rep, out: Path, src: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "PYTHONPATH": str(src), "MPLBACKEND": "Agg"}
    cli = [sys.executable, "-m", "mecanum_twin.cli.main"]
    _step(out, "reproduce", cli + ["reproduce", "--out", str(out / "reproduce"), "--jobs", "2"], out, env, rep)
    for s in SWEEPS:
        _step(out, f"sweep-{s}", cli + ["sweep", s, "--out", str(out / f"sweep-{s}"), "--quiet"], out, env, rep)
    if (src / "benchmarks" / "__main__.py").exists():
        table = [sys.executable, "-m", "benchmarks", "study", "ideal_table", "--json", str(out / "ideal_table.json")]
        where = src
    else:                                            # a checkout from before the harness
        table, where = [sys.executable, str(src / "benchmarks" / "ideal_table.py")], out
    _step(out, "ideal_table", table, where, env, rep)
    (out / "ideal_table.md").write_text((out / "ideal_table.log").read_text())
    with (out / "status").open("a") as st:
        st.write("done\n")


def run(rep, paths: list = (), compare: bool = False) -> int:
    if compare:
        if len(paths) != 2:
            raise SystemExit("numbers --compare OLD_DIR NEW_DIR")
        diffs = compare_trees(Path(paths[0]), Path(paths[1]))
        for d in diffs[:200]:
            rep.line(d)
        rep.line(f"{len(diffs)} difference(s)" if diffs else "every number unchanged")
        rep.data["differences"] = len(diffs)
        return 1 if diffs else 0
    if len(paths) not in (1, 2):
        raise SystemExit("numbers OUT_DIR [CHECKOUT]")
    write_numbers(rep, Path(paths[0]).resolve(), Path(paths[1]).resolve() if len(paths) == 2 else ROOT)
    return 0
