"""An example four-Mecanum base in the layout ROS 2 Mecanum descriptions use (base_footprint -> base_link, four
continuous wheel joints, no rollers, meshes by ``package://`` paths that do not exist, right-hand joints mirrored):
the robot the tests read with ``mecanum-twin robot`` and docs/calibration.md's step-by-step calibrates.
"""
from __future__ import annotations

import math


# the description's numbers: chosen so that every formula below has its own inputs
BASE_Z = 0.06
BASE = dict(m=11.5, com=(0.012, -0.004, 0.03), izz=0.41, ixx=0.13, iyy=0.29)
LIDAR = dict(m=0.7, xyz=(0.18, 0.0, 0.12), izz=0.0009)       # fixed to base_link, counts in the chassis
WHEEL = dict(m=0.45, r=0.0485, width=0.04, iyy=0.00053, ixx=0.00031)
L1, L2, WZ = 0.195, 0.2275, -0.02
# joint name, (x, y), axis, origin rpy: the right-hand wheels mirrored once by the axis, once by a rotation
CORNERS = {
    "front_left_wheel_joint": ((L1, L2), "0 1 0", "0 0 0"),
    "front_right_wheel_joint": ((L1, -L2), "0 -1 0", "0 0 0"),
    "rear_left_wheel_joint": ((-L1, L2), "0 1 0", "0 0 0"),
    "rear_right_wheel_joint": ((-L1, -L2), "0 1 0", f"{math.pi} 0 0"),
}


def _inertia(ixx, iyy, izz):
    return f'<inertia ixx="{ixx}" ixy="0" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/>'


def _wheel(joint, xy, axis, rpy, collision=True, inertial=True, rollers=0):
    link = joint.replace("_joint", "_link")
    col = (f'<collision><origin rpy="{math.pi / 2} 0 0"/><geometry><cylinder radius="{WHEEL["r"]}" '
           f'length="{WHEEL["width"]}"/></geometry></collision>') if collision else ""
    ine = (f'<inertial><mass value="{WHEEL["m"]}"/>{_inertia(WHEEL["ixx"], WHEEL["iyy"], WHEEL["ixx"])}'
           '</inertial>') if inertial else ""
    out = f"""
  <link name="{link}">
    <visual><geometry><mesh filename="package://mecanum_description/meshes/mecanum_wheel.stl"/></geometry></visual>
    {col}{ine}
  </link>
  <joint name="{joint}" type="continuous">
    <parent link="base_link"/><child link="{link}"/>
    <origin xyz="{xy[0]} {xy[1]} {WZ}" rpy="{rpy}"/><axis xyz="{axis}"/>
  </joint>"""
    for k in range(rollers):        # rollers hang from the wheel: not wheels, their mass the wheel's
        a = 2 * math.pi * k / rollers
        out += f"""
  <link name="{link}_roller{k}"><inertial><mass value="0.01"/>{_inertia(1e-6, 1e-6, 1e-6)}</inertial></link>
  <joint name="{joint}_roller{k}" type="continuous">
    <parent link="{link}"/><child link="{link}_roller{k}"/>
    <origin xyz="{0.04 * math.cos(a)} 0 {0.04 * math.sin(a)}"/><axis xyz="1 1 0"/>
  </joint>"""
    return out


def description(corners=CORNERS, base_inertial=True, **wheel):
    b = BASE
    ine = (f'<inertial><origin xyz="{b["com"][0]} {b["com"][1]} {b["com"][2]}"/><mass value="{b["m"]}"/>'
           f'{_inertia(b["ixx"], b["iyy"], b["izz"])}</inertial>') if base_inertial else ""
    wheels = "".join(_wheel(j, xy, ax, rpy, **wheel) for j, (xy, ax, rpy) in corners.items())
    lid = LIDAR
    return f"""<?xml version="1.0"?>
<robot name="lab_mecanum">
  <link name="base_footprint"/>
  <joint name="base_footprint_joint" type="fixed">
    <parent link="base_footprint"/><child link="base_link"/><origin xyz="0 0 {BASE_Z}"/>
  </joint>
  <link name="base_link">
    <visual><geometry><mesh filename="package://mecanum_description/meshes/base.dae"/></geometry></visual>
    <collision><geometry><box size="0.5 0.4 0.1"/></geometry></collision>
    {ine}
  </link>
  <link name="laser_link"><inertial><mass value="{lid['m']}"/>{_inertia(1e-4, 1e-4, lid['izz'])}</inertial></link>
  <joint name="laser_joint" type="fixed">
    <parent link="base_link"/><child link="laser_link"/>
    <origin xyz="{lid['xyz'][0]} {lid['xyz'][1]} {lid['xyz'][2]}"/>
  </joint>
  <link name="imu_link"/>
  <joint name="imu_joint" type="fixed"><parent link="base_link"/><child link="imu_link"/></joint>{wheels}
</robot>
"""
