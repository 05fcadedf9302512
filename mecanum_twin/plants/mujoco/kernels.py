"""The MuJoCo twin's side of the compiled chunk loop (:func:`mecanum_twin.sim.chunk.chunk_body`): its
``PlantInfo.q_v``, its step (MuJoCo's ``mj_step`` per physics step, :mod:`mecanum_twin.plants.mujoco.engine`), its
pose, and the kept runs' plant series. One copy of each formula: the yaw, the unwrapped heading, the yaw rate
and the tilt are jitable functions that :class:`~mecanum_twin.plants.mujoco.MujocoPlant`'s numpy methods call
on arrays and these kernels on scalars, and the plant's ``contact_slip`` is :func:`contact_slip` over its
batch's rows (the same bits on both paths: tests/test_kernels_twin.py).

``pargs = plant.kernel_args(dt)``, a :class:`TwinArgs` (:meth:`MujocoPlant.kernel_args` builds them; each run
on its own ``MjData``, its state copied from the plant's batch row and back after each call):

* ``mj`` (:class:`TwinView`, also what :func:`contact_slips` reads of the plant's own batch rows):
  ``addr`` (9, B) uint64: rows :data:`A_MODEL` .. :data:`A_SUBTREE_COM`, the ``MjModel``, the ``MjData`` and
  the data's ``qpos``, ``qvel``, ``ctrl``, ``xfrc_applied``, ``sensordata``, ``cvel``, ``subtree_com``;
  ``dims`` int64: :data:`D_NSTEP` physics steps per control period, the chassis body, the rollers' tree root,
  wheels, rollers per wheel, a roller sensor's size, ``nq``, ``nv``, ``nu``, ``nsensordata``, ``nbody``;
  ``wheel_dof`` (4,), ``roller_body`` (wheels x rollers,), ``wheel_qpos`` (4,) int64: the wheels' dofs, each
  contact sensor's roller, the wheels' joint angles in ``qpos``;
* ``theta`` (B,): the unwrapped heading (the plant's own array, updated in place);
* ``delta`` (B, L, 3) the disturbance evaluated ahead (the plant's block) and ``cursor`` (1,) int64 the block
  row of the next physics step, advanced by each step;
* ``engine`` (1,): seconds inside ``mj_step``, accumulated;
* ``logged``: the kept runs' chunk buffers (K, kept, width) of ``wheel_speed``, ``slip``, ``chassis_height``,
  ``chassis_tilt``, row ``j`` written for the runs ``slots`` before the step.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from mecanum_twin.compiled import jit, jitable
from mecanum_twin.plants.mujoco.engine import f64_array, mj_step, now

A_MODEL, A_DATA, A_QPOS, A_QVEL, A_CTRL, A_XFRC, A_SENSOR, A_CVEL, A_SUBTREE_COM = range(9)
D_NSTEP, D_CHASSIS, D_ROOT, D_WHEELS, D_ROLLERS, D_SENSOR_DIM, D_NQ, D_NV, D_NU, D_NSENSOR, D_NBODY = range(11)
DIMS = 11
# [V]: a run commanding a voltage beyond this (or a non-finite one) is not stepped, its heading set to NaN, so
# the loop stops it as diverged (its pose non-finite) before MuJoCo sees the voltage: far above any motor
# supply, and far enough below the voltages whose accelerations reach MuJoCo's mjMAXVAL (where MuJoCo warns on
# stderr, writes MUJOCO_LOG.TXT in the working directory and resets the run's data)
CTRL_LIMIT = 1e7


class TwinView(NamedTuple):
    """Where the kernels find each run's MuJoCo arrays, and the model's sizes (the module docstring)."""
    addr: np.ndarray
    dims: np.ndarray
    wheel_dof: np.ndarray
    roller_body: np.ndarray
    wheel_qpos: np.ndarray


class TwinArgs(NamedTuple):
    """The twin's kernels' ``pargs`` (the module docstring)."""
    mj: TwinView
    theta: np.ndarray
    delta: np.ndarray
    cursor: np.ndarray
    engine: np.ndarray
    logged: tuple


# ------------------------------------------------------------------ the formulas (numpy arrays or compiled scalars)
@jitable
def quat_yaw(w, x, y, z):
    """Yaw of the unit quaternion ``(w, x, y, z)``."""
    return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


@jitable
def unwrapped(theta, yaw):
    """The heading nearest ``theta`` whose angle is ``yaw`` (a continuous theta across +-pi)."""
    return theta + (yaw - theta + np.pi) % (2.0 * np.pi) - np.pi


@jitable
def yaw_rate(w, x, y, z, wx, wy, wz):
    """The world-z component of the body-frame angular velocity ``(wx, wy, wz)``: ``(R^T e_z) . omega``."""
    return 2 * (x * z - w * y) * wx + 2 * (y * z + w * x) * wy + (1 - 2 * (x * x + y * y)) * wz


@jitable
def tilt(x, y):
    """Angle between the body z axis and the vertical [rad] (``R^T e_z``'s z entry, clipped: NaN stays NaN)."""
    return np.arccos(np.minimum(np.maximum(1 - 2 * (x * x + y * y), -1.0), 1.0))


# The numpy methods' forms of the two formulas that take an arc function: compiled over arrays, so they call the C
# library's atan2 and acos as the kernels do (numpy's own SIMD versions on AVX-512 CPUs differ in the last bit,
# and the heading feeds the loop back).
quat_yaw_rows = jit(quat_yaw)
tilt_rows = jit(tilt)




@jit
def twin_info(pargs, q_v):
    """``MujocoPlant.info().q_v``: the free joint's linear velocity (world frame) and the world-z component of
    its body-frame angular velocity, ``(R^T e_z) . omega_body``."""
    addr, dims = pargs.mj.addr, pargs.mj.dims
    for b in range(q_v.shape[0]):
        qp = f64_array(addr[A_QPOS, b], dims[D_NQ])
        qv = f64_array(addr[A_QVEL, b], dims[D_NV])
        q_v[b, 0] = qv[0]
        q_v[b, 1] = qv[1]
        q_v[b, 2] = yaw_rate(qp[3], qp[4], qp[5], qp[6], qv[3], qv[4], qv[5])


@jit
def refused(U, b):
    """Whether run ``b``'s voltages are beyond :data:`CTRL_LIMIT` or not finite (NaN fails the test)."""
    for i in range(U.shape[1]):
        if not abs(U[b, i]) <= CTRL_LIMIT:
            return True
    return False


@jit
def twin_step(pargs, U, t, alive):
    """``MujocoPlant.step(U, t, dt, active)``: the voltages held, delta written to the chassis before each of
    the period's physics steps, ``mj_step``, then the heading unwrapped; stopped runs are not stepped, nor a
    run whose voltages are :func:`refused` (its heading NaN)."""
    addr, dims, theta, delta, cursor, engine = (pargs.mj.addr, pargs.mj.dims, pargs.theta, pargs.delta,
                                                pargs.cursor, pargs.engine)
    n, base = dims[D_NSTEP], 6 * dims[D_CHASSIS]
    j0 = cursor[0]
    spent = 0.0
    for b in range(U.shape[0]):
        if not alive[b]:
            continue
        if refused(U, b):
            theta[b] = math.nan
            continue
        ctrl = f64_array(addr[A_CTRL, b], dims[D_NU])
        for i in range(dims[D_NU]):
            ctrl[i] = U[b, i]
        xfrc = f64_array(addr[A_XFRC, b], 6 * dims[D_NBODY])
        for s in range(n):
            xfrc[base] = delta[b, j0 + s, 0]
            xfrc[base + 1] = delta[b, j0 + s, 1]
            xfrc[base + 5] = delta[b, j0 + s, 2]
            t0 = now()
            mj_step(addr[A_MODEL, b], addr[A_DATA, b])
            spent += now() - t0
        qp = f64_array(addr[A_QPOS, b], dims[D_NQ])
        theta[b] = unwrapped(theta[b], quat_yaw(qp[3], qp[4], qp[5], qp[6]) + math.pi / 2)
    cursor[0] = j0 + n
    engine[0] += spent


@jit
def twin_measure(pargs, q, alive):
    """``MujocoPlant.measure()``: the chassis origin's x, y and the unwrapped heading; stopped runs read 0."""
    addr, dims, theta = pargs.mj.addr, pargs.mj.dims, pargs.theta
    for b in range(q.shape[0]):
        if alive[b]:
            qp = f64_array(addr[A_QPOS, b], dims[D_NQ])
            q[b, 0], q[b, 1], q[b, 2] = qp[0], qp[1], theta[b]
        else:
            q[b, 0] = q[b, 1] = q[b, 2] = 0.0


@jit
def contact_slip(mj, b, out):
    """``MujocoPlant.contact_slip()`` of run ``b`` into ``out`` (4,): per wheel, the normal-force-weighted
    tangential speed of the roller surface over the floor at its contacts, NaN off the floor; ``mj`` a
    :class:`TwinView`."""
    addr, dims, roller_body = mj.addr, mj.dims, mj.roller_body
    nw, nr, dim = dims[D_WHEELS], dims[D_ROLLERS], dims[D_SENSOR_DIM]
    sens = f64_array(addr[A_SENSOR, b], dims[D_NSENSOR])
    cvel = f64_array(addr[A_CVEL, b], 6 * dims[D_NBODY])
    com = f64_array(addr[A_SUBTREE_COM, b], 3 * dims[D_NBODY])
    root = 3 * dims[D_ROOT]
    num = [0.0] * nw
    den = [0.0] * nw
    for k in range(nw * nr):               # numpy's nonzero order, and bincount's sums in it
        s = k * dim
        f = sens[s + 1]
        if sens[s] > 0 and f > 0:
            c = 6 * roller_body[k]
            r0, r1, r2 = sens[s + 4] - com[root], sens[s + 5] - com[root + 1], sens[s + 6] - com[root + 2]
            vx = cvel[c + 3] + cvel[c + 1] * r2 - cvel[c + 2] * r1
            vy = cvel[c + 4] + cvel[c + 2] * r0 - cvel[c] * r2
            num[k // nr] += f * math.hypot(vx, vy)
            den[k // nr] += f
    for i in range(nw):
        out[i] = num[i] / den[i] if den[i] > 0 else math.nan


@jit
def contact_slips(mj, out):
    """:func:`contact_slip` of every run into ``out`` (B, 4)."""
    for b in range(out.shape[0]):
        contact_slip(mj, b, out[b])


@jit
def twin_log(pargs, slots, j):
    """Row ``j`` of the kept runs' plant series (``PlantInfo``'s wheel speeds, slip and diagnostics)."""
    addr, dims, wheel_dof = pargs.mj.addr, pargs.mj.dims, pargs.mj.wheel_dof
    speed, slip, height, angle = pargs.logged     # KERNEL_SERIES' order
    for s in range(slots.shape[0]):
        b = slots[s]
        qp = f64_array(addr[A_QPOS, b], dims[D_NQ])
        qv = f64_array(addr[A_QVEL, b], dims[D_NV])
        for i in range(wheel_dof.shape[0]):
            speed[j, s, i] = qv[wheel_dof[i]]
        contact_slip(pargs.mj, b, slip[j, s])
        height[j, s, 0] = qp[2]
        angle[j, s, 0] = tilt(qp[4], qp[5])


@jit
def read_wheels(mj, dargs, t):
    """The wheels as a speed drive's encoders see them (:mod:`mecanum_twin.blocks.driver_kernels`): each wheel
    joint's angle and speed into ``dargs.phi``, ``dargs.w`` (B, 4), the reading's time ``t``; ``mj`` a
    :class:`TwinView` (the compiled loop's or the plant's own batch rows)."""
    addr, dims, wheel_dof, wheel_qpos = mj.addr, mj.dims, mj.wheel_dof, mj.wheel_qpos
    phi, w = dargs.phi, dargs.w
    for b in range(phi.shape[0]):
        qp = f64_array(addr[A_QPOS, b], dims[D_NQ])
        qv = f64_array(addr[A_QVEL, b], dims[D_NV])
        for i in range(4):
            phi[b, i] = qp[wheel_qpos[i]]
            w[b, i] = qv[wheel_dof[i]]
    dargs.t_last[0] = t


@jit
def twin_wheels(pargs, dargs, t):
    """The chunk loop's wheel reading (:func:`read_wheels` of the compiled loop's own ``MjData``)."""
    read_wheels(pargs.mj, dargs, t)
