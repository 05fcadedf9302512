"""The ROS 2 messages of a ros2_control Mecanum robot under ``mecanum_drive_controller``, built with the typestore
:func:`mecanum_twin.logs.bag.typestore` reads bags with (Humble's types and control_msgs'
``MecanumDriveControllerState``): what the tests' bags and docs/calibration.md's step-by-step robot write.

``/joint_states`` lists the wheels in hardware order (the ros2_control tag's), not eq. (4)'s, with the right-hand
joints mirrored: :data:`HARDWARE`, :data:`HW_SIGN`, :data:`HW_WHEEL`.
"""
from __future__ import annotations

import math

import numpy as np

from mecanum_twin.logs.bag import typestore

RS = typestore()
R = RS.types
T0 = 1_765_000_000_000_000_000          # ns, a Unix time: the example bags' first stamp
HARDWARE = ["front_left_wheel_joint", "front_right_wheel_joint", "rear_left_wheel_joint", "rear_right_wheel_joint"]
HW_SIGN = np.array([1, -1, 1, -1])
HW_WHEEL = [0, 1, 3, 2]       # eq. (4)'s row of each hardware joint: FL 1, FR 2, RL 4, RR 3 (0-based)


def stamp(ns: int):
    return R["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)


def header(ns: int, frame: str = "odom"):
    return R["std_msgs/msg/Header"](stamp=stamp(ns), frame_id=frame)


def quaternion(yaw: float):
    return R["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))


def pose(x: float, y: float, yaw: float):
    return R["geometry_msgs/msg/Pose"](position=R["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
                                       orientation=quaternion(yaw))


def vector3(x, y, z):
    return R["geometry_msgs/msg/Vector3"](x=float(x), y=float(y), z=float(z))


def twist(v):
    """base_link's twist ``v = (v_x, v_y, omega)`` (x forward, y left, yaw rate)."""
    return R["geometry_msgs/msg/Twist"](linear=vector3(v[0], v[1], 0.0), angular=vector3(0.0, 0.0, v[2]))
