"""The MuJoCo twin as a :class:`Plant`: motor voltages in, chassis pose out, contact physics in between.

The model comes from :func:`mecanum_twin.plants.mujoco.model.build_model` (so it follows ``Params``). Conventions are the
paper's: pose ``(x, y, theta)`` with ``theta = psi + pi/2`` (``psi`` the chassis yaw, eq. 1), the disturbance
``delta(t)`` of eq. (26) a world-frame generalized force ``(F_x, F_y, M_z)`` on the chassis.
"""
from __future__ import annotations

import math
import os
import sys

import mujoco
import numpy as np

from ...kinematics import wheel_speeds
from .model import build_model, payload_inertia
from ...params import Params
from ..base import Plant, PlantInfo

MODEL_OPTIONS = ("integrator", "impratio", "noslip_iterations", "iterations", "rollers")  # see mjcf.build_robot_spec
DELTA_BLOCK = 1000  # physics steps of delta(t) evaluated per call of the disturbance
SETTLE_TIME = 0.1   # [s] of zero-voltage stepping in reset() to let the contacts take the weight


def _yaw(quat: np.ndarray) -> float:
    w, x, y, z = quat
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class MujocoPlant(Plant):
    """Digital twin on MuJoCo (docs/twin.md). ``options`` go to the model builder (``integrator``,
    ``impratio``, ``noslip_iterations``, ``iterations``, ``rollers``) for diagnostics; the defaults are the
    documented model. ``model`` and ``data`` are public (MuJoCo's own objects)."""

    def __init__(self, params: Params, disturbance, *, integration_step: float = 1e-3, view: bool = False,
                 **options):
        self.params = params
        self.disturbance = disturbance
        unknown = set(options) - set(MODEL_OPTIONS)
        if unknown:
            raise ValueError(f"unknown mujoco plant option(s) {sorted(unknown)}; allowed: {', '.join(MODEL_OPTIONS)}")
        self.h = float(integration_step)
        if not 0.0 < self.h <= 1e-3 + 1e-15:
            raise ValueError(f"integration_step must be in (0, 1e-3] s, got {integration_step}")
        self.model = build_model(params, timestep=self.h, **options)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.chassis_id = m.body("chassis").id
        self.payload_id = m.body("payload").id
        self._wheel_dof = np.array([m.jnt_dofadr[m.joint(f"wheel{i}").id] for i in range(1, 5)])
        self._wheel_qpos = np.array([m.jnt_qposadr[m.joint(f"wheel{i}").id] for i in range(1, 5)])
        # geom id -> wheel index (0..3), -1 for non-roller geoms: maps contacts to wheels for the slip report
        self._geom_wheel = np.full(m.ngeom, -1)
        for g in range(m.ngeom):
            name = m.geom(g).name
            if "_roller" in name:
                self._geom_wheel[g] = int(name[5]) - 1
        self._geom_wheel_list = self._geom_wheel.tolist()
        self._xfrc = self.data.xfrc_applied[self.chassis_id]   # views stay valid: mjData arrays never move
        self._qpos, self._qvel = self.data.qpos, self.data.qvel
        self._dblock: list | None = None   # disturbance evaluated ahead (see _delta)
        self._dt0 = 0.0
        self._theta = 0.0
        self.viewer = None
        if view:
            self.viewer = _open_viewer(m, self.data)
        self.reset(np.array([0.0, 0.0, math.pi / 2]), np.zeros(3))

    # --- state ----------------------------------------------------------------------------------------
    def reset(self, q, q_v, *, wheel_angles=None) -> None:
        """Pose ``q = (x, y, theta)``, velocity ``q_v`` (world). The robot is dropped onto its wheels from
        touching height and settled for ``SETTLE_TIME`` at zero voltage; then x, y, yaw are put back to ``q``
        (the floor is flat, so the settled contact state is unchanged) and the velocities are set:
        chassis to ``q_v``, wheels to ``E R(theta)^-1 q_v`` (rolling without slip), rollers at rest.
        ``wheel_angles`` (4,) [rad] sets the wheels' roller phases (default all 0, i.e. in phase)."""
        m, d = self.model, self.data
        q = np.asarray(q, float)
        q_v = np.asarray(q_v, float)
        mujoco.mj_resetData(m, d)
        psi = q[2] - math.pi / 2
        quat = np.array([math.cos(psi / 2), 0.0, 0.0, math.sin(psi / 2)])
        d.qpos[0:3] = (q[0], q[1], self.params.r)
        d.qpos[3:7] = quat
        if wheel_angles is not None:
            d.qpos[self._wheel_qpos] = wheel_angles
        n = max(1, round(SETTLE_TIME / self.h))
        mujoco.mj_step(m, d, n)
        d.qpos[0:2] = q[:2]
        yaw_now = _yaw(d.qpos[3:7])          # re-apply the yaw, keep the settled roll/pitch
        dq = np.zeros(4)
        mujoco.mju_axisAngle2Quat(dq, np.array([0.0, 0.0, 1.0]), psi - yaw_now)
        mujoco.mju_mulQuat(d.qpos[3:7], dq, d.qpos[3:7].copy())
        d.qvel[:] = 0.0
        d.qvel[0:2] = q_v[:2]
        d.qvel[3:6] = self._world_to_local(np.array([0.0, 0.0, q_v[2]]))
        d.qvel[self._wheel_dof] = wheel_speeds(self.params, q[2], q_v)
        d.time = 0.0
        d.ctrl[:] = 0.0
        mujoco.mj_forward(m, d)
        self._theta = float(q[2])
        self._dblock = None

    def _world_to_local(self, w: np.ndarray) -> np.ndarray:
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, self.data.qpos[3:7])
        return R.reshape(3, 3).T @ w

    def step(self, U, t: float, dt: float) -> None:
        """Hold the 4 voltages for ``dt`` (``round(dt/h)`` physics steps); ``delta(t)`` is applied to the
        chassis every physics step as world-frame force (F_x, F_y, 0) and torque (0, 0, M_z) at its COM."""
        m, d = self.model, self.data
        n = round(dt / self.h)
        if n < 1 or abs(n * self.h - dt) > 1e-9 * max(1.0, dt):
            raise ValueError(f"dt={dt} must be a positive multiple of the physics step {self.h}")
        d.ctrl[:] = U
        xfrc = self._xfrc
        for fx, fy, mz in self._delta(t, n):
            xfrc[0], xfrc[1], xfrc[5] = fx, fy, mz
            mujoco.mj_step(m, d)
        self._theta += _wrap(_yaw(self._qpos[3:7]) + math.pi / 2 - self._theta)   # unwrap: continuous theta
        if self.viewer is not None:
            if not self.viewer.is_running():
                raise RuntimeError("viewer closed")
            self.viewer.sync()

    def _delta(self, t: float, n: int) -> list:
        """delta at the n physics-step times from t, as rows (F_x, F_y, M_z).

        The disturbance is a function of time (vectorized over it), so it is evaluated ahead for a block of
        ``DELTA_BLOCK`` physics steps and rows are served from that block while the requested times fall on
        its grid; any other t (a new run, an irregular call) re-evaluates. This saves a numpy call per step."""
        blk = self._dblock
        j = round((t - self._dt0) / self.h)
        if blk is None or j < 0 or j + n > len(blk) or abs(self._dt0 + j * self.h - t) > 1e-9:
            self._dt0, j = t, 0
            blk = self._dblock = np.reshape(self.disturbance(t + self.h * np.arange(max(n, DELTA_BLOCK))),
                                            (-1, 3)).tolist()
        return blk[j:j + n]

    def measure(self) -> np.ndarray:
        qp = self._qpos
        return np.array([qp[0], qp[1], self._theta])

    def info(self) -> PlantInfo:
        qv = self._qvel
        w, x, y, z = self._qpos[3:7].tolist()
        wx, wy, wz = qv[3:6].tolist()                     # free joint: angular velocity in the body frame
        thetadot = 2 * (x * z - w * y) * wx + 2 * (y * z + w * x) * wy + (1 - 2 * (x * x + y * y)) * wz
        q_v = np.array([qv[0], qv[1], thetadot])          # linear part is already world frame
        return PlantInfo(q_v=q_v, wheel_speed=qv[self._wheel_dof], slip=self.contact_slip())

    def contact_slip(self) -> np.ndarray:
        """Per wheel, the tangential speed of the roller surface over the floor at its contact(s) [m/s]
        (normal-force-weighted over that wheel's active contacts; NaN if the wheel is off the floor).

        Read from the friction rows of the constraint velocity ``J qvel`` of the last physics step. A plain
        loop: there are 4-8 contacts, and numpy's per-call overhead would cost 3x more here."""
        d = self.data
        nc = d.ncon
        num, den = [0.0] * 4, [0.0] * 4
        if nc:
            con = d.contact
            adr = con.efc_address[:nc].tolist()
            geom = con.geom[:nc].tolist()
            f, v, gw = d.efc_force.tolist(), d.efc_vel.tolist(), self._geom_wheel_list
            for i in range(nc):
                a = adr[i]
                fn = f[a] if a >= 0 else 0.0
                if fn > 0.0:
                    w = max(gw[geom[i][0]], gw[geom[i][1]])
                    num[w] += fn * math.hypot(v[a + 1], v[a + 2])
                    den[w] += fn
        return np.array([n / s if s > 0.0 else math.nan for n, s in zip(num, den)])

    def chassis_height(self) -> float:
        """Height of the chassis frame origin (the axle plane) above the floor [m]."""
        return float(self.data.qpos[2])

    def set_payload(self, mass: float) -> None:
        """Payload mass on the chassis, effective from the next physics step. Its inertia is the chassis-
        footprint plate of ``Params.payload_J``. The contact impedance follows because the model computes
        the constraint-space diagonal exactly at run time (``diagexact``), not from compile-time masses."""
        self.params = self.params.replace(payload_mass=float(mass))
        self.model.body_mass[self.payload_id] = mass
        self.model.body_inertia[self.payload_id] = payload_inertia(self.params, mass)

    def close(self) -> None:
        if self.viewer is not None:
            self.viewer.close()
            self.viewer = None


def _open_viewer(model, data):
    """``mujoco.viewer.launch_passive`` where a display exists; a one-line error where none does."""
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise RuntimeError("no display: --view needs a display (DISPLAY unset)")
    import mujoco.viewer  # noqa: PLC0415  (needs a GUI stack; only when asked)

    try:
        return mujoco.viewer.launch_passive(model, data)
    except Exception as exc:  # noqa: BLE001 - any GUI failure becomes one clear line
        raise RuntimeError(f"cannot open the MuJoCo viewer: {exc}") from exc
