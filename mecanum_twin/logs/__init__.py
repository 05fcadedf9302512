"""Robot logs (docs/logs.md): the CSV log format (:mod:`.format`) and ROS 2 bags read into it (:mod:`.bag`,
which imports the optional ``rosbags`` only when a bag is read); identification programs (:mod:`.excite`) and
their open-loop playback (:mod:`.playback`)."""
from mecanum_twin.logs.bag import bag_to_log, convert_bag, read_topic_map
from mecanum_twin.io.logfile import (GAP_THRESHOLD_S, MAX_VOLTAGE_V, METADATA, Log, LogError, derive_speeds, read_log,
    split_segments, unwrap_heading, write_log)
from mecanum_twin.logs.excite import ExcitationError, excitation, write_experiment
from mecanum_twin.blocks.playback import VoltageProgram

__all__ = ["GAP_THRESHOLD_S", "MAX_VOLTAGE_V", "METADATA", "Log", "LogError", "bag_to_log", "convert_bag",
           "ExcitationError", "VoltageProgram", "derive_speeds",
           "excitation", "read_log", "write_experiment", "read_topic_map", "split_segments", "unwrap_heading", "write_log"]
