"""``python -m benchmarks``: argument parsing only; the measurements are the modules named below."""
from __future__ import annotations

import argparse
import importlib
import inspect
import os
import sys
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")   # the benchmarks choose their threads; no BLAS threads on top
os.environ.setdefault("OMP_NUM_THREADS", "1")

SPEED = ("loop", "batch", "twin", "replay", "identify", "sweep", "tune", "ideal", "drive")
STUDIES = ("fidelity", "cross_machine", "dcmotor", "excite_slip", "identify_checks", "identify_coverage",
           "replay_gap", "recording_cost", "ideal_table", "odometry", "live_detect", "live_latency",
           "identify_speed_coverage", "identify_speed_fisher", "live_screenshot")


def _module(kind: str, name: str):
    return importlib.import_module({"speed": f"benchmarks.speed.{name}", "study": f"benchmarks.studies.{name}",
                                    "startup": "benchmarks.startup", "numbers": "benchmarks.numbers",
                                    "docs": "benchmarks.docs"}[kind])


def _fail(msg: str):
    print(f"python -m benchmarks: {msg}", file=sys.stderr)
    raise SystemExit(2)


def _value(name: str, text: str, default):
    kind = type(default)
    try:
        if kind is bool:
            if text.lower() not in ("1", "0", "true", "false", "yes", "no"):
                raise ValueError
            return text.lower() in ("1", "true", "yes")
        if kind in (list, tuple):
            item = type(default[0]) if default else str
            return kind(item(x) for x in text.split(",") if x)
        return kind(text)
    except ValueError:
        _fail(f"--{name.replace('_', '-')} {text!r}: not a {kind.__name__}")


def options(fn, tokens: list[str], where: str) -> dict:
    """``--name VALUE`` / ``--flag`` / ``--name=VALUE`` tokens as keyword arguments of ``fn`` (typed by its
    defaults); other tokens go to its ``paths`` argument if it has one."""
    params = {n: p.default for n, p in inspect.signature(fn).parameters.items() if n != "rep"}
    allowed = ", ".join(f"--{n.replace('_', '-')}" for n in params if n != "paths") or "none"
    out, paths, i = {}, [], 0
    while i < len(tokens):
        tok = tokens[i]
        i += 1
        if not tok.startswith("--"):
            if "paths" not in params:
                _fail(f"{where}: unexpected argument {tok!r}; options: {allowed}")
            paths.append(tok)
            continue
        name, eq, text = tok[2:].partition("=")
        key = name.replace("-", "_")
        if key not in params or key == "paths":
            _fail(f"{where}: unknown option {tok.split('=')[0]}; allowed: {allowed}")
        default = params[key]
        if isinstance(default, bool) and not eq:
            out[key] = True
            continue
        if not eq:
            if i >= len(tokens):
                _fail(f"{where}: {tok} needs a value")
            text, i = tokens[i], i + 1
        out[key] = _value(key, text, default)
    if paths:
        out["paths"] = paths
    return out


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    ap = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__.splitlines()[0])
    ap.add_argument("kind", choices=("speed", "startup", "study", "numbers", "docs"))
    ap.add_argument("name", nargs="?", help=f"speed: {', '.join(SPEED)}; study: {', '.join(STUDIES)}")
    ap.add_argument("--quick", action="store_true", help="fewer repeats, shorter runs (the output says so)")
    ap.add_argument("--json", metavar="FILE", help="write the report here (default: out/bench/KIND-NAME.json)")
    args, rest = ap.parse_known_args(argv)
    if args.kind in ("speed", "study"):
        names = SPEED if args.kind == "speed" else STUDIES
        if args.name not in names:
            _fail(f"{args.kind} {args.name or ''}: allowed: {', '.join(names)}".replace("  ", " "))
    elif args.name is not None:
        rest.insert(0, args.name)
        args.name = None
    mod = _module(args.kind, args.name)
    where = " ".join(x for x in (args.kind, args.name) if x)
    opts = {**(getattr(mod, "QUICK", {}) if args.quick else {}), **options(mod.run, rest, where)}

    from benchmarks.machine import line, load, record   # noqa: PLC0415  (after the options are checked)
    from benchmarks.report import OUT, Report, write_json   # noqa: PLC0415

    rec = record()
    command = "python -m benchmarks " + " ".join(argv)
    print(f"{line(rec)}; load average {load():.2f}", flush=True)
    rep = Report(command)
    rc = mod.run(rep, **opts) or 0
    out = Path(args.json) if args.json else OUT / f"{where.replace(' ', '-')}.json"
    if args.kind != "docs":
        print(f"wrote {write_json(out, [rep], rec)}")
    return rc


if __name__ == "__main__":
    sys.exit(main())
