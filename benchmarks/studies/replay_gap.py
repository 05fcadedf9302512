"""The twin-versus-ideal gap by replay (docs/logs.md, "Replay"), beside docs/fidelity.md's own route.

1. A steady voltage program for each direction of docs/fidelity.md section 1 (``U = (D / gain) E v``, the
   ideal model's steady state for ``v`` = v_x 0.15 m/s, v_y 0.15 m/s, omega 0.5 rad/s in the robot frame),
   played open loop on the twin for 2 s (``mecanum-twin run`` of a ``controller.kind = "program"`` scenario,
   no disturbance), then ``mecanum-twin replay RUN --plant ideal``: the twin's mean speed over the last 1.5 s
   over the ideal model's, from replay.csv. fidelity.md measures the same ratio against the commanded speed.
2. The circle in closed loop on the twin (``run circle --plant mujoco --set duration=10``) replayed on the
   ideal model: replay.json's errors.
"""
from __future__ import annotations

import contextlib
import io
import json
import math
import tempfile
from pathlib import Path

import numpy as np

from mecanum_twin.cli.main import main
from mecanum_twin.logs import Log, write_log
from mecanum_twin.model.params import E_matrix, Params

DIRECTIONS = {"v_x = 0.15": (0.15, 0.0, 0.0), "v_y = 0.15": (0.0, 0.15, 0.0), "omega_z = 0.5": (0.0, 0.0, 0.5)}
SCENARIO = """name = "steady"
plant = "mujoco"
duration = 2.0
[controller]
kind = "program"
file = "program.csv"
[observer]
kind = "exact"
[disturbance]
kind = "none"
[initial]
pose = [0.0, 0.0, 1.5707963267948966]
"""


def _quiet(argv):
    with contextlib.redirect_stdout(io.StringIO()):
        rc = main(argv)
    assert rc == 0, argv


def steady_gain(work: Path, name: str, v) -> float:
    p = Params()
    U = (p.motor_damping / p.motor_gain) * (E_matrix(p) @ np.asarray(v))
    t = np.arange(2001) * 1e-3
    d = work / name.replace(" ", "").replace("=", "_")
    d.mkdir()
    write_log(d / "program.csv", Log(t, np.tile(U, (len(t), 1))))
    (d / "steady.toml").write_text(SCENARIO)
    _quiet(["run", str(d / "steady.toml"), "--out", str(d / "twin")])
    _quiet(["replay", str(d / "twin"), "--plant", "ideal", "--out", str(d / "replay")])
    tab = np.genfromtxt(d / "replay" / "replay.csv", delimiter=",", names=True)
    k = int(np.searchsorted(tab["t"], 0.5))
    if v[2]:     # the heading's change
        return (tab["theta"][-1] - tab["theta"][k]) / (tab["ideal_theta"][-1] - tab["ideal_theta"][k])

    def dist(cx, cy):   # the distance covered (at theta = pi/2 the robot frame is the world's)
        return math.hypot(tab[cx][-1] - tab[cx][k], tab[cy][-1] - tab[cy][k])
    return dist("x", "y") / dist("ideal_x", "ideal_y")


def run(rep, out: str = "") -> int:
    """``out``: keep the runs there (default: a temporary directory)."""
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(out or tmp)
        work.mkdir(parents=True, exist_ok=True)
        rep.line("1. steady voltages, 2 s, twin's mean speed over [0.5, 2] s / the ideal model's (replay)")
        for name, v in DIRECTIONS.items():
            rep.figure(f"gain {name}", f"{name}: twin / ideal", steady_gain(work, name, v), "", None, ".4f")
        circle = work / "circle"
        _quiet(["run", "circle", "--plant", "mujoco", "--set", "duration=10", "--out", str(circle / "twin")])
        _quiet(["replay", str(circle / "twin"), "--plant", "ideal", "--out", str(circle / "replay")])
        got = json.loads((circle / "replay" / "replay.json").read_text())
        rep.line("2. circle, closed loop on the twin, 10 s, replayed open loop on the ideal model (replay.json)")
        for sig, e in got["ideal"].items():
            rep.line(f"   {sig:6s} rms {e['rms_error']:.3g}  max {e['max_error']:.3g}  ({e['rms_error_pct']:.3g} % of RMS)")
        rep.line(f"   pose drift at 10 s: {got['pose_drift']['ideal'][-1]['distance']:.3g} m; "
                 f"log noise w1 {got['log_noise']['w1']:.2g} rad/s")
    return 0
