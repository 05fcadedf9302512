"""``mecanum-twin``: the command line. Argument parsing only; every command calls the library.

Each command is a pair ``_add_<name>(subparsers)`` / ``_cmd_<name>(args) -> int`` listed in
:data:`COMMANDS` with its one-line help; adding one is a new pair and one entry there. A command's module, and
what its parser needs (the plants, the methods), is imported only when that command is asked for: the list of
commands (``--help``) imports neither numpy nor numba.

Exit statuses and the one-line errors are :mod:`mecanum_twin.io.errors` (docs/outputs.md): 0 done, 1 a run
diverged, 2 bad input or an output that cannot be written (checked before the run), 130 interrupted (the
interrupted run's files are written, marked incomplete, as a diverged run's are).
"""
from __future__ import annotations

import argparse
import importlib
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from mecanum_twin.io.errors import (EXIT_INCOMPLETE, EXIT_INTERRUPTED, EXIT_OK, PROG, UsageError, check_choice, count_arg,
    make_out_dir, parse_list, report_error, warn)
from mecanum_twin.io.progress import ProgressBar

if TYPE_CHECKING:
    from mecanum_twin.sim.scenario import Scenario


class _Parser(argparse.ArgumentParser):
    """argparse prints usage plus an error over several lines and exits; we want one line and a return code."""

    def error(self, message):
        raise UsageError(f"{message} (see {self.prog} --help)")


# ------------------------------------------------------------------ shared pieces
def _add_scenario_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", metavar="SCENARIO", help="a scenario file (TOML, see docs/scenarios.md) or the "
                   f"name of a shipped one ({PROG} scenarios lists them)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key, dotted for tables (trajectory.omega=0.5, params.m_1=9); "
                        "VALUE is a TOML value, else a bare string; repeat for several keys")
    p.add_argument("--params", metavar="FILE.toml", help="the plant's parameters from a file's [plant_params] table "
                   "(as identify writes: identified.toml), applied before --set")
    p.add_argument("--out", metavar="DIR", help="output directory")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _load(args, **fixed: str) -> Scenario:
    """The scenario file with ``--params``, then ``--set`` applied, then ``fixed`` (``--method``/``--plant`` win)."""
    from mecanum_twin.cli.identify import params_overrides
    from mecanum_twin.sim.scenario import load_scenario

    overrides = (params_overrides(args.params) + list(args.overrides)
                 + [f"{k}={v}" for k, v in fixed.items() if v is not None])
    return load_scenario(args.scenario, overrides)


def _recording(option: str):
    """The Rerun recording module, imported only when a recording is asked for."""
    try:
        return importlib.import_module("mecanum_twin.recording")
    except ImportError as exc:
        raise UsageError(f"{option}: cannot import the recording module: {exc}") from None


def method_label(sc: Scenario) -> str:
    """What ``Result.method`` will be (:func:`mecanum_twin.blocks.methods.method_label` of the scenario's blocks)."""
    from mecanum_twin.blocks import methods

    return methods.method_label(sc.controller, sc.observer)


def _out_dir(path: Path, option: str = "--out") -> None:
    """Create the output directory and check that files can be written in it: fail now, not after a long run."""
    from mecanum_twin.io import files

    make_out_dir(path, option)
    try:
        files.check_writable(path / "metrics.json")
    except OSError as exc:
        raise UsageError(f"{option} {path}: cannot write in it: {exc.strerror or exc}") from None


def _out_file(path: str, option: str) -> None:
    """Check before the run that ``path`` can be written (its directory is created if needed)."""
    from mecanum_twin.io import files

    p = Path(path)
    try:
        p.resolve().parent.mkdir(parents=True, exist_ok=True)
        files.check_writable(p)
    except OSError as exc:
        raise UsageError(f"{option} {path}: cannot write: {exc.strerror or exc}") from None


def _simulate(sc: Scenario, label: str, quiet: bool, monitors=(), plant_options=None):
    """Build the blocks (a plant that rejects its options is a user error), then run with a progress bar."""
    from mecanum_twin.sim.scenario import ScenarioError
    from mecanum_twin.sim.simulate import build_blocks, simulate

    try:
        plant, observer, controller = build_blocks(sc, **(plant_options or {}))
    except ScenarioError:
        raise
    except RuntimeError as exc:   # e.g. the MuJoCo viewer with no display
        where = "--view" if (plant_options or {}).get("view") else f"{sc.source}: plant {sc.plant}"
        raise UsageError(f"{where}: {exc}") from None
    except (TypeError, ValueError) as exc:
        raise UsageError(f"{sc.source}: cannot build the {sc.plant} plant, observer or controller: {exc}") from None
    bar = None if quiet else ProgressBar(label)
    try:
        return simulate(sc, plant=plant, observer=observer, controller=controller, progress=bar,
                        monitors=monitors)
    finally:
        if bar is not None:
            bar.close()


def _write_run(result, out: Path, option: str = "--out"):
    from mecanum_twin.sim import outputs

    try:
        return outputs.write_run(result, out)
    except OSError as exc:
        raise UsageError(f"{option} {out}: cannot write: {exc.strerror or exc}") from None


def _exit_status(results, interrupted: bool = False) -> int:
    """130 if interrupted, else 1 if a run diverged, else 0; says on stderr which runs are incomplete."""
    bad = [r for r in results if not r.complete]
    interrupted = interrupted or any(r.status == "interrupted" for r in bad)
    if bad:
        warn("incomplete: " + "; ".join(f"{r.method} on {r.plant}: {r.message}" for r in bad)
             + ' (files written with "complete": false)')
    if interrupted:
        return EXIT_INTERRUPTED
    return EXIT_INCOMPLETE if bad else EXIT_OK


def run_summary(result) -> str:
    """The few lines ``run`` prints: method, plant, per-axis errors, peak voltage, settling, speed, status."""
    from mecanum_twin.io import files

    m, sc = result.metrics, result.scenario
    name = sc.name if sc is not None else "run"
    status = "complete" if result.complete else f"INCOMPLETE: {result.message}"
    lines = [
        f"{name}: {result.method} on the {result.plant} plant, {status}",
        f"  {'':22s}{'x [m]':>11s}{'y [m]':>11s}{'theta [rad]':>13s}",
        "  {:22s}{:>11.3e}{:>11.3e}{:>13.3e}".format("RMS error", *m["rms_error"]),
        "  {:22s}{:>11.3e}{:>11.3e}{:>13.3e}".format("max |error|, last 10 s", *m["max_error_last_10s"]),
        f"  peak voltage {files.number_cell(m['peak_voltage_V'], '.4g')} V, settling time (2 %) "
        f"{files.number_cell(m['settling_time_s'], '.4g')} s",
        f"  {m['sim_time_s']:g} s simulated in {m['wall_time_s']:.3g} s "
        f"({files.number_cell(m['realtime_factor'], '.4g')}x real time)",
    ]
    return "\n".join(lines)


# ------------------------------------------------------------------ run
def _add_run(sub) -> None:
    from mecanum_twin.blocks.methods import METHODS
    from mecanum_twin.plants import PLANTS

    p = sub.add_parser("run", description="Run one scenario; write DIR/metrics.json "
                       "and DIR/timeseries.csv (default DIR: runs/<name>-<method>-<plant>). Exit 1 if the run "
                       "diverged, 130 if interrupted (files still written, marked incomplete), 2 on bad input.")
    _add_scenario_args(p)
    p.add_argument("--plant", help=f"shorthand for --set plant=...: {', '.join(PLANTS)}")
    p.add_argument("--method", help=f"shorthand for --set method=...: {', '.join(METHODS)}")
    p.add_argument("--rrd", metavar="FILE", help="also write a Rerun recording")
    live = p.add_mutually_exclusive_group()
    live.add_argument("--spawn", action="store_true", help="stream live to a spawned Rerun viewer")
    live.add_argument("--connect", metavar="ADDR", help="stream live to a running Rerun viewer at ADDR")
    p.add_argument("--view", action="store_true", help="watch the run in MuJoCo's viewer (MuJoCo plant only)")
    p.add_argument("--log-out", metavar="LOG.csv", help="also write the run as a robot log (docs/logs.md, 'Logs the "
                   "twin writes'): the pose the controller saw, the applied voltages, the [sensing] encoders")
    p.set_defaults(func=_cmd_run)


def _cmd_run(args) -> int:
    from mecanum_twin.blocks.methods import METHODS
    from mecanum_twin.io import files
    from mecanum_twin.plants import PLANTS

    if args.method is not None:
        check_choice("--method", args.method, METHODS)
    if args.plant is not None:
        check_choice("--plant", args.plant, PLANTS)
    sc = _load(args, method=args.method, plant=args.plant)
    from mecanum_twin.plants import require_plant  # noqa: PLC0415  (--help imports no plant)
    require_plant(sc.plant, "--plant mujoco" if args.plant else f"{sc.source}: plant")
    if args.view and sc.plant != "mujoco":
        raise UsageError("--view: needs the MuJoCo plant (--plant mujoco); the ideal model has no 3-D scene")
    want_live = args.spawn or args.connect is not None
    rec = _recording("--rrd" if args.rrd else ("--spawn" if args.spawn else "--connect")) \
        if (args.rrd or want_live) else None

    label = method_label(sc)
    out = Path(args.out) if args.out else Path("runs") / f"{files.safe_name(sc.name, 'scenario')}-{label}-{sc.plant}"
    _out_dir(out)             # fail now, not after a long run
    if args.rrd:
        _out_file(args.rrd, "--rrd")
    if args.log_out:
        _out_file(args.log_out, "--log-out")
    live = None
    if want_live:   # streams while the run goes; with --rrd it also writes the file as it streams
        try:
            live = rec.LiveRecorder(label, spawn=args.spawn, connect=args.connect, path=args.rrd, scenario=sc)
        except (RuntimeError, OSError, ValueError) as exc:
            raise UsageError(f"{'--spawn' if args.spawn else '--connect ' + args.connect}: {exc}") from None

    try:
        result = _simulate(sc, f"{label} on {sc.plant}", args.quiet, [live] if live else [],
                           {"view": True} if args.view else None)
    except BaseException:
        if live is not None:
            live.abort()      # no half-written recording
        raise
    paths = _write_run(result, out)       # an interrupted or diverged run too: what it had, marked incomplete
    print(run_summary(result))
    print(f"  wrote {paths['metrics']} and {paths['timeseries'].name}")
    if args.log_out:
        _write_log_out(result, args.log_out)
    if live is not None:
        try:
            live.finish(result)
        except OSError as exc:
            raise UsageError(f"--rrd {args.rrd}: cannot write: {exc.strerror or exc}") from None
    elif args.rrd:
        _write_recording(rec, [result], args.rrd, [label])
    if args.rrd:
        print(f"  wrote {args.rrd}")
    return _exit_status([result])


def _write_log_out(result, path) -> None:
    from mecanum_twin.io.tomlfile import InputError
    from mecanum_twin.logs.logout import write_result_log

    try:
        write_result_log(path, result)
    except InputError as exc:       # a run with too few rows a log can hold: the run's own status stands
        warn(f"--log-out {path}: not written: {exc}")
        return
    except OSError as exc:
        raise UsageError(f"--log-out {path}: cannot write: {exc.strerror or exc}") from None
    print(f"  wrote {path}")


def _write_recording(rec, results, path, labels) -> None:
    try:
        rec.write_recording(results, path, labels=labels)
    except OSError as exc:
        raise UsageError(f"--rrd {path}: cannot write: {exc.strerror or exc}") from None


# ------------------------------------------------------------------ compare
def _add_compare(sub) -> None:
    from mecanum_twin.blocks.methods import METHODS, PAPER_METHODS
    from mecanum_twin.plants import PLANTS

    p = sub.add_parser("compare",
                       description="Run several methods (x plants) on the same scenario; print one table; write "
                       "DIR/<method>-<plant>/{metrics.json,timeseries.csv} and DIR/compare.{csv,json} "
                       "(default DIR: runs/<name>-compare). Exit 1 if any run diverged; 130 if interrupted (the runs done and "
                       "the interrupted one are written, and the table of them).")
    _add_scenario_args(p)
    p.add_argument("--methods", default=",".join(PAPER_METHODS),
                   help=f"comma-separated from {','.join(METHODS)} (default: the paper's, {','.join(PAPER_METHODS)}); "
                        "kinematic runs the same robot with its motor drivers speed-driven (drive.kind = \"speed\")")
    p.add_argument("--plants", help=f"comma-separated from {','.join(PLANTS)} (default: the scenario's plant)")
    p.add_argument("--rrd", metavar="FILE", help="also write all runs into one Rerun recording")
    p.add_argument("--jobs", type=count_arg, metavar="N",
                   help="worker processes (default: the core count, at most one per run; 1: the runs one after "
                        "another in this process, each with its progress bar)")
    p.set_defaults(func=_cmd_compare)


def _cmd_compare(args) -> int:
    from mecanum_twin.blocks.methods import METHODS, PRESETS
    from mecanum_twin.io import files
    from mecanum_twin.plants import PLANTS
    from mecanum_twin.sim import outputs
    from mecanum_twin.sim.scenario import scenario_dict

    methods = parse_list("--methods", args.methods, METHODS)
    plants = parse_list("--plants", args.plants, PLANTS) if args.plants is not None else None
    base = _load(args)                               # validates the file and --set once, up front
    plants = plants or [base.plant]
    from mecanum_twin.plants import require_plant  # noqa: PLC0415  (--help imports no plant)
    for pl in plants:
        require_plant(pl, f"--plants {pl}" if args.plants else f"{base.source}: plant")
    rec = _recording("--rrd") if args.rrd else None
    out = Path(args.out) if args.out else Path("runs") / f"{files.safe_name(base.name, 'scenario')}-compare"
    _out_dir(out)
    if args.rrd:
        _out_file(args.rrd, "--rrd")

    runs = [(m, pl) for pl in plants for m in methods]
    jobs = min(args.jobs or os.cpu_count() or 1, len(runs))
    # every file and --set checked before any run; each method on the drive its preset commands
    scs = [_load(args, method=m, plant=pl, **({"drive.kind": '"speed"'} if PRESETS[m].drive == "speed" else {}))
           for m, pl in runs]
    results, dirs, interrupted = _compare_runs(scs, jobs, out, args.quiet)
    if not results:
        warn("interrupted before the first run ended; nothing written")
        return EXIT_INTERRUPTED

    record = {"scenario": scenario_dict(base), "runs": [
        {"dir": d, "metrics": r.metrics, "message": r.message} for d, r in zip(dirs, results)]}
    try:
        files.atomic_write(out / "compare.csv", outputs.compare_csv(results))
        files.write_json(out / "compare.json", record)
    except OSError as exc:
        raise UsageError(f"--out {out}: cannot write: {exc.strerror or exc}") from None

    print(f"{base.name}: {len(results)} runs" + (f" of {len(runs)} (interrupted)" if len(results) < len(runs) else ""))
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
    return _exit_status(results, interrupted)


def _compare_dir(sc: Scenario) -> str:
    """A compared run's directory under ``--out``: ``<method>-<plant>``."""
    return f"{method_label(sc)}-{sc.plant}"


def _compare_runs(scs, jobs: int, out: Path, quiet: bool):
    """The runs through the runner (:func:`mecanum_twin.sim.runner.run_cases`), each written as it ends: on
    ``jobs`` processes (one progress bar), or one after another here (``jobs`` 1, each run its bar)."""
    from mecanum_twin.sim.runner import result_row, run_cases

    n = len(scs)
    bar = None if quiet or jobs == 1 else ProgressBar(f"compare ({n} runs on {jobs} processes)")

    done = {}

    def write(i, res):
        _write_run(res, out / _compare_dir(scs[i]))    # written as each run ends: an interrupt keeps them
        done[i] = res
        if bar is not None:
            bar(len(done), n)

    def run_bar(idx):
        i = idx[0]
        return None if quiet else ProgressBar(f"{method_label(scs[i])} on {scs[i].plant} ({i + 1}/{n})")

    interrupted = False
    try:
        run_cases(scs, jobs, load=None, row=result_row, on_row=write, bar=run_bar)
    except KeyboardInterrupt:                        # the runs that ended (interrupted ones too) are written
        interrupted = True
    except (TypeError, ValueError, RuntimeError) as exc:   # a block that could not be built
        raise UsageError(f"{scs[0].source}: a run could not start: {exc}") from None
    finally:
        if bar is not None:
            bar.close()
    order = sorted(done)                             # the table in the order asked, not the order finished
    return [done[i] for i in order], [_compare_dir(scs[i]) for i in order], interrupted


# ------------------------------------------------------------------ scenarios
def _add_scenarios(sub) -> None:
    p = sub.add_parser("scenarios", description=f"List the scenarios shipped with the package, each with its one-line "
                       f"description. `{PROG} run NAME` runs one; copy its file (the last line says where "
                       "they are) to make your own.")
    p.set_defaults(func=_cmd_scenarios)


def _cmd_scenarios(args) -> int:
    from mecanum_twin.data import SCENARIO_DIR, scenario_descriptions

    described = scenario_descriptions()
    width = max(map(len, described), default=0)
    for name, text in described.items():
        print(f"{name:<{width}}  {text}".rstrip())
    print(f"(files in {SCENARIO_DIR})")
    return EXIT_OK


# ------------------------------------------------------------------ view
def _add_view(sub) -> None:
    p = sub.add_parser("view")
    p.add_argument("file", metavar="FILE.rrd")
    p.set_defaults(func=_cmd_view)


def _cmd_view(args) -> int:
    path = Path(args.file)
    if not path.is_file():
        raise UsageError(f"{path}: file not found")
    return int(_recording(f"{PROG} view").view(str(path)))


# ------------------------------------------------------------------ entry point
# name: (module, its function adding the command's parser, the one-line help); None: this module. A command's
# module is imported when that command is asked for (its parser built), not for the list of commands.
COMMANDS = {
    "run": (None, "_add_run", "run one scenario"),
    "compare": (None, "_add_compare", "run several methods (x plants) on one scenario"),
    "scenarios": (None, "_add_scenarios", "list the shipped scenarios"),
    "view": (None, "_add_view", "open a Rerun recording (.rrd) in the viewer"),
    "reproduce": ("mecanum_twin.cli.reproduce", "add_parser",
                  "run the paper's experiment matrix on both plants; claims table, report, figures"),
    "sweep": ("mecanum_twin.cli.sweep", "add_parser",
              "run a grid / Monte Carlo sweep of a scenario on local cores or Ray"),
    "tune": ("mecanum_twin.cli.tune", "add_parser", "tune gains by differential evolution on batches; check them on "
             "held-out paths, the other plant and noise"),
    "log": ("mecanum_twin.cli.logs", "add_log_parser", "robot logs: convert a ROS 2 or ROS 1 bag to the CSV log format"),
    "excite": ("mecanum_twin.cli.logs", "add_excite_parser", "write an identification experiment (a voltage program, or --drive speed a setpoint program)"),
    "replay": ("mecanum_twin.cli.logs", "add_replay_parser",
               "replay a log's voltages open loop on a plant and compare"),
    "identify": ("mecanum_twin.cli.identify", "add_parser", "fit the plant's parameters to logs, with 95 %% intervals "
                 "and a validation on data the fit never saw"),
    "robot": ("mecanum_twin.cli.robot", "add_parser", "a four-Mecanum base's URDF as [params] and a topic-map skeleton"),
    "odometry": ("mecanum_twin.cli.odometry", "add_parser", "calibrate the odometry from the wheels' encoders and a "
                 "pose (no voltage needed), checked on a held-out log"),
    "live": ("mecanum_twin.cli.live", "add_parser", "the twin beside a running robot over Zenoh: kept in step, "
             "predicting ahead, detecting when the robot leaves it (and live fake-robot)"),
}


class _OneCommand:
    """The subparsers as a command's adder sees them: its ``add_parser`` gives the command its one-line help
    from :data:`COMMANDS` (one place for it: the list of commands shows it without importing the command)."""

    def __init__(self, sub, help_line: str):
        self._sub, self._help = sub, help_line

    def add_parser(self, name: str, **kw) -> argparse.ArgumentParser:
        return self._sub.add_parser(name, help=self._help, **kw)


def _asked(argv: list[str]) -> str | None:
    """The command ``argv`` names (its first word not an option), or None."""
    first = next((a for a in argv if not a.startswith("-")), None)
    return first if first in COMMANDS else None


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The parser for ``argv`` (default: this process's arguments): the whole parser of the command it names,
    the others by name and help only (enough to list them, or to refuse an unknown one)."""
    asked = _asked(sys.argv[1:] if argv is None else argv)
    parser = _Parser(prog=PROG, description="Digital twin of a four-Mecanum-wheel robot: the paper's "
                     "controllers and observers on the ideal model and on MuJoCo.",
                     epilog="Exit status: 0 done, 1 a run diverged, 130 interrupted (in both cases the run's "
                     "files are written, marked incomplete), 2 bad input. See docs/scenarios.md and docs/outputs.md.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, (module, adder, help_line) in COMMANDS.items():
        if name != asked:
            sub.add_parser(name, help=help_line)
            continue
        add = globals()[adder] if module is None else getattr(importlib.import_module(module), adder)
        add(_OneCommand(sub, help_line))
    return parser


def main(argv: list[str] | None = None) -> int:
    try:
        args = build_parser(argv).parse_args(argv)
        from mecanum_twin.io.tomlfile import InputError   # every file's one-line error (scenario, sweep, log...)

        try:
            return args.func(args)
        except InputError as exc:
            return report_error(str(exc))
    except SystemExit as exc:           # --help / --version: argparse exits; return its status instead
        return exc.code if isinstance(exc.code, int) else 0
    except UsageError as exc:
        return report_error(str(exc))
    except BrokenPipeError:             # `mecanum-twin ... | head`: the reader left; that is not an error
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK
    except KeyboardInterrupt:
        print(file=sys.stderr)
        warn("interrupted (files of finished runs are complete; none is half-written)")
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
