"""The robot as the 3-D view draws it, read off the twin's compiled MJCF model (the same boxes, hubs and
rollers that MuJoCo simulates), so the ideal plant and the twin are drawn alike."""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from mecanum_twin.model.params import Params


@dataclass(frozen=True)
class WheelGeometry:
    """One wheel in the chassis frame; hub and rollers in the wheel frame (which spins about its +y)."""

    position: np.ndarray        # (3,) wheel centre
    hub_radius: float
    hub_length: float
    hub_quat: np.ndarray        # (4,) xyzw: the cylinder's +z onto the axle
    roller_centers: np.ndarray  # (n, 3)
    roller_half_sizes: np.ndarray   # (n, 3) ellipsoid semi-axes
    roller_quats: np.ndarray    # (n, 4) xyzw


@dataclass(frozen=True)
class RobotGeometry:
    """What the 3-D view draws. The chassis frame is the paper's robot frame ``(x_c, y_c, z)`` at axle height."""

    base_height: float          # chassis frame above the floor [m]
    wheel_radius: float         # r: the spin marker's length
    box_centers: np.ndarray     # (m, 3) chassis boxes
    box_half_sizes: np.ndarray  # (m, 3)
    box_quats: np.ndarray       # (m, 4) xyzw
    wheels: tuple[WheelGeometry, ...]

    @property
    def deck_top(self) -> float:
        return float(np.max(self.box_centers[:, 2] + self.box_half_sizes[:, 2]))


def _xyzw(q_wxyz) -> np.ndarray:
    return np.asarray(q_wxyz, float)[[1, 2, 3, 0]]


@functools.lru_cache(maxsize=16)
def robot_geometry(params: Params) -> RobotGeometry:
    """Chassis boxes, wheel hubs and rollers of the compiled model built by
    :func:`mecanum_twin.plants.mujoco.model.build_robot_spec` for ``params``."""
    import mujoco  # noqa: PLC0415  (heavy; only when a recording is made)

    from mecanum_twin.plants.mujoco.model import build_robot_spec  # noqa: PLC0415

    m = build_robot_spec(params).compile()
    chassis = m.body("chassis").id
    box, cyl = mujoco.mjtGeom.mjGEOM_BOX, mujoco.mjtGeom.mjGEOM_CYLINDER
    boxes = [g for g in range(m.ngeom) if m.geom_bodyid[g] == chassis and m.geom_type[g] == box]
    wheels = []
    for i in range(1, 5):
        b = m.body(f"wheel{i}").id
        hub = next(g for g in range(m.ngeom) if m.geom_bodyid[g] == b and m.geom_type[g] == cyl)
        centers, halves, quats = [], [], []
        for rb in (k for k in range(m.nbody) if m.body_parentid[k] == b):
            for g in (g for g in range(m.ngeom) if m.geom_bodyid[g] == rb):
                c, q = np.zeros(3), np.zeros(4)
                mujoco.mju_rotVecQuat(c, m.geom_pos[g], m.body_quat[rb])
                mujoco.mju_mulQuat(q, m.body_quat[rb], m.geom_quat[g])
                centers.append(m.body_pos[rb] + c)
                halves.append(m.geom_size[g].copy())
                quats.append(_xyzw(q))
        wheels.append(WheelGeometry(
            position=m.body_pos[b].copy(), hub_radius=float(m.geom_size[hub][0]),
            hub_length=2 * float(m.geom_size[hub][1]), hub_quat=_xyzw(m.geom_quat[hub]),
            roller_centers=np.array(centers).reshape(-1, 3), roller_half_sizes=np.array(halves).reshape(-1, 3),
            roller_quats=np.array(quats).reshape(-1, 4)))
    return RobotGeometry(
        base_height=float(m.body_pos[chassis][2]), wheel_radius=params.r,
        box_centers=m.geom_pos[boxes].copy(), box_half_sizes=m.geom_size[boxes].copy(),
        box_quats=np.array([_xyzw(m.geom_quat[g]) for g in boxes]).reshape(-1, 4), wheels=tuple(wheels))
