"""``mecanum-twin tune``: search the gains of a tune file, then check them where they were not tuned.

    mecanum-twin tune TUNE.toml [--plant ideal|mujoco] [--budget N] [--jobs N] [--backend local|ray]
                      [--address ADDR] [--max-runs N] [--out DIR] [--resume] [--duration S] [--no-figures] [--quiet]

Writes ``DIR/history.csv`` after every generation (an interrupted tune keeps them; ``--resume`` goes on
from there), then ``tuned.toml``, ``report.md``, ``summary.json`` and ``convergence.png``. The file format
is :mod:`mecanum_twin.studies.tune.spec`; the search :mod:`~mecanum_twin.studies.tune.search`; the checks
:mod:`~mecanum_twin.studies.tune.checks`; the files :mod:`~mecanum_twin.studies.tune.report`.
"""
from __future__ import annotations

import argparse
import dataclasses
import datetime
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from mecanum_twin.io.files import dumps_json
from mecanum_twin.plants import PLANTS, require_plant
from mecanum_twin.sim.scenario import ScenarioError, load_scenario
from mecanum_twin.studies.tune import checks as checks_mod
from mecanum_twin.studies.tune import report
from mecanum_twin.studies.tune.objective import describe
from mecanum_twin.studies.tune.search import Evaluator, run_search
from mecanum_twin.studies.tune.spec import TuneError, TuneSpec, load_tune, run_overrides

from mecanum_twin.io.errors import (EXIT_INTERRUPTED, EXIT_OK, PROG, UsageError, count_arg, make_out_dir,
    seconds_arg)
from mecanum_twin.io.errors import report_error as _error
from mecanum_twin.sim.runner import BackendError, add_backend_options, add_max_runs_option, check_backend, max_runs_kwargs


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "tune",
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
    p.add_argument("--params", metavar="FILE.toml", help="the plant's parameters from a file's [plant_params] table "
                   "(as identify writes: identified.toml), applied to every run's scenario before the file's [set]")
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


@dataclass
class _Tune:
    """What the command's steps pass on: the options, the tune, where it writes, and (once run) the search's
    outcome, the tuned gains, the checks and the times (``perf_counter``: start, search done, checks done)."""
    args: argparse.Namespace
    spec: TuneSpec
    out: Path
    say: Callable[[str], None]
    figure_note: str                  # why no convergence.png ("" draws it)
    where: str = ""
    outcome: Any = None
    tuned: dict[str, Any] = field(default_factory=dict)
    results: list = field(default_factory=list)
    t0: float = 0.0
    t1: float = 0.0
    t2: float = 0.0

    @property
    def hist_path(self) -> Path:
        return self.out / "history.csv"


def _main(args) -> int:
    check_backend(args.backend, args.address)
    spec = load_tune(args.tune_file, plant=args.plant, budget=args.budget, **max_runs_kwargs(args))
    if args.params is not None:                       # identified.toml: under the file's [set], as on run
        from mecanum_twin.cli.identify import params_overrides
        from mecanum_twin.sim.scenario import parse_value
        file_params = dict(item.split("=", 1) for item in params_overrides(args.params))
        spec.set_overrides = {**{k: parse_value(v) for k, v in file_params.items()}, **spec.set_overrides}
    bad = _duration_error(spec, args.duration)
    if bad is not None:
        return _error(bad)
    if spec.plant == "mujoco":
        require_plant("mujoco", "--plant mujoco")
    t = _Tune(args, spec, out=Path(args.out) if args.out else Path("runs") / f"tune-{spec.name}-{spec.plant}",
              say=(lambda *a: None) if args.quiet else (lambda msg: print(msg, file=sys.stderr, flush=True)),
              figure_note=_figure_note(args.no_figures))
    make_out_dir(t.out)
    previous = report.read_history(t.hist_path, spec) if args.resume else []
    t.say(f"tune {spec.name}: {spec.method} on the {spec.plant} plant, {len(spec.space)} dimensions "
          f"({', '.join(spec.space.labels)}), {spec.generations} generations x {spec.population} candidates x "
          f"{len(spec.scenarios)} scenarios" + (f", {len(previous)} candidates from {t.hist_path}" if previous else ""))
    t.t0 = time.perf_counter()
    if not _search_and_check(t, previous):
        return EXIT_INTERRUPTED
    t.t2 = time.perf_counter()
    default_params = load_scenario(spec.scenarios[0].path,
                                   run_overrides(spec, spec.scenarios[0], spec.plant)).params
    meta = _meta(t)
    figure = None
    if not t.figure_note:
        tuning = next(c for c in t.results if c.key == "tuning")
        try:
            report.draw_convergence(t.outcome, tuning.objective(spec, "default"), t.out / report.FIGURE)
        except OSError as exc:
            return _error(f"--out {t.out}: cannot write {report.FIGURE}: {exc.strerror or exc}")
        figure = report.FIGURE
    lines = report.summary_lines(spec, t.results)
    _write_files(t, meta, default_params, figure, lines)
    _print_summary(t, default_params, figure, lines)
    return EXIT_OK


def _duration_error(spec: TuneSpec, duration: float | None) -> str | None:
    """``--duration``: the error of the first scenario it breaks (e.g. an event past the new end), else None."""
    if duration is None:
        return None
    for rs in spec.scenarios + spec.held_out:
        try:
            load_scenario(rs.path, run_overrides(spec, rs, spec.plant, duration))
        except ScenarioError as exc:
            return f"--duration {duration:g}: {exc}"
    return None


def _figure_note(no_figures: bool) -> str:
    """Why convergence.png is not drawn, or "" when it is."""
    if no_figures:
        return "--no-figures"
    try:
        import matplotlib  # noqa: F401, PLC0415
    except ImportError:
        return "matplotlib is not installed: pip install 'mecanum-twin[report]'"
    return ""


def _search_and_check(t: _Tune, previous) -> bool:
    """Search (``history.csv`` rewritten after every generation), then run the checks; False on Ctrl-C, after
    saying what is kept."""
    spec, args = t.spec, t.args

    def on_generation(o):
        report.write_text(t.hist_path, report.history_csv(spec, o.candidates))
        t.say(f"  generation {o.generations}/{spec.generations}: best objective {o.best.objective:.4g} "
              f"({len(o.candidates)} candidates, {time.perf_counter() - t.t0:.1f} s)")

    with Evaluator(args.jobs, progress=not args.quiet, backend=args.backend, address=args.address) as runner:
        t.where = _where(args.backend, runner.runner.workers)
        try:
            t.outcome = run_search(spec, runner, previous=previous, on_generation=on_generation,
                                   duration=args.duration)
            t.t1 = time.perf_counter()
            t.tuned = spec.space.param_values(t.outcome.best.values)
            t.say(f"searched in {t.t1 - t.t0:.1f} s; validating the default and the tuned gains")
            t.results = checks_mod.run_checks(
                spec, {f"params.{k}": v for k, v in t.tuned.items()}, runner, args.duration,
                progress=lambda c: t.say(f"  checked {c.title} ({c.plant}): {c.verdict(spec)}"))
        except KeyboardInterrupt:
            print(f"\n{PROG}: interrupted; {t.hist_path} keeps every finished generation: rerun with --resume",
                  file=sys.stderr)
            return False
    return True


def _meta(t: _Tune) -> dict[str, Any]:
    """The run's facts for the report and summary.json: command, date, machine, where, times."""
    from mecanum_twin.io.machine import machine

    args = t.args
    return {"command": _command(args), "date": datetime.datetime.now().strftime("%Y-%m-%d %H:%M"),
            "machine": machine(), "jobs": args.jobs, "backend": args.backend, "where": t.where,
            "duration": args.duration, "search_s": t.t1 - t.t0, "checks_s": t.t2 - t.t1, "total_s": t.t2 - t.t0,
            "figure_note": t.figure_note}


def _write_files(t: _Tune, meta: dict, default_params, figure: str | None, lines: list[str]) -> None:
    """tuned.toml, report.md and summary.json (history.csv is written during the search)."""
    spec = t.spec
    report.write_text(t.out / "tuned.toml", report.tuned_toml(spec, t.tuned, "\n".join(lines)))
    report.write_text(t.out / "report.md", report.report_md(spec, meta, t.outcome, default_params, t.tuned,
                                                            t.results, figure))
    report.write_text(t.out / "summary.json", dumps_json(_summary(t, meta)))


def _summary(t: _Tune, meta: dict) -> dict[str, Any]:
    """summary.json: the tune, the tuned gains, the best candidate and every check's default and tuned runs."""
    spec, outcome = t.spec, t.outcome
    return {
        "meta": meta, "tune": spec.source, "method": spec.method, "plant": spec.plant,
        "objective": describe(spec.objective), "tuned": t.tuned,
        "best": {"evaluation": outcome.best.evaluation, "objective": outcome.best.objective},
        "evaluated": len(outcome.candidates), "replayed": outcome.replayed,
        "checks": [{"key": c.key, "title": c.title, "plant": c.plant, "duration_s": c.duration_s,
                    "scenarios": [rs.name for rs in c.runs], "note": c.note, "skipped": c.skipped,
                    "default_objective": c.objective(spec, "default"), "tuned_objective": c.objective(spec, "tuned"),
                    "verdict": c.verdict(spec),
                    "default": [dataclasses.asdict(s) for s in c.default],
                    "tuned": [dataclasses.asdict(s) for s in c.tuned]} for c in t.results]}


def _print_summary(t: _Tune, default_params, figure: str | None, lines: list[str]) -> None:
    """The last lines on stdout: counts and times, each tuned gain (default -> tuned), the checks, the files."""
    print(f"tune {t.spec.name}: {len(t.outcome.candidates)} candidates in {t.t1 - t.t0:.1f} s (validation "
          f"{t.t2 - t.t1:.1f} s, total {t.t2 - t.t0:.1f} s, {t.where})")
    for k, v in t.tuned.items():
        dv = getattr(default_params, k)
        fmt = (lambda x: "[" + ", ".join(f"{y:.4g}" for y in x) + "]") if isinstance(v, list) else (lambda x: f"{x:.4g}")
        print(f"  {k:>8s}: {fmt(dv)} -> {fmt(v)}")
    for line in lines:
        print(f"  {line}")
    print(f"wrote {t.out}/tuned.toml, history.csv, report.md, summary.json" + (f", {figure}" if figure else ""))
