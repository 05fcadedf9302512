"""``mecanum-twin log convert`` (a ROS 2 bag to the CSV log format) and ``mecanum-twin excite`` (an
identification experiment): argument parsing and printing only; the work is :mod:`.bag` and :mod:`.excite`.
Their errors are :class:`~mecanum_twin.tomlfile.InputError` lines (exit 2, nothing written)."""
from __future__ import annotations

import argparse
import warnings
from pathlib import Path

from ..errors import EXIT_OK, PROG, UsageError, choice_arg, seconds_arg, warn
from ..files import check_writable
from . import excite


def add_log_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("log", help="robot logs: convert a ROS 2 bag to the CSV log format",
                              description="Robot logs in the project's CSV format (docs/logs.md).")
    sub = p.add_subparsers(dest="log_command", metavar="ACTION", required=True)
    c = sub.add_parser("convert", help="a ROS 2 bag (MCAP or sqlite3) to a CSV log through a topic map",
                       description="Read a ROS 2 bag with rosbags (the 'ros' extra; no ROS installation) through "
                       "a TOML topic map (docs/logs.md, 'ROS 2 bags') and write the CSV log.")
    c.add_argument("bag", metavar="BAG", help="the bag's directory (or its .mcap / .db3 file)")
    c.add_argument("--topics", required=True, metavar="MAP.toml", help="the topic map")
    c.add_argument("--out", required=True, metavar="LOG.csv", help="the CSV log to write")
    c.set_defaults(func=_cmd_convert)
    return p


def _cmd_convert(args) -> int:
    from .bag import convert_bag

    out = Path(args.out)
    try:
        check_writable(out)
    except OSError as exc:
        raise UsageError(f"--out {out}: cannot write: {exc.strerror or exc}") from None
    log = convert_bag(args.bag, args.topics, out)
    print(f"wrote {out}: {len(log.t)} rows over {log.t[-1] - log.t[0]:.3f} s, {len(log.segments)} segment(s)")
    return EXIT_OK


def add_excite_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("excite", help="write an identification experiment (a voltage program)",
                              description="A voltage program shaped in the robot's directions (v_x, v_y, omega) "
                              "and mapped through eq. (3)'s E: program.csv to play on a robot, and a scenario "
                              "that plays it on either plant (docs/logs.md, 'Experiment design').")
    p.add_argument("--seconds", type=seconds_arg, default=60.0, help="length of the program [s] (default 60)")
    p.add_argument("--amplitude", type=float, metavar="V", default=None,
                   help="peak wheel voltage of each direction's part [V] (default: "
                        + ", ".join(f"{v:g} V for {k}" for k, v in excite.AMPLITUDE_V.items()) + ")")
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
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", UserWarning)
        csv_path, toml_path = excite.write_experiment(args.out, args.seconds, args.amplitude, args.mode, args.kind,
                                                      seed=args.seed, plant=args.plant)
    for w in caught:
        warn(str(w.message))
    print(f"wrote {csv_path} (play it on the robot) and {toml_path} (`{PROG} run {toml_path}` plays it on the "
          f"{args.plant} plant)")
    return EXIT_OK
