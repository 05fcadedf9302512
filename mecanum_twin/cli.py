"""``mecanum-twin``: the command line. Argument parsing only; every command calls the library.

Each command is a pair ``_add_<name>(subparsers)`` / ``_cmd_<name>(args) -> int`` listed in
:data:`COMMANDS`; adding one is a new pair and one entry there.

Exit statuses (docs/outputs.md): 0 done, 1 a run diverged (its files are still written, with
``"complete": false``), 2 bad input or a feature that is not available (one line on stderr, no
traceback), 130 interrupted.
"""
from __future__ import annotations

import argparse
import importlib
import re
import sys
from pathlib import Path

from . import outputs
from .plants import PLANTS
from .progress import ProgressBar
from .scenario import METHODS, Scenario, ScenarioError, load_scenario, scenario_dict

PROG = "mecanum-twin"
EXIT_OK, EXIT_INCOMPLETE, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130


class CliError(Exception):
    """A user error; ``str()`` is the one line printed before exiting with status 2."""


class _Parser(argparse.ArgumentParser):
    """argparse prints usage plus an error over several lines and exits; we want one line and a return code."""

    def error(self, message):
        raise CliError(f"{message} (see {self.prog} --help)")


# ------------------------------------------------------------------ shared pieces
def _add_scenario_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", metavar="SCENARIO", help="scenario file (TOML, see docs/scenarios.md)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key, dotted for tables (trajectory.omega=0.5, params.m_1=9); "
                        "VALUE is a TOML value, else a bare string; repeat for several keys")
    p.add_argument("--out", metavar="DIR", help="output directory")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _check_choice(option: str, value: str, allowed) -> str:
    if value not in allowed:
        raise CliError(f"{option}: unknown value {value!r}; allowed: {', '.join(allowed)}")
    return value


def _parse_list(option: str, text: str, allowed) -> list[str]:
    items = [s.strip() for s in text.split(",") if s.strip()]
    if not items:
        raise CliError(f"{option}: empty list; allowed: a comma-separated subset of {', '.join(allowed)}")
    for it in items:
        _check_choice(option, it, allowed)
    return list(dict.fromkeys(items))   # drop repeats, keep order


def _load(args, **fixed: str) -> Scenario:
    """The scenario file with ``--set`` applied, then ``fixed`` (``--method``/``--plant`` shorthands win)."""
    overrides = list(args.overrides) + [f"{k}={v}" for k, v in fixed.items() if v is not None]
    return load_scenario(args.scenario, overrides)


def _require_plant(plant: str, option: str) -> None:
    """Fail before running if the plant's module cannot be imported (the MuJoCo twin is optional)."""
    if plant != "mujoco":
        return
    try:
        importlib.import_module("mecanum_twin.plants.mujoco.plant")
    except ImportError as exc:
        raise CliError(f"{option}: cannot import the MuJoCo plant: {exc}") from None


def _recording(option: str):
    """The Rerun recording module, imported only when a recording is asked for."""
    try:
        return importlib.import_module("mecanum_twin.recording")
    except ImportError as exc:
        raise CliError(f"{option}: cannot import the recording module: {exc}") from None


def method_label(sc: Scenario) -> str:
    """What ``Result.method`` will be: the preset name, or ``controller+observer`` when the file overrides them."""
    return sc.method if METHODS[sc.method] == (sc.controller, sc.observer) else f"{sc.controller}+{sc.observer}"


def _safe_name(name: str) -> str:
    """A scenario name as a directory name (no path separators, no leading dots)."""
    return re.sub(r"[^A-Za-z0-9._+-]+", "_", name).strip("._") or "scenario"


def _mkdir(path: Path, option: str) -> None:
    if path.exists() and not path.is_dir():
        raise CliError(f"{option} {path}: exists and is not a directory")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CliError(f"{option} {path}: cannot create the directory: {exc.strerror or exc}") from None


def _simulate(sc: Scenario, label: str, quiet: bool, monitors=(), plant_options=None):
    """Build the blocks (a plant that rejects its options is a user error), then run with a progress bar."""
    from .simulate import build_blocks, simulate

    try:
        plant, observer, controller = build_blocks(sc, **(plant_options or {}))
    except ScenarioError:
        raise
    except RuntimeError as exc:   # e.g. the MuJoCo viewer with no display
        where = "--view" if (plant_options or {}).get("view") else f"{sc.source}: plant {sc.plant}"
        raise CliError(f"{where}: {exc}") from None
    except (TypeError, ValueError) as exc:
        raise CliError(f"{sc.source}: cannot build the {sc.plant} plant, observer or controller: {exc}") from None
    bar = None if quiet else ProgressBar(label)
    try:
        return simulate(sc, plant=plant, observer=observer, controller=controller, progress=bar,
                        monitors=monitors)
    finally:
        if bar is not None:
            bar.close()


def _write_run(result, out: Path, option: str = "--out"):
    try:
        return outputs.write_run(result, out)
    except OSError as exc:
        raise CliError(f"{option} {out}: cannot write: {exc.strerror or exc}") from None


def _fmt(v: float) -> str:
    return "-" if v is None or v != v else f"{v:.4g}"


def run_summary(result) -> str:
    """The few lines ``run`` prints: method, plant, per-axis errors, peak voltage, settling, speed, status."""
    m, sc = result.metrics, result.scenario
    name = sc.name if sc is not None else "run"
    status = "complete" if result.complete else f"INCOMPLETE: {result.message}"
    lines = [
        f"{name}: {result.method} on the {result.plant} plant, {status}",
        f"  {'':22s}{'x [m]':>11s}{'y [m]':>11s}{'theta [rad]':>13s}",
        "  {:22s}{:>11.3e}{:>11.3e}{:>13.3e}".format("RMS error", *m["rms_error"]),
        "  {:22s}{:>11.3e}{:>11.3e}{:>13.3e}".format("max |error|, last 10 s", *m["max_error_last_10s"]),
        f"  peak voltage {_fmt(m['peak_voltage_V'])} V, settling time (2 %) {_fmt(m['settling_time_s'])} s",
        f"  {m['sim_time_s']:g} s simulated in {m['wall_time_s']:.3g} s ({_fmt(m['realtime_factor'])}x real time)",
    ]
    return "\n".join(lines)


# ------------------------------------------------------------------ run
def _add_run(sub) -> None:
    p = sub.add_parser("run", help="run one scenario", description="Run one scenario; write DIR/metrics.json "
                       "and DIR/timeseries.csv (default DIR: runs/<name>-<method>-<plant>). Exit 1 if the run "
                       "diverged (files still written), 2 on bad input.")
    _add_scenario_args(p)
    p.add_argument("--plant", help=f"shorthand for --set plant=...: {', '.join(PLANTS)}")
    p.add_argument("--method", help=f"shorthand for --set method=...: {', '.join(METHODS)}")
    p.add_argument("--rrd", metavar="FILE", help="also write a Rerun recording")
    live = p.add_mutually_exclusive_group()
    live.add_argument("--spawn", action="store_true", help="stream live to a spawned Rerun viewer")
    live.add_argument("--connect", metavar="ADDR", help="stream live to a running Rerun viewer at ADDR")
    p.add_argument("--view", action="store_true", help="watch the run in MuJoCo's viewer (MuJoCo plant only)")
    p.set_defaults(func=_cmd_run)


def _cmd_run(args) -> int:
    if args.method is not None:
        _check_choice("--method", args.method, METHODS)
    if args.plant is not None:
        _check_choice("--plant", args.plant, PLANTS)
    sc = _load(args, method=args.method, plant=args.plant)
    _require_plant(sc.plant, "--plant mujoco" if args.plant else f"{sc.source}: plant")
    if args.view and sc.plant != "mujoco":
        raise CliError("--view: needs the MuJoCo plant (--plant mujoco); the ideal model has no 3-D scene")
    want_live = args.spawn or args.connect is not None
    rec = _recording("--rrd" if args.rrd else ("--spawn" if args.spawn else "--connect")) \
        if (args.rrd or want_live) else None

    label = method_label(sc)
    out = Path(args.out) if args.out else Path("runs") / f"{_safe_name(sc.name)}-{label}-{sc.plant}"
    _mkdir(out, "--out")      # fail now, not after a long run
    if args.rrd:
        _mkdir(Path(args.rrd).resolve().parent, "--rrd")
    live = None
    if want_live:   # streams while the run goes; with --rrd it also writes the file as it streams
        try:
            live = rec.LiveRecorder(label, spawn=args.spawn, connect=args.connect, path=args.rrd, scenario=sc)
        except (RuntimeError, OSError, ValueError) as exc:
            raise CliError(f"{'--spawn' if args.spawn else '--connect ' + args.connect}: {exc}") from None

    try:
        result = _simulate(sc, f"{label} on {sc.plant}", args.quiet, [live] if live else [],
                           {"view": True} if args.view else None)
    except BaseException:
        if live is not None:
            live.abort()      # no half-written recording
        raise
    paths = _write_run(result, out)
    print(run_summary(result))
    print(f"  wrote {paths['metrics']} and {paths['timeseries'].name}")
    if live is not None:
        try:
            live.finish(result)
        except OSError as exc:
            raise CliError(f"--rrd {args.rrd}: cannot write: {exc.strerror or exc}") from None
    elif args.rrd:
        _write_recording(rec, [result], args.rrd, [label])
    if args.rrd:
        print(f"  wrote {args.rrd}")
    if not result.complete:
        print(f"{PROG}: run incomplete: {result.message} (files written with \"complete\": false)", file=sys.stderr)
        return EXIT_INCOMPLETE
    return EXIT_OK


def _write_recording(rec, results, path, labels) -> None:
    try:
        rec.write_recording(results, path, labels=labels)
    except OSError as exc:
        raise CliError(f"--rrd {path}: cannot write: {exc.strerror or exc}") from None


# ------------------------------------------------------------------ compare
def _add_compare(sub) -> None:
    p = sub.add_parser("compare", help="run several methods (x plants) on one scenario",
                       description="Run several methods (x plants) on the same scenario; print one table; write "
                       "DIR/<method>-<plant>/{metrics.json,timeseries.csv} and DIR/compare.{csv,json} "
                       "(default DIR: runs/<name>-compare). Exit 1 if any run diverged.")
    _add_scenario_args(p)
    p.add_argument("--methods", default=",".join(METHODS), help=f"comma-separated (default: {','.join(METHODS)})")
    p.add_argument("--plants", help=f"comma-separated from {','.join(PLANTS)} (default: the scenario's plant)")
    p.add_argument("--rrd", metavar="FILE", help="also write all runs into one Rerun recording")
    p.set_defaults(func=_cmd_compare)


def _cmd_compare(args) -> int:
    methods = _parse_list("--methods", args.methods, METHODS)
    plants = _parse_list("--plants", args.plants, PLANTS) if args.plants is not None else None
    base = _load(args)                               # validates the file and --set once, up front
    plants = plants or [base.plant]
    for pl in plants:
        _require_plant(pl, f"--plants {pl}" if args.plants else f"{base.source}: plant")
    rec = _recording("--rrd") if args.rrd else None
    out = Path(args.out) if args.out else Path("runs") / f"{_safe_name(base.name)}-compare"
    _mkdir(out, "--out")
    if args.rrd:
        _mkdir(Path(args.rrd).resolve().parent, "--rrd")

    runs = [(m, pl) for pl in plants for m in methods]
    results, dirs = [], []
    for i, (m, pl) in enumerate(runs, 1):
        sc = _load(args, method=m, plant=pl)
        label = method_label(sc)
        res = _simulate(sc, f"{label} on {pl} ({i}/{len(runs)})", args.quiet)
        d = out / f"{label}-{pl}"
        _write_run(res, d)                           # written as each run ends: an interrupt keeps them
        results.append(res)
        dirs.append(d.name)

    record = {"scenario": scenario_dict(base), "runs": [
        {"dir": d, "metrics": r.metrics, "message": r.message} for d, r in zip(dirs, results)]}
    try:
        outputs.atomic_write(out / "compare.csv", outputs.compare_csv(results))
        outputs.atomic_write(out / "compare.json", outputs.dumps_json(record))
    except OSError as exc:
        raise CliError(f"--out {out}: cannot write: {exc.strerror or exc}") from None

    print(f"{base.name}: {len(results)} runs")
    print(outputs.format_table(results))
    print(f"wrote {out}/compare.csv, compare.json and one directory per run")
    if rec is not None:
        if len(plants) == 1:
            labels = [r.method for r in results]
        elif len(methods) == 1:
            labels = [r.plant for r in results]
        else:
            labels = [f"{r.method}-{r.plant}" for r in results]
        _write_recording(rec, results, args.rrd, labels)
        print(f"wrote {args.rrd}")
    bad = [f"{r.method}-{r.plant}" for r in results if not r.complete]
    if bad:
        print(f"{PROG}: incomplete runs: {', '.join(bad)} (files written with \"complete\": false)", file=sys.stderr)
        return EXIT_INCOMPLETE
    return EXIT_OK


# ------------------------------------------------------------------ view
def _add_view(sub) -> None:
    p = sub.add_parser("view", help="open a Rerun recording (.rrd) in the viewer")
    p.add_argument("file", metavar="FILE.rrd")
    p.set_defaults(func=_cmd_view)


def _cmd_view(args) -> int:
    path = Path(args.file)
    if not path.is_file():
        raise CliError(f"{path}: file not found")
    return int(_recording(f"{PROG} view").view(str(path)))


# ------------------------------------------------------------------ entry point
from .reproduction.command import add_parser as _add_reproduce  # noqa: E402  (its logic lives in reproduce.py)
from .tune.command import add_parser as _add_tune  # noqa: E402  (its logic lives in tune/)

COMMANDS = (_add_run, _add_compare, _add_view, _add_reproduce, _add_tune)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog=PROG, description="Digital twin of a four-Mecanum-wheel robot: the paper's "
                     "controllers and observers on the ideal model and on MuJoCo.",
                     epilog="Exit status: 0 done, 1 a run diverged (files still written), 2 bad input, "
                     "130 interrupted. See docs/scenarios.md and docs/outputs.md.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for add in COMMANDS:
        add(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        return args.func(args)
    except SystemExit as exc:           # --help / --version: argparse exits; return its status instead
        return exc.code if isinstance(exc.code, int) else 0
    except (CliError, ScenarioError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except BrokenPipeError:             # `mecanum-twin ... | head`: the reader left; that is not an error
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK
    except KeyboardInterrupt:
        print(f"\n{PROG}: interrupted (files of finished runs are complete; none is half-written)", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
