"""Cost of a Rerun recording: the 40 s circle (RSTSM-HGO) with and without one, and the file's size.

Per plant (ideal and the MuJoCo twin), the three alternated, best of ``repeats``, wall time end to end:

* bare:   ``simulate(sc)``;
* live:   ``simulate(sc, monitors=[LiveRecorder(path=...)])`` + ``finish`` (streams while running, as
  ``run --spawn``/``--connect`` do; here into a file so it is measured without a viewer);
* after:  ``simulate(sc)`` + ``write_recording([res], path)`` (as ``run --rrd``).

After one untimed run (the first compiles or loads the kernels). Not pinned to a core: rerun encodes and
writes on background threads, as it does in real use. The one-time
cost of a process's first recording (import rerun, build the drawing geometry from the MJCF model) is
printed apart: a CLI run pays it once. Targets: recording adds <= 20 %; a 40 s twin file < 50 MB.
"""
from __future__ import annotations

import tempfile
from pathlib import Path

from benchmarks.timer import best_of, rounds
from mecanum_twin.sim.scenario import load_scenario
from mecanum_twin.sim.simulate import simulate

TARGET_RATIO, TARGET_MB = 1.20, 50.0
QUICK = {"repeats": 1, "duration": 4.0}


def run(rep, repeats: int = 3, scenario: str = "circle", duration: float = 0.0, keep: str = "") -> int:
    over = {"method": "rstsm-hgo", **({"duration": duration} if duration else {})}
    scenarios = {p: load_scenario(scenario, {"plant": p, **over}) for p in ("ideal", "mujoco")}

    def first():
        from mecanum_twin import recording  # noqa: PLC0415  (its import is part of the one-time cost)
        for sc in scenarios.values():
            recording.robot_geometry(sc.plant_params)
        return recording
    once = best_of(first, 1)
    recording = once.value
    tmp = None if keep else tempfile.TemporaryDirectory(prefix="recording_cost-")
    out = Path(keep or tmp.name)
    out.mkdir(parents=True, exist_ok=True)
    rep.setting(f"{scenario} ({next(iter(scenarios.values())).duration:g} s), rstsm-hgo, best of {repeats}")
    rep.figure("one-time", "one-time (import rerun + geometry from the MJCF model)", once.s, "s", None, ".2f")
    rows = []
    for plant, sc in scenarios.items():
        def live(plant=plant, sc=sc):
            rec = recording.LiveRecorder(f"rstsm-hgo-{plant}", path=str(out / f"live-{plant}.rrd"), scenario=sc)
            res = simulate(sc, monitors=[rec])
            rec.finish(res)
            return res

        def after(plant=plant, sc=sc):
            res = simulate(sc)
            recording.write_recording([res], str(out / f"after-{plant}.rrd"))
            return res
        simulate(sc)        # untimed: the method's first run compiles or loads its kernels
        best = rounds({"bare": lambda sc=sc: simulate(sc), "live": live, "after": after}, repeats)
        mb = max((out / f"{m}-{plant}.rrd").stat().st_size for m in ("live", "after")) / 1e6
        r = {m: (best[m].s / best["bare"].s, best[m].cpu / best["bare"].cpu) for m in ("live", "after")}
        rows.append([plant, len(best["bare"].value.t), f"{best['bare'].s:.2f}", f"{best['live'].s:.2f}",
                     f"{r['live'][0]:.2f}", f"{r['live'][1]:.2f}", f"{best['after'].s:.2f}", f"{r['after'][0]:.2f}",
                     f"{r['after'][1]:.2f}", f"{mb:.1f}"])
        rep.figure(f"ratio {plant}", f"{plant}: recording's wall time / bare", max(v[0] for v in r.values()), "x",
                   ("<=", TARGET_RATIO), ".2f")
        if plant == "mujoco":
            rep.figure("file", "twin file", mb, "MB", ("<", TARGET_MB), ".1f")
    rep.table("cost", ["plant", "rows", "bare s", "live s", "ratio", "cpu", "after s", "ratio", "cpu", "file MB"], rows,
              "wall s: end to end, best of the repeats; ratio: wall / bare wall; cpu: the same for the process's CPU "
              "time (all threads: rerun's encoder and writer included)")
    if keep:
        rep.line(f"recordings in {out}")
    return 0
