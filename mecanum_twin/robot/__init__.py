"""A robot's own description brought to the twin (docs/robot.md): a URDF of a four-Mecanum base read into the
``[params]`` it determines and a topic-map skeleton with its wheel joints (:mod:`.urdf`)."""
from mecanum_twin.robot.urdf import RobotDescription, URDFError, Wheel, read_urdf, topic_map_fields, write_robot

__all__ = ["RobotDescription", "URDFError", "Wheel", "read_urdf", "topic_map_fields", "write_robot"]
