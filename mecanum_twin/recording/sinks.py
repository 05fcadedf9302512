"""Where a recording goes: a file (written atomically), a viewer spawned here, or one elsewhere; and
opening a file in the viewer."""
from __future__ import annotations

import os
import subprocess
import sys
import uuid
from pathlib import Path

import rerun as rr

APP_ID = "mecanum-twin"
DEFAULT_GRPC_PORT = 9876
# `rerun FILE` serves the file through the viewer's own server, 1 GiB by default: too little for a 40 s compare
# of 4 runs (60 MB on disk), which then fails with "Data source finished without loading a recording"
VIEW_SERVER_MEMORY = "50%"


def has_display() -> bool:
    """A viewer window can open: always on macOS/Windows; on Linux/BSD only with X11 or Wayland."""
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def grpc_url(addr: str) -> str:
    """``host:port`` (or a full ``rerun+http://host:port/proxy`` URL) of a running viewer."""
    if "://" in addr:
        return addr
    return f"rerun+http://{addr}/proxy"


class Stream:
    """A dedicated recording stream and its sinks; a file is written under a temporary name in the same
    directory and moved onto ``path`` only by :meth:`close` (an interrupted run leaves no truncated file)."""

    def __init__(self, path: str | os.PathLike | None, spawn: bool, connect: str | None):
        self.path, self.tmp = (Path(path) if path is not None else None), None
        self.rec = rr.RecordingStream(APP_ID, recording_id=uuid.uuid4())
        sinks = []
        if self.path is not None:
            if not self.path.parent.is_dir():
                raise FileNotFoundError(2, "no such directory", str(self.path.parent))
            self.tmp = str(self.path.parent / f".{self.path.name}.{uuid.uuid4().hex[:8]}.part")
            sinks.append(rr.FileSink(self.tmp))
        urls = []
        if spawn:
            if has_display():
                rr.spawn(port=DEFAULT_GRPC_PORT, connect=False, recording=self.rec)   # (checks that rec is enabled)
                urls.append(grpc_url(f"127.0.0.1:{DEFAULT_GRPC_PORT}"))
            else:
                print("mecanum-twin: --spawn: no display (DISPLAY/WAYLAND_DISPLAY unset), not opening a viewer; "
                      "use --connect HOST:PORT to stream to a viewer elsewhere", file=sys.stderr)
        if connect is not None and grpc_url(connect) not in urls:
            urls.append(grpc_url(connect))
        sinks += [rr.GrpcSink(u) for u in urls]
        self.active = bool(sinks)
        if self.active:
            self.rec.set_sinks(*sinks)

    def close(self) -> None:
        """Flush and close every sink, then move the file into place."""
        self.rec.flush()
        self.rec.disconnect()
        if self.tmp is not None:
            os.replace(self.tmp, self.path)
            self.tmp = None

    def abort(self) -> None:
        try:
            self.rec.disconnect()
        finally:
            if self.tmp is not None:
                Path(self.tmp).unlink(missing_ok=True)
                self.tmp = None


def view(path: str) -> int:
    """Open a recording in the Rerun viewer; 1 (with a one-line hint) when there is no display, 2 if no file."""
    p = Path(path)
    if not p.is_file():
        print(f"{path}: no such recording file", file=sys.stderr)
        return 2
    if not has_display():
        print(f"no display to open a viewer here (DISPLAY/WAYLAND_DISPLAY unset): copy {p.name} to a machine with "
              f"one and run `rerun {p.name}`, or `rerun --web-viewer {p.name}` for the browser viewer",
              file=sys.stderr)
        return 1
    return subprocess.call([sys.executable, "-m", "rerun", "--server-memory-limit", VIEW_SERVER_MEMORY, str(p)])
