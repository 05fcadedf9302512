"""Frames, wheel kinematics and the voltage map, eqs. (1), (4) and (23).

Convention (eq. 1): ``R(theta)`` maps robot-frame vectors to the world, ``R(theta) = Rot_z(theta - pi/2)``,
so ``theta`` is the heading of the robot's ``y_c`` axis. Everything is batched over leading axes.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mecanum_twin.model import vmap as _k
from mecanum_twin.compiled import rows
from mecanum_twin.model.vmap import to_robot, to_world
from mecanum_twin.model.params import E_matrix, Params, as_batch


def rotation(theta: np.ndarray | float) -> np.ndarray:
    """Eq. (1): ``R(theta) = [[sin, cos, 0], [-cos, sin, 0], [0, 0, 1]]`` (world <- robot); (..., 3, 3)."""
    s, c = np.sin(theta), np.cos(theta)
    z, o = np.zeros_like(s), np.ones_like(s)
    return np.stack([np.stack([s, c, z], -1), np.stack([-c, s, z], -1), np.stack([z, z, o], -1)], -2)


def _planar(theta, v, axis):
    v = np.asarray(v, float)
    s, c = np.sin(theta), np.cos(theta)
    if axis == 0:     # axis-major (3, ...) arrays: contiguous rows
        out = np.empty(v.shape)
        out[2] = v[2]
        return s, c, v[0], v[1], out, (0, 1)
    # the loop's case (theta (B,), v (B, 3)) skips the (slow, pure-Python) shape broadcast
    ss = np.shape(s)
    shape = v.shape if ss == () or ss == v.shape[:-1] else np.broadcast_shapes(ss + (3,), v.shape)
    out = np.empty(shape)
    out[..., 2] = v[..., 2]
    return s, c, v[..., 0], v[..., 1], out, ((..., 0), (..., 1))


def world_to_robot(theta, v_world: np.ndarray, axis: int = -1) -> np.ndarray:
    """``R(theta)^{-1} v = R^T v = (s v_x - c v_y, c v_x + s v_y, w)``, without building the matrix; ``axis``
    is the axis of (x, y, theta): -1, or 0 for axis-major (3, ...) arrays."""
    s, c, vx, vy, out, (ix, iy) = _planar(theta, v_world, axis)
    out[ix], out[iy] = to_robot(s, c, vx, vy)
    return out


def robot_to_world(theta, v_robot: np.ndarray, axis: int = -1) -> np.ndarray:
    """``R(theta) v = (s v_x + c v_y, -c v_x + s v_y, w)`` (``axis`` as for :func:`world_to_robot`)."""
    s, c, vx, vy, out, (ix, iy) = _planar(theta, v_robot, axis)
    out[ix], out[iy] = to_world(s, c, vx, vy)
    return out


def E_pinv_T(p: Params) -> np.ndarray:
    """``(E^T)^+ = E (E^T E)^{-1}`` (4x3): the paper's ``E^+`` in eq. (23), read as the pseudo-inverse
    of ``E^T`` (the only reading with the right shape). ``E^T (E^T)^+ = I_3``."""
    E = E_matrix(p)
    return E @ np.linalg.inv(E.T @ E)


def wheel_speeds(p: Params, theta, q_v: np.ndarray) -> np.ndarray:
    """Wheel angular speeds ``omega = E R(theta)^{-1} qdot`` [rad/s], (..., 4)."""
    return world_to_robot(theta, q_v) @ E_matrix(p).T


def voltage_from_tau(p: Params, theta, tau: np.ndarray) -> np.ndarray:
    """Eq. (23): ``U = R_a/(k_a r_e) (E^T)^+ R(theta)^{-1} tau`` [V], (..., 4)."""
    return world_to_robot(theta, tau) @ E_pinv_T(p).T / p.motor_gain


def tau_from_voltage(p: Params, theta, U: np.ndarray) -> np.ndarray:
    """Inverse of eq. (23): the voltage part of the generalized force, ``tau = R(theta) E^T (r_e k_a/R_a) U``.

    Both plants are driven through this: the speed-dependent part of the motor torque is the ``D`` of eq. (3).
    """
    return robot_to_world(theta, (np.asarray(U) @ E_matrix(p)) * p.motor_gain)


def _batch_rows(x, width: int) -> np.ndarray:
    """``x`` (n, width) in the kernels' layout."""
    x = np.asarray(x, dtype=float)
    if x.ndim != 2 or x.shape[1] != width:
        raise ValueError(f"expected an array of shape (n, {width}), got {x.shape}")
    return rows(x, x.shape)


class VoltageMap:
    """Eq. (23) and its inverse with the matrices built once per run (hot-loop form), (B, ...); the arithmetic
    is :mod:`mecanum_twin.model.vmap`'s. A map of one parameter set serves any number of rows."""

    def __init__(self, params: Params | Sequence[Params]):
        ps = as_batch(params)
        EpT = np.array([E_pinv_T(p) / p.motor_gain for p in ps])            # (B, 4, 3): U = EpT tau_robot
        Eg = np.array([E_matrix(p).T * p.motor_gain for p in ps])           # (B, 3, 4): F = Eg U
        self.EpT_cols = np.ascontiguousarray(EpT.transpose(2, 1, 0))   # (3, 4, B): column j as (4, B)
        self.Eg_cols = np.ascontiguousarray(Eg.transpose(2, 1, 0))     # (4, 3, B)

    def _check(self, n: int) -> None:
        P = self.Eg_cols.shape[2]
        if P != 1 and P != n:
            raise ValueError(f"a voltage map of {P} runs got {n} rows")

    def _theta(self, theta, n: int) -> np.ndarray:
        self._check(n)
        return rows(theta, (n,))

    def voltage(self, theta, tau):
        """Eq. (23): ``U`` (B, 4) from ``tau`` (B, 3) at headings ``theta`` (B,)."""
        tau = _batch_rows(tau, 3)
        U = np.empty((len(tau), 4))
        _k.voltage(self.EpT_cols, self._theta(theta, len(tau)), tau, U)
        return U

    def robot_force_rows(self, U):
        """``E^T (r_e k_a/R_a) U``: the motors' generalized force in the robot frame, (3, B) from ``U`` (B, 4)."""
        U = _batch_rows(U, 4)
        self._check(len(U))
        F = np.empty((3, len(U)))
        _k.robot_force_rows(self.Eg_cols, U, F)
        return F

    def robot_force(self, U):
        """:meth:`robot_force_rows` as (B, 3)."""
        return self.robot_force_rows(U).T.copy()

    def tau(self, theta, U):
        """Inverse of eq. (23): ``tau = R(theta) E^T (r_e k_a/R_a) U``, (B, 3)."""
        U = _batch_rows(U, 4)
        tau = np.empty((len(U), 3))
        _k.force(self.Eg_cols, self._theta(theta, len(U)), U, tau)
        return tau


class SetpointMap:
    """Eq. (4) on the controller's side of a speed drive: the wheel-speed setpoints ``w = E twist`` [rad/s] of a
    robot-frame body twist, with the controller's (nominal) ``r`` and ``l_1 + l_2`` (as ros2_control's
    ``mecanum_drive_controller`` uses its configured ones), (B, ...); the arithmetic is
    :func:`mecanum_twin.model.vmap.setpoints`."""

    def __init__(self, params: Params | Sequence[Params]):
        ps = as_batch(params)
        self.E_cols = np.ascontiguousarray(np.array([E_matrix(p) for p in ps]).transpose(2, 1, 0))   # (3, 4, B)

    def wheels(self, twist):
        """``w = E twist``, (B, 4) from ``twist`` (B, 3)."""
        twist = _batch_rows(twist, 3)
        W = np.empty((len(twist), 4))
        _k.setpoints(self.E_cols, twist, W)
        return W
