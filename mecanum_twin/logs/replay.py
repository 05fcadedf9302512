"""Replay a log on a plant (docs/logs.md, "Replay"): the logged voltages drive the plant open loop (no
controller, no observer) from the logged state, and the prediction is compared with what was logged.

:func:`predict` is the core: the log is cut into pieces (its gaps, and ``segment_s`` for multiple shooting),
each piece is one run of ONE batch of the plant, for each parameter set given (B = parameter sets x pieces,
parameter-set-major: run ``b = p * S + s``). :func:`compare` reduces a :class:`Prediction` to the errors of
replay.json.

Timing: every piece runs on a grid of the plant's step ``h`` (:func:`grid_step`) in its own time from its
first sample; each sample time is rounded to the nearest grid point (``Prediction.time_shift_s`` is the
largest shift, 0 for a log on the grid: every log the twin makes). The batch steps from one grid point where
some piece has a sample to the next, each piece holding its latest voltage, so a regular log is stepped
exactly as the closed loop stepped it (one ``plant.step(U, k h, h)`` per sample): one
:func:`mecanum_twin.sim.rollout.rollout` of the batch. The log's metadata is read once
(:func:`mecanum_twin.logs.setup.log_setup`); a caller that predicts many times passes its ``setup``.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from mecanum_twin.model import disturbances as dist
from mecanum_twin.model.kinematics import wheel_speeds
from mecanum_twin.model.params import Params
from mecanum_twin.plants import PLANTS, make_plant
from mecanum_twin.plants.mujoco.options import MUJOCO_MAX_STEP
from mecanum_twin.blocks.drivers import Driver
from mecanum_twin.io.logfile import INPUT_NAMES, Log, LogError
from mecanum_twin.logs.commands import wheel_setpoints
from mecanum_twin.logs.setup import LogSetup, log_setup
from mecanum_twin.sim.rollout import DrivenSetpoints, HeldVoltages, rollout, velocity_from_wheels

COMMAND_PERIOD_RTOL = 1e-3          # a robot's median sample interval / drive_period: whole to this share (timing jitter)
INPUTS = ("voltage", "command")      # what may drive a replay (--inputs): the logged U, or the logged commands
SIGNALS = ("w1", "w2", "w3", "w4", "x", "y", "theta", "i1", "i2", "i3", "i4")


@dataclass(frozen=True)
class _Shifted:
    """A disturbance seen from a piece that starts at ``offset`` [s] of the log: ``d(offset + t)``."""

    d: object
    offset: float

    def __call__(self, t):
        return self.d(self.offset + np.asarray(t, float))


@dataclass
class Prediction:
    """What :func:`predict` gives. Arrays are per parameter set ``p`` over the log's rows: ``pose`` (P, N, 3),
    ``q_v`` (P, N, 3), ``w`` (P, N, 4) and ``i`` (P, N, 4) (None where the log has no currents) predicted at
    each logged sample time, each row by the piece it falls in, NaN for rows not reached (interrupted).
    ``pieces``: the row ranges ``[start, stop)`` replayed, each restarted from the logged state; ``piece_of``
    (N,) the piece index of each row. ``initial_velocity``: ``"wheel speeds"`` (the no-slip inverse of eq. (4)
    of the logged ``w``) or ``"rest"`` (the log has none). ``h``: the grid step [s]; ``time_shift_s``: the
    largest shift of a sample time onto it. ``interrupted``: Ctrl-C stopped it (rows after ``rows_done``
    of each piece are NaN). ``engine_time_s``: the plant's own engine time (0 for the ideal plant).
    ``inputs``: what drove it (:data:`INPUTS`); ``U`` (P, N, 4): on ``command``, the drivers' voltages of the
    tick at each row, a piece's last row (which starts no step) the row before's (None on ``voltage``: the
    log's own)."""

    plant: str
    params: tuple[Params, ...]
    pieces: tuple[tuple[int, int], ...]
    piece_of: np.ndarray
    pose: np.ndarray
    q_v: np.ndarray
    w: np.ndarray
    i: np.ndarray | None
    initial_velocity: str
    disturbance: str
    h: float
    time_shift_s: float
    steps: int = 0
    interrupted: bool = False
    wall_s: float = 0.0
    engine_time_s: float = 0.0
    inputs: str = "voltage"
    U: np.ndarray | None = None

    @property
    def batch_size(self) -> int:
        return len(self.params) * len(self.pieces)


# ------------------------------------------------------------------ the pieces and the grid
def pieces(log: Log, segment_s: float | None = None) -> tuple[tuple[int, int], ...]:
    """The log's segments (its gaps), each cut every ``segment_s`` seconds from its first sample."""
    out = []
    for a, b in log.segments:
        if segment_s is None:
            out.append((a, b))
            continue
        if not segment_s > 0:
            raise LogError(f"--segment {segment_s!r}; allowed: a number of seconds > 0")
        k = np.floor((log.t[a:b] - log.t[a]) / segment_s + 1e-9).astype(int)
        cuts = (np.flatnonzero(np.diff(k)) + 1 + a).tolist()
        if cuts and b - cuts[-1] < 2:      # a last piece of one sample compares nothing: it joins the one before
            cuts.pop()
        bounds = [a, *cuts, b]
        out += list(zip(bounds[:-1], bounds[1:]))
    return tuple(out)


def grid_step(log: Log, plant: str, integration_step: float | None = None, setup: LogSetup | None = None) -> float:
    """The plant's step [s]: ``integration_step`` if given; else the log's ``integration_step`` or
    ``control_period`` (metadata of a twin's log, through ``setup``: :func:`~mecanum_twin.logs.setup.log_setup`)
    or its median sample interval, cut for the twin into the fewest equal steps of at most
    :data:`MUJOCO_MAX_STEP` (the scenarios' own rule: a 1 ms control period steps the twin at 1 ms)."""
    setup = log_setup(log) if setup is None else setup
    if integration_step is None:
        integration_step = setup.integration_step      # a twin's log: its scenario's own step
    if integration_step is not None:
        h = float(integration_step)
    else:
        h = float(setup.control_period or np.median(np.diff(log.t)))
        if plant == "mujoco" and h > MUJOCO_MAX_STEP:
            h = h / math.ceil(h / MUJOCO_MAX_STEP - 1e-9)
    if not h > 0 or (plant == "mujoco" and h > MUJOCO_MAX_STEP * (1 + 1e-12)):
        raise LogError(f"integration step {h!r} s; allowed: > 0" + (f" and at most {MUJOCO_MAX_STEP:g} s for the "
                                                                     "MuJoCo plant" if plant == "mujoco" else ""))
    return h


def _state_at(v: np.ndarray, row: int, a: int, b: int) -> np.ndarray:
    """Columns of ``v`` (N, m) at ``row``: the logged value where sampled, else the nearest sample of rows
    ``[a, b)`` (NaN where a column has none)."""
    out = np.array(v[row], float)
    for j in np.flatnonzero(~np.isfinite(out)):
        ok = np.flatnonzero(np.isfinite(v[a:b, j]))
        if ok.size:
            out[j] = v[a + ok[np.argmin(np.abs(ok - (row - a)))], j]
    return out


def initial_state(log: Log, p: Params, row: int, a: int, b: int) -> tuple[np.ndarray, np.ndarray]:
    """Pose and velocity (world) at ``row`` (of segment ``[a, b)``): the logged pose (``(0, 0, pi/2)`` when the
    log has none), and ``q_v = R(theta) E^+ w`` from the logged wheel speeds, the no-slip inverse of eq. (4)
    (``E^+ = ((E^T)^+)^T``, :func:`~mecanum_twin.model.kinematics.E_pinv_T`), or zero without wheel speeds."""
    q = np.array([0.0, 0.0, math.pi / 2]) if log.pose is None else _state_at(log.pose, row, a, b)
    q = np.where(np.isfinite(q), q, [0.0, 0.0, math.pi / 2])
    if log.w is None:
        return q, np.zeros(3)
    w = _state_at(log.w, row, a, b)
    w = np.where(np.isfinite(w), w, 0.0)
    return q, velocity_from_wheels(p, q[2], w)


# ------------------------------------------------------------------ what drives the replay
def replay_inputs(log: Log, asked: str | None = None) -> str:
    """What drives a replay of ``log`` (:data:`INPUTS`): ``asked`` (``--inputs``), else the logged voltages where
    the log holds them, else its commands. A log without the input asked for (or without any) is one line."""
    if asked is None:
        asked = "voltage" if log.U is not None else "command"
    if asked not in INPUTS:
        raise LogError(f"--inputs {asked!r}; allowed: {', '.join(INPUTS)}")
    if asked == "voltage" and log.U is None:
        raise LogError(f"log: has no voltages (it has {INPUT_NAMES[log.inputs]}); allowed: --inputs command for a "
                       "log of wheel-speed or twist commands (replayed through the motor drivers), or a log with "
                       "U1..U4")
    if asked == "command" and log.command is None:
        raise LogError(f"log: has no wheel-speed or twist commands (it has {INPUT_NAMES[log.inputs]}); allowed: "
                       "--inputs voltage for a log with U1..U4, replay --kinematic for a log of wheel motion only, "
                       "or a log with w_cmd1..w_cmd4 or vx_cmd, vy_cmd, wz_cmd")
    return asked


def command_grid_step(log: Log, plant: str, ps, h: float, setup: LogSetup) -> float:
    """The grid of a command replay: the drivers' period ``drive_period`` (one per replay: the parameter sets
    share it), each sample time rounded to its multiples and each tick's voltage held over one period, the
    plant stepped inside it at its own step ``h`` (:func:`grid_step`). One line (exit 2) where the period
    does not fit: not a whole multiple of the twin's physics step, or not dividing the control period the
    log's metadata names."""
    periods = sorted({p.drive_period for p in ps})
    if len(periods) > 1:
        raise LogError(f"params: drive_period {', '.join(f'{x:g}' for x in periods)} s; allowed: one drive_period "
                       "for all parameter sets of a replay")
    hd = periods[0]
    whole = lambda big, small: abs(big / small - round(big / small)) <= 1e-9 * big / small and big >= small * (1 - 1e-9)  # noqa: E731
    if plant == "mujoco" and not whole(hd, h):
        raise LogError(f"params: drive_period {hd:g} s is not a whole multiple of the MuJoCo plant's step {h:g} s; "
                       "allowed: drive_period / step a whole number >= 1 (--set plant_params.drive_period=...)")
    if setup.control_period is not None and not whole(setup.control_period, hd):
        raise LogError(f"params: drive_period {hd:g} s does not divide the log's control_period "
                       f"{setup.control_period:g} s; allowed: control_period / drive_period a whole number >= 1 "
                       "(--set plant_params.drive_period=...)")
    dt = float(np.median(np.diff(log.t)))
    ratio = dt / hd
    if setup.control_period is None and abs(ratio - round(ratio)) > COMMAND_PERIOD_RTOL * ratio:
        raise LogError(f"params: drive_period {hd:g} s does not divide the log's sample interval {dt:g} s (its "
                       f"median); allowed: sample interval / drive_period a whole number (to "
                       f"{COMMAND_PERIOD_RTOL:g} of it; --set plant_params.drive_period=...)")
    return hd


def driver_integrals(log: Log, W: np.ndarray, ps, cut, q0: np.ndarray, qv0: np.ndarray) -> np.ndarray:
    """The drivers' integrals at each piece's start (B, 4), run ``ip * S + s``: zero where the piece starts at
    the log's first row (the drivers start with the log, as a twin's run starts them); elsewhere (a piece
    after a gap or cut by ``--segment``: the drivers have been running) the drivers in the steady state of the piece's initial wheel speeds ``w0`` (those of
    its initial pose and velocity ``q0``, ``qv0`` (B, 3), eq. 4): the integral whose voltage holds ``w0`` against the motor's damping,
    ``ki I = (d / b) w0 - kff w_set - kp (w_set - w0)`` (:func:`~mecanum_twin.blocks.drivers.wheel_motor_model`'s
    ``b``, ``d``; each wheel's gains with their per-wheel factors; the acceleration's share left out)."""
    S = len(cut)
    out = np.zeros((len(ps) * S, 4))
    for ip, p in enumerate(ps):
        kp, ki, kff = (p.drive_kp * np.asarray(p.drive_kp_scale), p.drive_ki * np.asarray(p.drive_ki_scale),
                       p.drive_kff * np.asarray(p.drive_kff_scale))
        for s, (a, _) in enumerate(cut):
            if a == 0:
                continue
            b_ = ip * S + s
            w0 = wheel_speeds(p, q0[b_, 2:3], qv0[b_][None])[0]
            out[b_] = np.where(ki > 0, (p.motor_damping / p.motor_gain * w0 - kff * W[a] - kp * (W[a] - w0))
                               / np.where(ki > 0, ki, 1.0), 0.0)
    return out


def check_replay(log: Log, plant: str, params: Params, inputs: str | None = None,
                 setup: LogSetup | None = None) -> str:
    """What :func:`predict` would refuse about the replay's inputs and timing, up front (before any file is
    written): the inputs (:func:`replay_inputs`), the plant's step and, for commands, the drivers' period
    (:func:`command_grid_step`). Returns the inputs."""
    setup = log_setup(log) if setup is None else setup
    inputs = replay_inputs(log, inputs)
    h = grid_step(log, plant, None, setup)
    if inputs == "command":
        command_grid_step(log, plant, [params], h, setup)
    return inputs


# ------------------------------------------------------------------ what the log's metadata asks for
def log_params(log: Log, setup: LogSetup | None = None) -> Params:
    """The plant's parameters a twin's log names (metadata ``params``), else Table 1's."""
    setup = log_setup(log) if setup is None else setup
    return Params() if setup.params is None else setup.params


def log_disturbance(log: Log, setup: LogSetup | None = None):
    """The disturbance of the scenario a twin's log came from (metadata ``disturbance``), else None: a
    robot's log carries none."""
    return (log_setup(log) if setup is None else setup).disturbance


def motor_current(p: Params, U: np.ndarray, w: np.ndarray) -> np.ndarray:
    """The motor law of docs/equations.md (item 6), solved for the current, per wheel:
    ``i = (U - k_b r_e omega) / R_a`` [A] (no inductance), with the per-wheel factors ``*_scale``."""
    R_a = p.R_a * np.asarray(p.R_a_scale)
    k_b = p.k_b * np.asarray(p.k_b_scale)
    return (U - k_b * p.r_e * w) / R_a


# ------------------------------------------------------------------ the core
def predict(log: Log, plant: str = "ideal", params: Params | list[Params] | None = None,
            segment_s: float | None = None, plant_options: dict | None = None, disturbance=None, *,
            integration_step: float | None = None, progress=None, setup: LogSetup | None = None,
            inputs: str | None = None) -> Prediction:
    """Drive ``plant`` (``"ideal"`` | ``"mujoco"``) with the log's voltages, open loop, from the logged state
    of each piece (:func:`pieces`, :func:`initial_state`), for each of ``params`` (one ``Params`` or a list;
    default :func:`log_params`), all in one batch. ``disturbance``: a ``delta(t)`` callable (log time); default
    :func:`log_disturbance` (a twin's log's own), else none. ``plant_options``: the plant's ``OPTIONS``.
    ``setup``: the log's metadata read once (:func:`~mecanum_twin.logs.setup.log_setup`, read here when not
    given). ``inputs``: ``"voltage"`` (the logged ``U``) or ``"command"`` (the logged wheel-speed setpoints, or
    the twist through ``E``, driven through the motor drivers: :func:`command_replay`); default
    :func:`replay_inputs`'. ``progress(k, K)`` is called now and then. Ctrl-C returns what was computed,
    ``interrupted`` set."""
    if plant not in PLANTS:
        raise LogError(f"plant {plant!r}; allowed: {', '.join(PLANTS)}")
    inputs = replay_inputs(log, inputs)
    setup = log_setup(log) if setup is None else setup
    ps = [log_params(log, setup)] if params is None else ([params] if isinstance(params, Params) else list(params))
    if plant_options is None:           # a twin's log: the options its scenario gave this plant
        plant_options = setup.options_for(plant)
    if not ps:
        raise ValueError("predict: params is an empty list")
    cut = pieces(log, segment_s)
    h = grid_step(log, plant, integration_step, setup)
    hg = h if inputs == "voltage" else command_grid_step(log, plant, ps, h, setup)
    g = _piece_grid(log, cut, hg, inputs)
    if disturbance is None:
        disturbance = setup.disturbance
    d_name = "none" if disturbance is None else type(disturbance).__name__
    if disturbance is None:
        disturbance = dist.NoDisturbance()
    run_params = [p for p in ps for _ in cut]
    run_dist = [disturbance if off == 0.0 or isinstance(disturbance, dist.NoDisturbance)   # (zero at every time)
                else _Shifted(disturbance, off) for _ in ps for off in (float(log.t[a]) for a, _ in cut)]
    held, running = _held_rows(g, len(ps))
    payload = setup.payload_schedule(log, ps[0].payload_mass)
    initial = _initial_states(log, ps, cut)
    wall0 = time.perf_counter()
    pl = make_plant(plant, run_params, run_dist, integration_step=h, **(plant_options or {}))
    try:
        if inputs == "voltage":
            held_in = HeldVoltages(np.ascontiguousarray(log.U[held]))
        else:
            W = wheel_setpoints(log)
            held_in = DrivenSetpoints(np.ascontiguousarray(W[held]), Driver(run_params),
                                      driver_integrals(log, W, ps, cut, *initial))
        ro = rollout(pl, *initial, g.grid, hg, held_in, running=running,
                     payload=None if payload is None else payload[held], carried=[p.payload_mass for p in run_params],
                     wheels=plant == "mujoco", progress=progress)
    finally:
        pl.close()
    wall = time.perf_counter() - wall0
    pose, q_v, w = _at_log_rows(g, ro, ps, len(cut), len(log.t))
    U_rows = None
    if inputs == "command":
        U_rows = _rows_of(g, held_in.U, len(ps), len(cut), len(log.t))
        if not ro.interrupted:      # a piece's last row starts no step: it shows the tick before's voltages
            for a, b in cut:
                U_rows[:, b - 1] = U_rows[:, b - 2] if b - a > 1 else U_rows[:, b - 1]
    cur = None
    if log.i is not None:
        cur = np.stack([motor_current(p, log.U if U_rows is None else U_rows[ip], w[ip]) for ip, p in enumerate(ps)])
    piece_of = np.zeros(len(log.t), np.int64)
    for s, (a, b) in enumerate(cut):
        piece_of[a:b] = s
    return Prediction(plant=plant, params=tuple(ps), pieces=cut, piece_of=piece_of, pose=pose, q_v=q_v, w=w, i=cur,
                      initial_velocity="rest" if log.w is None else "wheel speeds", disturbance=d_name, h=h,
                      time_shift_s=g.shift, steps=ro.steps, interrupted=ro.interrupted, wall_s=wall,
                      engine_time_s=float(getattr(pl, "engine_time_s", 0.0)), inputs=inputs, U=U_rows)


@dataclass
class _Grid:
    """The pieces' samples on the plant's step grid: ``grid`` the union of the pieces' grid points (in steps
    of ``h``), ``at[s, j]`` the log row of piece s at grid point j (-1: none), ``last[s]`` its last point."""

    grid: np.ndarray
    at: np.ndarray
    last: np.ndarray
    shift: float          # the largest |sample time - its grid point| [s]


def _piece_grid(log: Log, cut, h: float, inputs: str = "voltage") -> _Grid:
    """Each piece's samples on its own grid (rounded to the step ``h``; two samples on one point are refused)."""
    local = [np.rint((log.t[a:b] - log.t[a]) / h).astype(np.int64) for a, b in cut]
    shift = max(float(np.max(np.abs(n * h - (log.t[a:b] - log.t[a])))) for n, (a, b) in zip(local, cut))
    for n, (a, _) in zip(local, cut):
        bad = np.flatnonzero(np.diff(n) < 1)
        if bad.size:
            k = a + bad[0] + 1
            if inputs == "command":
                raise LogError(f"log: row {k}: t = {log.t[k]!r} is {log.t[k] - log.t[k - 1]:.3g} s after the row "
                               f"before, less than half the drivers' period drive_period = {h:g} s, at which a "
                               "command replay holds each setpoint; allowed: a drive_period (--set "
                               "plant_params.drive_period=...) no longer than the shortest sample interval")
            raise LogError(f"log: row {k}: t = {log.t[k]!r} is {log.t[k] - log.t[k - 1]:.3g} s after the row before, "
                           f"less than half the plant's step {h:g} s; allowed: an integration_step below the "
                           "shortest sample interval")
    grid = np.unique(np.concatenate(local))
    at = np.full((len(cut), len(grid)), -1, np.int64)
    for s, (n, (a, _)) in enumerate(zip(local, cut)):
        at[s, np.searchsorted(grid, n)] = np.arange(a, a + len(n))
    return _Grid(grid, at, np.array([n[-1] for n in local]), shift)


def _held_rows(g: _Grid, P: int) -> tuple[np.ndarray, np.ndarray]:
    """The log row each run holds at each grid point (J, B: its piece's latest sample; every piece samples at
    its grid 0) and whether it still runs there (J, B); run ``b = p * S + s``."""
    J = len(g.grid)
    jj = np.maximum.accumulate(np.where(g.at >= 0, np.arange(J), 0), axis=1)
    held = np.take_along_axis(g.at, jj, 1).T                       # (J, S)
    return np.tile(held, (1, P)), np.tile(g.grid[:, None] < g.last[None, :], (1, P))


def _initial_states(log: Log, ps, cut) -> tuple[np.ndarray, np.ndarray]:
    """Pose and velocity (B, 3) at each piece's first row, per parameter set (run ``ip * S + s``)."""
    S = len(cut)
    q0 = np.empty((len(ps) * S, 3))
    qv0 = np.empty((len(ps) * S, 3))
    for ip, p in enumerate(ps):
        for s, (a, b) in enumerate(cut):
            seg = next((sa, sb) for sa, sb in log.segments if sa <= a < sb)
            q0[ip * S + s], qv0[ip * S + s] = initial_state(log, p, a, *seg)
    return q0, qv0


def _rows_of(g: _Grid, arr: np.ndarray, P: int, S: int, N: int) -> np.ndarray:
    """A (J, B, m) array over the grid at the log's rows, (P, N, m) (NaN where not reached)."""
    out = np.full((P, N, arr.shape[2]), np.nan)
    for s in range(S):
        js = np.flatnonzero(g.at[s] >= 0)
        for ip in range(P):
            out[ip, g.at[s, js]] = arr[js, ip * S + s]
    return out


def _at_log_rows(g: _Grid, ro, ps, S: int, N: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The rollout's pose, velocity (P, N, 3) and wheel speeds (P, N, 4) at the log's rows (NaN where not
    reached); without the plant's own wheel speeds, eq. (4)'s, from its pose and velocity."""
    P = len(ps)
    pose = np.full((P, N, 3), np.nan)
    q_v = np.full((P, N, 3), np.nan)
    w_plant = np.full((P, N, 4), np.nan)
    for s in range(S):
        js = np.flatnonzero(g.at[s] >= 0)
        rows = g.at[s, js]
        if js[-1] - js[0] == rows[-1] - rows[0] == len(js) - 1:     # a log on the grid: slices copy faster
            js, rows = slice(js[0], js[-1] + 1), slice(rows[0], rows[-1] + 1)
        for ip in range(P):
            pose[ip, rows], q_v[ip, rows] = ro.pose[js, ip * S + s], ro.q_v[js, ip * S + s]
            if ro.w is not None:
                w_plant[ip, rows] = ro.w[js, ip * S + s]
    w = np.full((P, N, 4), np.nan)
    for ip, p in enumerate(ps):
        w[ip] = w_plant[ip] if ro.w is not None else wheel_speeds(p, pose[ip, :, 2], q_v[ip])
    return pose, q_v, w


# ------------------------------------------------------------------ the comparison
def logged(log: Log) -> dict[str, np.ndarray]:
    """The logged signals a replay compares, name -> (N,) (NaN where not sampled)."""
    out = {}
    if log.w is not None:
        out.update({f"w{j + 1}": log.w[:, j] for j in range(4)})
    if log.pose is not None:
        out.update({c: log.pose[:, j] for j, c in enumerate(("x", "y", "theta"))})
    if log.i is not None:
        out.update({f"i{j + 1}": log.i[:, j] for j in range(4)})
    return out


def predicted(pred: Prediction, p: int = 0) -> dict[str, np.ndarray]:
    """Parameter set ``p``'s predicted signals, name -> (N,), with the names of :func:`logged`."""
    out = {f"w{j + 1}": pred.w[p, :, j] for j in range(4)}
    out.update({c: pred.pose[p, :, j] for j, c in enumerate(("x", "y", "theta"))})
    if pred.i is not None:
        out.update({f"i{j + 1}": pred.i[p, :, j] for j in range(4)})
    return out


def signal_errors(log: Log, pred: Prediction, p: int = 0) -> dict[str, dict]:
    """Per logged signal: ``rms_error``, ``max_error`` (of predicted - logged, over the rows where both exist)
    and ``rms_error_pct`` (100 rms_error / the logged signal's RMS over those rows)."""
    have, got = logged(log), predicted(pred, p)
    out = {}
    for name in SIGNALS:
        if name not in have or name not in got:
            continue
        ok = np.isfinite(have[name]) & np.isfinite(got[name])
        if not ok.any():
            continue
        e = got[name][ok] - have[name][ok]
        rms = float(np.sqrt(np.mean(e * e)))
        ref = float(np.sqrt(np.mean(have[name][ok] ** 2)))
        out[name] = {"rms_error": rms, "max_error": float(np.max(np.abs(e))),
                     "rms_error_pct": 100.0 * rms / ref if ref > 0 else None, "samples": int(ok.sum())}
    return out


def pose_drift(log: Log, pred: Prediction, p: int = 0) -> list[dict]:
    """Per piece, the pose error (predicted - logged) at its last row where both exist."""
    out = []
    for a, b in pred.pieces:
        item = {"t_start": float(log.t[a]), "t_end": float(log.t[b - 1]), "dx": None, "dy": None, "dtheta": None,
                "distance": None}
        if log.pose is not None:
            ok = np.flatnonzero(np.isfinite(log.pose[a:b]).all(1) & np.isfinite(pred.pose[p, a:b]).all(1))
            if ok.size:
                k = a + ok[-1]
                e = pred.pose[p, k] - log.pose[k]
                item.update(t_end=float(log.t[k]), dx=float(e[0]), dy=float(e[1]), dtheta=float(e[2]),
                            distance=float(math.hypot(e[0], e[1])))
        out.append(item)
    return out


def noise_level(log: Log) -> dict[str, float | None]:
    """The log's own noise per signal, from its high-frequency content: the RMS of the second differences of
    consecutive samples (within each segment) over ``sqrt(6)``, the standard deviation of white noise added to
    a signal smooth at the sampling rate (``n_{k+1} - 2 n_k + n_{k-1}`` has variance ``6 sigma^2``). A smooth
    signal's own curvature adds ``(dt^2 x'')^2``: an upper bound, exact for white noise on a straight line."""
    out = {}
    for name, v in logged(log).items():
        d2 = []
        for a, b in log.segments:
            x = v[a:b][np.isfinite(v[a:b])]
            if len(x) >= 3:
                d2.append(x[2:] - 2 * x[1:-1] + x[:-2])
        d2 = np.concatenate(d2) if d2 else np.empty(0)
        out[name] = float(np.sqrt(np.mean(d2 * d2)) / math.sqrt(6.0)) if d2.size else None
    return out


def compare(log: Log, preds: dict[str, Prediction]) -> dict:
    """replay.json's object: ``{plant: {signal: {rms_error, max_error, rms_error_pct, samples}}}`` for each
    plant replayed, plus ``pose_drift`` ({plant: per piece}), ``log_noise`` ({signal: std}) and ``replay``
    (how it was run)."""
    out: dict = {name: signal_errors(log, pred) for name, pred in preds.items()}
    out["pose_drift"] = {name: pose_drift(log, pred) for name, pred in preds.items()}
    out["log_noise"] = noise_level(log)
    any_pred = next(iter(preds.values()))
    out["replay"] = {
        "plants": list(preds), "rows": len(log.t), "duration_s": float(log.t[-1] - log.t[0]),
        "pieces": len(any_pred.pieces), "segments": len(log.segments),
        "initial_velocity": any_pred.initial_velocity,
        "inputs": any_pred.inputs if any_pred.inputs == "voltage" else
                  f"command ({log.command}: {INPUT_NAMES[log.command]}"
                  + (", mapped through eq. (4)'s E" if log.command == "twist" else "")
                  + f", through the motor drivers every drive_period = {any_pred.params[0].drive_period:g} s)",
        "disturbance": any_pred.disturbance,
        "step_s": {n: pr.h for n, pr in preds.items()},
        "time_shift_s": {n: pr.time_shift_s for n, pr in preds.items()},
        "currents": ("i = (U - k_b r_e w) / R_a from the " + ("logged U" if any_pred.inputs == "voltage" else "drivers' U")
                     + " and the predicted w (docs/equations.md, 6)")
                    if log.i is not None else None,
        "interrupted": any(pr.interrupted for pr in preds.values()),
        "wall_s": {n: pr.wall_s for n, pr in preds.items()},
    }
    return out


def replay_table(log: Log, preds: dict[str, Prediction]) -> tuple[list[str], np.ndarray]:
    """replay.csv's header and rows: ``t``, ``piece``, the logged ``U`` (a command replay: the setpoints
    ``w_cmd1..4`` it held) and signals, then each plant's predicted signals as ``<plant>_<signal>`` (a command
    replay: also its drivers' voltages ``<plant>_U1..4``)."""
    have = logged(log)
    first = next(iter(preds.values()))
    held = ({f"U{j + 1}": log.U[:, j] for j in range(4)} if first.inputs == "voltage" else
            {f"w_cmd{j + 1}": c for j, c in enumerate(wheel_setpoints(log).T)})
    cols = {"t": log.t, "piece": first.piece_of.astype(float), **held, **have}
    for name, pred in preds.items():
        cols.update({f"{name}_{k}": v for k, v in predicted(pred).items() if k in have or not k.startswith("i")})
        if pred.U is not None:
            cols.update({f"{name}_U{j + 1}": pred.U[0, :, j] for j in range(4)})
    return list(cols), np.column_stack(list(cols.values()))


__all__ = ["INPUTS", "Prediction", "predict", "replay_inputs", "command_grid_step", "check_replay", "compare", "pieces", "grid_step", "initial_state", "log_params",
           "log_disturbance", "motor_current", "signal_errors", "pose_drift", "noise_level", "replay_table"]
