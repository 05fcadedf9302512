"""``python -m benchmarks docs``: docs/performance.md and the generated blocks of README.md and docs/results.md,
from one run.

Each section below is run as its own process (``python -m benchmarks ... --json FILE``: a pinned core or a
changed environment stays in it), with ``--quick`` where the docs run is quick; docs/performance.md gets the
machine record, then per section the command, what it ran, its figures beside their targets and its tables.
The README gets, between ``<!-- performance:speed -->`` and ``<!-- /performance:speed -->``, the headline speed
figures (:data:`HEADLINES`), and between ``<!-- performance:results -->`` and ``<!-- /performance:results -->``
the ideal-model results table; neither block carries the date, the machine or a load figure (those are in
docs/performance.md); docs/results.md gets the control-period and sign-form table between
``<!-- performance:results-period -->`` and ``<!-- /performance:results-period -->``. A file without a block's
markers is left alone for that block, and the run says so.
"""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from benchmarks.report import OUT, ROOT, Figure, Table, replace_marked

# The start-up figures' baseline: the last commit before the package was redrawn into its floors (docs/extending.md)
BEFORE = "620a0f4"
# (command, title, options of the docs run): each a section of docs/performance.md, in this order
SECTIONS = (
    ("startup", "Start-up: whole processes, beside the commit before the redraw", ["--before", BEFORE]),
    ("speed loop", "The closed loop on the ideal plant: one run, a batch, the twin", ["--twin"]),
    ("speed batch", "Many runs at once: processes, and the twin's batch on threads", []),
    ("speed twin", "The twin: one run against the bare engine", []),
    ("speed replay", "Replay on the twin", []),
    ("speed ideal", "The ideal model per method", []),
    ("speed identify", "Identification", []),
    ("speed sweep", "Sweeps", []),
    ("speed tune", "Gain tuning", []),
    ("speed drive", "A speed-driven robot beside voltage-driven ones", []),
    ("study ideal_table", "Results on the ideal model", []),
)
# the README's speed block: (section, figure key, what the README calls it)
HEADLINES = (
    ("startup", "help", "`mecanum-twin --help`"),
    ("startup", "run", "warm `mecanum-twin run circle`, the whole process"),
    ("startup", "compare", "warm `mecanum-twin compare circle`, the whole process"),
    ("startup", "cold run", "cold `mecanum-twin run circle` (empty caches, as after install)"),
    ("startup", "cold compare", "cold `mecanum-twin compare circle` (empty caches)"),
    ("speed loop", "one run compiled", "ideal model, one run: per control step"),
    ("speed loop", "batch compiled", "ideal model, a batch: per run-step"),
    ("speed loop", "twin compiled", "twin, one run: closed loop / the bare engine"),
    ("speed twin", "closed loop rt", "twin, 40 s circle: real-time factor"),
    ("speed replay", "ratio", "replay on the twin / the bare engine"),
)
RESULTS = ("study ideal_table", "results")
PERIODS = ("study ideal_table", "periods")
MARKERS = {which: (f"<!-- performance:{which} -->", f"<!-- /performance:{which} -->")
           for which in ("speed", "results", "results-period")}
QUICK = {"quick": True}


def _measure(rep, command: str, extra: list[str], quick: bool, cold: bool, where: Path) -> dict | None:
    argv = command.split() + extra + (["--quick"] if quick else []) + (["--cold"] if cold and command == "startup"
                                                                      else [])
    out = where / f"{command.replace(' ', '-')}.json"
    rep.line(f"\n=== python -m benchmarks {' '.join(argv)}")
    rc = subprocess.run([sys.executable, "-m", "benchmarks", *argv, "--json", str(out)], cwd=ROOT).returncode
    if rc != 0 or not out.exists():
        rep.line(f"  exit {rc}: section left out")
        return None
    return {**json.loads(out.read_text()), "command": f"python -m benchmarks {' '.join(argv)}"}   # as typed


def _figures(rec: dict) -> dict[str, Figure]:
    return {k: Figure(**{f: v for f, v in d.items() if f != "met"}) for k, d in rec["figures"].items()}


def _tables(rec: dict) -> dict[str, Table]:
    return {k: Table(**d) for k, d in rec["tables"].items()}


def _figure_rows(figs) -> list[str]:
    rows = [f"| {f.label} | {f.text()}{' (' + f.note + ')' if f.note else ''} | {f.target_text()} |" for f in figs]
    return ["| figure | measured | target |", "|---|---|---|", *rows] if rows else []


def performance_md(runs: dict[str, dict], command: str, quick: bool) -> str:
    rec = next(iter(runs.values()))["machine"]
    lines = ["# Performance", "",
             f"Every figure here was measured by `{command}` (each section's own command is above its table; run "
             "it alone to measure that section again), on the machine below. Figures are the best of their "
             "repeats; a target is the one the project set for the figure.", ""]
    if quick:
        lines += ["This was a quick run: smaller batches, shorter runs and one repeat, as each section's setting line "
                  "says, so its figures are not the targets' own; `python -m benchmarks docs` measures those.", ""]
    lines += ["## Machine", "", "| field | value |", "|---|---|"]
    lines += [f"| {k} | {v} |" for k, v in rec.items()] + [""]
    for command_, title, _ in SECTIONS:
        r = runs.get(command_)
        if r is None:
            continue
        lines += [f"## {title}", "", f"`{r['command']}`", ""]
        if r["settings"]:
            lines += [r["settings"], ""]
        rows = _figure_rows(_figures(r).values())
        lines += rows + ([""] if rows else [])
        for t in _tables(r).values():
            if t.title:
                lines += [t.title.strip(), ""]
            lines += t.markdown() + [""]
    return "\n".join(lines)


def speed_block(runs: dict[str, dict], command: str) -> list[str]:
    figs = [(name, _figures(runs[s])[k]) for s, k, name in HEADLINES if s in runs and k in runs[s]["figures"]]
    rows = [f"| {name} | {f.text()} | {f.target_text().split(':')[0]} |" for name, f in figs]
    return (["| figure | measured | target |", "|---|---|---|", *rows, "",
             f"Measured by `{command}`; the machine, each figure's own command and the rest of the figures are in "
             "[docs/performance.md](docs/performance.md)."])


def results_block(runs: dict[str, dict], which=RESULTS) -> list[str] | None:
    """The ideal-model table ``which`` (section, table) as the block's lines, or None if it was not measured."""
    r = runs.get(which[0])
    if r is None or which[1] not in r["tables"]:
        return None
    t = _tables(r)[which[1]]
    return [t.title.strip(), "", *t.markdown(), "",
            f"Made by `python -m benchmarks {which[0]}` (the figures do not depend on the machine's speed)."]


def replace_block(text: str, which: str, body: list[str]) -> str | None:
    """``text`` with the lines between the block's markers replaced by ``body``; None without the markers."""
    return replace_marked(text, *MARKERS[which], body)


def run(rep, quick: bool = False, cold: bool = False, only: list = (), readme: str = str(ROOT / "README.md"),
        out: str = str(ROOT / "docs" / "performance.md"), results: str = str(ROOT / "docs" / "results.md")) -> int:
    chosen = [s for s in SECTIONS if not only or s[0].split()[-1] in only]
    where = OUT / "docs"
    where.mkdir(parents=True, exist_ok=True)
    runs = {}
    for command, _, extra in chosen:
        got = _measure(rep, command, extra, quick, cold, where)
        if got is not None:
            runs[command] = got
    if not runs:
        rep.line("no section measured: nothing written")
        return 1
    Path(out).write_text(performance_md(runs, rep.command, quick) + "\n")
    rep.line(f"\nwrote {out} ({len(runs)} of {len(SECTIONS)} sections)")
    blocks = {readme: {"speed": speed_block(runs, rep.command), "results": results_block(runs)},
              results: {"results-period": results_block(runs, PERIODS)}}
    for name, bodies in blocks.items():
        _regenerate(rep, Path(name), bodies)
    return 0


def _regenerate(rep, path: Path, bodies: dict) -> None:
    """``path``'s blocks replaced by ``bodies`` (which -> lines, None: not measured), written once if changed."""
    text = path.read_text() if path.exists() else ""
    for which, body in bodies.items():
        if body is None:
            rep.line(f"{path.name}: the {which} block not regenerated (its section was not measured)")
            continue
        new = replace_block(text, which, body)
        if new is None:
            rep.line(f"{path.name}: markers {' ... '.join(MARKERS[which])} not found: {path} left alone for this block")
            continue
        text = new
        rep.line(f"{path.name}: the {which} block regenerated")
    if path.exists() and text != path.read_text():
        path.write_text(text)
