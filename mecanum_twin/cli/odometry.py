"""``mecanum-twin odometry`` (the odometry calibration of a log of the wheels' encoders and an external pose):
argument parsing and printing only; the work is :mod:`mecanum_twin.studies.odometry` (docs/calibration.md,
"Odometry from encoders and a pose"). Bad input is one line, exit 2, nothing written. The kinematic replay is the
replay command's ``--kinematic`` (:mod:`mecanum_twin.cli.logs`)."""
from __future__ import annotations

import argparse

from mecanum_twin.io.errors import EXIT_OK, UsageError, seconds_arg


def _counts(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        v = 0
    if v <= 0:
        raise argparse.ArgumentTypeError(f"{text!r}: allowed: a whole number of counts per wheel turn > 0")
    return v


def add_parser(subparsers) -> argparse.ArgumentParser:
    from mecanum_twin.studies.odometry.fit import MAX_OFFSET_S, WINDOW_S

    p = subparsers.add_parser("odometry",
                              description="Calibrate the odometry (wheel radii, l_1 + l_2, the encoders' time "
                              "offset, the lateral slip) from a log of the wheels' encoders (w or phi) and an "
                              "external pose (x, y, theta), no voltage or command needed; beside it the plain fit "
                              "of r and l_1 + l_2; with --holdout, both checked on a log the fit never saw "
                              "(docs/calibration.md, 'Odometry from encoders and a pose').")
    p.add_argument("log", metavar="LOG", help="the fit log (CSV, a run directory, or a bag with --topics)")
    p.add_argument("--holdout", metavar="LOG", default=None, help="a log of the same robot the fit never sees")
    p.add_argument("--params", metavar="FILE.toml", default=None,
                   help="the nominal geometry: a [plant_params] table (default Table 1's r, l_1, l_2)")
    p.add_argument("--window", type=seconds_arg, default=WINDOW_S, metavar="SECONDS",
                   help=f"the residual's window (default {WINDOW_S:g} s)")
    p.add_argument("--max-offset", type=seconds_arg, default=MAX_OFFSET_S, metavar="SECONDS",
                   help=f"the encoders' time offset is searched within +- this (default {MAX_OFFSET_S:g} s)")
    p.add_argument("--counts", type=_counts, default=None, metavar="N",
                   help="the counts per wheel turn the log's ticks were turned to radians with: the report gives "
                        "each wheel's counts per turn that would explain its scale at the nominal radius")
    p.add_argument("--topics", metavar="MAP.toml", default=None, help="LOG and --holdout are bags read through this")
    p.add_argument("--out", default="odometry", metavar="DIR", help="output directory (default ./odometry)")
    p.set_defaults(func=_cmd_odometry)
    return p


def _read(path: str, topics: str | None):
    from mecanum_twin.cli.logs import _read_any_log   # the replay command's reader: CSV, run directory or bag

    return _read_any_log(path, topics)


def _cmd_odometry(args) -> int:
    from mecanum_twin.cli.identify import _nominal
    from mecanum_twin.io.errors import make_out_dir
    from mecanum_twin.studies.odometry.run import calibrate_log, write_outputs

    nominal = _nominal(args.params)
    log = _read(args.log, args.topics)
    holdout = None if args.holdout is None else _read(args.holdout, args.topics)
    if args.window <= 0 or args.max_offset <= 0:
        raise UsageError("--window, --max-offset: allowed: a time > 0")
    out = make_out_dir(args.out)
    rep = calibrate_log(log, nominal, holdout, window=args.window, max_offset=args.max_offset,
                        counts_per_turn=args.counts)
    paths = write_outputs(out, rep, str(args.log))
    f, pl = rep["full"], rep["plain"]
    print(f"calibrated {args.log}: {f['windows']} windows of {args.window:g} s")
    print(f"  full: r {f['r']:.5g} m, l_1 + l_2 {f['l_1 + l_2']:.5g} m, wheel scale "
          f"{', '.join(f'{s:.4f}' for s in f['wheel_scale'])}, time offset {f['time_offset'] * 1e3:.3g} ms "
          f"(cross-correlation {f['time_offset_xcorr'] * 1e3:.3g} ms), lateral slip {f['slip'][1]:.4f}; "
          f"{f['evaluations']} evaluations, {f['wall_s']:.2g} s")
    print(f"  plain: r {pl['r']:.5g} m, l_1 + l_2 {pl['l_1 + l_2']:.5g} m")
    s = rep["slip"]["nominal"]
    print("  slip (measured / wheels' motion, nominal geometry): "
          + ", ".join(f"{k} {v:.4f}" if v is not None else f"{k} -" for k, v in s.items()))
    if "holdout" in rep:
        h = rep["holdout"]
        print(f"  held-out {args.holdout}: position error RMS / end [m]: "
              + "; ".join(f"{n} {e['position_rms']:.4g} / {e['position_end']:.4g}" for n, e in h["errors"].items()))
        t = h["targets"]
        print(f"  nominal / full: RMS {t['rms_ratio_nominal_over_full']:.3g}x, end {t['end_ratio_nominal_over_full']:.3g}x "
              f"(target >= {t['ratio_required']:g}x); full no worse than plain: {t['full_at_most_plain']}")
    print(f"wrote {', '.join(map(str, paths))}")
    return EXIT_OK
