"""``mecanum-twin log convert`` (a ROS 2 bag to the CSV log format) and ``mecanum-twin excite`` (an
identification experiment): argument parsing and printing only; the work is :mod:`.bag` and :mod:`.excite`.
Their errors are :class:`~mecanum_twin.io.tomlfile.InputError` lines (exit 2, nothing written)."""
from __future__ import annotations

import argparse
import warnings
from pathlib import Path

from mecanum_twin.io.errors import EXIT_OK, PROG, UsageError, choice_arg, seconds_arg, warn
from mecanum_twin.io.files import check_writable


def add_log_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("log",
                              description="Robot logs in the project's CSV format (docs/logs.md).")
    sub = p.add_subparsers(dest="log_command", metavar="ACTION", required=True)
    c = sub.add_parser("convert", help="a ROS 2 (MCAP or sqlite3) or ROS 1 bag to a CSV log through a topic map",
                       description="Read a ROS 2 or ROS 1 bag with rosbags (the 'ros' extra; no ROS installation) "
                       "through a TOML topic map (docs/logs.md, 'ROS bags') and write the CSV log.")
    c.add_argument("bag", metavar="BAG", help="the ROS 2 bag's directory (or its .mcap / .db3 file), or a ROS 1 .bag")
    c.add_argument("--topics", required=True, metavar="MAP.toml", help="the topic map")
    c.add_argument("--out", required=True, metavar="LOG.csv", help="the CSV log to write")
    c.set_defaults(func=_cmd_convert)
    return p


def _cmd_convert(args) -> int:
    from mecanum_twin.logs.bag import convert_bag

    out = Path(args.out)
    try:
        check_writable(out)
    except OSError as exc:
        raise UsageError(f"--out {out}: cannot write: {exc.strerror or exc}") from None
    log = convert_bag(args.bag, args.topics, out)
    print(f"wrote {out}: {len(log.t)} rows over {log.t[-1] - log.t[0]:.3f} s, {len(log.segments)} segment(s)")
    return EXIT_OK


def add_excite_parser(subparsers) -> argparse.ArgumentParser:
    from mecanum_twin.logs import excite   # scipy.signal: for this command only

    p = subparsers.add_parser("excite",
                              description="A voltage program shaped in the robot's directions (v_x, v_y, omega) "
                              "and mapped through eq. (3)'s E: program.csv to play on a robot, and a scenario "
                              "that plays it on either plant (docs/logs.md, 'Experiment design').")
    p.add_argument("--seconds", type=seconds_arg, default=60.0, help="length of the program [s] (default 60)")
    p.add_argument("--amplitude", type=float, metavar="V|RAD/S", default=None,
                   help="peak wheel voltage of each direction's part [V] (default: "
                        + ", ".join(f"{v:g} V for {k}" for k, v in excite.AMPLITUDE_V.items()) + "); with --drive "
                        "speed the peak wheel-speed setpoint [rad/s] (default: "
                        + ", ".join(f"{v:g} rad/s for {k}" for k, v in excite.AMPLITUDE_RAD_S.items()) + ")")
    p.add_argument("--drive", type=choice_arg(excite.DRIVES), default="voltage",
                   help="voltage (a voltage program, default) or speed: wheel-speed setpoints w_cmd and their body "
                        "twist vx_cmd, vy_cmd, wz_cmd for a robot whose motor drivers close the speed loop "
                        f"(multisine band {excite.SPEED_BAND_HZ[0]:g}-{excite.SPEED_BAND_HZ[1]:g} Hz, floor only; "
                        "docs/calibration.md)")
    p.add_argument("--mode", type=choice_arg(excite.MODES), default="floor",
                   help=f"{' or '.join(excite.MODES)} (default floor: stays within {excite.AREA_M:g} m and "
                        f"under {excite.MAX_SPEED:g} m/s on the ideal model)")
    p.add_argument("--kind", type=choice_arg(excite.KINDS), default="multisine",
                   help=f"{' or '.join(excite.KINDS)} (default multisine, {excite.BAND_HZ[0]:g}-{excite.BAND_HZ[1]:g} Hz)")
    p.add_argument("--seed", type=int, default=0, help="draws the multisines' shifts and the PRBS registers")
    p.add_argument("--plant", type=choice_arg(("ideal", "mujoco")), default="ideal",
                   help="the plant the written scenario names (default ideal; --plant on run overrides it)")
    p.add_argument("--out", default="excite", metavar="DIR", help="output directory (default ./excite)")
    p.set_defaults(func=_cmd_excite)
    return p


def _cmd_excite(args) -> int:
    from mecanum_twin.logs import excite

    if args.drive == "speed":
        return _excite_speed(args)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", UserWarning)
        csv_path, toml_path = excite.write_experiment(args.out, args.seconds, args.amplitude, args.mode, args.kind,
                                                      seed=args.seed, plant=args.plant)
    for w in caught:
        warn(str(w.message))
    print(f"wrote {csv_path} (play it on the robot) and {toml_path} (`{PROG} run {toml_path}` plays it on the "
          f"{args.plant} plant)")
    return EXIT_OK


def _excite_speed(args) -> int:
    """``excite --drive speed``: the setpoint program as ``program.csv`` (no scenario: the voltage playback
    controller plays voltages; ``replay --inputs command`` plays the program through the drivers)."""
    from mecanum_twin.io.files import check_writable as _writable
    from mecanum_twin.io.logfile import write_log
    from mecanum_twin.logs import excite

    if args.mode != "floor":
        raise UsageError("--drive speed: --mode lifted is the voltage program's; allowed: --mode floor")
    log = excite.setpoint_excitation(args.seconds, args.amplitude, args.kind, seed=args.seed)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "program.csv"
    try:
        _writable(path)
    except OSError as exc:
        raise UsageError(f"--out {out}: cannot write: {exc.strerror or exc}") from None
    write_log(path, log)
    ex = log.metadata["excitation"]["excursion"]
    print(f"wrote {path}: {len(log.t)} rows of wheel-speed setpoints w_cmd1..4 and the twist vx_cmd, vy_cmd, wz_cmd "
          f"(send the twist to the robot's controller); on the ideal model through its drivers: within "
          f"{ex['distance']:.3g} m of the start, at most {ex['speed']:.3g} m/s, {ex['traction']:.2f} of the grip")
    return EXIT_OK


# ------------------------------------------------------------------ replay
def add_replay_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("replay",
                              description="Drive the plant with a log's voltages, or its wheel-speed or twist "
                              "commands through the motor drivers, open loop (no controller, no observer), from "
                              "the logged initial state, and compare the prediction with the log (docs/logs.md, "
                              "'Replay'). LOG: a CSV log, a run directory (run --out DIR) or, with --topics, a ROS "
                              "2 bag.")
    p.add_argument("log", metavar="LOG", help="the CSV log (or a run directory, or a bag with --topics)")
    p.add_argument("--plant", type=choice_arg(("ideal", "mujoco", "both")), default="both",
                   help="ideal, mujoco or both (default both)")
    p.add_argument("--params", action="append", default=[], metavar="FILE.toml|log",
                   help="where the plant's parameters come from, over Params()'s defaults (Table 1), in the order "
                        "given (repeatable): a file with a [plant_params] table (as 'identify' writes), or 'log' "
                        "for the log's own metadata params (a twin's log); a parameter none names keeps its default")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="plant_params.NAME=VALUE or plant_options.PLANT.NAME=VALUE (repeatable)")
    p.add_argument("--segment", type=seconds_arg, metavar="SECONDS", default=None,
                   help="restart from the logged state every SECONDS (multiple shooting; gaps always split)")
    p.add_argument("--inputs", type=choice_arg(("voltage", "command")), default=None,
                   help="what drives the plant: voltage (the logged U1..U4) or command (the logged w_cmd1..w_cmd4, "
                        "else the twist vx_cmd, vy_cmd, wz_cmd through eq. (4)'s E, through the motor drivers at "
                        "plant_params.drive_period); default: the voltages where the log has them, else its commands")
    p.add_argument("--topics", metavar="MAP.toml", default=None, help="LOG is a ROS 2 bag read through this topic map")
    p.add_argument("--out", default="replay", metavar="DIR", help="output directory (default ./replay)")
    p.add_argument("--rrd", metavar="FILE", default=None, help="also write a Rerun recording")
    p.add_argument("--kinematic", action="store_true",
                   help="the kinematic replay instead: the chassis moved by the logged wheel motion (no voltage "
                        "needed), compared with the logged pose (docs/logs.md, 'Kinematic replay')")
    p.set_defaults(func=_cmd_replay)
    return p


def _read_any_log(path: str, topics: str | None):
    """The log at ``path`` (a CSV log, a run directory, or a bag through ``topics``), its two command groups
    checked against each other (one line where they disagree)."""
    from mecanum_twin.io.logfile import read_log
    from mecanum_twin.logs.commands import check_commands
    from mecanum_twin.logs.run import run_to_log

    if topics is not None:
        from mecanum_twin.logs.bag import bag_to_log

        log = bag_to_log(path, topics)
    elif Path(path).is_dir():
        log = run_to_log(path)
    else:
        log = read_log(path)
    check_commands(str(path), log)
    return log


def _cmd_replay(args) -> int:
    from mecanum_twin.io.errors import EXIT_INTERRUPTED, make_out_dir
    from mecanum_twin.logs.replay_plants import replay_plants, write_replay

    if args.kinematic:
        return _replay_kinematic(args)
    plants = ["ideal", "mujoco"] if args.plant == "both" else [args.plant]
    from mecanum_twin.io.logfile import LogError
    from mecanum_twin.logs.param_sources import replay_settings
    from mecanum_twin.logs.replay import replay_inputs
    from mecanum_twin.logs.setup import log_setup

    log = _read_any_log(args.log, args.topics)
    try:
        inputs = replay_inputs(log, args.inputs)
    except LogError as exc:
        raise LogError(f"{args.log}: {str(exc).removeprefix('log: ')}") from None
    setup = log_setup(log)
    sources, options = replay_settings(setup, args.params, args.set, plants, str(args.log))
    from mecanum_twin.logs.replay import check_replay

    for plant in plants:
        try:
            check_replay(log, plant, sources.params, inputs, setup)
        except LogError as exc:
            raise LogError(f"{args.log}: {str(exc).removeprefix('log: ')}") from None
    if "mujoco" in plants:
        from mecanum_twin.plants import require_plant

        require_plant("mujoco", "--plant")
    out = make_out_dir(args.out)
    if args.rrd is not None:
        try:
            check_writable(Path(args.rrd))
        except OSError as exc:
            raise UsageError(f"--rrd {args.rrd}: cannot write: {exc.strerror or exc}") from None
    print(sources.line())
    done = replay_plants(log, plants, sources.params, args.segment, options, str(args.log), setup=setup,
                         params_source=sources.to_json(), inputs=inputs)
    if done is None:
        print("interrupted before any prediction: nothing written")
        return EXIT_INTERRUPTED
    paths = write_replay(out, log, done)
    if args.rrd is not None:
        from mecanum_twin.recording.replay import write_replay_recording

        write_replay_recording(args.rrd, log, done.preds)
        paths.append(Path(args.rrd))
    preds, report, interrupted = done.preds, done.report, done.interrupted
    first = next(iter(preds.values()))
    print(f"replayed {args.log}: {len(log.t)} rows, {len(first.pieces)} piece(s), from the logged pose with "
          f"{'the velocity of the logged wheel speeds' if first.initial_velocity == 'wheel speeds' else 'zero velocity (no wheel speeds in the log: assumed at rest)'}; "
          f"disturbance: {first.disturbance}; inputs: {report['replay']['inputs']}")
    for name, sig in ((n, report[n]) for n in preds):
        cells = ", ".join(f"{s} {v['rms_error']:.3g} ({v['rms_error_pct']:.2g} %)" if v["rms_error_pct"] is not None
                          else f"{s} {v['rms_error']:.3g}" for s, v in sig.items())
        drift = [d["distance"] for d in report["pose_drift"][name] if d["distance"] is not None]
        print(f"  {name}: RMS error {cells}" + (f"; end-of-piece drift max {max(drift):.3g} m" if drift else ""))
    print(f"wrote {', '.join(map(str, paths))}" + (" (interrupted: partial)" if interrupted else ""))
    return EXIT_INTERRUPTED if interrupted else EXIT_OK


def _replay_kinematic(args) -> int:
    """``replay LOG --kinematic``: the parameters by replay's one rule (``Params()``'s defaults, each ``--params``
    source in order, then ``--set plant_params.*``) and the ``[odometry]`` table of the last ``--params`` file."""
    from mecanum_twin.io.errors import make_out_dir
    from mecanum_twin.logs.kinematic import read_odometry_file
    from mecanum_twin.logs.kinematic_replay import kinematic_replay, summary_lines, write_kinematic
    from mecanum_twin.logs.param_sources import replay_settings
    from mecanum_twin.logs.setup import log_setup

    if args.segment is not None or args.rrd is not None:
        raise UsageError("--kinematic: --segment and --rrd are the voltage replay's; allowed: without them")
    plants = ["ideal", "mujoco"] if args.plant == "both" else [args.plant]
    log = _read_any_log(args.log, args.topics)
    sources, _ = replay_settings(log_setup(log), args.params, args.set, plants, str(args.log))
    print(sources.line())
    files = [src for src in args.params if src != "log"]
    odo = read_odometry_file(files[-1] if files else None, sources.params)
    if "mujoco" in plants:
        from mecanum_twin.plants import require_plant  # noqa: PLC0415  (--help imports no plant)
        require_plant("mujoco", "--plant")
    out = make_out_dir(args.out)
    done = kinematic_replay(log, odo, plants)
    report, paths = write_kinematic(out, log, odo, done, str(args.log))
    print("\n".join(summary_lines(report, plants)))
    print(f"wrote {', '.join(map(str, paths))}")
    return EXIT_OK
