"""Robot logs (docs/logs.md): the CSV log format (:mod:`.format`) and ROS 2 bags read into it (:mod:`.bag`,
which needs the optional ``rosbags``, imported only when a bag is read)."""
from .format import (GAP_THRESHOLD_S, MAX_VOLTAGE_V, METADATA, Log, LogError, derive_speeds, read_log,
                     split_segments, unwrap_heading, write_log)

__all__ = ["GAP_THRESHOLD_S", "MAX_VOLTAGE_V", "METADATA", "Log", "LogError", "bag_to_log", "convert_bag",
           "derive_speeds", "read_log", "split_segments", "unwrap_heading", "write_log"]


def bag_to_log(bag_path, topic_map_path):
    """:func:`mecanum_twin.logs.bag.bag_to_log` (imports rosbags on first use)."""
    from .bag import bag_to_log as convert
    return convert(bag_path, topic_map_path)


def convert_bag(bag_path, topic_map_path, out_path):
    """:func:`mecanum_twin.logs.bag.convert_bag` (imports rosbags on first use)."""
    from .bag import convert_bag as convert
    return convert(bag_path, topic_map_path, out_path)
