"""Kinematic replay of a log's wheel encoders (docs/logs.md, "Kinematic replay"): the chassis moved by the
measured wheel motion through eq. (4)'s forward kinematics, from the first measured pose of each segment, and
compared with the log's external pose (a motion-capture pose). No voltage and no command is read: a log with
the wheels' encoders (``w`` or ``phi``) and a pose is enough. The twin's counterpart (the wheels servoed to the
measured speeds, the rollers and the floor doing the rest) is :mod:`.kinematic_twin`.

The odometry model (:class:`Odometry`), per interval ``[t_k, t_k+1]`` of the log's rows:

1. the wheel angles ``Phi(t)`` (:func:`wheel_angles`): the logged ``phi``, else the trapezoid integral of the
   logged ``w`` from 0 at each segment's first row; piecewise linear in time;
2. the encoders' time offset ``tau`` (``time_offset``): the wheels at pose time ``t`` are ``Phi(t + tau)``
   (a positive ``tau``: the encoders' time stamps lag the pose's); a replay predicts only the rows whose
   ``t + tau`` lies within the segment's encoder data (:func:`known_rows`), the last ``tau`` of a segment (or the
   first, for a negative ``tau``) is not known;
3. the per-wheel scale ``s_j`` (``wheel_scale``: wheel ``j`` rolls on a radius ``r s_j``, or its encoder counts
   ``1 / s_j`` times the turns it reports);
4. the robot-frame increment ``db = k . E^+ (s . dPhi)`` (:func:`body_increments`), with ``E^+ = (E^T E)^-1 E^T``
   the left inverse of eq. (4)'s ``E`` (:func:`mecanum_twin.model.kinematics.E_pinv_T`, transposed) and ``k``
   the slip factors per robot-frame direction (``slip``: ``x_c``, ``y_c``, rotation);
5. heading ``theta_k+1 = theta_k + db_theta``, position ``p_k+1 = p_k + R(theta_k + db_theta / 2) (db_x, db_y)``
   (eq. 1's ``R`` at the interval's mid heading: second order in the step) (:func:`integrate`);
6. a replay starts each segment from the pose that best fits the measured poses of its first :data:`START_S`
   seconds through the odometry's own motion (:func:`start_pose`): one sample's noise would otherwise set the
   heading of the whole replay.

Everything is batched over a leading axis of odometry models (one model is a batch of one).
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from mecanum_twin.io.logfile import Log, LogError
from mecanum_twin.io.tomlfile import InputError, Option, check_declared, read_toml
from mecanum_twin.model.kinematics import E_pinv_T, robot_to_world
from mecanum_twin.model.params import Params

START_S = 0.5   # [s] the measured poses a replay's start pose is fitted to (start_pose)

# The odometry's own factors beyond Params' r, l_1, l_2 (a calibrated file's [odometry] table, docs/logs.md)
ODOMETRY_OPTIONS = {
    "wheel_scale": Option("vector", (1.0, 1.0, 1.0, 1.0), "per-wheel factor on the rolling radius r (or the "
                          "inverse of the encoder's counts per turn over the nominal)", lo=0.0, lo_open=True, n=4),
    "time_offset": Option("number", 0.0, "the encoders' time stamps lag the pose's by this: the wheels at pose "
                          "time t are the logged ones at t + time_offset", lo=-10.0, hi=10.0, unit="s"),
    "slip": Option("vector", (1.0, 1.0, 1.0), "ratio of the chassis' motion to the wheels' per robot-frame "
                   "direction (x_c, y_c, rotation); the ideal model only (the twin's floor makes its own)",
                   lo=0.0, lo_open=True, n=3),
}


@dataclass(frozen=True)
class Odometry:
    """One odometry model: ``params`` (its ``r``, ``l_1``, ``l_2`` are eq. (4)'s ``E``) and the factors of
    :data:`ODOMETRY_OPTIONS` (at their defaults: the nominal kinematics of eq. 4)."""

    params: Params = field(default_factory=Params)
    wheel_scale: tuple = ODOMETRY_OPTIONS["wheel_scale"].default
    time_offset: float = ODOMETRY_OPTIONS["time_offset"].default
    slip: tuple = ODOMETRY_OPTIONS["slip"].default

    def factors(self) -> dict:
        """The :data:`ODOMETRY_OPTIONS` values, by name."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name in ODOMETRY_OPTIONS}


def odometry_from_table(src: str, table: dict | None, params: Params) -> Odometry:
    """An :class:`Odometry` of ``params`` and a file's ``[odometry]`` table (checked against
    :data:`ODOMETRY_OPTIONS`: a bad key or value is one :class:`InputError` line naming ``src``)."""
    kw = check_declared(InputError, src, "odometry", table or {}, ODOMETRY_OPTIONS, "odometry")
    return Odometry(params, **{k: (tuple(v) if isinstance(v, (list, tuple)) else float(v)) for k, v in kw.items()})


def read_odometry_file(path, params: Params) -> Odometry:
    """The odometry of ``params`` and the ``[odometry]`` table of the TOML file at ``path`` (``odometry``
    writes it; none: the nominal factors; no file: ``Odometry(params)``)."""
    if path is None:
        return Odometry(params)
    raw, _ = read_toml(Path(path), InputError, "params file")
    return odometry_from_table(str(path), raw.get("odometry"), params)


def as_models(odos: Odometry | Sequence[Odometry]) -> tuple[Odometry, ...]:
    """One model or a sequence of them, as a tuple (one is a batch of one)."""
    return (odos,) if isinstance(odos, Odometry) else tuple(odos)


# --- the model --------------------------------------------------------------------------------------------
def wheel_angles(t: np.ndarray, w: np.ndarray | None, phi: np.ndarray | None, segments) -> np.ndarray:
    """Step 1 of the module doc: ``Phi`` (N, 4) [rad], the logged angles where the log has them, else the
    trapezoid integral of ``w`` from 0 at each segment's first row. A row where a wheel was not sampled (NaN)
    takes the straight line between its neighbours (held past the last)."""
    src = phi if phi is not None else w
    if src is None:
        raise LogError("log: no wheel motion (w1..w4 or phi1..phi4); allowed: a log with wheel speeds or angles")
    out = np.full(src.shape, np.nan)
    for a, b in segments:
        ts = t[a:b]
        for j in range(4):
            v = src[a:b, j]
            ok = np.isfinite(v)
            if ok.sum() < 2:
                raise LogError(f"log: wheel {j + 1} has {int(ok.sum())} sample(s) in rows {a}..{b - 1}; allowed: "
                               "at least 2 per segment")
            filled = np.interp(ts, ts[ok], v[ok])
            if phi is None:     # trapezoid rule over the rows
                filled = np.concatenate([[0.0], np.cumsum(0.5 * np.diff(ts) * (filled[1:] + filled[:-1]))])
            out[a:b, j] = filled
    return out


def shifted_angles(t: np.ndarray, Phi: np.ndarray, tau: float) -> np.ndarray:
    """Step 2: ``Phi(t + tau)`` (N, 4) over one segment's rows (linear between rows, held past its ends: only
    :func:`known_rows` are the wheels')."""
    if tau == 0.0:
        return Phi
    ts = t + tau
    return np.stack([np.interp(ts, t, Phi[:, j]) for j in range(Phi.shape[1])], -1)


def known_rows(t: np.ndarray, tau: float) -> np.ndarray:
    """Which of one segment's rows ``t`` have their wheels known at ``t + tau`` (within ``[t_0, t_end]``)."""
    ts = t + tau
    return (ts >= t[0] - 1e-12) & (ts <= t[-1] + 1e-12)


def forward_matrix(p: Params) -> np.ndarray:
    """``E^+ = (E^T E)^-1 E^T`` (3x4), the left inverse of eq. (4)'s ``E``: the robot-frame twist of four wheel
    speeds (least squares over the four): ``E_pinv_T(p).T``."""
    return E_pinv_T(p).T


def body_increments(odo: Odometry, dPhi: np.ndarray) -> np.ndarray:
    """Steps 3-4: the robot-frame increments ``k . E^+ (s . dPhi)`` (n, 3) of wheel increments ``dPhi`` (n, 4)."""
    return (dPhi * np.asarray(odo.wheel_scale)) @ forward_matrix(odo.params).T * np.asarray(odo.slip)


def integrate(q0: np.ndarray, db: np.ndarray) -> np.ndarray:
    """Step 5: the poses (n + 1, 3) from ``q0`` (3,) through robot-frame increments ``db`` (n, 3): the heading
    summed, each displacement turned to the world by eq. (1)'s ``R`` at its interval's mid heading."""
    theta = q0[2] + np.concatenate([[0.0], np.cumsum(db[:, 2])])
    mid = theta[:-1] + 0.5 * db[:, 2]
    dxy = robot_to_world(mid, np.column_stack([db[:, 0], db[:, 1], np.zeros(len(db))]))[:, :2]
    xy = q0[:2] + np.concatenate([np.zeros((1, 2)), np.cumsum(dxy, axis=0)])
    return np.column_stack([xy, theta])


# --- the replay and its errors ---------------------------------------------------------------------------------
def pose_rows(log: Log) -> np.ndarray:
    if log.pose is None:
        raise LogError("log: no pose (x, y, theta); allowed: a log with an external pose to compare with")
    return np.all(np.isfinite(log.pose), axis=1)


def replay_ideal(log: Log, odos: Odometry | Sequence[Odometry]) -> np.ndarray:
    """The kinematic replay on the ideal model: the poses (B, N, 3) the odometry models give at the log's rows,
    each segment from its first row with a measured pose and known wheels (:func:`replay_rows`; other rows NaN)."""
    models = as_models(odos)
    Phi = wheel_angles(log.t, log.w, log.phi, log.segments)
    out = np.full((len(models), len(log.t), 3), np.nan)
    for i, odo in enumerate(models):
        for (a, b), (k0, k1) in zip(log.segments, replay_rows(log, odo.time_offset)):
            if k1 > k0:
                dPhi = np.diff(shifted_angles(log.t[a:b], Phi[a:b], odo.time_offset)[k0 - a:k1 - a + 1], axis=0)
                rel = integrate(np.zeros(3), body_increments(odo, dPhi))
                out[i, k0:k1 + 1] = placed(start_pose(log, k0, rel), rel)
    return out


def placed(q0: np.ndarray, rel: np.ndarray) -> np.ndarray:
    """Poses ``rel`` (n, 3), integrated from the origin at heading 0 (:func:`integrate`), moved to start at ``q0``:
    ``theta = theta_0 + theta_rel``, ``p = p_0 + Rot_z(theta_0) p_rel`` (what :func:`integrate` from ``q0`` gives:
    eq. (1)'s ``R`` is a rotation)."""
    c, s = math.cos(q0[2]), math.sin(q0[2])
    x, y = rel[:, 0], rel[:, 1]
    return np.column_stack([q0[0] + c * x - s * y, q0[1] + s * x + c * y, q0[2] + rel[:, 2]])


def start_pose(log: Log, k0: int, rel: np.ndarray, seconds: float | None = None) -> np.ndarray:
    """The replay's start pose at row ``k0``: the pose that, moved by the odometry's own motion ``rel`` (rows ``k0``
    on, from the origin), best fits (least squares) the measured poses of the rows within ``seconds`` (default
    :data:`START_S`) of ``k0``: their noise averaged, where one sample's heading noise alone would turn the whole
    replay. ``theta_0`` the mean of ``theta_k - theta_rel,k``, then ``p_0`` the mean of ``p_k - Rot_z(theta_0)
    p_rel,k``."""
    span = START_S if seconds is None else seconds
    n = int(np.searchsorted(log.t, log.t[k0] + span, side="right")) - k0
    rows = np.flatnonzero(pose_rows(log)[k0:k0 + min(n, len(rel))])
    meas, r = log.pose[k0 + rows], rel[rows]
    th0 = float(np.mean(meas[:, 2] - r[:, 2]))
    moved = placed(np.array([0.0, 0.0, th0]), r)
    return np.array([*np.mean(meas[:, :2] - moved[:, :2], axis=0), th0])


def replay_rows(log: Log, tau: float) -> list[tuple[int, int]]:
    """Per segment, the first and the last row a replay predicts: from the first row with a measured pose and known
    wheels (:func:`known_rows`) to the last with known wheels; ``(0, 0)`` where there is none."""
    has = pose_rows(log)
    out = []
    for a, b in log.segments:
        known = known_rows(log.t[a:b], tau)
        start = np.flatnonzero(has[a:b] & known)
        last = np.flatnonzero(known)
        out.append((a + int(start[0]), a + int(last[-1])) if start.size else (0, 0))
    return out


def pose_errors(log: Log, pred: np.ndarray) -> dict:
    """The prediction ``pred`` (N, 3) against the log's pose, over the rows where both are finite: per segment
    the position error's RMS and its value at the segment's last such row (``position_rms``, ``position_end``
    [m]) and the heading's (``heading_rms``, ``heading_end`` [rad]), the distance the pose travelled
    (``path_length`` [m]); and the log's: the RMS over every compared row, the end errors as the RMS of the
    segments' (the one segment's end for a log without gaps)."""
    ok = pose_rows(log) & np.all(np.isfinite(pred), axis=1)
    segs, all_p, all_h, ends_p, ends_h = [], [], [], [], []
    for a, b in log.segments:
        rows = a + np.flatnonzero(ok[a:b])
        if not rows.size:
            continue
        dp = np.hypot(*(pred[rows, :2] - log.pose[rows, :2]).T)
        dh = pred[rows, 2] - log.pose[rows, 2]
        path = float(np.sum(np.hypot(*np.diff(log.pose[rows, :2], axis=0).T)))
        segs.append({"rows": [int(a), int(b)], "t": [float(log.t[rows[0]]), float(log.t[rows[-1]])],
                     "path_length": path, "position_rms": _rms(dp), "position_end": float(dp[-1]),
                     "heading_rms": _rms(dh), "heading_end": float(abs(dh[-1]))})
        all_p.append(dp)
        all_h.append(dh)
        ends_p.append(dp[-1])
        ends_h.append(dh[-1])
    if not segs:
        raise LogError("log: no row with both a pose and a prediction; allowed: a log whose segments have a pose")
    return {"position_rms": _rms(np.concatenate(all_p)), "position_end": _rms(np.array(ends_p)),
            "heading_rms": _rms(np.concatenate(all_h)), "heading_end": _rms(np.array(ends_h)), "segments": segs}


def _rms(v) -> float:
    return float(math.sqrt(np.mean(np.square(v))))
