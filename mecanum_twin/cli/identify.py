"""``mecanum-twin identify``: argument parsing, the files it writes and its printing; the work is
:func:`mecanum_twin.studies.identify.run.identify_logs` (docs/calibration.md, "The command").

Exit: 0 converged; 1 not converged (the budget ran out or the solver failed: every file is written, status
said); 2 bad input (one line, nothing written); 130 Ctrl-C (the best estimate so far is written, marked
interrupted; a Ctrl-C while report.md's figures or validation.rrd are made leaves them out, report.md says so)."""
from __future__ import annotations

import argparse
import math

from mecanum_twin.io.errors import EXIT_INCOMPLETE, EXIT_INTERRUPTED, EXIT_OK, PROG, choice_arg, count_arg, seconds_arg


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("identify",
                              description="Identify the plant parameters a fit file names from logs (CSV, a run "
                              "directory, or ROS 2 bags with --topics) by least squares on the replay over "
                              "pieces restarted from the logged state; flag what the data cannot determine; "
                              "validate on --validate logs or, without them, on every 4th piece "
                              "(docs/calibration.md).")
    p.add_argument("logs", nargs="+", metavar="LOG", help="the fit logs")
    p.add_argument("--fit", required=True, metavar="SPEC.toml", help="the fit file ([fit], [signals], [options])")
    p.add_argument("--plant", type=choice_arg(("ideal", "mujoco")), default=None,
                   help="ideal or mujoco (default: the fit file's plant)")
    p.add_argument("--validate", nargs="+", default=[], metavar="LOG",
                   help="validation logs (default: every 4th piece of the fit logs, held out)")
    p.add_argument("--segment", type=seconds_arg, metavar="SECONDS", default=None,
                   help="restart from the logged state every SECONDS (default: the fit file's options.segment, "
                        "else 2 s)")
    p.add_argument("--params", metavar="FILE.toml", default=None,
                   help="the nominal parameters: a [plant_params] table (default Table 1's)")
    p.add_argument("--jobs", type=count_arg, default=1, metavar="N",
                   help="processes to split each batch's replays over (each log's pieces in N groups; the same "
                        "result for any N; default 1)")
    p.add_argument("--topics", metavar="MAP.toml", default=None, help="the LOGs are ROS 2 bags read through this map")
    p.add_argument("--out", default="identify", metavar="DIR", help="output directory (default ./identify)")
    p.add_argument("--quiet", action="store_true", help="no progress lines (each iteration of the fit)")
    p.set_defaults(func=_cmd_identify)
    return p


def _nominal(params_file: str | None):
    from mecanum_twin.model.params import Params
    from mecanum_twin.sim.scenario import read_params_file

    return Params() if params_file is None else read_params_file(params_file)[1]


def _g(x) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.4g}"


def error_table(res) -> str:
    """report.md's errors: per signal the fit's RMS, the validation's with the nominal and the identified
    parameters, and the logs' noise floor (1 sigma)."""
    sigs = [s for s in res.fit if s != "weighted"] or list(res.noise)
    v = res.validation or {}
    rows = ["| signal | noise floor | fit (identified) | validation, nominal | validation, identified |",
            "|---|---|---|---|---|"]
    for s in sigs:
        rows.append(f"| `{s}` | {_g(res.noise.get(s))} | {_g(res.fit.get(s))} | {_g(v.get('nominal', {}).get(s))} | "
                    f"{_g(v.get('identified', {}).get(s))} |")
    rows.append(f"| all, noise units | 1 | {_g(res.fit.get('weighted'))} | "
                f"{_g(v.get('nominal', {}).get('weighted'))} | "
                f"{_g(v.get('identified', {}).get('weighted'))} |")
    return "\n".join(rows) + "\n"


# report.md's sentence on how to read each figure
READING = {
    "residuals.png": "per signal group, (predicted - logged) / noise over time with the identified parameters in "
                     "colour (bold: a 50 ms moving mean; faint: every sample) and the nominal ones in grey, on a "
                     "scale linear inside +-1 noise level (grey band) and logarithmic outside; shaded: the "
                     "validation pieces. A good fit is noise around 0 inside the band; a bold line away from 0 (an "
                     "offset, or a drift along a piece) is a bias: a wrong or unmodelled parameter, or a piece's "
                     "start (each piece starts from the logged, noisy, state; the pose's constant part of that is "
                     "profiled out where options.pose_offsets is on); spikes at the same time on every wheel are "
                     "contact events or something the model lacks.",
    "predicted.png": "per logged signal, the logged values (dark), the nominal (dashed) and the identified "
                     "(solid) predictions on the validation pieces, back to back (each restarted from the logged "
                     "state, the pose with the initial offset the fit profiles out; its log time at the top), with a zoom on the first piece's start where the pieces "
                     "are long: the identified line should lie on the logged one where the nominal does not.",
    "convergence.png": "the cost (0.5 SSR, noise units) of every parameter set the solver ran, in order, log "
                       "scale: grey every point (the Jacobian's columns and the trial points), blue the accepted "
                       "points, red crosses rejected trial steps, green dashed the cost of pure noise at the "
                       "noise levels (half the number of cells); a dotted line where a round refits with "
                       "parameters frozen. A flat tail of accepted points is convergence; one far above the green "
                       "line is a model that does not explain the data.",
}


def report_extras(res, out) -> tuple[list[str], bool]:
    """Draw report.md's figures and the validation recording into ``out``: report.md's lines on them (which
    are missing and why: matplotlib not installed, nothing validated, a Ctrl-C) and whether a Ctrl-C stopped
    them."""
    from mecanum_twin.studies.identify.figures import FIGURES, MissingMatplotlib, draw, report_data, require_matplotlib
    from mecanum_twin.studies.identify.outputs import RECORDED_ROWS, validation_recording

    for name in (*FIGURES, "validation.rrd"):       # an earlier run's, which this report would not describe
        (out / name).unlink(missing_ok=True)
    lines = ["## Figures", ""]
    data, stopped = None, None
    try:
        data = report_data(res)
    except KeyboardInterrupt:
        stopped = "interrupted (Ctrl-C) during the figures' replays"
    try:
        require_matplotlib()
        try:
            draw(data, res, out)
        except KeyboardInterrupt:
            stopped = stopped or "interrupted (Ctrl-C) while drawing"
    except MissingMatplotlib as exc:
        lines += [f"Figures not drawn ({', '.join(FIGURES)}): {exc}.", ""]
    for name in FIGURES:
        if (out / name).exists():
            lines += [f"![{name}]({name})", "", f"**{name}**: {READING[name]}", ""]
    missing = [n for n in FIGURES if not (out / n).exists()]
    if missing and stopped:
        lines += [f"Not drawn ({', '.join(missing)}): {stopped}.", ""]
    lines += ["## Recording", ""]
    rrd = out / "validation.rrd"
    if data is None:
        return lines + [f"`validation.rrd` not written: {stopped}.", ""], True
    try:
        stride = validation_recording(data, rrd)
    except KeyboardInterrupt:
        return lines + ["`validation.rrd` not written: interrupted (Ctrl-C) while writing it.", ""], True
    if not stride:
        return lines + [f"`validation.rrd` not written: nothing was validated (validation: {res.validation_source}).",
                        ""], stopped is not None
    every = "" if stride == 1 else (f", one row in {stride} of the pieces (at most {RECORDED_ROWS} rows; the "
                                    "figures have them all)")
    lines += [f"`validation.rrd` ({rrd.stat().st_size / 1e6:.2g} MB{every}): the validation replay for Rerun, "
              f"`rerun {rrd}`: the logged robot as a grey ghost with its trail, the nominal (blue) and identified "
              "(orange) predictions beside it in one 3-D view, and per wheel the logged and predicted wheel speeds "
              "(and currents where logged), on the time axis of residuals.png (each piece restarted from the "
              "logged state, its trail not joined to the one before).", ""]
    return lines, stopped is not None


def report_md(res, logs: list[str], validate: list[str], fit_file: str, plant: str,
              extras: list[str] | None = None) -> str:
    from mecanum_twin.studies.identify.outputs import correlation_table, parameter_table

    j = res.to_json()
    lines = [f"# Identification ({res.status})", "",
             f"`{PROG} identify {' '.join(logs)} --fit {fit_file} --plant {plant}"
             + (f" --validate {' '.join(validate)}" if validate else "") + "`", "",
             f"Status **{res.status}** ({res.idf.result.message}); {j['iterations']} Jacobians, {j['evaluations']} "
             f"trial points, {j['rounds']} round(s), {res.replays} replays; {res.pieces_fit} pieces fitted, "
             f"validation on {res.validation_source}; wall {res.wall_s:.3g} s, engine {res.engine_s:.3g} s.", ""]
    lines += [f"**Warning: {w}.**" for w in res.warnings] + ([""] if res.warnings else [])
    lines += ["## Parameters", "", parameter_table(res.idf), "## Correlation", "", correlation_table(res.idf),
              "## Errors (RMS of predicted - logged, in each signal's unit)", "",
              "The noise floor is each signal's noise level (the fit file's [signals], else estimated from the log's "
              "second differences: an upper bound where the signal itself curves at the sampling rate).", "",
              error_table(res)]
    lines += extras or []
    return "\n".join(lines)


def _cmd_identify(args) -> int:
    from mecanum_twin.io.errors import make_out_dir
    from mecanum_twin.io.files import atomic_write, write_json
    from mecanum_twin.cli.logs import _read_any_log
    from mecanum_twin.io.logfile import LogError
    from mecanum_twin.studies.identify.outputs import identified_toml
    from mecanum_twin.studies.identify.run import identify_logs
    from mecanum_twin.studies.identify.solve import IterationLines
    from mecanum_twin.studies.identify.spec import load_fit

    base = _nominal(args.params)
    spec = load_fit(args.fit, base, plant=args.plant)
    if spec.plant == "mujoco":
        from mecanum_twin.plants import require_plant  # noqa: PLC0415  (--help imports no plant)
        require_plant("mujoco", "--plant")

    def read(path):
        try:
            return _read_any_log(path, args.topics)
        except LogError as exc:
            msg = str(exc)
            raise LogError(msg if msg.startswith(str(path)) else f"{path}: {msg.removeprefix('log: ')}") from None

    logs = [read(p) for p in args.logs]
    vlogs = [read(p) for p in args.validate]
    from mecanum_twin.studies.identify.run import check_logs

    check_logs(logs, args.logs, spec, vlogs, args.validate, plant=args.plant, base=base)   # refuse before --out
    out = make_out_dir(args.out)
    progress = None if args.quiet else IterationLines()
    try:
        res = identify_logs(logs, spec, validate=vlogs, segment_s=args.segment, base=base, names=args.logs,
                            validate_names=args.validate, jobs=args.jobs, progress=progress)
    finally:
        if progress is not None:
            progress.close()
    header = (f"logs: {', '.join(args.logs)}; plant: {spec.plant}"
              + ("; INTERRUPTED: the best estimate so far" if res.status == "interrupted" else ""))
    atomic_write(out / "identified.toml", identified_toml(res.idf, base, header=header))
    write_json(out / "identify.json", res.to_json())
    extras, stopped = report_extras(res, out)
    atomic_write(out / "report.md", report_md(res, args.logs, args.validate, args.fit, spec.plant, extras))
    for key, e in res.idf.parameters().items():
        ci = "" if e["ci95"] is None else f" [{e['ci95'][0]:.5g}, {e['ci95'][1]:.5g}]"
        flag = "" if e["identifiable"] else f"  NOT IDENTIFIABLE: {e['reason']}"
        print(f"  {key.removeprefix('plant_params.')}: {e['nominal']:.5g} -> {e['value']:.5g}{ci}{flag}")
    if res.validation:
        print(f"  RMS in noise units: fit {res.fit['weighted']:.3g}; validation nominal "
              f"{res.validation['nominal']['weighted']:.3g}, identified {res.validation['identified']['weighted']:.3g}")
    for w in res.warnings:
        print(f"  warning: {w}")
    from mecanum_twin.studies.identify.identifiability import fit_line

    print(f"  {fit_line(res.to_json()['solver'])}; with the validation {res.wall_s:.3g} s")
    extra = [n for n in ("residuals.png", "predicted.png", "convergence.png", "validation.rrd") if (out / n).exists()]
    print(f"{res.status}: wrote {out / 'identified.toml'}, {out / 'identify.json'}, {out / 'report.md'}"
          + (f" (with {', '.join(extra)})" if extra else "") + f" ({res.wall_s:.3g} s, engine {res.engine_s:.3g} s)")
    if stopped:
        print("  interrupted (Ctrl-C) while drawing report.md's figures or writing validation.rrd: report.md says "
              "which are missing")
    if res.status == "interrupted" or stopped:
        return EXIT_INTERRUPTED
    return EXIT_OK if res.status == "converged" else EXIT_INCOMPLETE


def params_overrides(params_file: str | None) -> list[str]:
    """``run``/``compare --params FILE``: the file's ``[plant_params]`` table (identified.toml) as ``--set
    plant_params.NAME=VALUE`` overrides, checked by the scenario's declarations like any ``--set``."""
    if params_file is None:
        return []
    from mecanum_twin.io.files import toml_value
    from mecanum_twin.sim.scenario import read_params_file

    table, _ = read_params_file(params_file)      # checked here: a bad key or value named with this file
    return [f"plant_params.{k}={toml_value(v)}" for k, v in table.items()]
