"""Cost of a Rerun recording: the 40 s circle (RSTSM-HGO) with and without one, and the file's size.

    python benchmarks/recording_cost.py [--repeats 3] [--scenario scenarios/circle.toml] [--keep DIR]

Per plant (ideal and the MuJoCo twin), all in this one run,
alternating, best of ``--repeats`` (other load only ever slows a run down, so the minimum is the least
disturbed figure), wall time end to end:

* bare:   ``simulate(sc)``;
* live:   ``simulate(sc, monitors=[LiveRecorder(path=...)])`` + ``finish`` (streams while running, as
  ``run --spawn``/``--connect`` do; here into a file so it is measured without a viewer);
* after:  ``simulate(sc)`` + ``write_recording([res], path)`` (as ``run --rrd``).

Not pinned to a core: rerun encodes and writes on background threads, as it does in real use. The one-time
cost of a process's first recording (import rerun, build the drawing geometry from the MJCF model) is
printed apart: a CLI run pays it once. Targets: recording adds <= 20 %; a 40 s twin file < 50 MB.
"""
from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

TARGET_RATIO, TARGET_MB = 1.20, 50.0
ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--scenario", default=str(ROOT / "scenarios" / "circle.toml"))
    ap.add_argument("--keep", metavar="DIR", help="keep the recordings here (default: a temporary directory)")
    args = ap.parse_args()

    from mecanum_twin.sim.scenario import load_scenario
    from mecanum_twin.sim.simulate import simulate

    plants = ["ideal", "mujoco"]
    scenarios = {p: load_scenario(args.scenario, {"plant": p, "method": "rstsm-hgo"}) for p in plants}

    t0 = time.perf_counter()
    from mecanum_twin import recording
    for sc in scenarios.values():
        recording.robot_geometry(sc.plant_params)
    one_time = time.perf_counter() - t0

    tmp = None if args.keep else tempfile.TemporaryDirectory(prefix="recording_cost-")
    out = Path(args.keep or tmp.name)
    out.mkdir(parents=True, exist_ok=True)
    print(f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores; {args.scenario}, rstsm-hgo, "
          f"best of {args.repeats}")
    print(f"one-time (import rerun + geometry from the MJCF model): {one_time:.2f} s")
    print("wall s: end to end, best of the repeats; ratio: wall / bare wall; cpu: the same for the process's CPU time "
          "(all threads: rerun's encoder and writer included), less disturbed by other load than wall time")
    print(f"{'plant':7s} {'rows':>6s} {'bare s':>7s} {'live s':>7s} {'ratio':>6s} {'cpu':>6s} {'after s':>8s} "
          f"{'ratio':>6s} {'cpu':>6s} {'file MB':>8s}")
    ok = True
    for plant, sc in scenarios.items():
        best: dict[str, tuple[float, float]] = {}

        def keep(name, wall, cpu):
            w, c = best.get(name, (float("inf"), float("inf")))
            best[name] = (min(w, wall), min(c, cpu))

        for _ in range(args.repeats):
            for mode in ("bare", "live", "after"):
                t, c = time.perf_counter(), time.process_time()
                if mode == "live":
                    rec = recording.LiveRecorder(f"rstsm-hgo-{plant}", path=str(out / f"live-{plant}.rrd"), scenario=sc)
                    res = simulate(sc, monitors=[rec])
                    rec.finish(res)
                else:
                    res = simulate(sc)
                    if mode == "after":
                        recording.write_recording([res], str(out / f"after-{plant}.rrd"))
                keep(mode, time.perf_counter() - t, time.process_time() - c)
        mb = max((out / f"{m}-{plant}.rrd").stat().st_size for m in ("live", "after")) / 1e6
        ratios = {m: (best[m][0] / best["bare"][0], best[m][1] / best["bare"][1]) for m in ("live", "after")}
        ok &= max(r[0] for r in ratios.values()) <= TARGET_RATIO and (plant != "mujoco" or mb < TARGET_MB)
        print(f"{plant:7s} {len(res.t):6d} {best['bare'][0]:7.2f} {best['live'][0]:7.2f} {ratios['live'][0]:6.2f} "
              f"{ratios['live'][1]:6.2f} {best['after'][0]:8.2f} {ratios['after'][0]:6.2f} {ratios['after'][1]:6.2f} "
              f"{mb:8.1f}")
    print(f"targets: ratio <= {TARGET_RATIO:.2f}, twin file < {TARGET_MB:g} MB: {'met' if ok else 'NOT met'}")
    if args.keep:
        print(f"recordings in {out}")


if __name__ == "__main__":
    main()
