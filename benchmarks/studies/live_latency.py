"""The live twin's transport on localhost (docs/live.md, "Measured"): the fake robot publishing the nominal circle
in real time (voltages at 1 kHz as one Float64MultiArray, joints at 500 Hz, the pose at 100 Hz, the bridge's keys)
from a thread of this process to a Zenoh peer on a free localhost port, received two ways:

* source only: :class:`~mecanum_twin.live.source.ZenohSource` decoding onto its queue, drained every 50 ms;
* the session: ``mecanum-twin live`` in this process (the twin in step on the ideal plant, the prediction ahead
  every segment, the detector), as a user runs it.

Per way: the samples sent and decoded, those lost (sent but never decoded, and the queue's drops), and two
latencies: receive-and-decode (from the sample's arrival in Zenoh's callback to its decoded message) and
source-to-decoded (from the sample's time on the robot's clock, which runs on this machine's wall clock, to its
decoded message: the transport, the robot's own lateness and the decode together). Targets: no sample lost;
receive-and-decode p99 <= 5 ms. The figures and the table go into docs/live.md between ``<!-- live_latency -->``
and ``<!-- /live_latency -->``.
"""
from __future__ import annotations

import contextlib
import io
import json
import socket
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from benchmarks.report import write_marked
from mecanum_twin.cli.main import main
from mecanum_twin.live import transport
from mecanum_twin.live.decode import Decoder
from mecanum_twin.live.robot import EXAMPLE_MAP, publish, robot_log
from mecanum_twin.live.source import Feed, Store, ZenohSource, expected_types
from mecanum_twin.logs.bag import read_topic_map

ROOT = Path(__file__).resolve().parents[2]
BLOCK = "live_latency"
TARGET_P99_MS = 5.0
QUICK = {"seconds": 4.0}


def _endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def _robot(log, tmap, ep):
    zs = transport.open_session(listen=ep)
    sent = {}
    th = threading.Thread(target=lambda: sent.update(publish(zs, log, tmap, "map", rate=1.0)), daemon=True)
    th.start()
    return th, zs, sent


def _pct(a):
    a = np.asarray(a, float)
    return float(np.percentile(a, 50)), float(np.percentile(a, 99)), float(a.max())


def source_only(log, tmap, ep) -> dict:
    dec, feed = Decoder(expected_types(tmap)), Feed()
    store = Store(dec.expected)
    zs = transport.open_session(connect=ep)
    src = ZenohSource(zs, dec, feed)
    th, rs, sent = _robot(log, tmap, ep)
    decode, e2e = [], []
    while th.is_alive() or not feed.queue.empty():
        time.sleep(0.05)
        got = feed.drain()
        store.add(got)
        decode += [s.decode_ns / 1e6 for s in got]
        e2e += [(s.arrived_ns + s.decode_ns - s.record_ns) / 1e6 for s in got]
    src.close()
    zs.close()
    rs.close()
    return {"sent": sent["samples"], "decoded": store.count, "queue_lost": feed.lost, "decode": _pct(decode),
            "e2e": _pct(e2e), "late": sent["late_rows"]}


def session(log, tmap, ep, work: Path) -> dict:
    th, rs, sent = _robot(log, tmap, ep)
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        main(["live", "--connect", ep, "--topics", str(work / "map.toml"), "--out", str(work / "s"), "--timeout",
              "1"])
    th.join(10)
    rs.close()
    doc = json.loads((work / "s" / "live.json").read_text())
    L = doc["latency_ms"]
    return {"sent": sent["samples"], "decoded": doc["samples"]["decoded"], "queue_lost": doc["samples"]["lost"],
            "decode": (L["receive_and_decode"]["p50"], L["receive_and_decode"]["p99"], L["receive_and_decode"]["max"]),
            "e2e": (L["source_to_arrival"]["p50"], L["source_to_arrival"]["p99"], L["source_to_arrival"]["max"]),
            "late": sent["late_rows"], "predict": doc["prediction"]["compute_ms"]}


def docs_block(rep) -> list[str]:
    out = [f"Made by `{rep.command}` ({rep.settings}):", ""]
    out += [f"* {f.label}: {f.text()}" + (f" (target {f.target_text()})" if f.target_text() else "")
            for f in rep.figures.values()]
    for t in rep.tables.values():
        out += ["", *t.markdown(), "", t.title]
    return out


def run(rep, seconds: float = 20.0, scenario: str = "circle_nominal", docs: str = str(ROOT / "docs" / "live.md")) -> int:
    """``seconds``: the stream's length; ``docs``: the file whose block is rewritten (``""``: none)."""
    with tempfile.TemporaryDirectory(prefix="live_latency-") as tmp:
        work = Path(tmp)
        (work / "map.toml").write_text(EXAMPLE_MAP)
        tmap = read_topic_map(work / "map.toml")
        log, _ = robot_log(scenario, [f"duration={seconds:g}"])
        rep.setting(f"{scenario}, {seconds:g} s in real time: 1 kHz voltages + 500 Hz joints + 100 Hz pose "
                    "(bridge keys), localhost")
        rows = []
        for name, fn in (("source only", lambda: source_only(log, tmap, _endpoint())),
                         ("session (ideal)", lambda: session(log, tmap, _endpoint(), work))):
            r = fn()
            lost = r["sent"] - r["decoded"] + r["queue_lost"]
            rows.append([name, r["sent"], r["decoded"], lost, f"{r['decode'][0]:.3f}", f"{r['decode'][1]:.3f}",
                         f"{r['decode'][2]:.2f}", f"{r['e2e'][0]:.2f}", f"{r['e2e'][1]:.2f}", f"{r['e2e'][2]:.1f}",
                         r["late"]])
            rep.figure(f"lost {name}", f"{name}: samples lost", lost, "", ("<=", 0), ".0f")
            rep.figure(f"p99 {name}", f"{name}: receive-and-decode p99", r["decode"][1], "ms",
                       ("<=", TARGET_P99_MS), ".3f")
            if "predict" in r:
                rep.figure("predict", "session: the 1 s prediction ahead (ideal, open loop), p50",
                           r["predict"]["p50"], "ms", ("<=", 50.0), ".1f")
        rep.table("latency", ["way", "sent", "decoded", "lost", "decode p50 ms", "p99", "max", "source-to-decoded "
                              "p50 ms", "p99", "max", "late rows"], rows,
                  "decode: arrival in Zenoh's callback to the decoded message; source-to-decoded: the sample's time "
                  "on the robot's clock to the decoded message; late rows: rows the robot published more than "
                  "10 ms after their time")
    if docs:
        rep.line(f"{docs}: block {BLOCK} " + ("rewritten" if write_marked(Path(docs), BLOCK, docs_block(rep)) else
                                              "markers not found: left alone"))
    return 0
