"""Zenoh keys of ROS 2 topics, in the two schemes a ROS 2 robot reaches Zenoh by:

* ``bridge``: zenoh-bridge-ros2dds routes topic ``/joint_states`` as key ``joint_states`` (the name without its
  leading slash); the key carries no type;
* ``rmw_zenoh``: the native middleware writes ``<domain>/<topic>/<type>/<hash>``, the type in DDS spelling
  (``sensor_msgs::msg::dds_::JointState_``) and the hash ``RIHS01_...`` (Humble writes ``TypeHashNotSupported``).

The payload is CDR in both.
"""
from __future__ import annotations

SCHEMES = ("bridge", "rmw_zenoh")
HUMBLE_HASH = "TypeHashNotSupported"


def dds_type(msgtype: str) -> str:
    """``sensor_msgs/msg/JointState`` as rmw_zenoh spells it: ``sensor_msgs::msg::dds_::JointState_``."""
    pkg, kind, name = msgtype.split("/")
    return f"{pkg}::{kind}::dds_::{name}_"


def ros_type(dds: str) -> str | None:
    """The inverse of :func:`dds_type`, or None when ``dds`` is not in that spelling."""
    parts = dds.split("::")
    if len(parts) != 4 or parts[2] != "dds_" or not parts[3].endswith("_"):
        return None
    return f"{parts[0]}/{parts[1]}/{parts[3][:-1]}"


def key_of(topic: str, msgtype: str, scheme: str, domain: int = 0) -> str:
    """The key a publisher of ``topic`` (of ``msgtype``) writes in ``scheme``."""
    name = topic.strip("/")
    if scheme == "bridge":
        return name
    return f"{domain}/{name}/{dds_type(msgtype)}/{HUMBLE_HASH}"


def subscriptions(topic: str, domain: int = 0) -> tuple[str, str]:
    """The key expressions that receive ``topic`` in either scheme (any type and hash in rmw_zenoh's)."""
    name = topic.strip("/")
    return name, f"{domain}/{name}/*/*"


def parse_key(key: str) -> tuple[str, str, str | None]:
    """``(scheme, topic, msgtype or None)`` of a received key; the type is None in the bridge's scheme, or when
    rmw_zenoh's type chunk is not in DDS spelling."""
    parts = key.split("/")
    if len(parts) >= 4 and parts[0].isdigit() and "::" in parts[-2]:
        return "rmw_zenoh", "/" + "/".join(parts[1:-2]), ros_type(parts[-2])
    return "bridge", "/" + key, None
