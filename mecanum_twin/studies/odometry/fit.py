"""The odometry calibration (docs/calibration.md, "Odometry from encoders and a pose"): the odometry model of
:mod:`mecanum_twin.logs.kinematic` fitted to a log of the wheels' encoders and an external pose by
``scipy.optimize.least_squares``.

The residual: the pose's motion over windows of ``window`` seconds (starting every half window, within a
segment and ``max_offset`` clear of its ends, from one pose sample to the last one at most ``window`` later), each window's measured increment
against the odometry's, both in the robot frame at the window's start: ``(dx_c, dy_c, L dtheta)`` with ``L``
the nominal ``l_1 + l_2`` (a heading in metres at the wheels). The odometry's increment is read off one
integration of the whole segment from the origin (:func:`~mecanum_twin.logs.kinematic.integrate`; a rotation
and a shift of its start move every window's increment with it), so a window starts from the measured pose at
no extra cost. Windows, not the sample-to-sample increments: the pose's noise enters every increment's two
ends whatever its length, so increments of one sample (a few millimetres of motion) are mostly noise and the
time offset moves them hardly at all; and not the whole integrated path: its heading error accumulates, which
makes the residual strongly nonlinear in the parameters and lets the first seconds weigh on all the rest.

The fitted parameters (:data:`FULL`): the four wheels' rolling radii ``r_j`` (the report's ``r`` is their mean
and ``wheel_scale`` ``r_j / r``), ``l_1 + l_2`` (split in the nominal ratio ``l_1 : l_2``: the log sees only
the sum), the encoders' time offset (started from :func:`cross_correlation_offset`) and the lateral slip
factor ``k_y`` (``x_c`` and rotation factors would repeat ``r`` and ``l_1 + l_2``). :data:`PLAIN` is the plain
two-parameter fit of ``r`` and ``l_1 + l_2`` alone.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from mecanum_twin.io.logfile import Log, LogError
from mecanum_twin.logs.kinematic import (Odometry, body_increments, forward_matrix, integrate, pose_errors,
                                         pose_rows, replay_ideal, shifted_angles, wheel_angles)
from mecanum_twin.model.kinematics import robot_to_world, world_to_robot
from mecanum_twin.model.params import Params

FULL = ("wheel_radii", "sum_l", "time_offset", "lateral_slip")
PLAIN = ("r", "sum_l")
WINDOW_S = 1.0          # [s] the residual's window (module doc)
STRIDE = 0.5            # windows start every STRIDE * window (half overlapping)
MAX_OFFSET_S = 0.5      # [s] the time offset searched within +- this


def windows(log: Log, window: float, margin: float = 0.0) -> list[np.ndarray]:
    """Per segment, the (n, 2) rows (start, end) of the residual's windows (module doc), ``margin`` [s] clear of
    the segment's ends (the encoders' data at ``t + time_offset`` known for every offset searched)."""
    has = pose_rows(log)
    out = []
    for a, b in log.segments:
        inner = (log.t[a:b] >= log.t[a] + margin) & (log.t[a:b] <= log.t[b - 1] - margin)
        rows = a + np.flatnonzero(has[a:b] & inner)
        t = log.t[rows]
        if len(rows) < 2:
            out.append(np.zeros((0, 2), int))
            continue
        pairs, start = [], 0
        while start < len(rows) - 1:
            end = int(np.searchsorted(t, t[start] + window * (1 + 1e-9), side="right")) - 1
            if end > start:
                pairs.append((rows[start], rows[end]))
            nxt = int(np.searchsorted(t, t[start] + STRIDE * window * (1 - 1e-9)))
            start = max(nxt, start + 1)
        out.append(np.array(pairs, int).reshape(-1, 2))
    return out


def measured_increments(log: Log, wins: list[np.ndarray]) -> np.ndarray:
    """The pose's increments over the windows, (n, 3) ``(dx_c, dy_c, dtheta)`` in the robot frame at each start."""
    parts = [np.zeros((0, 3))]
    for w in wins:
        if len(w):
            q0, q1 = log.pose[w[:, 0]], log.pose[w[:, 1]]
            d = np.column_stack([q1[:, :2] - q0[:, :2], q1[:, 2] - q0[:, 2]])
            parts.append(world_to_robot(q0[:, 2], d))
    return np.concatenate(parts)


def predicted_increments(log: Log, Phi: np.ndarray, odo: Odometry, wins: list[np.ndarray]) -> np.ndarray:
    """The odometry's increments over the windows (as :func:`measured_increments`), from one integration per
    segment (module doc)."""
    parts = [np.zeros((0, 3))]
    for (a, b), w in zip(log.segments, wins):
        if len(w):
            dPhi = np.diff(shifted_angles(log.t[a:b], Phi[a:b], odo.time_offset), axis=0)
            P = integrate(np.zeros(3), body_increments(odo, dPhi))
            q0, q1 = P[w[:, 0] - a], P[w[:, 1] - a]
            d = np.column_stack([q1[:, :2] - q0[:, :2], q1[:, 2] - q0[:, 2]])
            parts.append(world_to_robot(q0[:, 2], d))
    return np.concatenate(parts)


def cross_correlation_offset(log: Log, Phi: np.ndarray, nominal: Params, max_offset: float = MAX_OFFSET_S) -> float:
    """The encoders' time offset [s] at the peak of the cross-correlation of the wheels' velocity with the pose's,
    summed over x, y and ``L omega``: the wheels' through eq. (4)'s forward kinematics of the nominal geometry,
    turned to the world by the measured heading; on a uniform grid of the median row interval, the pose's rows the
    same for every lag (the grid less ``max_offset`` at each end). Each lag's correlation is normalized by the
    wheels' energy over the rows it takes (the correlation coefficient, which is largest where the two agree up to
    a scale; the raw sum is not, where the motion's energy changes near the ends), to the grid's resolution (the fit
    refines it). Positive: the encoders lag."""
    has = pose_rows(log)
    dt = float(np.median(np.diff(log.t)))
    L = nominal.l_1 + nominal.l_2
    nlag = int(math.ceil(max_offset / dt))
    num, energy = np.zeros(2 * nlag + 1), np.zeros(2 * nlag + 1)
    for a, b in log.segments:
        rows = a + np.flatnonzero(has[a:b])
        if len(rows) < 2 or log.t[rows[-1]] - log.t[rows[0]] < 4 * max_offset + 8 * dt:
            continue
        grid = np.arange(log.t[rows[0]], log.t[rows[-1]], dt)
        pose = np.column_stack([np.interp(grid, log.t[rows], log.pose[rows, j]) for j in range(3)])
        phi = np.column_stack([np.interp(grid, log.t[a:b], Phi[a:b, j]) for j in range(4)])
        v_pose = np.gradient(pose, dt, axis=0) * [1.0, 1.0, L]
        v_wheel = robot_to_world(pose[:, 2], np.gradient(phi, dt, axis=0) @ forward_matrix(nominal).T) * [1.0, 1.0, L]
        v_pose -= v_pose.mean(axis=0)
        v_wheel -= v_wheel.mean(axis=0)
        n = len(grid)
        ref = v_pose[nlag:n - nlag]
        for k, lag in enumerate(range(-nlag, nlag + 1)):   # the wheels at t + lag dt against the pose at t
            x = v_wheel[nlag + lag:n - nlag + lag]
            num[k] += float(np.sum(x * ref))
            energy[k] += float(np.sum(x * x))
    if not np.all(energy > 0):
        return 0.0
    return (int(np.argmax(num / np.sqrt(energy))) - nlag) * dt


@dataclass
class Fit:
    """A fitted odometry: the model, what was fitted, the residual's RMS per component (``dx_c, dy_c [m], L
    dtheta [m]``), the cost's evaluations and the fit's wall time, the cross-correlation's offset."""

    odometry: Odometry
    fitted: tuple
    residual_rms: tuple
    evaluations: int
    wall_s: float
    offset_xcorr: float | None
    windows: int

    def summary(self, nominal: Params, counts_per_turn: int | None = None) -> dict:
        o = self.odometry
        s = np.asarray(o.wheel_scale)
        out = {"fitted": list(self.fitted), "r": o.params.r, "l_1 + l_2": o.params.l_1 + o.params.l_2,
               "l_1": o.params.l_1, "l_2": o.params.l_2, "wheel_scale": s.tolist(),
               "wheel_radii": (o.params.r * s).tolist(), "time_offset": o.time_offset, "slip": list(o.slip),
               "time_offset_xcorr": self.offset_xcorr, "windows": self.windows,
               "residual_rms": {"dx_c": self.residual_rms[0], "dy_c": self.residual_rms[1],
                                "L dtheta": self.residual_rms[2]},
               "evaluations": self.evaluations, "wall_s": self.wall_s}
        if counts_per_turn:    # the counts per turn that would explain each wheel's scale, its radius nominal
            out["counts_per_turn"] = (counts_per_turn * nominal.r / (o.params.r * s)).tolist()
        return out


def _geometry(nominal: Params, r: float, sum_l: float) -> Params:
    share = nominal.l_1 / (nominal.l_1 + nominal.l_2)
    return nominal.replace(r=float(r), l_1=float(sum_l * share), l_2=float(sum_l * (1 - share)))


def _model(nominal: Params, what: tuple, x: np.ndarray) -> Odometry:
    if what == PLAIN:
        return Odometry(_geometry(nominal, x[0], x[1]))
    radii = x[:4]
    r = float(np.mean(radii))
    return Odometry(_geometry(nominal, r, x[4]), wheel_scale=tuple(float(v) for v in radii / r),
                    time_offset=float(x[5]), slip=(1.0, float(x[6]), 1.0))


def calibrate(log: Log, nominal: Params, what: tuple = FULL, *, window: float = WINDOW_S,
              max_offset: float = MAX_OFFSET_S) -> Fit:
    """Fit :data:`FULL` or :data:`PLAIN` (module doc) to ``log`` from the ``nominal`` geometry."""
    if what not in (FULL, PLAIN):
        raise ValueError(f"what: {what!r}; allowed: FULL or PLAIN")
    Phi = wheel_angles(log.t, log.w, log.phi, log.segments)
    wins = windows(log, window, max_offset)
    n = sum(len(w) for w in wins)
    k = 2 if what == PLAIN else 7
    if 3 * n < 2 * k:
        raise LogError(f"log: {n} window(s) of {window:g} s with a pose; allowed: at least {math.ceil(2 * k / 3)} "
                       f"(a longer log, or a shorter --window)")
    meas = measured_increments(log, wins)
    L = nominal.l_1 + nominal.l_2
    weight = np.array([1.0, 1.0, L])
    r0, a0 = nominal.r, L
    t0 = time.perf_counter()
    offset0 = None
    if what == PLAIN:
        x0, lo, hi = np.array([r0, a0]), [0.2 * r0, 0.2 * a0], [5 * r0, 5 * a0]
        scale = x0.copy()
    else:
        offset0 = cross_correlation_offset(log, Phi, nominal, max_offset)
        x0 = np.array([r0, r0, r0, r0, a0, offset0, 1.0])
        lo = [0.2 * r0] * 4 + [0.2 * a0, -max_offset, 0.2]
        hi = [5 * r0] * 4 + [5 * a0, max_offset, 5.0]
        scale = np.array([r0] * 4 + [a0, 0.01, 1.0])      # the offset's scale: 10 ms

    def residual(x):
        return ((predicted_increments(log, Phi, _model(nominal, what, x), wins) - meas) * weight).ravel()

    res = least_squares(residual, x0, bounds=(lo, hi), x_scale=scale, method="trf")
    wall = time.perf_counter() - t0
    per = res.fun.reshape(-1, 3)
    rms = tuple(float(v) for v in np.sqrt(np.mean(per ** 2, axis=0)))
    return Fit(_model(nominal, what, res.x), what, rms, int(res.nfev), wall, offset0, n)


def slip_figures(log: Log, odo: Odometry, window: float = WINDOW_S, margin: float = MAX_OFFSET_S) -> dict:
    """Per robot-frame direction (``x_c``, ``y_c``, rotation), the ratio of the motion the pose measured to the
    motion the odometry ``odo`` gives (least squares through the origin over the windows of the residual):
    below 1, the chassis moved less than its wheels say (slip)."""
    Phi = wheel_angles(log.t, log.w, log.phi, log.segments)
    wins = windows(log, window, margin)
    meas, pred = measured_increments(log, wins), predicted_increments(log, Phi, odo, wins)
    out = {}
    for j, name in enumerate(("x_c", "y_c", "rotation")):
        den = float(np.sum(pred[:, j] ** 2))
        out[name] = float(np.sum(meas[:, j] * pred[:, j]) / den) if den > 0 else None
    return out


def validate(log: Log, models: dict) -> dict:
    """The kinematic replay (ideal model) of each named odometry model over ``log``: name -> its
    :func:`~mecanum_twin.logs.kinematic.pose_errors`."""
    names = list(models)
    pred = replay_ideal(log, [models[n] for n in names])
    return {n: pose_errors(log, pred[i]) for i, n in enumerate(names)}
