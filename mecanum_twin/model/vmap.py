"""The voltage map (23), its inverse and the supply limit, per run, with the matrices of
:class:`mecanum_twin.model.kinematics.VoltageMap` (``EpT_cols`` (3, 4, P): ``U = sum_j EpT_cols[j] tau_robot[j]``;
``Eg_cols`` (4, 3, P): ``F = sum_j Eg_cols[j] U[j]``; P the parameter sets, B or 1 for all rows).

Each sum runs in the order ``j = 0, 1, ...`` (the order the numpy form used); every kernel writes into the
arrays it is given: ``theta`` (B,), forces (B, 3), voltages (B, 4), robot-frame forces as rows (3, B).
"""
from __future__ import annotations

import numpy as np

from mecanum_twin.compiled import jit, jitable


@jitable
def to_robot(s, c, vx, vy):
    """Eq. (1) inverted, planar part: ``R(theta)^T (v_x, v_y) = (s v_x - c v_y, c v_x + s v_y)``
    (``s, c = sin theta, cos theta``; the theta component passes through)."""
    return s * vx - c * vy, c * vx + s * vy


@jitable
def to_world(s, c, vx, vy):
    """Eq. (1), planar part: ``R(theta) (v_x, v_y) = (s v_x + c v_y, -c v_x + s v_y)``."""
    return s * vx + c * vy, s * vy - c * vx


@jitable
def motor_force(e0, e1, e2, e3, u0, u1, u2, u3):
    """One component of ``E^T (r_e k_a/R_a) U`` (eqs. (3)/(23)), the robot-frame motor force: the four voltage
    columns ``e_j`` (a row of ``VoltageMap.Eg_cols``) times the voltages, summed in column order (the ideal
    plant's kernel and the voltage map's both call it)."""
    return e0 * u0 + e1 * u1 + e2 * u2 + e3 * u3


@jit
def _motor_force(Eg_cols, p, U, b, i):
    """Component ``i`` of ``E^T (r_e k_a/R_a) U_b`` (the robot-frame motor force), parameter set ``p``."""
    return motor_force(Eg_cols[0, i, p], Eg_cols[1, i, p], Eg_cols[2, i, p], Eg_cols[3, i, p],
                       U[b, 0], U[b, 1], U[b, 2], U[b, 3])


@jit
def _tau_row(Eg_cols, p, theta, U, b, tau_out):
    """Inverse of (23) for row ``b``: ``tau = R(theta) E^T (r_e k_a/R_a) U`` into ``tau_out[b]``."""
    fx, fy, ft = _motor_force(Eg_cols, p, U, b, 0), _motor_force(Eg_cols, p, U, b, 1), _motor_force(Eg_cols, p, U, b, 2)
    tau_out[b, 0], tau_out[b, 1] = to_world(np.sin(theta[b]), np.cos(theta[b]), fx, fy)
    tau_out[b, 2] = ft


@jit
def voltage(EpT_cols, theta, tau, U_out):
    """Eq. (23): ``U = R_a/(k_a r_e) (E^T)^+ R(theta)^{-1} tau`` per row."""
    one = EpT_cols.shape[2] == 1
    for b in range(tau.shape[0]):
        p = 0 if one else b
        rx, ry = to_robot(np.sin(theta[b]), np.cos(theta[b]), tau[b, 0], tau[b, 1])
        rt = tau[b, 2]
        for i in range(4):
            U_out[b, i] = EpT_cols[0, i, p] * rx + EpT_cols[1, i, p] * ry + EpT_cols[2, i, p] * rt


@jit
def force(Eg_cols, theta, U, tau_out):
    """Inverse of (23): ``tau = R(theta) E^T (r_e k_a/R_a) U`` per row."""
    one = Eg_cols.shape[2] == 1
    for b in range(U.shape[0]):
        _tau_row(Eg_cols, 0 if one else b, theta, U, b, tau_out)


@jit
def robot_force_rows(Eg_cols, U, F_out):
    """``E^T (r_e k_a/R_a) U``, the motors' generalized force in the robot frame, as rows: ``F_out`` (3, B)."""
    one = Eg_cols.shape[2] == 1
    for b in range(U.shape[0]):
        p = 0 if one else b
        for i in range(3):
            F_out[i, b] = _motor_force(Eg_cols, p, U, b, i)


@jit
def supply_limit(Eg_cols, limited, U_max, theta, tau, U, U_out, tau_out):
    """``[supply] U_max``: each voltage clipped to ``[-U_max, U_max]`` (NaN stays NaN, as ``np.clip``) into
    ``U_out``; ``tau_out`` the force the clipped voltages apply (inverse of (23)) for the ``limited`` runs,
    ``tau`` as asked for the others. ``U_max`` (B,) is inf for an unlimited run."""
    one = Eg_cols.shape[2] == 1
    for b in range(U.shape[0]):
        hi = U_max[b]
        lo = -hi
        for j in range(4):
            u = U[b, j]
            U_out[b, j] = u if u != u else (lo if u < lo else (hi if u > hi else u))
        if limited[b]:
            _tau_row(Eg_cols, 0 if one else b, theta, U_out, b, tau_out)
        else:
            for i in range(3):
                tau_out[b, i] = tau[b, i]


@jit
def setpoints(E_cols, twist, W_out):
    """Eq. (4) on a speed drive: the wheel-speed setpoints ``w = E twist`` (``twist`` the robot-frame body twist,
    (B, 3)) per row into ``W_out`` (B, 4); ``E_cols`` (3, 4, P) column j of E as (4, P), summed in column order."""
    one = E_cols.shape[2] == 1
    for b in range(twist.shape[0]):
        p = 0 if one else b
        for i in range(4):
            W_out[b, i] = E_cols[0, i, p] * twist[b, 0] + E_cols[1, i, p] * twist[b, 1] + E_cols[2, i, p] * twist[b, 2]
