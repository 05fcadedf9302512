"""``mecanum-twin sweep``: many runs of one base scenario, on local cores or a Ray cluster.

    mecanum-twin sweep SWEEP.toml [--backend local|ray] [--address ADDR] [--jobs N] [--max-runs N] [--out DIR]
                      [--resume]

SWEEP is a sweep file (docs/sweeps.md) or the name of a shipped one (``payload_mass``, ``eps_noise``,
``mass_mc``). Writes ``DIR/runs.csv``, ``DIR/summary.csv``, ``DIR/sweep.json``, ``DIR/findings.md`` and prints the summary
table and the findings. The batches run
through :mod:`mecanum_twin.sim.runner`.
Exit 0 done, 1 some runs diverged or failed (recorded in the files) or batches were lost, 2 bad input,
130 interrupted (finished runs are on disk: ``--resume`` runs the rest).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from mecanum_twin.io.errors import EXIT_INCOMPLETE, EXIT_INTERRUPTED, EXIT_OK, PROG, UsageError, count_arg
from mecanum_twin.io.errors import report_error as _error
from mecanum_twin.sim.runner import BackendError, add_backend_options, add_max_runs_option, check_backend, max_runs_kwargs
from mecanum_twin.sim.scenario import ScenarioError, parse_value
from mecanum_twin.studies.sweep.spec import MAX_BATCH, MIN_BATCHES, SweepError, shipped_sweeps


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "sweep",
        description="Run every run of a sweep file (grids, zipped lists and Monte Carlo draws over scenario "
                    "keys, for several methods and plants) in batches spread over worker processes or Ray "
                    "tasks; write DIR/runs.csv (one row per run), DIR/summary.csv (per method, plant and grid "
                    "point) and DIR/sweep.json, and print the summary. Shipped sweeps: "
                    f"{', '.join(shipped_sweeps())}. Exit 1 if runs diverged or failed (recorded), 2 on bad "
                    "input, 130 interrupted (--resume finishes it).")
    p.add_argument("sweep", metavar="SWEEP", help="sweep file (TOML, docs/sweeps.md) or a shipped sweep's name")
    add_backend_options(p, "sweep")
    add_max_runs_option(p)
    p.add_argument("--jobs", type=count_arg, metavar="N", help="worker processes, or the local Ray's CPUs "
                                                               "(default: the core count)")
    p.add_argument("--batch-size", type=count_arg, metavar="N",
                   help=f"runs per batch (default: the file's batch_size, else at most {MAX_BATCH} and at least "
                        f"{MIN_BATCHES} batches in all)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="fix a scenario key for every run, as the file's [set] (duration=4 for a quick look); "
                        "VALUE is a TOML value; repeat for several keys")
    p.add_argument("--params", metavar="FILE.toml", help="the plant's parameters from a file's [plant_params] table "
                   "(as identify writes: identified.toml), applied to the base scenario before the sweep's keys")
    p.add_argument("--out", metavar="DIR", help="output directory (default: runs/sweep-<name>)")
    p.add_argument("--resume", action="store_true",
                   help="run only the runs missing in DIR (an interrupted sweep of the same file)")
    p.add_argument("--claims", action="store_true",
                   help="also judge the paper's accuracy and ranking claims at every grid point: DIR/claims.md "
                        "and one heat map per claim (DIR/claims/, needs matplotlib); e.g. with paper_conditions")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=main)
    return p


def _claims(out: Path) -> None:
    from mecanum_twin.io import files as outputs
    from mecanum_twin.studies.reproduction.figures import MissingMatplotlib
    from mecanum_twin.studies.sweep.claims import claim_regions, claims_markdown, heatmaps

    reg = claim_regions(out)
    md = claims_markdown(reg)
    outputs.atomic_write(out / "claims.md", md)
    print("\n".join(line.replace("**", "") for line in md.splitlines() if line.startswith("* ")))
    try:
        figs = heatmaps(reg, out / "claims")
        print(f"wrote {out}/claims.md and {len(figs)} heat maps in {out}/claims/")
    except MissingMatplotlib as exc:
        print(f"wrote {out}/claims.md (no heat maps: {exc})")


def _apply_params(sweep, params_file: str | None) -> None:
    """``--params FILE``: the file's ``[plant_params]`` into the base scenario, so the sweep's [set], grids and
    draws (relative ones included) and ``--set`` apply on top of it, as on ``run``."""
    from mecanum_twin.cli.identify import params_overrides
    from mecanum_twin.studies.sweep.expand import set_key

    for item in params_overrides(params_file):
        k, v = item.split("=", 1)
        set_key(sweep.base_raw, k, parse_value(v), str(params_file), f"--params {params_file}")


def main(args) -> int:
    from mecanum_twin.studies.sweep.outputs import format_summary, incomplete_message, read_findings
    from mecanum_twin.studies.sweep.run import run_sweep
    from mecanum_twin.studies.sweep.spec import load_sweep

    try:
        check_backend(args.backend, args.address)
        sweep = load_sweep(args.sweep, **max_runs_kwargs(args))
        _apply_params(sweep, args.params)
        for item in args.overrides:
            if "=" not in item:
                return _error(f"--set: {item!r}: expected KEY=VALUE, e.g. duration=4")
            k, v = item.split("=", 1)
            sweep.fix(k.strip(), parse_value(v.strip()))
        out = Path(args.out) if args.out else Path("runs") / f"sweep-{sweep.name}"
        if not args.quiet:
            print(f"sweep {sweep.name}: base {sweep.base_path.name}, methods {', '.join(sweep.methods)}, plants "
                  f"{', '.join(sweep.plants)}; backend {args.backend}", file=sys.stderr)
        res = run_sweep(sweep, out, backend=args.backend, jobs=args.jobs, address=args.address,
                        resume=args.resume, batch_size=args.batch_size, progress=not args.quiet)
    except (SweepError, ScenarioError, BackendError, UsageError) as exc:
        return _error(str(exc))
    except KeyboardInterrupt:
        print(f"\n{PROG}: sweep interrupted; the finished runs are on disk: run the same command with --resume "
              "to run only the missing ones", file=sys.stderr)
        return EXIT_INTERRUPTED
    except OSError as exc:
        return _error(f"--out {args.out or 'runs/'}: cannot write: {exc.strerror or exc}")

    grid_keys = [k for ax in sweep.axes for k in ax]
    n = len(res.plan.runs)
    print(f"sweep {sweep.name}: {n} runs in {len(res.plan.batches)} batches ({res.ran} run now in "
          f"{res.wall_s:.1f} s, {res.ran / res.wall_s if res.wall_s > 0 else 0:.3g} runs/s)")
    print(format_summary(res.summary, grid_keys))
    print(f"wrote {out}/runs.csv, summary.csv, sweep.json, findings.md")
    print(read_findings(out)["text"])
    code = EXIT_OK
    if res.failed:
        kinds = {}
        for r in res.failed:
            kinds[r["status"]] = kinds.get(r["status"], 0) + 1
        print(f"{PROG}: {len(res.failed)} of {n} runs did not complete ("
              + ", ".join(f"{v} {k}" for k, v in sorted(kinds.items())) + "; reasons in runs.csv)", file=sys.stderr)
        print(f"{PROG}: {incomplete_message(read_findings(out), f'{out}/findings.md')}", file=sys.stderr)
        code = EXIT_INCOMPLETE
    if args.claims:
        _claims(out)
    if res.lost:
        print(f"{PROG}: {len(res.lost)} batches were lost ({res.lost[0][1]}); run again with --resume",
              file=sys.stderr)
        code = EXIT_INCOMPLETE
    return code
