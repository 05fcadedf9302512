"""The live view's screenshot in docs/live.md (docs/img/live.png), made as a user makes one: the fake robot
(``mecanum-twin live fake-robot``, the circle on the ideal plant, wheel 2's ``k_a`` -30 % at ``onset`` s) and the
session beside it (``mecanum-twin live --rrd``, the twin on the ideal plant, the scenario named: closed-loop
prediction), each its own process on a free localhost port, in real time; then the recording rendered by
Rerun's viewer in a virtual screen (``xvfb-run``, ``rerun --screenshot-to``) at the stream's end, and stored with
a palette of 256 colours (:func:`palette`: the viewer's dark theme needs no more; a quarter of the bytes).
"""
from __future__ import annotations

import json
import shutil
import socket
import subprocess
import sys
import tempfile
from pathlib import Path

from mecanum_twin.live.robot import EXAMPLE_MAP

ROOT = Path(__file__).resolve().parents[2]
SCREEN = "1600x900"
FAULTS = '[[fault]]\nkind = "k_a"\ntime = {onset}\nwheel = 2\nfactor = 0.7\n'


def _endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def palette(png: str) -> None:
    """The image at ``png`` rewritten with an adaptive palette of 256 colours (Pillow, without dithering)."""
    from PIL import Image
    with Image.open(png) as im:
        q = im.convert("RGB").quantize(colors=256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    q.save(png, optimize=True)


def run(rep, seconds: float = 9.0, onset: float = 6.5, png: str = str(ROOT / "docs" / "img" / "live.png"),
        rrd: str = "") -> int:
    """``seconds``: the stream's length; ``onset``: the fault's time; ``png``: the screenshot; ``rrd``: keep the
    recording here (default: a temporary file)."""
    rep.setting(f"{seconds:g} s of the circle, wheel 2 k_a -30 % at {onset:g} s")
    cli = [sys.executable, "-m", "mecanum_twin.cli.main", "live"]
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        (d / "map.toml").write_text(EXAMPLE_MAP)
        (d / "faults.toml").write_text(FAULTS.format(onset=onset))
        ep, rec = _endpoint(), Path(rrd) if rrd else d / "live.rrd"
        robot = subprocess.Popen(cli + ["fake-robot", "--scenario", "circle_nominal", "--topics", str(d / "map.toml"),
                                        "--faults", str(d / "faults.toml"), "--set", f"duration={seconds}",
                                        "--listen", ep], cwd=ROOT)
        try:
            session = subprocess.run(cli + ["--connect", ep, "--topics", str(d / "map.toml"), "--scenario",
                                            "circle_nominal", "--rrd", str(rec), "--out", str(d / "out"),
                                            "--timeout", "2", "--wait", "180"], cwd=ROOT)
        finally:
            robot.wait(30)
        doc = json.loads((d / "out" / "live.json").read_text())
        dets = doc["detections"]
        rep.line(f"session: {session.returncode} ({doc['ended']}), {doc['rows']} rows, "
                 f"{len(dets)} detection(s)" + (f", the first at {dets[0]['t']:.2f} s: {dets[0]['guess']}"
                                               if dets else ""))
        viewer = shutil.which("rerun", path=str(Path(sys.executable).parent)) or "rerun"
        shot = subprocess.run(["xvfb-run", "-a", "-s", f"-screen 0 {SCREEN}x24", viewer, str(rec),
                               "--window-size", SCREEN, "--screenshot-to", png], cwd=ROOT)
        if shot.returncode == 0:
            palette(png)
        rep.line(f"{png}: " + ("written" if shot.returncode == 0 else f"rerun exited {shot.returncode}"))
        return shot.returncode
