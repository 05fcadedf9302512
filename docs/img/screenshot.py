"""Screenshot a recording as the Rerun viewer opens it: the images of docs/recording.md.

    xvfb-run -a -s "-screen 0 1600x900x24" python docs/img/screenshot.py FILE.rrd OUT.png

The viewer (the installed rerun-sdk's) fills the virtual 1600x900 screen at 1x; with
``WINIT_X11_SCALE_FACTOR=2`` in the environment it runs at 2x, i.e. an 800x450-point window (a 1600x900
screen with 200 % scaling, and what ``rerun FILE.rrd --screenshot-to OUT.png`` shows on that screen, since
its screenshots switch to 2x). Unlike ``--screenshot-to``, which shoots after a fixed number of frames, this
waits until the whole file has loaded. The PNG is reduced to 256 colours (Pillow) to keep it small.
Run it with HOME and XDG_* pointing at a scratch directory: the viewer saves its state there.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

from rerun.experimental import ViewerClient


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rrd")
    ap.add_argument("png")
    ap.add_argument("--port", type=int, default=9899)
    ap.add_argument("--settle", type=float, default=3.0, help="seconds to wait after loading (default 3)")
    args = ap.parse_args()
    out = Path(args.png).resolve()
    viewer = ViewerClient.spawn(port=args.port, hide_welcome_screen=True, detach_process=False)
    try:
        deadline = time.monotonic() + 120
        while True:                      # the viewer takes a moment to listen
            try:
                viewer.open(str(Path(args.rrd).resolve()))
                break
            except Exception:  # noqa: BLE001
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.5)
        while viewer.get_state().loading:
            if time.monotonic() > deadline:
                raise TimeoutError(f"{args.rrd}: still loading after 120 s")
            time.sleep(0.5)
        time.sleep(args.settle)          # let the plots fit their axes
        raw = out.with_suffix(".raw.png")
        viewer.save_screenshot(str(raw))
    finally:
        viewer.quit()
    from PIL import Image  # noqa: PLC0415

    Image.open(raw).convert("RGB").quantize(256).save(out, optimize=True)
    raw.unlink()
    print(f"{out}: {out.stat().st_size / 1e3:.0f} kB")


if __name__ == "__main__":
    main()
