"""CDR payloads into ROS 2 messages with rosbags' typestore (Humble's message definitions), and every payload
that could not be used counted by topic and reason, never fatal.

A sample's record time (what a bag's record time is to ``log convert``): the publisher's source timestamp from
rmw_zenoh's attachment when the sample carries one (Humble's layout: int64 sequence number, int64 source time in
ns since the epoch, the 16-byte publisher GID), else the time it arrived here. The topic map's ``stamp =
"header"`` takes ``header.stamp`` instead, as for bags.
"""
from __future__ import annotations

import struct
import time
from collections import Counter

ATTACHMENT = struct.Struct("<qqB16s")   # sequence number, source timestamp [ns], the GID's length (16), the GID
GID_LENGTH = 16


def attachment(seq: int, source_ns: int, gid: bytes = bytes(GID_LENGTH)) -> bytes:
    """rmw_zenoh's (Humble) attachment of a sample: its sequence number, its source time, its publisher's GID."""
    return ATTACHMENT.pack(seq, source_ns, GID_LENGTH, gid)


def source_time(att: bytes | None) -> int | None:
    """The source timestamp [ns] of an rmw_zenoh attachment, or None when ``att`` is not one."""
    if att is None or len(att) != ATTACHMENT.size:
        return None
    _, ns, n, _ = ATTACHMENT.unpack(att)
    return ns if n == GID_LENGTH and ns > 0 else None


class Decoder:
    """Decodes the payloads of the topics in ``expected`` (topic -> the message types allowed on it, the first
    one assumed where the key names none: the bridge's scheme). ``counts[(topic, reason)]``: payloads not
    decoded, ``reason`` one of ``wrong_type`` (the key names another type), ``malformed`` (the CDR does not decode
    as the type), ``unknown_type`` (a type the typestore lacks)."""

    def __init__(self, expected: dict[str, tuple[str, ...]]):
        from rosbags.typesys import Stores, get_typestore

        self.typestore = get_typestore(Stores.ROS2_HUMBLE)
        self.expected = expected
        self.counts: Counter = Counter()
        self.received: Counter = Counter()
        self.warm_s = self.warm()

    def warm(self) -> float:
        """Decode one message of each expected type now: the first decode of a type builds its deserializer
        (tens of ms), which must not fall on the first live sample. Returns the seconds it took."""
        t0 = time.perf_counter()
        for msgtype in {m for types in self.expected.values() for m in types}:
            self.typestore.deserialize_cdr(self.typestore.serialize_cdr(self.default(msgtype), msgtype), msgtype)
        return time.perf_counter() - t0

    def default(self, msgtype: str):
        """A message of ``msgtype`` with every field zero or empty (a built message's start)."""
        cls = self.typestore.types[msgtype]
        fields = self.typestore.fielddefs[msgtype][1]     # (name, (kind, detail)) per field
        return cls(**{name: self._zero(desc) for name, desc in fields})

    def _zero(self, desc):
        import numpy as np

        kind, rest = desc[0], desc[1]
        if kind == 1:     # a base type
            return "" if rest[0] == "string" else (False if rest[0] == "bool" else 0)
        if kind == 2:     # a message
            return self.default(rest)
        if kind == 3:     # an array of fixed length
            return np.zeros(rest[1]) if rest[0][0] == 1 and rest[0][1][0] != "string" else \
                [self._zero(rest[0])] * rest[1]
        return np.zeros(0) if rest[0][0] == 1 and rest[0][1][0] != "string" else []

    def decode(self, topic: str, msgtype: str | None, raw: bytes):
        """``(msgtype, message)`` of one payload on ``topic``, or None (counted) when it cannot be used."""
        self.received[topic] += 1
        allowed = self.expected[topic]
        if msgtype is None:
            msgtype = allowed[0]
        elif msgtype not in allowed:
            self.counts[(topic, "wrong_type")] += 1
            return None
        try:
            return msgtype, self.typestore.deserialize_cdr(raw, msgtype)
        except Exception:  # noqa: BLE001  (rosbags raises several kinds on a bad payload: all mean malformed)
            self.counts[(topic, "malformed")] += 1
            return None

    def serialize(self, msg, msgtype: str) -> bytes:
        return bytes(self.typestore.serialize_cdr(msg, msgtype))
