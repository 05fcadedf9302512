"""The twin kept in step with a live robot (docs/live.md, "The prediction").

Two parts, each for a batch of parameter sets (run ``b`` on ``params[b]``; one ``Params`` is a batch of one):

* :class:`Tracker`, the twin in step: every ``segment_s`` seconds (and after a gap in the stream) the plant
  restarts from the measured state and is then driven, open loop, by the received voltages, as
  :func:`mecanum_twin.logs.replay.predict` does a log offline (its pieces, grid and initial state): fed the
  rows of a log one by one (without wheel angles: replay restarts the twin's wheels at phase 0, see below) it
  gives replay's poses and velocities for the same pieces, bit for bit (the
  twin's wheel speeds too; the ideal plant's are eq. (4) of its pose and velocity, evaluated per sample here
  and over the whole log by replay: equal to the last bits of the matrix product). Its prediction at
  each received sample, against what was measured there, is the innovation the detector tests
  (:mod:`mecanum_twin.live.detect`).
* :class:`Horizon`, the prediction ahead: from the measured state at time ``t`` over ``horizon_s`` seconds,
  on a plant of its own (built once, reset per call): open loop with the last voltages held, or, given the
  scenario the robot runs, closed loop with that scenario's controller and observer in the twin.

What each assumes:

* the measured state is the pose as received and the velocity ``q_v = R(theta) E^+ w`` from the received wheel
  speeds, the no-slip inverse of eq. (4) (:func:`measured_velocity`; replay's rule,
  :func:`mecanum_twin.logs.replay.initial_state`); a wheel slipping at the restart therefore starts the
  twin at the wrong velocity;
* the restart holds the newest sample of each signal received so far (replay, offline, may take the nearest
  sample after the row too: live, there is none yet);
* the twin's wheels restart at the newest measured wheel angles where the stream has them (``phi``), so its
  rollers meet the floor in the robot's phase (the encoders' zero read as the model's roller phase 0); without
  them at phase 0, as replay restarts them; its rollers restart at rest;
* no external disturbance and no payload change unless given (a robot's stream carries neither); the
  plant's parameters are the calibrated ones given (``--params``), constant;
* a sample's voltages act from its time to the next sample's (the log format's zero-order hold);
* open loop ahead: the robot keeps its last voltages for the whole horizon, so the prediction is only as
  good as that hold (a controller changing its voltages within the horizon is not seen);
* closed loop ahead: the robot runs the named scenario's controller, observer and reference (the reference at
  the stream's time ``t``: the scenario's clock is the stream's), its disturbance (shifted to ``t``) and the
  payload events after ``t``; the twin's controller and observer are restarted at ``t`` (the observer from the
  measured pose and velocity, the controller's integrators and adaptive gains from their initial values:
  the robot's own are not in its stream), with an ideal pose sensor (the prediction is of the true pose).
"""
from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass

import numpy as np

from mecanum_twin.blocks import make_controller, make_observer
from mecanum_twin.blocks.sensing import SensorSpec
from mecanum_twin.model import disturbances as dist
from mecanum_twin.model.kinematics import E_pinv_T, robot_to_world, wheel_speeds
from mecanum_twin.model.params import E_matrix, Params
from mecanum_twin.model.references import Reference
from mecanum_twin.plants import PLANTS, make_plant
from mecanum_twin.plants.mujoco.options import MUJOCO_MAX_STEP
from mecanum_twin.sim.loop import ClosedLoop
from mecanum_twin.sim.scenario import Scenario

SIGNALS = ("x", "y", "theta", "w1", "w2", "w3", "w4")    # the innovation's signals, in Step.innovation's order
SEGMENT_S = 1.0      # s: the tracker's restart period (--segment)
HORIZON_S = 1.0      # s: how far ahead the horizon prediction runs (--horizon)
SAMPLE_S = 0.01      # s: the prediction's sample period (the cone a viewer draws)
GAP_S = 0.5          # s: a longer pause in the stream restarts the tracker (the log format's gap threshold)


def _batch(params) -> list[Params]:
    ps = [params] if isinstance(params, Params) else list(params)
    if not ps:
        raise ValueError("params is an empty list")
    return ps


def default_step(plant: str, sample_period: float) -> float:
    """The plant's step [s] for a stream sampled every ``sample_period`` s: replay's rule
    (:func:`mecanum_twin.logs.replay.grid_step` for a log without ``integration_step``): the sample period,
    cut for the twin into the fewest equal steps of at most :data:`MUJOCO_MAX_STEP`."""
    h = float(sample_period)
    if plant == "mujoco" and h > MUJOCO_MAX_STEP:
        h = h / math.ceil(h / MUJOCO_MAX_STEP - 1e-9)
    return h


def _multiple(name: str, value: float, period: float, what: str) -> int:
    """``value / period`` as a whole number >= 1, or a ValueError naming ``name``."""
    n = round(value / period)
    if n < 1 or abs(n * period - value) > 1e-9 * value:
        raise ValueError(f"{name} {value!r}; allowed: a whole number (>= 1) of {what} {period:g} s")
    return int(n)


def measured_velocity(p: Params, theta, w) -> np.ndarray:
    """The velocity (world frame) the measured wheel speeds ``w`` (..., 4) give at heading ``theta``: the no-slip
    inverse of eq. (4), ``q_v = R(theta) E^+ w`` (eq. (3)'s kinematics; :func:`~mecanum_twin.model.kinematics.
    E_pinv_T`), (..., 3)."""
    return robot_to_world(theta, np.asarray(w, float) @ E_pinv_T(p))


def wheel_null(p: Params) -> np.ndarray:
    """The unit wheel-speed direction (4,) that no rigid motion of the chassis makes: the null space of eq. (4)'s
    ``E^T`` (``E^T n = 0``; for the paper's ``E``, ``(-1, -1, 1, 1) / 2`` up to sign), by ``numpy.linalg.svd``."""
    return np.linalg.svd(E_matrix(p).T)[2][-1]


def _plant_state(pl, ps) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The plant's pose, velocity (B, 3) and wheel speeds (B, 4): the twin's own, the ideal plant's eq. (4)."""
    q = pl.measure()
    info = pl.info()
    if info.wheel_speed is not None:
        w = np.array(info.wheel_speed, float)
    else:
        w = np.stack([wheel_speeds(p, q[b, 2], info.q_v[b]) for b, p in enumerate(ps)])
    return np.array(q, float), np.array(info.q_v, float), w


# ------------------------------------------------------------------ the twin in step
@dataclass
class Step:
    """The tracker's prediction at one received sample, per run of the batch: ``pose`` (B, 3), ``w`` (B, 4),
    ``q_v`` (B, 3); ``restarted``: the plant restarted from the measured state at this sample (its pose
    innovation is then zero); ``piece``: the piece's index (restarts so far)."""

    t: float
    pose: np.ndarray
    w: np.ndarray
    q_v: np.ndarray
    restarted: bool
    piece: int

    def innovation(self, pose=None, w=None, run: int = 0) -> np.ndarray:
        """Measured minus predicted for run ``run``, (7,) in :data:`SIGNALS`' order: ``x``, ``y``, ``theta`` (the
        heading's difference wrapped into [-pi, pi)), ``w1``..``w4``; NaN where ``pose`` or ``w`` (the sample's
        measurements, NaN or None where not sampled) has none."""
        out = np.full(7, np.nan)
        if pose is not None:
            out[:3] = np.asarray(pose, float) - self.pose[run]
            out[2] = (out[2] + math.pi) % (2.0 * math.pi) - math.pi
        if w is not None:
            out[3:] = np.asarray(w, float) - self.w[run]
        return out


class Tracker:
    """The twin in step (module doc): ``update(t, U, pose, w, phi)`` per received sample, in time order, gives the
    twin's :class:`Step` at ``t``. ``U`` (4,) [V] is held from ``t`` to the next sample; ``pose`` (3,), ``w``
    (4,) and the wheel angles ``phi`` (4,) [rad] are the measurements at ``t`` (NaN, or None, where not sampled
    in this row). Without ``phi`` it is replay's prediction of the same pieces.

    ``plant``: ``"ideal"`` | ``"mujoco"``; ``params``: one ``Params`` or a list (a batch: one plant, B runs);
    ``step``: the plant's step [s] (the stream's time is rounded onto its grid within each piece, as replay
    does; default :func:`default_step` of the first two samples' interval); ``plant_options``: the plant's
    ``OPTIONS``; ``gap_s``: a longer pause between samples restarts the pieces' clock (replay's segments)."""

    def __init__(self, plant: str = "ideal", params: Params | list[Params] | None = None, *,
                 segment_s: float = SEGMENT_S, step: float | None = None, plant_options: dict | None = None,
                 gap_s: float = GAP_S):
        if plant not in PLANTS:
            raise ValueError(f"plant {plant!r}; allowed: {', '.join(PLANTS)}")
        if not segment_s > 0:
            raise ValueError(f"segment_s {segment_s!r}; allowed: a number of seconds > 0")
        self.kind, self.params = plant, _batch(Params() if params is None else params)
        self.segment_s, self.h, self.gap_s = float(segment_s), step, float(gap_s)
        self.options = dict(plant_options or {})
        self.plant = None
        self.pose = np.array([0.0, 0.0, math.pi / 2])     # the newest measured values (replay's defaults)
        self.w = np.zeros(4)
        self.phi = None                                    # the newest wheel angles, where the stream has them
        self.pieces = 0
        self._t0 = self._t_last = None      # the piece's first sample time, the previous sample's
        self._origin, self._k = None, 0     # the first sample after the stream's start or a pause; the piece's
                                            # index counted from there (replay cuts every segment_s from it)
        self._n_last = 0                    # the previous sample's grid point in its piece
        self._U = None                      # the voltages held since the previous sample (B, 4)
        self._pending = None                # the first sample, waiting for the second to fix the step

    def _build(self) -> None:
        self.plant = make_plant(self.kind, self.params, dist.NoDisturbance(), integration_step=self.h, **self.options)

    def _restart(self, t: float) -> None:
        B = len(self.params)
        q0 = np.tile(self.pose, (B, 1))
        qv0 = np.stack([measured_velocity(p, self.pose[2], self.w) for p in self.params])
        if self.phi is not None and self.kind == "mujoco":      # the rollers' phases: the robot's wheel angles
            self.plant.reset(q0, qv0, wheel_angles=np.tile(self.phi, (B, 1)))
        else:
            self.plant.reset(q0, qv0)
        self._t0, self._n_last = t, 0
        self.pieces += 1

    def _measured(self, pose, w, phi=None) -> None:
        if pose is not None:
            pose = np.asarray(pose, float)
            self.pose = np.where(np.isfinite(pose), pose, self.pose)
        if w is not None:
            w = np.asarray(w, float)
            self.w = np.where(np.isfinite(w), w, self.w)
        if phi is not None and np.isfinite(phi).all():
            self.phi = np.array(phi, float)

    def update(self, t: float, U, pose=None, w=None, phi=None) -> Step:
        """The twin at the sample ``t`` (module doc): restarted from the measured state where a new piece
        starts (at the first sample of each ``segment_s`` s counted from the first sample after the stream's
        start or a pause longer than ``gap_s``: replay's cuts), else stepped from the previous sample by its
        held voltages."""
        t = float(t)
        if self._t_last is not None and not t > self._t_last:
            raise ValueError(f"sample time {t!r} after {self._t_last!r}; allowed: strictly increasing times")
        if self.plant is None:
            if self.h is None:                              # the step follows from the first interval
                if self._t_last is None:
                    self._t_last = t
                    self._measured(pose, w, phi)
                    self._pending = (t, np.asarray(U, float))
                    return self._first_step(t)
                self.h = default_step(self.kind, t - self._t_last)
            self._build()
            if self._pending is not None:
                t_first, U_first = self._pending
                self._pending = None
                self._restart(t_first)
                self._origin, self._k = t_first, 0
                self._U = np.tile(U_first, (len(self.params), 1))
        if self._origin is None or (self._t_last is not None and t - self._t_last > self.gap_s):
            self._origin, self._k, new_piece = t, 0, True
        else:
            k = math.floor((t - self._origin) / self.segment_s + 1e-9)
            new_piece = self._t0 is None or k != self._k
            self._k = k
        self._measured(pose, w, phi)
        if new_piece:
            self._restart(t)
            restarted = True
        else:
            n = int(np.rint((t - self._t0) / self.h))
            if n <= self._n_last:
                raise ValueError(f"sample at t = {t!r} is less than half the plant's step {self.h:g} s after the "
                                 "one before; allowed: a step below the shortest sample interval")
            self.plant.step(self._U, float(self._n_last * self.h), float((n - self._n_last) * self.h))
            self._n_last = n
            restarted = False
        self._U = np.tile(np.asarray(U, float), (len(self.params), 1))
        self._t_last = t
        q, q_v, wp = _plant_state(self.plant, self.params)
        return Step(t, q, wp, q_v, restarted, self.pieces - 1)

    def _first_step(self, t: float) -> Step:
        """The first sample before the step is known: the twin is the measured state itself."""
        B = len(self.params)
        q = np.tile(self.pose, (B, 1))
        q_v = np.stack([measured_velocity(p, self.pose[2], self.w) for p in self.params])
        w = np.stack([wheel_speeds(p, self.pose[2], q_v[b]) for b, p in enumerate(self.params)])
        return Step(t, q, w, q_v, True, 0)

    def close(self) -> None:
        if self.plant is not None:
            self.plant.close()


# ------------------------------------------------------------------ the prediction ahead
@dataclass
class Forecast:
    """A prediction ahead from time ``t0``: ``t`` (K,) [s] the times (stream time, from ``t0``), ``pose`` (B, K,
    3), ``q_v`` (B, K, 3), ``w`` (B, K, 4) per run; ``mode`` ``"open loop"`` | ``"closed loop"``; ``wall_s``
    the time it took to compute, ``cpu_s`` the process's CPU time meanwhile."""

    t0: float
    t: np.ndarray
    pose: np.ndarray
    q_v: np.ndarray
    w: np.ndarray
    mode: str
    wall_s: float
    cpu_s: float = 0.0


class ShiftedReference(Reference):
    """A scenario's reference seen from stream time ``t0``: ``q_d(t0 + t)``."""

    name = "shifted"

    def __init__(self, ref: Reference, t0: float):
        self.ref, self.t0 = ref, float(t0)
        self.key = None if getattr(ref, "key", None) is None else ("shifted", ref.key, self.t0)

    def __call__(self, t):
        return self.ref(self.t0 + np.asarray(t, float))


def shifted_disturbance(d, t0: float):
    """``d`` seen from time ``t0``: ``delta(t0 + t)``. Eq. (26)'s :class:`~mecanum_twin.model.disturbances.
    Sinusoidal` stays one (its phases advanced by ``omega t0``), so the plant still evaluates it compiled."""
    if isinstance(d, dist.NoDisturbance) or t0 == 0.0:
        return d
    if isinstance(d, dist.Sinusoidal):
        return dataclasses.replace(d, phase=tuple(float(v) + d.omega * t0 for v in d.phase))
    raise ValueError(f"disturbance {type(d).__name__}: the closed-loop prediction shifts only sinusoidal "
                     "(eq. 26) or no disturbance")


class _OnClock:
    """A disturbance read at ``t0 + t``, ``t0`` set per prediction (the twin's plant evaluates its disturbances
    in numpy, ahead, from each reset)."""

    def __init__(self, d):
        self.d, self.t0 = d, 0.0

    def __call__(self, t):
        return self.d(self.t0 + np.asarray(t, float))


class _FromState(ClosedLoop):
    """The closed loop started from a measured state: the observer starts at the measured pose AND velocity
    (:class:`ClosedLoop` starts it at rest)."""

    def start(self) -> None:
        super().start()
        self.est = self.observer.reset(self.y, np.array([s.q_v0 for s in self.scs], float))


class Horizon:
    """The prediction ahead (module doc): ``predict(t, pose, w, U)`` gives a :class:`Forecast` over
    ``horizon_s`` seconds from the measured state at ``t`` (``pose`` (3,), ``w`` (4,)), for each run of the
    batch ``params``, every ``sample_s`` seconds. ``scenario``: the :class:`~mecanum_twin.sim.scenario.Scenario`
    the robot runs (closed loop, stepped at its control period); without it, open loop with ``U`` (4,) held.
    ``step``: the plant's step (default: 1 ms open loop, the scenario's physics step closed loop). The plant is
    built on the first call and reset on each."""

    def __init__(self, plant: str = "ideal", params: Params | list[Params] | None = None, *,
                 horizon_s: float = HORIZON_S, scenario: Scenario | None = None, step: float | None = None,
                 sample_s: float = SAMPLE_S, plant_options: dict | None = None):
        if plant not in PLANTS:
            raise ValueError(f"plant {plant!r}; allowed: {', '.join(PLANTS)}")
        self.kind, self.params, self.scenario = plant, _batch(Params() if params is None else params), scenario
        if scenario is not None:
            T = scenario.control_period
            h = step if step is not None else (scenario.integration_step or (T if plant == "ideal" else
                                                                             min(MUJOCO_MAX_STEP, T)))
        else:
            h = T = 1e-3 if step is None else float(step)
        self.every = _multiple("sample_s", sample_s, T, "the grid's period")
        self.n = _multiple("horizon_s", horizon_s, sample_s, "sample_s") * self.every    # grid steps
        self.horizon_s, self.sample_s, self.h, self.T = float(horizon_s), float(sample_s), float(h), float(T)
        self.options = dict(plant_options or {}) if plant_options is not None else (
            dict(scenario.plant_options) if scenario is not None and scenario.plant == plant else {})
        self.plant = None
        self._blocks = None

    @property
    def mode(self) -> str:
        return "open loop" if self.scenario is None else "closed loop"

    def predict(self, t: float, pose, w, U=None) -> Forecast:
        wall0, cpu0 = time.perf_counter(), time.process_time()
        pose = np.asarray(pose, float)
        q0 = np.tile(pose, (len(self.params), 1))
        qv0 = np.stack([measured_velocity(p, pose[2], w) for p in self.params])
        if self.scenario is None:
            if U is None:
                raise ValueError("the open-loop prediction needs the voltages U to hold")
            out = self._open_loop(q0, qv0, np.asarray(U, float))
        else:
            out = tuple(a[:, ::self.every] for a in self._closed_loop(float(t), q0, qv0))
        times = float(t) + np.arange(out[0].shape[1]) * self.sample_s
        return Forecast(float(t), times, *out, mode=self.mode, wall_s=time.perf_counter() - wall0,
                        cpu_s=time.process_time() - cpu0)

    def _open_loop(self, q0, qv0, U):
        """The held voltages, one plant step call per ``sample_s`` (the plant cuts it into its own steps):
        pose, velocity, wheel speeds at each sample."""
        if self.plant is None:
            self.plant = make_plant(self.kind, self.params, dist.NoDisturbance(), integration_step=self.h,
                                    **self.options)
        pl, B, n = self.plant, len(self.params), self.n // self.every
        pose, q_v = np.empty((B, n + 1, 3)), np.empty((B, n + 1, 3))
        w = np.empty((B, n + 1, 4)) if self.kind == "mujoco" else None
        UB = np.ascontiguousarray(np.tile(U, (B, 1)))
        pl.reset(q0, qv0)
        for k in range(n + 1):
            pose[:, k] = pl.measure()
            info = pl.info()
            q_v[:, k] = info.q_v
            if w is not None:
                w[:, k] = info.wheel_speed
            if k < n:
                pl.step(UB, k * self.sample_s, self.sample_s)
        if w is None:               # the ideal plant: eq. (4) of its pose and velocity
            w = np.stack([wheel_speeds(p, pose[b, :, 2], q_v[b]) for b, p in enumerate(self.params)])
        return pose, q_v, w

    def scenarios(self, t: float, q0, qv0) -> list[Scenario]:
        """The batch's closed-loop scenarios from the measured state at stream time ``t`` (module doc)."""
        sc = self.scenario
        events = [dataclasses.replace(ev, time=ev.time - t) for ev in sc.events if t < ev.time <= t + self.horizon_s]
        return [dataclasses.replace(sc, plant=self.kind, plant_params=p, q0=q0[b], q_v0=qv0[b],
                                    duration=self.n * self.T, reference=ShiftedReference(sc.reference, t),
                                    disturbance=shifted_disturbance(sc.disturbance, t), events=events,
                                    sensing=SensorSpec(), integration_step=self.h, plant_options=self.options)
                for b, p in enumerate(self.params)]

    def _closed_loop(self, t, q0, qv0):
        scs = self.scenarios(t, q0, qv0)
        pl = self._plant_for(scs, t)
        if self._blocks is None:       # built once (the observer's coefficients are its own); the loop resets them
            base = scs[0]
            self._blocks = (make_observer(base.observer, [s.params for s in scs], **base.observer_options),
                            make_controller(base.controller, [s.params for s in scs], **base.controller_options))
        loop = _FromState(scs, pl, *self._blocks, list(range(len(scs))), ())
        try:
            res = loop.run(None, "prediction")
        finally:
            if scs[0].events:          # the payload back to the parameters' own (the twin's plant is kept)
                pl.set_payload(np.array([p.payload_mass for p in self.params]), np.ones(len(scs), bool))
        pose = np.stack([r.q for r in res])
        q_v = np.stack([r.q_v for r in res])
        w = np.stack([r.wheel_speed for r in res])
        return pose, q_v, w

    def _plant_for(self, scs, t: float):
        """The ideal plant, which builds in a millisecond, is built per call with the call's shifted disturbance
        (eq. (26) stays compiled); the twin, whose models take long to compile, once, with the scenario's
        disturbance read on the stream's clock (:class:`_OnClock`), and reset by the loop."""
        if self.kind != "mujoco":
            self.plant = make_plant(self.kind, [s.plant_params for s in scs], [s.disturbance for s in scs],
                                    integration_step=self.h, **self.options)
            return self.plant
        if self.plant is None:
            self._clock = _OnClock(self.scenario.disturbance)
            self.plant = make_plant(self.kind, [s.plant_params for s in scs], self._clock, integration_step=self.h,
                                    **self.options)
        self._clock.t0 = t
        return self.plant

    def close(self) -> None:
        if self.plant is not None:
            self.plant.close()


__all__ = ["SIGNALS", "SEGMENT_S", "HORIZON_S", "SAMPLE_S", "Tracker", "Step", "Horizon", "Forecast",
           "ShiftedReference", "shifted_disturbance", "measured_velocity", "wheel_null", "default_step"]
