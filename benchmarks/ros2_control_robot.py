"""A hidden ros2_control robot for docs/calibration.md's step-by-step (benchmarks/calibration_speed_example.sh):
a setpoint program's twist (``excite --drive speed``'s ``program.csv``) sent to a speed-driven robot whose
parameters the calibration does not know, recorded as the ROS 2 bag such a robot writes, in the layout of
``tests/test_bags.py::ros2_control_bag`` (:mod:`mecanum_twin.logs.ros2_messages`' builders): the reference ``TwistStamped`` and
``/joint_states`` (hardware order, right-hand joints mirrored) at every program row, a motion-capture
``PoseStamped`` every 10th.

    python -m benchmarks.ros2_control_robot PROGRAM.csv ROBOT.toml HIDDEN.toml BAG_DIR SEED

The robot: the ideal model (eq. 2) with ROBOT.toml's ``[plant_params]`` then HIDDEN.toml's, its motor drivers
ticking every 1 ms on the robot's own setpoints (the twist through its ``E``), from rest; its joints' speeds
with white noise of 0.05 rad/s, their angles the trapezoid of the true speeds, the pose with 1e-4 m and
1e-4 rad (``SEED`` draws them).
"""
from __future__ import annotations

import math
import sys

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer

from mecanum_twin.io.logfile import Log, read_log
from mecanum_twin.logs.replay import predict
from mecanum_twin.sim.scenario import read_params_file
from mecanum_twin.logs.ros2_messages import HARDWARE, HW_SIGN, HW_WHEEL, RS, T0, R
from mecanum_twin.logs.ros2_messages import header as _header, pose as _pose, twist as _twist

NOISE_W, NOISE_POSE = 0.05, 1e-4


def main(program: str, robot: str, hidden: str, bag: str, seed: int) -> int:
    prog = read_log(program)
    _, p = read_params_file(robot)
    _, p = read_params_file(hidden, p)
    geometry = {"r": p.r, "l_1": p.l_1, "l_2": p.l_2}
    sent = Log(prog.t, twist_cmd=prog.twist_cmd, metadata={"params": geometry, "control_period": float(prog.t[1])})
    pred = predict(sent, "ideal", p)
    rng = np.random.default_rng(seed)
    w = pred.w[0]
    phi = np.vstack([np.zeros((1, 4)), np.cumsum(0.5 * (w[1:] + w[:-1]) * np.diff(prog.t)[:, None], axis=0)])
    w_meas = w + rng.normal(0, NOISE_W, w.shape)
    pose = pred.pose[0] + rng.normal(0, NOISE_POSE, pred.pose[0].shape)
    msgs = []
    for k, t in enumerate(prog.t):
        ns = T0 + int(round(t * 1e9))
        msgs.append(("/mecanum_drive_controller/reference",
                     R["geometry_msgs/msg/TwistStamped"](header=_header(ns, "base_link"), twist=_twist(prog.twist_cmd[k]))))
        msgs.append(("/joint_states", R["sensor_msgs/msg/JointState"](
            header=_header(ns, ""), name=HARDWARE, position=HW_SIGN * phi[k, HW_WHEEL],
            velocity=HW_SIGN * w_meas[k, HW_WHEEL], effort=np.array([], float))))
        if k % 10 == 0:
            x, y, theta = pose[k]
            msgs.append(("/mocap/base_link/pose", R["geometry_msgs/msg/PoseStamped"](
                header=_header(ns, "world"), pose=_pose(x, y, theta - math.pi / 2))))
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as wr:
        conns = {}
        for topic, msg in msgs:
            if topic not in conns:
                conns[topic] = wr.add_connection(topic, msg.__msgtype__, typestore=RS)
            wr.write(conns[topic], msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec,
                     RS.serialize_cdr(msg, msg.__msgtype__))
    print(f"wrote {bag}: {len(prog.t)} rows of the reference and the joint states, {len(prog.t[::10])} poses")
    return 0


if __name__ == "__main__":
    a = sys.argv[1:]
    sys.exit(main(a[0], a[1], a[2], a[3], int(a[4])))
