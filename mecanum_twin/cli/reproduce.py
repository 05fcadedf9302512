"""``mecanum-twin reproduce``: the paper's Section 5 experiment matrix on both plants, its claims, a report.

    mecanum-twin reproduce [--out DIR] [--plants ideal,mujoco] [--jobs N] [--quiet] [--duration S] [--set K=V]

Runs the four methods on circle, eight, anti-C (all with disturbance 26) and circle + 50 kg at 20 s, on each
plant, in parallel processes (:func:`mecanum_twin.sim.runner.run_cases`), plus a few diagnostic variants
that *measure* why the twin and the ideal model differ (the paper's C term removed, a 24 V supply, 24 rollers
per wheel, a 0.25 ms physics step). Writes ``results.csv``, ``results.json``, ``report.md`` (tables, the claims table with
verdicts from :mod:`mecanum_twin.studies.reproduction.claims`, the ideal-versus-twin section) and PNG figures
(:mod:`mecanum_twin.studies.reproduction.figures`, matplotlib, an optional extra).

This module is the command: options, the files (the runs go through :mod:`mecanum_twin.sim.runner`). What runs is :mod:`mecanum_twin.studies.reproduction.cases`
(the cases and the worker :func:`~mecanum_twin.studies.reproduction.cases.run_one`); the data, :mod:`.rows`; what is
written, :mod:`mecanum_twin.studies.reproduction.report`.
"""
from __future__ import annotations

import argparse
import datetime
import math
import os
import resource
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from mecanum_twin.sim import outputs
from mecanum_twin.io.errors import (EXIT_INCOMPLETE, EXIT_OK, PROG, count_arg, make_out_dir, parse_list,
    seconds_arg)
from mecanum_twin.io.errors import report_error as _error
from mecanum_twin.sim.runner import run_cases
from mecanum_twin.plants import PLANTS, require_plant
from mecanum_twin.io.progress import ProgressBar
from mecanum_twin.studies.reproduction.cases import (LOAD_PAIR, MATRIX_METHODS, PATHS, SCENARIO_DIR, add_load_effects,
    build_cases, cost_order, duration_overrides, load_study_case, case_row)
from mecanum_twin.studies.reproduction.report import Report
from mecanum_twin.io.machine import machine, versions
from mecanum_twin.studies.reproduction.rows import Meta, results_csv, results_record


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "reproduce",
        description="Run the four methods on circle, eight, anti-C (disturbance 26) and circle + 50 kg at 20 s, on "
                    "each plant, in parallel; write DIR/results.{csv,json}, DIR/report.md (claims with verdicts "
                    "computed from the numbers, ideal model versus twin) and PNG figures (needs matplotlib: "
                    "pip install 'mecanum-twin[report]'). Exit 1 if a run diverged (files still written).")
    p.add_argument("--out", metavar="DIR", default="reproduction", help="output directory (default: reproduction)")
    p.add_argument("--plants", default=",".join(PLANTS), help=f"comma-separated (default: {','.join(PLANTS)})")
    p.add_argument("--methods", default=",".join(MATRIX_METHODS),
                   help="comma-separated subset of the methods (default: all four; claims about a missing one "
                        "are 'not measurable')")
    p.add_argument("--paths", default=",".join(PATHS), help=f"comma-separated subset of {','.join(PATHS)}")
    p.add_argument("--jobs", type=count_arg, default=None, metavar="N", help="worker processes (default: the core count)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key in every run (as for `run`; e.g. duration=5 for a quick look: "
                        "the report then says the setting is not the paper's)")
    p.add_argument("--duration", type=seconds_arg, metavar="SECONDS",
                   help="shorten every run (the load step moves to the same fraction of the run); for a quick "
                        "look or a test: the report then says the setting is not the paper's")
    p.add_argument("--no-diagnostics", action="store_true",
                   help="skip the diagnostic variants (no C term, 24 V supply, 24 rollers, 0.25 ms step)")
    p.add_argument("--no-figures", action="store_true", help="write no PNGs (matplotlib not needed)")
    p.add_argument("--markdown", metavar="FILE",
                   help="also write the report to FILE, with the figure links relative to FILE")
    p.add_argument("--conditions", metavar="SWEEP_DIR", action="append", default=[],
                   help="a finished sweep (e.g. of sweeps/paper_conditions): add to the report where each claim "
                        "holds over it, with one heat map per claim (repeatable)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)
    return p


def _parse_list(option: str, text: str, allowed) -> list[str]:
    chosen = parse_list(option, text, allowed)     # raises errors.UsageError, a ValueError
    return [a for a in allowed if a in chosen]      # the matrix's order, whatever the user's


def _command(args) -> str:
    parts = [PROG, "reproduce", "--out", str(args.out)]
    if args.plants != ",".join(PLANTS):
        parts += ["--plants", args.plants]
    if args.methods != ",".join(MATRIX_METHODS):
        parts += ["--methods", args.methods]
    if args.paths != ",".join(PATHS):
        parts += ["--paths", args.paths]
    if args.duration is not None:
        parts += ["--duration", f"{args.duration:g}"]
    for o in args.overrides:
        parts += ["--set", repr(o) if " " in o else o]
    for flag in ("no_diagnostics", "no_figures"):
        if getattr(args, flag):
            parts.append("--" + flag.replace("_", "-"))
    if args.markdown:
        parts += ["--markdown", args.markdown]
    return " ".join(parts)


def _load_note(load0: float, wall_s: float, cpu_s: float, jobs: int) -> str:
    """Was the machine shared? Measured, not guessed: with ``jobs`` busy processes and nothing else running, the
    wall time is about CPU time / jobs (a little more: the last runs do not fill every core)."""
    ratio = wall_s / (cpu_s / jobs) if cpu_s > 0 else math.nan
    shared = ("Other work shared the cores: the wall time is {r:.2f}x the command's CPU time per process, so the "
              "figures are pessimistic." if ratio > 1.2 else
              "The cores were not noticeably shared: the wall time is {r:.2f}x the command's CPU time per process.")
    return shared.format(r=ratio) + f" (1-min load average just before the command: {load0:.2f}.)"


class _Refused(Exception):
    """A bad input found before anything runs; ``str()`` is its one-line message (exit 2)."""


@dataclass
class _Study:
    """What the steps of ``reproduce`` pass on: the checked selection, then the runs and their times
    (``perf_counter``: runs started, runs done, figures done), then what the report shows."""
    args: argparse.Namespace
    plants: list[str]
    methods: list[str]
    paths: list[str]
    regions: list                     # claim regions of the --conditions sweeps
    path_over: dict[str, tuple]       # path -> its --duration overrides
    out: Path | None = None
    jobs: int = 1
    rows: list = field(default_factory=list)
    n_matrix: int = 0
    n_total: int = 0
    load0: float = 0.0                # 1-min load average before the runs
    cpu0: float = 0.0                 # CPU seconds (this process and its children) before the runs
    t0: float = 0.0
    t2: float = 0.0
    t3: float = 0.0
    outcomes: dict = field(default_factory=dict)
    figures: list[Path] = field(default_factory=list)
    conditions: list = field(default_factory=list)


def run(args) -> int:
    try:
        s = _check_inputs(args)
        s.out = _out_dir(args.out)
    except _Refused as exc:
        return _error(str(exc))
    _run_all(s)
    _evaluate(s)
    meta = _meta(s)
    bad_out = _write_files(s, meta)
    if bad_out is not None:
        return _error(bad_out)
    _print_summary(s.outcomes, s.plants, meta, s.out, s.figures, args.markdown)
    bad = [f"{r.label} {r.method} {r.plant}" for r in s.rows if not r.complete]
    if bad:
        print(f"{PROG}: runs that diverged: {'; '.join(bad)} (in the files with \"complete\": false)", file=sys.stderr)
        return EXIT_INCOMPLETE
    return EXIT_OK


def _check_inputs(args) -> _Study:
    """The options and every input file, checked before any run (a bad one raises :class:`_Refused`)."""
    try:
        plants = _parse_list("--plants", args.plants, PLANTS)
        methods = _parse_list("--methods", args.methods, MATRIX_METHODS)
        paths = _parse_list("--paths", args.paths, PATHS)
    except ValueError as exc:
        raise _Refused(str(exc)) from None
    if not args.no_figures:
        from mecanum_twin.studies.reproduction.figures import MissingMatplotlib, require_matplotlib
        try:
            require_matplotlib()
        except MissingMatplotlib as exc:
            raise _Refused(f"reproduce: {exc}") from None
    if "mujoco" in plants:
        try:
            require_plant("mujoco", "--plants mujoco")
        except ValueError as exc:
            raise _Refused(f"{exc}; use --plants ideal") from None
    return _Study(args, plants, methods, paths, _regions(args.conditions), _path_overrides(args, paths))


def _regions(conditions: list[str]) -> list:
    """The claim regions of the ``--conditions`` sweeps, read now: a bad directory fails before any run."""
    from mecanum_twin.studies.sweep.claims import claim_regions
    regions = []
    for d in conditions:
        try:
            regions.append(claim_regions(d))
        except (OSError, ValueError, KeyError) as exc:
            raise _Refused(f"--conditions {d}: not a finished sweep directory ({exc})") from None
    return regions


def _path_overrides(args, paths: list[str]) -> dict[str, tuple]:
    """Each path's ``--duration`` overrides, its scenario loaded with them and ``--set``: a bad ``--set`` fails
    now, not in a worker."""
    from mecanum_twin.sim.scenario import ScenarioError, load_scenario

    path_over = {}
    for p in paths:
        f = SCENARIO_DIR / f"{p}.toml"
        if not f.is_file():
            raise _Refused(f"{f}: scenario file not found (reproduce reads the repository's scenarios/)")
        try:
            path_over[p] = duration_overrides(p, args.duration) if args.duration is not None else ()
            load_scenario(f, [*path_over[p], *args.overrides])
        except ScenarioError as exc:
            raise _Refused(str(exc)) from None
    return path_over


def _out_dir(out) -> Path:
    try:
        return make_out_dir(out)
    except ValueError as exc:
        raise _Refused(str(exc)) from None


def _cpu_s() -> float:
    """CPU seconds of this process and its children (joined pool workers are children)."""
    return sum(u.ru_utime + u.ru_stime for u in (resource.getrusage(resource.RUSAGE_SELF),
                                                  resource.getrusage(resource.RUSAGE_CHILDREN)))


def _run_all(s: _Study) -> None:
    """The matrix and the diagnostic variants together (a variant that differs only per run, the supply, joins
    a batch), with the load effects added to the rows."""
    args = s.args
    s.jobs = args.jobs or os.cpu_count() or 1
    every = build_cases(s.plants, s.methods, s.paths, tuple(args.overrides), diagnostics=not args.no_diagnostics,
                        path_overrides=s.path_over)
    cases = [c for c in every if c.variant is None]
    diag = [c for c in every if c.variant is not None]
    s.n_matrix, s.n_total = len(cases), len(cases) + len(diag)
    s.load0 = os.getloadavg()[0]
    s.cpu0 = _cpu_s()
    if not args.quiet:
        print(f"reproduce: {len(cases)} runs + {len(diag)} diagnostic runs on {s.jobs} processes", file=sys.stderr)
    s.t0 = time.perf_counter()
    bar = None if args.quiet else ProgressBar("reproduce", delay=0.0)
    try:
        todo = cases + diag
        s.rows = run_cases(todo, s.jobs, load=load_study_case, row=case_row, order=cost_order(todo), progress=bar)
    finally:
        if bar is not None:
            bar.close()
    s.t2 = time.perf_counter()
    add_load_effects(s.rows)


def _evaluate(s: _Study) -> None:
    """The claims' verdicts per plant, the figures and the --conditions sections."""
    from mecanum_twin.studies.reproduction.claims import evaluate
    rows = s.rows
    s.outcomes = {pl: evaluate([r for r in rows if r.plant == pl]) for pl in s.plants}
    if not s.args.no_figures:
        from mecanum_twin.studies.reproduction.figures import draw_all
        matrix = [r for r in rows if r.variant is None]
        series = {(r.path, r.method, r.plant): r.series for r in matrix if r.series is not None}
        load_t = next((r.figures.load_time_s for r in matrix if r.path == LOAD_PAIR[1]
                       and r.figures.load_time_s is not None), 20.0)
        s.figures = draw_all(series, s.plants, s.out, load_time=load_t, jobs=s.jobs)
    s.conditions = _conditions(s.regions, s.out, not s.args.no_figures)
    s.t3 = time.perf_counter()


def _meta(s: _Study) -> Meta:
    """The command's facts for the files: selection, times, CPU use, machine, versions."""
    args, rows = s.args, s.rows
    cpu_s = _cpu_s() - s.cpu0
    loop = [r.metrics["wall_time_s"] for r in rows]
    return Meta(command=_command(args), date=datetime.datetime.now().strftime("%Y-%m-%d %H:%M"),
                machine=machine(), plants=s.plants, methods=s.methods, paths=s.paths, jobs=s.jobs,
                overrides=list(args.overrides), duration=args.duration, n_cases=s.n_total, n_matrix=s.n_matrix,
                wall_runs_s=s.t2 - s.t0, wall_figures_s=s.t3 - s.t2, wall_s=s.t3 - s.t0, cpu_s=cpu_s,
                engine_s=sum(r.engine_time_s for r in rows),
                load_note=_load_note(s.load0, s.t3 - s.t0, cpu_s, s.jobs),
                n_matrix_cpu_share=sum(loop[: s.n_matrix]) / sum(loop) if sum(loop) > 0 else 1.0,
                versions=versions())


def _write_files(s: _Study, meta: Meta) -> str | None:
    """results.csv, results.json, report.md (and ``--markdown``'s copy); the error line if one cannot be
    written."""
    rows, outcomes, out = s.rows, s.outcomes, s.out
    report = Report(rows, outcomes, meta, s.figures, conditions=s.conditions)
    try:
        outputs.atomic_write(out / "results.csv", results_csv(rows))
        outputs.atomic_write(out / "results.json", outputs.dumps_json(results_record(meta, outcomes, rows)))
        outputs.atomic_write(out / "report.md", report.text())
        if s.args.markdown:
            md = Path(s.args.markdown)
            rel = os.path.relpath(out.resolve(), md.resolve().parent)
            outputs.atomic_write(md, Report(rows, outcomes, meta, s.figures, conditions=s.conditions,
                                            link_prefix="" if rel == "." else rel + "/").text())
    except OSError as exc:
        return f"--out {out}: cannot write: {exc.strerror or exc}"
    return None


def _print_summary(outcomes, plants, meta, out, figures, markdown) -> None:
    from mecanum_twin.studies.reproduction.claims import CLAIMS

    w = max(len(c.text) for c in CLAIMS)
    print(f"{'claim':<4} {'':<{w}}  " + "  ".join(f"{p:<18}" for p in plants))
    for c in CLAIMS:
        print(f"{c.id:<4} {c.text:<{w}}  " + "  ".join(f"{outcomes[p][c.id].verdict:<18}" for p in plants))
    print(f"wrote {out}/results.csv, results.json, report.md" + (f" and {len(figures)} figures" if figures else "")
          + (f"; {markdown}" if markdown else ""))
    print(f"total wall time {meta.wall_s:.1f} s (runs {meta.wall_runs_s:.1f} s, figures "
          f"{meta.wall_figures_s:.1f} s, {meta.jobs} processes; CPU {meta.cpu_s:.0f} s). {meta.floor_note()} "
          f"{meta.load_note}")



def _conditions(regions, out: Path, draw: bool) -> list[tuple[str, list[Path]]]:
    """Per finished sweep: its claims section (markdown) and its heat maps, drawn under ``out/conditions/``."""
    from mecanum_twin.studies.sweep.claims import claims_markdown, heatmaps

    sections = []
    for reg in regions:
        figs = heatmaps(reg, out / "conditions" / reg.sweep) if draw else []
        sections.append((claims_markdown(reg), figs))
    return sections
