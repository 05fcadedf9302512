"""Eclipse Zenoh sessions for the live twin (the ``live`` extra): peers on explicit endpoints, multicast scouting
off, so a session reaches exactly the endpoint it is given (no network discovery; tests run on localhost).

This is the package's only module that imports ``zenoh``; :func:`require_zenoh` turns its absence into one line.
"""
from __future__ import annotations

import json
import re

from mecanum_twin.io.errors import UsageError

ENDPOINT = re.compile(r"^(tcp|udp|quic|tls)/(\[[0-9a-fA-F:]+\]|[A-Za-z0-9.\-]+):(\d{1,5})$")
INSTALL = "pip install 'mecanum-twin[live]'"


def require_zenoh():
    """The ``zenoh`` module (rosbags, which decodes the payloads, checked too), or a :class:`UsageError` saying
    what to install."""
    try:
        import rosbags  # noqa: F401
        import zenoh
    except ImportError:
        raise UsageError(f"live: the live twin needs Eclipse Zenoh and rosbags: {INSTALL}") from None
    return zenoh


def check_endpoint(option: str, text: str) -> str:
    """``text`` if it is a Zenoh endpoint ``PROTO/HOST:PORT`` (``tcp/192.168.1.20:7447``), else a UsageError."""
    m = ENDPOINT.match(text)
    if not m or not 0 < int(m.group(3)) < 65536:
        raise UsageError(f"{option} {text!r}: allowed: a Zenoh endpoint such as tcp/192.168.1.20:7447 "
                         "(tcp, udp, quic or tls; a host and a port 1-65535)")
    return text


def open_session(*, listen: str | None = None, connect: str | None = None):
    """A peer session that listens on and/or connects to the given endpoints, multicast scouting off. A peer
    that cannot reach ``connect`` yet keeps trying in the background (a robot started after the twin)."""
    zenoh = require_zenoh()
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    if listen:
        conf.insert_json5("listen/endpoints", json.dumps([listen]))
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps([connect]))
    try:
        return zenoh.open(conf)
    except Exception as exc:  # noqa: BLE001  (zenoh's ZError: an endpoint that cannot be bound or is malformed)
        where = f"--listen {listen}" if listen else f"--connect {connect}"
        raise UsageError(f"{where}: cannot open a Zenoh session: {str(exc).splitlines()[0]}") from None
