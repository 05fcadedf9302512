"""The kinematic replay on the twin (docs/logs.md, "Kinematic replay"): each wheel servoed to the log's measured
wheel motion by MuJoCo's own ``<velocity>`` actuator (``MjsActuator.set_to_velocity``, in place of the motor),
the rollers and the floor doing the rest; the chassis' pose read back at the log's rows.

The robot is the twin's (:func:`mecanum_twin.plants.mujoco.model.build_scene_spec` of the odometry's
``params``, ``fidelity = "fast"``: the whole motor law in the actuator, which the servo replaces; the Newton
solver), at physics step ``h``. Per interval ``[t_k, t_k+1)`` of a segment, ``n_k = round((t_k+1 - t_k) / h)``
physics steps with wheel ``j``'s setpoint held at ``s_j dPhi_j / (n_k h)`` (the shifted angles' increment of
:mod:`.kinematic`, steps 1-3): a stiff servo turns each wheel by the log's increment over the interval. The
odometry's ``slip`` factors are not applied: the twin's floor makes its own. Each segment starts from its first
measured pose: the chassis set there at axle height, settled on its wheels at rest for :data:`SETTLE_S`, its
position put back, then its velocity and the wheels' set from the first interval's wheel speeds (rolling without
slip, eq. 4).
"""
from __future__ import annotations

import math
from collections.abc import Sequence

import mujoco
import numpy as np

from mecanum_twin.io.logfile import Log, LogError
from mecanum_twin.logs.kinematic import (Odometry, as_models, body_increments, forward_matrix, integrate,
                                         replay_rows, shifted_angles, start_pose, wheel_angles)
from mecanum_twin.model.kinematics import robot_to_world
from mecanum_twin.plants.mujoco.kernels import quat_yaw, unwrapped
from mecanum_twin.plants.mujoco.model import build_scene_spec
from mecanum_twin.plants.mujoco.options import MUJOCO_MAX_STEP

SERVO_GAIN = 20.0   # the <velocity> actuator's kv as a multiple of the motor's own damping r_e^2 (k_a k_b / R_a + k_v)
SETTLE_S = 0.1      # [s] on the wheels at rest before a segment starts (the contacts take the weight)


def servo_model(p, h: float) -> mujoco.MjModel:
    """The twin of ``p`` with each wheel's motor replaced by a ``<velocity>`` servo (gear 1, ``kv =``
    :data:`SERVO_GAIN` times the motor damping) at physics step ``h``."""
    spec = build_scene_spec(p, timestep=h, fidelity="fast")
    for i in range(1, 5):
        act = spec.actuator(f"motor{i}")
        act.gear = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        act.set_to_velocity(kv=SERVO_GAIN * p.motor_damping)
    return spec.compile()


def _place(m, d, q, wheel_dof) -> None:
    """The chassis at pose ``q`` (x, y, theta) at axle height, at rest, settled on its wheels for
    :data:`SETTLE_S` with the servos at 0; then its x, y put back exactly."""
    mujoco.mj_resetData(m, d)
    psi = q[2] - math.pi / 2
    d.qpos[0:3] = (q[0], q[1], m.body("chassis").pos[2])
    d.qpos[3:7] = (math.cos(psi / 2), 0.0, 0.0, math.sin(psi / 2))
    d.ctrl[:] = 0.0
    mujoco.mj_step(m, d, nstep=max(1, round(SETTLE_S / m.opt.timestep)))
    d.qpos[0:2] = q[:2]
    d.qvel[:] = 0.0
    d.time = 0.0


def _heading(d, theta_prev: float) -> float:
    return float(unwrapped(theta_prev, quat_yaw(*d.qpos[3:7]) + math.pi / 2))


def replay_twin(log: Log, odos: Odometry | Sequence[Odometry], *, h: float | None = None) -> np.ndarray:
    """The kinematic replay on the twin (module doc): the poses (B, N, 3) at the log's rows, each segment from
    its first row with a measured pose (earlier rows NaN). ``h``: the physics step (default: the log's
    ``integration_step``, else the largest step at most :data:`MUJOCO_MAX_STEP` that divides the median row
    interval)."""
    models = as_models(odos)
    Phi = wheel_angles(log.t, log.w, log.phi, log.segments)
    dt_med = float(np.median(np.diff(log.t)))
    if h is None:
        h = log.metadata.get("integration_step") or dt_med / math.ceil(dt_med / MUJOCO_MAX_STEP * (1 - 1e-9))
    if not 0.0 < h <= MUJOCO_MAX_STEP * (1 + 1e-12):
        raise LogError(f"log: physics step {h!r} s; allowed: (0, {MUJOCO_MAX_STEP:g}] s")
    out = np.full((len(models), len(log.t), 3), np.nan)
    for i, odo in enumerate(models):
        m = servo_model(odo.params, h)
        d = mujoco.MjData(m)
        dof = np.array([m.jnt_dofadr[m.joint(f"wheel{j}").id] for j in range(1, 5)])
        for (a, b), (k0, k1) in zip(log.segments, replay_rows(log, odo.time_offset)):
            if k1 <= k0:
                continue
            t = log.t[k0:k1 + 1]
            dPhi = np.diff(shifted_angles(log.t[a:b], Phi[a:b], odo.time_offset)[k0 - a:k1 - a + 1], axis=0)
            steps = np.maximum(1, np.round(np.diff(t) / h).astype(int))
            setpoint = dPhi * np.asarray(odo.wheel_scale) / (steps * h)[:, None]
            q0 = start_pose(log, k0, integrate(np.zeros(3), body_increments(odo, dPhi)))
            _place(m, d, q0, dof)
            v0 = forward_matrix(odo.params) @ setpoint[0]       # the robot-frame twist of the first speeds
            d.qvel[0:2] = robot_to_world(q0[2], v0)[:2]
            d.qvel[5] = v0[2]
            d.qvel[dof] = setpoint[0]
            theta = q0[2]
            out[i, k0] = q0
            for k in range(len(steps)):
                d.ctrl[:] = setpoint[k]
                mujoco.mj_step(m, d, nstep=int(steps[k]))
                theta = _heading(d, theta)
                out[i, k0 + k + 1] = (d.qpos[0], d.qpos[1], theta)
    return out
