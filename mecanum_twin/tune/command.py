"""``mecanum-twin tune``: search the gains of a tune file, then check them where they were not tuned.

    mecanum-twin tune TUNE.toml [--plant ideal|mujoco] [--budget N] [--jobs N] [--backend local|ray]
                      [--address ADDR] [--max-runs N] [--out DIR] [--resume] [--duration S] [--no-figures] [--quiet]

Writes ``DIR/history.csv`` after every generation (an interrupted tune keeps them; ``--resume`` goes on
from there), then ``tuned.toml``, ``report.md``, ``summary.json`` and ``convergence.png``. The file format
is :mod:`mecanum_twin.tune.spec`; the search :mod:`~mecanum_twin.tune.search`; the checks
:mod:`~mecanum_twin.tune.checks`; the files :mod:`~mecanum_twin.tune.report`.
"""
from __future__ import annotations

import argparse
import dataclasses
import datetime
import sys
import time
from pathlib import Path

from ..files import dumps_json
from ..plants import PLANTS
from ..scenario import ScenarioError, load_scenario
from . import checks as checks_mod
from . import report
from .objective import describe
from .search import Runner, run_search
from .spec import TuneError, load_tune, run_overrides

from ..errors import (EXIT_INTERRUPTED, EXIT_OK, PROG, UsageError, count_arg, make_out_dir, require_plant,
                      seconds_arg)
from ..errors import report_error as _error
from ..runner import BackendError, add_backend_options, add_max_runs_option, check_backend, max_runs_kwargs


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "tune", help="tune gains by differential evolution on batches; check them on held-out paths, the other "
                     "plant and noise",
        description="Search the gains named in TUNE.toml (docs/tuning.md) with differential evolution, one batch "
                    "of runs per generation; then run the default and the tuned gains on the tuning scenarios, "
                    "held-out paths, the other plant and under measurement noise. Writes DIR/history.csv (after "
                    "every generation), tuned.toml, report.md, summary.json and convergence.png (needs "
                    "matplotlib: pip install 'mecanum-twin[report]'). Exit 2 on bad input, 130 if interrupted "
                    "(history.csv keeps the finished generations: rerun with --resume).")
    p.add_argument("tune_file", metavar="TUNE.toml", help="tune file, or a shipped tune by name (rstsm_hgo, pid: scenarios/tune/*.toml)")
    p.add_argument("--plant", choices=PLANTS, help="plant to tune on (default: the file's, else ideal)")
    p.add_argument("--budget", type=count_arg, metavar="N", help="candidates to evaluate (default: the file's budget)")
    p.add_argument("--jobs", type=count_arg, default=1, metavar="N",
                   help="processes a generation's batch is split over, or the local Ray's CPUs (default 1; results "
                        "do not depend on it)")
    add_backend_options(p, "tune")
    add_max_runs_option(p)
    p.add_argument("--out", metavar="DIR", help="output directory (default: runs/tune-<name>-<plant>)")
    p.add_argument("--resume", action="store_true",
                   help="go on from DIR/history.csv: generations found there are read back, not simulated")
    p.add_argument("--duration", type=seconds_arg, metavar="SECONDS",
                   help="shorten every run (events move to the same fraction of the run), for a quick look")
    p.add_argument("--no-figures", action="store_true", help="write no convergence.png (matplotlib not needed)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=main)
    return p


def _command(args) -> str:
    parts = [PROG, "tune", args.tune_file]
    for opt in ("plant", "budget", "jobs", "backend", "address", "max_runs", "out", "duration"):
        v = getattr(args, opt)
        if v is not None and not (opt == "jobs" and v == 1) and not (opt == "backend" and v == "local"):
            parts += [f"--{opt.replace('_', '-')}", f"{v:g}" if isinstance(v, float) else str(v)]
    parts += [f"--{f.replace('_', '-')}" for f in ("resume", "no_figures") if getattr(args, f)]
    return " ".join(parts)


def _where(backend: str, workers: int) -> str:
    """Where the batches ran, for the report and the last line."""
    return f"{workers} process(es)" if backend == "local" else f"Ray tasks on {workers} CPUs"


def main(args) -> int:
    try:
        return _main(args)
    except (TuneError, ScenarioError, UsageError, BackendError) as exc:
        return _error(str(exc))


def _main(args) -> int:
    from ..machine import machine

    check_backend(args.backend, args.address)
    spec = load_tune(args.tune_file, plant=args.plant, budget=args.budget, **max_runs_kwargs(args))
    if args.duration is not None:
        for rs in spec.scenarios + spec.held_out:     # e.g. an event past the new end: fail now
            try:
                load_scenario(rs.path, run_overrides(spec, rs, spec.plant, args.duration))
            except ScenarioError as exc:
                return _error(f"--duration {args.duration:g}: {exc}")
    if spec.plant == "mujoco":
        require_plant("mujoco", "--plant mujoco")
    figure_note = ""
    if not args.no_figures:
        try:
            import matplotlib  # noqa: F401, PLC0415
        except ImportError:
            figure_note = "matplotlib is not installed: pip install 'mecanum-twin[report]'"
    else:
        figure_note = "--no-figures"
    out = Path(args.out) if args.out else Path("runs") / f"tune-{spec.name}-{spec.plant}"
    make_out_dir(out)
    hist_path = out / "history.csv"
    previous = report.read_history(hist_path, spec) if args.resume else []

    say = (lambda *a: None) if args.quiet else (lambda msg: print(msg, file=sys.stderr, flush=True))
    say(f"tune {spec.name}: {spec.method} on the {spec.plant} plant, {len(spec.space)} dimensions "
        f"({', '.join(spec.space.labels)}), {spec.generations} generations x {spec.population} candidates x "
        f"{len(spec.scenarios)} scenarios" + (f", {len(previous)} candidates from {hist_path}" if previous else ""))
    t0 = time.perf_counter()

    def on_generation(o):
        report.write_text(hist_path, report.history_csv(spec, o.candidates))
        say(f"  generation {o.generations}/{spec.generations}: best objective {o.best.objective:.4g} "
            f"({len(o.candidates)} candidates, {time.perf_counter() - t0:.1f} s)")

    with Runner(args.jobs, progress=not args.quiet, backend=args.backend, address=args.address) as runner:
        where = _where(args.backend, runner.runner.workers)
        try:
            outcome = run_search(spec, runner, previous=previous, on_generation=on_generation,
                                 duration=args.duration)
            t1 = time.perf_counter()
            tuned = spec.space.param_values(outcome.best.values)
            say(f"searched in {t1 - t0:.1f} s; validating the default and the tuned gains")
            results = checks_mod.run_checks(
                spec, {f"params.{k}": v for k, v in tuned.items()}, runner, args.duration,
                progress=lambda c: say(f"  checked {c.title} ({c.plant}): {c.verdict(spec)}"))
        except KeyboardInterrupt:
            print(f"\n{PROG}: interrupted; {hist_path} keeps every finished generation: rerun with --resume",
                  file=sys.stderr)
            return EXIT_INTERRUPTED
    t2 = time.perf_counter()

    default_params = load_scenario(spec.scenarios[0].path,
                                   run_overrides(spec, spec.scenarios[0], spec.plant)).params
    meta = {"command": _command(args), "date": datetime.datetime.now().strftime("%Y-%m-%d %H:%M"),
            "machine": machine(), "jobs": args.jobs, "backend": args.backend, "where": where, "duration": args.duration, "search_s": t1 - t0,
            "checks_s": t2 - t1, "total_s": t2 - t0, "figure_note": figure_note}
    figure = None
    if not figure_note:
        tuning = next(c for c in results if c.key == "tuning")
        try:
            report.draw_convergence(outcome, tuning.objective(spec, "default"), out / report.FIGURE)
        except OSError as exc:
            return _error(f"--out {out}: cannot write {report.FIGURE}: {exc.strerror or exc}")
        figure = report.FIGURE
    lines = report.summary_lines(spec, results)
    report.write_text(out / "tuned.toml", report.tuned_toml(spec, tuned, "\n".join(lines)))
    report.write_text(out / "report.md", report.report_md(spec, meta, outcome, default_params, tuned, results,
                                                          figure))
    report.write_text(out / "summary.json", dumps_json({
        "meta": meta, "tune": spec.source, "method": spec.method, "plant": spec.plant,
        "objective": describe(spec.objective), "tuned": tuned,
        "best": {"evaluation": outcome.best.evaluation, "objective": outcome.best.objective},
        "evaluated": len(outcome.candidates), "replayed": outcome.replayed,
        "checks": [{"key": c.key, "title": c.title, "plant": c.plant, "duration_s": c.duration_s,
                    "scenarios": [rs.name for rs in c.runs], "note": c.note, "skipped": c.skipped,
                    "default_objective": c.objective(spec, "default"), "tuned_objective": c.objective(spec, "tuned"),
                    "verdict": c.verdict(spec),
                    "default": [dataclasses.asdict(s) for s in c.default],
                    "tuned": [dataclasses.asdict(s) for s in c.tuned]} for c in results]}))

    print(f"tune {spec.name}: {len(outcome.candidates)} candidates in {t1 - t0:.1f} s (validation {t2 - t1:.1f} s, "
          f"total {t2 - t0:.1f} s, {where})")
    for k, v in tuned.items():
        dv = getattr(default_params, k)
        fmt = (lambda x: "[" + ", ".join(f"{y:.4g}" for y in x) + "]") if isinstance(v, list) else (lambda x: f"{x:.4g}")
        print(f"  {k:>8s}: {fmt(dv)} -> {fmt(v)}")
    for line in lines:
        print(f"  {line}")
    print(f"wrote {out}/tuned.toml, history.csv, report.md, summary.json" + (f", {figure}" if figure else ""))
    return EXIT_OK
