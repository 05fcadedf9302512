"""Identification experiments (docs/logs.md, "Experiment design"): voltage programs shaped in the robot's own
directions ``(v_x, v_y, omega)`` and mapped to the four wheels through the columns of eq. (4)'s ``E``.

Why shaped: the wheels' voltages then lie in ``E``'s column space, the only voltages that move the chassis
without the wheels fighting. A voltage component in ``E``'s left null space (``(1, 1, -1, -1)``: the two
diagonals against each other) cannot be followed by rolling wheels; on the floor it makes the rollers slip
(issue 18 measured 46 % of the wheel-speed RMS for independent per-motor multisines, against 4 % shaped;
``python -m benchmarks study excite_slip`` measures it here).

A program is a sequence of parts, one per direction, with rests (zero volts) before, between and after
them. Direction ``j``'s part drives wheel ``i`` with ``A_j s(t) E_ij / max_i |E_ij|`` (every wheel at
``+-A_j s(t)``), ``s`` a unit-peak signal:

* ``multisine``: a Schroeder-phased multisine with lines ``k f_0`` over the band ``[f_0, f_1]``
  (default 0.5 to 200 Hz; its top is above the motors' corner frequencies on the floor, ``1/(2 pi tau)`` =
  87 Hz in translation and 172 Hz in rotation for Table 1, and near the lifted wheel's 251 Hz, where it lags
  38 degrees: so the inertias are seen), whole periods ``1/f_0`` only, so each part has zero mean to rounding;
* ``prbs``: a maximum-length binary sequence at a clock period ``T_c`` (default 2 ms: about three quarters
  of its power below ``0.443/T_c`` = 221 Hz), its mean removed.

``floor``: the parts are zero-mean and the resulting motion is computed on the ideal model (the program
played open loop on :class:`~mecanum_twin.plants.IdealPlant`, no disturbance, :func:`excursion`): a program
whose chassis centre leaves the disc of radius ``area`` around its start, whose speed exceeds ``max_speed``,
or whose accelerations need more than the floor's friction at a wheel (the rollers would slip: above a few
volts the Table 1 motors' force at high frequency exceeds it), is refused. ``lifted``: the wheels spin in the
air, so no bound is needed; each part is followed by a staircase of held levels (``+-A, +-A/2, +-A/4,
+-A/10``) whose steady wheel speeds give the motors' static gain (and a dry friction's dead band).

A speed-driven robot (``--drive speed``, :func:`setpoint_excitation`) is excited through its motor drivers:
the same parts and rests, shaped the same way, as wheel-speed setpoints [rad/s] (``w_cmd``) and the body
twist they are (``vx_cmd, vy_cmd, wz_cmd``, ``E^+ w``: what a ros2_control robot is sent), the floor bounds
checked on the ideal model through the drivers (:func:`speed_excursion`).
"""
from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
from scipy.signal import max_len_seq

from mecanum_twin.model.disturbances import NoDisturbance
from mecanum_twin.io.files import atomic_write, toml_value
from mecanum_twin.model.kinematics import VoltageMap, world_to_robot
from mecanum_twin.model.params import M_C, E_matrix, ModelCoeffs, Params
from mecanum_twin.plants.ideal import IdealPlant
from mecanum_twin.io.tomlfile import InputError
from mecanum_twin.io.logfile import Log, write_log

DIRECTIONS = ("x", "y", "omega")     # the robot-frame velocity (v_x, v_y, omega) of eq. (3): E's columns
MODES = ("floor", "lifted")
KINDS = ("multisine", "prbs")
BAND_HZ = (0.5, 200.0)       # multisine lines k f_0 from f_0 to f_1 [Hz]
CLOCK_S = 0.002              # PRBS clock period [s]
REST_S = 1.0                 # zero volts before, between and after the parts [s]
SUPPLY_V = 12.0              # the supply limit |U_i| <= SUPPLY_V [V]
AREA_M = 0.25                # floor: the chassis centre stays within this distance of its start [m]
MAX_SPEED = 0.2              # floor: translational speed limit [m/s]
FRICTION = 1.0               # floor: the rollers' Coulomb coefficient (the twin's, plants/mujoco/model.py)
AMPLITUDE_V = {"multisine": 2.0, "prbs": 1.2}   # default peak wheel voltage [V]: within the floor's traction
                                                # for Table 1 (0.88 and 0.92 of it; docs/logs.md)
DRIVES = ("voltage", "speed")
SPEED_BAND_HZ = (0.5, 10.0)  # a speed program's multisine band [Hz], below the default drivers' 100 rad/s (16 Hz)
                             # loop: its equal lines' accelerations grow with the top line, and at 20 Hz an
                             # amplitude of 1 rad/s already needs 1.2 times the floor's grip (Table 1, ideal model)
AMPLITUDE_RAD_S = {"multisine": 1.5, "prbs": 0.08}  # default peak wheel-speed setpoint [rad/s]: 0.76 and 0.75 of
                                                    # the floor's traction for Table 1 (a PRBS steps its setpoint)
TAPER_S = 0.5                # a speed part fades in and out over this long (a raised cosine): a setpoint step is a
                             # step of the drivers' feed-forward voltage (drive_kff per rad/s), beyond the grip
GRAVITY = 9.81
STAIR_LEVELS = (1.0, 0.5, 0.25, 0.1, -0.1, -0.25, -0.5, -1.0)   # lifted: held levels, times the amplitude
STAIR_HOLD_S = 0.25          # lifted: each level held this long [s] (the lifted wheel settles in ~1 ms)
PRBS_3DB = 0.443             # a PRBS's power spectrum sinc^2(f T_c) is half its peak at 0.443 / T_c


class ExcitationError(InputError):
    """A program that cannot be made or would break a bound; ``str()`` is the one-line message."""


def volts_per_wheel_speed(p: Params) -> float:
    """Steady-state voltage per wheel speed [V s/rad], ``r_e (k_b + k_v R_a / k_a)``: in eq. (2) with ``U`` in
    ``E``'s column space, ``R E^T (r_e k_a/R_a) U = D qdot`` at rest acceleration, and ``D = r_e^2 (k_a k_b/R_a
    + k_v) E^T E`` (eq. 3), so ``omega = E R^{-1} qdot = U (r_e k_a/R_a) / (r_e^2 (k_a k_b/R_a + k_v))``
    (:attr:`Params.motor_damping` / :attr:`Params.motor_gain`; the C term neglected). Lifted, the same."""
    return p.motor_damping / p.motor_gain


def direction_patterns(p: Params) -> np.ndarray:
    """(3, 4): row ``j`` is ``E``'s column ``j`` scaled to a largest entry of 1 (every entry is then +-1):
    the wheel voltages of a unit step in direction ``DIRECTIONS[j]``."""
    E = E_matrix(p)
    return (E / np.abs(E).max(axis=0)).T


def null_direction(p: Params) -> np.ndarray:
    """(4,): the unit vector spanning ``E``'s left null space (``n^T E = 0``): voltages along it move no
    rolling wheel (``(1, 1, -1, -1) / 2`` for eq. (4)'s ``E``)."""
    u, _, _ = np.linalg.svd(E_matrix(p))
    n = u[:, 3]
    return n * np.sign(n[0])


def multisine(n: int, dt: float, band=BAND_HZ, shift: float = 0.0) -> np.ndarray:
    """A unit-peak Schroeder multisine of ``n`` samples at ``dt``: lines ``k f_0``, ``k = 1 .. K``
    (``K f_0 <= f_1``), phases ``-pi k (k - 1) / K`` (Schroeder 1970: a low crest factor), delayed by
    ``shift`` [s] (a time shift keeps the crest factor). The peak is taken over one period."""
    f0, f1 = band
    K = int(math.floor(f1 / f0 + 1e-9))
    k = np.arange(1, K + 1)
    phase = -np.pi * k * (k - 1) / K
    period = int(round(1.0 / (f0 * dt)))
    t = (np.arange(max(n, period)) * dt + shift)[:, None]
    s = np.cos(2 * np.pi * f0 * k * t + phase).sum(axis=1)
    return s[:n] / np.abs(s[:period]).max()


def prbs_register(n: int, dt: float, clock: float) -> int:
    """The register length of :func:`prbs`'s sequence for ``n`` samples: the longest whose period
    ``2^nbits - 1`` bits fits in ``n`` (2 to 24)."""
    bits = max(1, n // int(round(clock / dt)))
    return int(min(24, max(2, math.floor(math.log2(bits + 1)))))


def prbs(n: int, dt: float, clock: float, rng: np.random.Generator) -> np.ndarray:
    """A PRBS of ``n`` samples: a maximum-length sequence (``scipy.signal.max_len_seq``, its register
    started from ``rng``) of +-1 bits, each held ``clock / dt`` samples, the longest that fits once in ``n``
    (repeated to fill), then its mean removed and scaled to a unit peak."""
    m = int(round(clock / dt))
    bits = max(1, n // m)
    nbits = prbs_register(n, dt, clock)
    state = rng.integers(0, 2, nbits)
    if not state.any():
        state[0] = 1
    seq = 2.0 * max_len_seq(nbits, state=state)[0] - 1.0
    s = np.repeat(np.resize(seq, bits), m)
    s = np.concatenate([s, np.full(n - len(s), s[-1])]) if len(s) < n else s[:n]
    s = s - s.mean()
    return s / np.abs(s).max()


def _amplitudes(amplitude, directions) -> np.ndarray:
    try:
        a = np.broadcast_to(np.asarray(amplitude, float), (len(directions),)) if np.ndim(amplitude) == 0 \
            else np.asarray(amplitude, float)
    except (TypeError, ValueError):
        a = np.array([np.nan])
    if a.shape != (len(directions),) or not np.all(np.isfinite(a)) or np.any(a < 0):
        raise ExcitationError(f"excite: amplitude = {amplitude!r}; allowed: a voltage >= 0, or one per direction "
                              f"({', '.join(directions)})")
    return a.copy()


def _check(ok: bool, key: str, value, allowed: str) -> None:
    if not ok:
        raise ExcitationError(f"excite: {key} = {value!r}; allowed: {allowed}")


def excitation(seconds: float = 60.0, amplitude=None, mode: str = "floor", kind: str = "multisine",
               dt: float = 0.001, seed: int = 0, params: Params = Params(), *, band=BAND_HZ, clock: float = CLOCK_S,
               rest: float = REST_S, supply: float = SUPPLY_V, area: float = AREA_M, max_speed: float = MAX_SPEED,
               friction: float = FRICTION, directions=DIRECTIONS) -> Log:
    """An identification program as a :class:`Log` (``t``, ``U`` columns; the ``excitation`` metadata says
    how it was made, with the floor motion computed on the ideal model). ``amplitude`` [V]: the peak wheel
    voltage of each direction's part (one number, or one per direction in ``directions``; default
    :data:`AMPLITUDE_V` of the kind); an amplitude
    above ``supply`` is scaled down to it, with a warning and a note in the metadata. Deterministic: the
    same arguments give the same doubles (``seed`` draws the multisines' time shifts and the PRBS registers).
    Raises :class:`ExcitationError` (one line naming the argument) for bad arguments, a program that does
    not fit in ``seconds``, or a floor program leaving ``area``, exceeding ``max_speed`` or needing more than
    the floor's ``friction`` at a wheel (:func:`excursion`)."""
    dirs = _check_arguments(seconds, mode, kind, dt, seed, supply, rest, friction, directions)
    requested = _amplitudes(AMPLITUDE_V[kind] if amplitude is None else amplitude, dirs)
    amp, notes = _within_supply(requested, supply)
    unit = _part_unit(kind, band, clock, dt)
    n, n_rest, n_stair, n_part = _layout(seconds, rest, mode, dirs, unit, dt)
    U, parts = _program(n, n_rest, n_stair, n_part, unit, dirs, amp, kind, band, clock, dt, seed, params)
    meta = {"mode": mode, "kind": kind, "seconds": float(seconds), "dt": float(dt), "seed": seed,
            "directions": list(dirs), "amplitude": amp.tolist(), "requested_amplitude": requested.tolist(),
            "supply": float(supply), "rest": float(rest), "parts": parts,
            "volts_per_wheel_speed": volts_per_wheel_speed(params)}
    if kind == "multisine":
        meta["band"] = [float(b) for b in band]
    else:
        seq_period = (2 ** prbs_register(n_part, dt, clock) - 1) * clock     # its lowest line is 1 / period
        meta.update(clock=float(clock), band=[1.0 / seq_period, PRBS_3DB / clock])
    log = Log(np.arange(n) * dt, U, metadata={"voltage_source": "commanded", "seed": seed, "control_period": float(dt)})
    if mode == "floor":
        ex = excursion(log, params, friction)
        meta.update(area=float(area), max_speed=float(max_speed), friction=float(friction), excursion=ex)
        _check_floor(ex, amp, area, max_speed, friction)
    what = (f"the chassis centre within {area:g} m of its start, speed <= {max_speed:g} m/s, traction within "
            f"friction {friction:g} (ideal model)" if mode == "floor" else "wheels in the air: not for the floor")
    notes.insert(0, f"identification program (mecanum_twin.logs.excite): {kind}, {mode}; {what}")
    log.metadata.update(notes="; ".join(notes), excitation=meta)
    return log


def setpoint_excitation(seconds: float = 60.0, amplitude=None, kind: str = "multisine", dt: float = 0.001,
                        seed: int = 0, params: Params = Params(), *, band=SPEED_BAND_HZ, clock: float = CLOCK_S,
                        rest: float = REST_S, area: float = AREA_M, max_speed: float = MAX_SPEED,
                        friction: float = FRICTION, directions=DIRECTIONS) -> Log:
    """A speed-driven robot's identification program (the module's docstring) as a :class:`Log` of ``t``,
    ``w_cmd`` (direction ``j``'s part: every wheel at ``+-A_j s(t)`` rad/s, ``E``'s column ``j``'s pattern) and
    ``twist_cmd = E^+ w_cmd`` (robot frame); ``amplitude`` [rad/s] the peak wheel-speed setpoint of each part
    (default :data:`AMPLITUDE_RAD_S`). Floor mode only (the drivers' speed loop holds the wheels on the floor's
    grip or not at all): a program whose motion through the drivers on the ideal model (:func:`speed_excursion`,
    ``params``' drivers) leaves ``area``, exceeds ``max_speed`` or needs more than ``friction`` is refused in
    one line, as :func:`excitation`'s."""
    from mecanum_twin.model.kinematics import E_pinv_T

    dirs = _check_arguments(seconds, "floor", kind, dt, seed, SUPPLY_V, rest, friction, directions)
    amp = _amplitudes(AMPLITUDE_RAD_S[kind] if amplitude is None else amplitude, dirs)
    unit = _part_unit(kind, band, clock, dt)
    n, n_rest, n_stair, n_part = _layout(seconds, rest, "floor", dirs, unit, dt)
    W, parts = _program(n, n_rest, n_stair, n_part, unit, dirs, amp, kind, band, clock, dt, seed, params)
    W *= _taper(n, parts, dt)[:, None]
    twist = W @ E_pinv_T(params)
    meta = {"mode": "floor", "kind": kind, "drive": "speed", "seconds": float(seconds), "dt": float(dt),
            "seed": seed, "directions": list(dirs), "amplitude_rad_s": amp.tolist(), "rest": float(rest),
            "parts": parts, "band": [float(b) for b in band] if kind == "multisine" else
            [1.0 / ((2 ** prbs_register(n_part, dt, clock) - 1) * clock), PRBS_3DB / clock],
            "drivers": {k: getattr(params, k) for k in ("drive_kp", "drive_ki", "drive_kff", "drive_period")}}
    if kind == "prbs":
        meta["clock"] = float(clock)
    log = Log(np.arange(n) * dt, w_cmd=W, twist_cmd=twist,
              metadata={"seed": seed, "control_period": float(dt), "params": {"r": params.r, "l_1": params.l_1,
                                                                               "l_2": params.l_2}})
    ex = speed_excursion(log, params, friction)
    meta.update(area=float(area), max_speed=float(max_speed), friction=float(friction), excursion=ex)
    _check_floor(ex, amp, area, max_speed, friction, "rad/s")
    log.metadata.update(notes=f"identification program (mecanum_twin.logs.excite): {kind} wheel-speed setpoints "
                              f"and their twist, for a speed-driven robot; the chassis centre within {area:g} m of "
                              f"its start, speed <= {max_speed:g} m/s, traction within friction {friction:g} "
                              "(ideal model through its drivers)", excitation=meta)
    return log


def _taper(n: int, parts, dt: float) -> np.ndarray:
    """(n,): 1 inside each part, rising and falling over :data:`TAPER_S` (at most a quarter of the part) at its
    ends as ``(1 - cos(pi t / TAPER_S)) / 2``; 0 in the rests."""
    out = np.zeros(n)
    for part in parts:
        a, b = int(round(part["start"] / dt)), int(round(part["stop"] / dt))
        m = max(1, min(int(round(TAPER_S / dt)), (b - a) // 4))
        ramp = 0.5 * (1.0 - np.cos(np.pi * np.arange(m) / m))
        out[a:b] = 1.0
        out[a:a + m] = ramp
        out[b - m:b] = ramp[::-1]
    return out


def _check_arguments(seconds, mode, kind, dt, seed, supply, rest, friction, directions) -> tuple:
    """The arguments that need no computation, checked; the directions as a tuple."""
    _check(mode in MODES, "mode", mode, ", ".join(MODES))
    _check(kind in KINDS, "kind", kind, ", ".join(KINDS))
    _check(isinstance(dt, (int, float)) and 0 < dt <= 0.1, "dt", dt, "a sample period in (0, 0.1] s")
    _check(isinstance(seconds, (int, float)) and math.isfinite(seconds) and seconds > 0, "seconds", seconds, "> 0")
    _check(isinstance(seed, int) and not isinstance(seed, bool) and seed >= 0, "seed", seed, "an integer >= 0")
    _check(supply > 0, "supply", supply, "> 0 V")
    _check(rest >= 0, "rest", rest, ">= 0 s")
    _check(friction > 0, "friction", friction, "> 0")
    dirs = tuple(directions)
    _check(len(dirs) > 0 and len(set(dirs)) == len(dirs) and set(dirs) <= set(DIRECTIONS), "directions", dirs,
           f"distinct names among {', '.join(DIRECTIONS)}")
    return dirs


def _within_supply(requested: np.ndarray, supply: float) -> tuple[np.ndarray, list[str]]:
    """The amplitudes scaled down to the supply limit (a warning and a note when any is)."""
    amp = np.minimum(requested, supply)
    notes = []
    if np.any(requested > supply):
        msg = (f"excite: amplitude {requested.tolist()} V scaled down to {amp.tolist()} V: the supply limit is "
               f"supply = {supply:g} V")
        warnings.warn(msg, stacklevel=3)
        notes.append(msg.removeprefix("excite: "))
    return amp, notes


def _part_unit(kind: str, band, clock: float, dt: float) -> int:
    """The samples a part's length is a whole multiple of: the multisine's period 1/f_0, or the PRBS clock."""
    if kind == "multisine":
        f0, f1 = (float(b) for b in band)
        _check(0 < f0 < f1 <= 0.5 / dt, "band", list(band), f"0 < f_0 < f_1 <= {0.5 / dt:g} Hz (the Nyquist "
                                                         f"frequency of dt = {dt:g} s)")
        per = 1.0 / (f0 * dt)
        _check(abs(per - round(per)) < 1e-6 * per, "band", list(band), f"f_0 with 1/f_0 a whole number of dt = {dt:g} s")
        return round(per)                                  # a part is whole periods
    m = clock / dt
    _check(m >= 1 - 1e-9 and abs(m - round(m)) < 1e-6 * m, "clock", clock, f"a whole multiple of dt = {dt:g} s")
    return int(round(m))


def _layout(seconds, rest, mode, dirs, unit: int, dt: float) -> tuple[int, int, int, int]:
    """Samples in all, per rest, per staircase (lifted) and per part; a program that does not fit is refused."""
    n = int(round(seconds / dt))
    n_rest = int(round(rest / dt))
    n_stair = int(round(STAIR_HOLD_S / dt)) * len(STAIR_LEVELS) if mode == "lifted" else 0
    budget = n - n_rest * (len(dirs) + 1) - n_stair * len(dirs)
    n_part = budget // len(dirs) // unit * unit
    if n_part < unit:
        need = (n - budget + unit * len(dirs)) * dt
        raise ExcitationError(f"excite: seconds = {seconds:g}: too short for {len(dirs)} parts of at least "
                              f"{unit * dt:g} s with rests of {rest:g} s; allowed: >= {need:g} s")
    return n, n_rest, n_stair, n_part


def _program(n, n_rest, n_stair, n_part, unit, dirs, amp, kind, band, clock, dt, seed, params):  # noqa: PLR0913
    """The wheel voltages (n, 4): rest, then per direction its part (and, lifted, its staircase) and a rest."""
    rng = np.random.default_rng(seed)
    patterns = dict(zip(DIRECTIONS, direction_patterns(params)))
    U = np.zeros((n, 4))
    parts = []
    k = n_rest
    for d, a in zip(dirs, amp):
        if kind == "multisine":
            s = multisine(n_part, dt, tuple(float(b) for b in band), shift=float(rng.integers(0, unit)) * dt)
        else:
            s = prbs(n_part, dt, clock, rng)
        U[k:k + n_part] = a * s[:, None] * patterns[d]
        parts.append({"name": d, "signal": kind, "start": k * dt, "stop": (k + n_part) * dt, "amplitude": float(a)})
        k += n_part
        if n_stair:
            hold = n_stair // len(STAIR_LEVELS)
            levels = np.repeat(np.asarray(STAIR_LEVELS) * a, hold)
            U[k:k + n_stair] = levels[:, None] * patterns[d]
            parts.append({"name": d, "signal": "steps", "start": k * dt, "stop": (k + n_stair) * dt,
                          "amplitude": float(a)})
            k += n_stair
        k += n_rest
    return U, parts


def _check_floor(ex: dict, amp: np.ndarray, area: float, max_speed: float, friction: float, unit: str = "V") -> None:
    """A floor program must stay in ``area``, under ``max_speed`` and within the floor's traction (``unit``:
    the amplitude's, V or rad/s)."""
    if ex["distance"] > area:
        raise ExcitationError(f"excite: amplitude = {amp.tolist()} {unit} moves the chassis centre {ex['distance']:.3g} m "
                              f"from its start on the ideal model; allowed: within area = {area:g} m (lower the "
                              "amplitude, raise the band's low end, or enlarge area)")
    if ex["speed"] > max_speed:
        raise ExcitationError(f"excite: amplitude = {amp.tolist()} {unit} drives the chassis at {ex['speed']:.3g} m/s on "
                              f"the ideal model; allowed: at most max_speed = {max_speed:g} m/s (lower the amplitude)")
    if ex["traction"] > 1.0:
        raise ExcitationError(f"excite: amplitude = {amp.tolist()} {unit} needs {ex['traction']:.3g} times the floor's "
                              f"friction (friction = {friction:g}) at a wheel on the ideal model, so the rollers would slip; "
                              f"allowed: at most 1 times (an amplitude up to about "
                              f"{float(amp.max()) / ex['traction']:.3g} {unit}" + (", or mode lifted)" if unit == "V" else ")"))


def excursion(log: Log, params: Params = Params(), friction: float = FRICTION) -> dict:
    """The motion a program gives on the floor, from the ideal model (eq. 2 with the C term, no
    disturbance, from rest at the origin), played at the log's rows, each held to the next: the largest
    distance of the chassis centre from its start [m], translational speed [m/s], yaw rate [rad/s] and
    heading change [rad], the distance at the end [m], and ``traction``: the largest share of the floor's
    friction a wheel needs (above 1 the rollers slip).

    Traction: at each row (its voltage just applied) the chassis' rigid-body force ``M_C qddot`` (eq. 4's
    ``M_C``, the acceleration from eq. (5)) is split over the wheels' rolling-direction forces ``f`` with
    ``r E^T f = F`` (the least-norm split); a free roller at 45 degrees passes only the force across its axis,
    ``sqrt(2) |f_i|``, against ``friction`` times the wheel's static share of the weight. An estimate: it
    ignores weight transfer and the rollers' own inertia."""
    t = log.t
    plant = IdealPlant(params, NoDisturbance(), max_step=float(np.min(np.diff(t))))
    plant.reset(np.zeros((1, 3)), np.zeros((1, 3)))
    n = len(t)
    q, v = np.empty((n, 3)), np.empty((n, 3))
    q[0], v[0] = 0.0, 0.0
    steps = np.diff(t)
    for k in range(n - 1):
        plant.step(log.U[k][None], float(t[k]), float(steps[k]))
        q[k + 1] = plant.measure()[0]
        v[k + 1] = plant.info().q_v[0]
    return _motion(q, v, log.U, params, friction)


def speed_excursion(log: Log, params: Params = Params(), friction: float = FRICTION) -> dict:
    """:func:`excursion` of a setpoint program (``w_cmd``): the ideal model driven through its motor drivers
    (:func:`~mecanum_twin.logs.replay.predict` of the program's commands, from rest at the origin, no
    disturbance), the traction from eq. (5) at the drivers' voltage of each row."""
    from mecanum_twin.logs.replay import predict

    start = Log(log.t, w_cmd=log.w_cmd, pose=np.vstack([np.zeros((1, 3)), np.full((len(log.t) - 1, 3), np.nan)]),
                metadata={"control_period": float(np.median(np.diff(log.t)))})
    pred = predict(start, "ideal", params, inputs="command")
    return _motion(pred.pose[0], pred.q_v[0], pred.U[0], params, friction)


def _motion(q, v, U, params: Params, friction: float) -> dict:
    """The figures of :func:`excursion` from the motion ``q``, ``v`` (n, 3) and the voltages ``U`` (n, 4)."""
    model = ModelCoeffs.of(params)
    qdd = model.f(v) + model.g * VoltageMap(params).tau(q[:, 2], U)     # eq. (5) at each row's start
    F = world_to_robot(q[:, 2], np.diag(M_C(params)) * qdd)
    f = F @ np.linalg.pinv(params.r * E_matrix(params).T).T
    weight = (params.m_1 + params.payload_mass + 4 * params.m_2) * GRAVITY / 4
    dist = np.hypot(q[:, 0], q[:, 1])
    return {"distance": float(dist.max()), "speed": float(np.hypot(v[:, 0], v[:, 1]).max()),
            "yaw_rate": float(np.abs(v[:, 2]).max()), "heading": float(np.abs(q[:, 2]).max()),
            "final_distance": float(dist[-1]),
            "traction": float(np.sqrt(2.0) * np.abs(f).max() / (friction * weight))}


def scenario_text(log: Log, program: str = "program.csv", name: str = "excite", plant: str = "ideal") -> str:
    """The scenario that plays ``program`` open loop (``controller.kind = "program"``, the exact observer,
    no disturbance), from rest at the origin, for the program's length, on either plant."""
    ex = log.metadata.get("excitation", {})
    dt = float(ex.get("dt", log.t[1] - log.t[0]))
    duration = len(log.t) * dt
    lines = [
        f"# Plays {program} open loop: {ex.get('kind', 'a')} identification program, mode {ex.get('mode', '?')}",
        "# (mecanum_twin.logs.excite.write_experiment; docs/logs.md, \"Experiment design\"). Either plant:",
        "# --set plant=mujoco. The reference is the start pose held: the tracking error is the excursion.",
    ]
    if ex.get("mode") == "lifted":
        lines.append("# mode lifted: the plants model the robot on the floor (no lifted option), so this plays the "
                     "lifted program on the floor.")
    lines += [
        f"name = {toml_value(name)}",
        f"description = {toml_value('open-loop identification program ' + program)}",
        f"plant = {toml_value(plant)}",
        f"duration = {toml_value(duration)}",
        f"control_period = {toml_value(dt)}",
        f"seed = {int(log.metadata.get('seed', 0))}",
        "",
        "[controller]",
        'kind = "program"',
        f"file = {toml_value(program)}      # relative to this file",
        "",
        "[observer]",
        'kind = "exact"',
        "",
        "[disturbance]",
        'kind = "none"',
        "",
        "[trajectory]",
        'kind = "waypoints"',
        f"points = [[0.0, 0.0, 0.0, 0.0], [{toml_value(duration)}, 0.0, 0.0, 0.0]]",
        "",
        "[initial]",
        "pose = [0.0, 0.0, 0.0]",
    ]
    if "supply" in ex:
        lines += ["", "[supply]", f"U_max = {toml_value(ex['supply'])}"]
    return "\n".join(lines) + "\n"


def write_experiment(out_dir, seconds: float = 60.0, amplitude=None, mode: str = "floor", kind: str = "multisine",
                     *, name: str = "excite", plant: str = "ideal", **options) -> tuple[Path, Path]:
    """Make the program (:func:`excitation`, with ``options`` passed on) and write ``out_dir/program.csv``
    (the log, :func:`~mecanum_twin.io.logfile.write_log`: the CSV to play on a robot) and
    ``out_dir/excite.toml`` (the scenario that plays it on either plant). Nothing is written when the
    program is refused. Returns the two paths."""
    log = excitation(seconds, amplitude, mode, kind, **options)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    csv_path, toml_path = out / "program.csv", out / f"{name}.toml"
    write_log(csv_path, log)
    atomic_write(toml_path, scenario_text(log, csv_path.name, name, plant))
    return csv_path, toml_path
