"""The odometry calibration from encoders and a motion-capture pose (docs/calibration.md, "Odometry from encoders
and a pose"), on logs the twin made of a robot whose geometry is not the nominal one.

1. The twin (``mecanum-twin run --plant mujoco``, the scenario's closed loop on the nominal [params]) drives a
   robot whose plant has ``r`` 3 % above nominal, ``l_1`` 0.01 m longer, roller bearings with viscous friction
   and a floor friction of 0.7 (``--set plant_params.*``), ideal encoders: ``eight`` (80 s) is the fit log,
   ``waypoints`` (30 s, another seed) the held-out log; each ``--log-out``.
2. Each becomes an encoder-only log (``studies.odometry.testlogs.encoder_only``): 100 Hz rows, no voltage, the
   encoders 30 ms late, wheel 2's encoder counting 0.98 of its turns, 4096 counts per turn, the pose with
   0.5 mm / 0.5 mm / 2 mrad white noise (seeded; ``noise_seeds`` realizations, the first written).
3. ``mecanum-twin odometry fit.csv --holdout hold.csv --counts 4096``: the held-out position errors (RMS, end)
   with the nominal geometry, the plain two-parameter fit and the full calibration, against the targets (the
   full calibration at least 3x below nominal, and no worse than the plain fit).
4. ``mecanum-twin replay hold.csv --kinematic --plant both`` with the nominal geometry and with odometry.toml:
   the kinematic replay on the ideal model and on the twin (the wheels servoed).
5. The same calibration and validation (``studies.odometry.run.calibrate_log``) over every noise realization: the
   ratios' smallest and median values (the targets hold for each, or the report says for how many).
"""
from __future__ import annotations

import contextlib
import io
import json
import tempfile
from pathlib import Path

import numpy as np

from mecanum_twin.cli.main import main
from mecanum_twin.io.logfile import read_log, write_log
from mecanum_twin.model.params import Params
from mecanum_twin.studies.odometry.run import TARGET_RATIO, calibrate_log
from mecanum_twin.studies.odometry.testlogs import encoder_only

TRUTH = {"r": 0.0515, "l_1": 0.23, "roller_damping": 0.002, "floor_friction": 0.7}
ENCODERS = dict(every=10, time_offset=0.03, encoder_scale=(1.0, 0.98, 1.0, 1.0), counts_per_turn=4096,
                pose_noise=(5e-4, 5e-4, 2e-3))
RUNS = {"fit": ("eight", 80.0, 0), "hold": ("waypoints", 30.0, 1)}
QUICK = {"seconds": 0.5, "noise_seeds": 2}


def _quiet(argv) -> str:
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(argv)
    assert rc == 0, argv
    return buf.getvalue()


def run(rep, seconds: float = 1.0, noise_seeds: int = 8, out: str = "") -> int:
    """``seconds``: the runs' lengths as a fraction of the defaults'; ``noise_seeds``: the noise realizations of
    step 5; ``out``: keep the files there."""
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(out or tmp)
        work.mkdir(parents=True, exist_ok=True)
        sets = [a for k, v in TRUTH.items() for a in ("--set", f"plant_params.{k}={v}")]
        rep.setting(f"twin plant: {', '.join(f'{k} = {v}' for k, v in TRUTH.items())}; encoder-only logs: {ENCODERS}")
        twins = {}
        for name, (scenario, length, seed) in RUNS.items():
            twin = work / f"{name}_twin.csv"
            _quiet(["run", scenario, "--plant", "mujoco", "--quiet", "--set", f"duration={length * seconds:g}",
                    "--set", f"seed={seed}", *sets, "--log-out", str(twin), "--out", str(work / f"{name}_run")])
            twins[name] = read_log(twin)
            write_log(work / f"{name}.csv", encoder_only(twins[name], seed=_noise_seed(name, 0), **ENCODERS))
            rep.line(f"{name}: {scenario}, {length * seconds:g} s on the twin -> {work / f'{name}.csv'}")
        _quiet(["odometry", str(work / "fit.csv"), "--holdout", str(work / "hold.csv"), "--counts", "4096",
                "--out", str(work / "cal")])
        got = json.loads((work / "cal" / "odometry.json").read_text())
        f, pl = got["full"], got["plain"]
        true_radii = [TRUTH["r"] / s for s in ENCODERS["encoder_scale"]]
        rep.table("fitted", ["", "truth", "nominal", "plain fit", "full calibration"], [
            ["wheel radii [m]", " ".join(f"{v:.5f}" for v in true_radii), "0.05000", f"{pl['r']:.5f}",
             " ".join(f"{v:.5f}" for v in f["wheel_radii"])],
            ["l_1 + l_2 [m]", f"{TRUTH['l_1'] + 0.35:.4f}", "0.5700", f"{pl['l_1 + l_2']:.4f}", f"{f['l_1 + l_2']:.4f}"],
            ["time offset [ms]", f"{ENCODERS['time_offset'] * 1e3:g}", "0", "0",
             f"{f['time_offset'] * 1e3:.3g} (cross-correlation {f['time_offset_xcorr'] * 1e3:.3g})"],
            ["lateral slip k_y", "-", "1", "1", f"{f['slip'][1]:.4f}"],
            ["counts per turn (radius nominal)", "4096 / 0.98 on wheel 2", "4096", "-",
             " ".join(f"{v:.0f}" for v in f["counts_per_turn"])]], title="the fit log's estimates")
        rep.line(f"the fit: {f['evaluations']} evaluations, {f['wall_s']:.3g} s; {f['windows']} windows")
        s = got["slip"]
        rep.line("slip figures on the fit log (measured / wheels' motion): nominal geometry "
                 + ", ".join(f"{k} {v:.4f}" for k, v in s["nominal"].items()) + "; calibrated "
                 + ", ".join(f"{k} {v:.4f}" for k, v in s["full"].items()))
        h = got["holdout"]["errors"]
        rep.table("holdout", ["held-out position error", "nominal", "plain fit (r, l_1 + l_2)", "full calibration"],
                  [["RMS [m]", *(f"{h[n]['position_rms']:.4g}" for n in ("nominal", "plain", "full"))],
                   ["at the end [m]", *(f"{h[n]['position_end']:.4g}" for n in ("nominal", "plain", "full"))],
                   ["heading RMS [rad]", *(f"{h[n]['heading_rms']:.4g}" for n in ("nominal", "plain", "full"))]],
                  title=f"held-out log ({h['full']['segments'][0]['path_length']:.3g} m of path)")
        rep.figure("rms_ratio", "nominal / full, RMS", h["nominal"]["position_rms"] / h["full"]["position_rms"], "x",
                   (">=", TARGET_RATIO))
        rep.figure("end_ratio", "nominal / full, at the end", h["nominal"]["position_end"] / h["full"]["position_end"],
                   "x", (">=", TARGET_RATIO))
        rep.figure("rms_vs_plain", "full / plain, RMS", h["full"]["position_rms"] / h["plain"]["position_rms"], "",
                   ("<=", 1.0))
        rep.figure("end_vs_plain", "full / plain, at the end", h["full"]["position_end"] / h["plain"]["position_end"],
                   "", ("<=", 1.0))
        rows = []
        for label, extra in (("nominal", []), ("calibrated", ["--params", str(work / "cal" / "odometry.toml")])):
            _quiet(["replay", str(work / "hold.csv"), "--kinematic", "--plant", "both", *extra,
                    "--out", str(work / f"kr_{label}")])
            k = json.loads((work / f"kr_{label}" / "kinematic.json").read_text())
            rows += [[f"{label}, {p}", f"{k[p]['position_rms']:.4g}", f"{k[p]['position_end']:.4g}",
                      f"{k[p]['heading_rms']:.4g}"] for p in ("ideal", "mujoco")]
        rep.table("kinematic", ["replay --kinematic of the held-out log", "position RMS [m]", "at the end [m]",
                                "heading RMS [rad]"], rows,
                  title="the kinematic replay: ideal model (eq. 4) and the twin (wheels servoed)")
        ratios = []
        for k in range(noise_seeds):
            logs = {n: encoder_only(twins[n], seed=_noise_seed(n, k), **ENCODERS) for n in RUNS}
            t = calibrate_log(logs["fit"], Params(), logs["hold"])["holdout"]["targets"]
            ratios.append((t["rms_ratio_nominal_over_full"], t["end_ratio_nominal_over_full"], t["met"]))
        r = np.array([x[:2] for x in ratios])
        met = sum(x[2] for x in ratios)
        rep.line(f"over {noise_seeds} noise realizations (fit and held-out logs' encoders and pose): nominal / full "
                 f"RMS min {r[:, 0].min():.3g}x, median {np.median(r[:, 0]):.3g}x; at the end min {r[:, 1].min():.3g}x, "
                 f"median {np.median(r[:, 1]):.3g}x; every target met in {met} of {noise_seeds}")
        rep.figure("rms_ratio_min", "nominal / full, RMS, smallest over the realizations", r[:, 0].min(), "x",
                   (">=", TARGET_RATIO))
        rep.figure("end_ratio_min", "nominal / full, at the end, smallest over the realizations", r[:, 1].min(), "x",
                   (">=", TARGET_RATIO))
        rep.data["ratios"] = [list(x) for x in ratios]
    return 0


def _noise_seed(name: str, k: int) -> int:
    return 1000 * k + (10 if name == "fit" else 11)
