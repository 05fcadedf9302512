"""The closed loop of Fig. 2 and the :class:`Result` it returns.

    plant.measure() -> observer.update() -> controller.compute() -> voltage map (23) -> plant.step(U)

The loop owns time and logging; the blocks own their state. Observer and controller are built from the
scenario's nominal parameters, the plant from its (possibly different) true ones.
"""
from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass, field

import numpy as np

from .controllers import Controller, make_controller
from .kinematics import VoltageMap, wheel_speeds
from .metrics import compute_metrics, tracking_error
from .observers import Observer, make_observer
from .plants import Plant, make_plant
from .scenario import Scenario

BLOWUP_LIMIT = 1e3   # |pose| [m, rad] beyond which a run is declared diverged (NaN fails the test too)


@dataclass
class Result:
    """Time series of one run (row k is time t[k]; ``tau``/``U`` are the inputs held over [t_k, t_k+1))."""

    t: np.ndarray
    q: np.ndarray
    q_ref: np.ndarray
    q_v_ref: np.ndarray
    q_hat: np.ndarray
    q_v_hat: np.ndarray
    q_v: np.ndarray
    tau: np.ndarray
    U: np.ndarray
    wheel_speed: np.ndarray
    internals: dict[str, np.ndarray]
    slip: np.ndarray | None
    complete: bool
    message: str              # "complete", or why not: "diverged at t = ...", "interrupted at t = ..."
    method: str
    plant: str
    wall_time_s: float
    scenario: Scenario | None = field(default=None, repr=False)
    metrics: dict = field(default_factory=dict)

    @property
    def status(self) -> str:
        """``complete``, ``diverged`` or ``interrupted`` (the first word of an incomplete run's message)."""
        return "complete" if self.complete else self.message.split(" ", 1)[0]

    @property
    def error(self) -> np.ndarray:
        return tracking_error(self.q_ref, self.q)


def build_blocks(sc: Scenario, plant: Plant | None = None, **plant_options):
    """The scenario's plant, observer and controller (a user can also build their own and call :func:`run_loop`)."""
    if plant is None:
        opts = {**sc.plant_options, **plant_options}
        plant = make_plant(sc.plant, sc.plant_params, sc.disturbance, integration_step=plant_step(sc), **opts)
    observer = make_observer(sc.observer, sc.params, **sc.observer_options)
    controller = make_controller(sc.controller, sc.params, **sc.controller_options)
    return plant, observer, controller


def plant_step(sc: Scenario) -> float:
    """The plant's internal step: the scenario's, else the control period (ideal) or at most 1 ms (twin)."""
    if sc.integration_step is not None:
        return sc.integration_step
    return sc.control_period if sc.plant == "ideal" else min(1e-3, sc.control_period)


def simulate(sc: Scenario, *, plant: Plant | None = None, observer: Observer | None = None,
             controller: Controller | None = None, progress=None, monitors=(), **plant_options) -> Result:
    """Run a scenario; any block can be replaced by the caller's own.

    ``progress(k, N)`` is called after each control step; each of ``monitors`` gets
    ``on_chunk(log, k0, k1)`` every :data:`CHUNK_STEPS` steps and at the end, with ``log`` a dict of the
    run's preallocated arrays (rows ``k0:k1`` are new), for live streaming.
    """
    built = build_blocks(sc, plant, **plant_options) if (plant is None or observer is None or controller is None) else (plant, observer, controller)
    plant, observer, controller = plant or built[0], observer or built[1], controller or built[2]
    try:
        return run_loop(sc, plant, observer, controller, progress=progress, monitors=monitors)
    finally:
        plant.close()


CHUNK_STEPS = 100


def run_loop(sc: Scenario, plant: Plant, observer: Observer, controller: Controller, progress=None,
             monitors=()) -> Result:
    """Fig. 2's loop at the control period ``T``; the plant integrates in between."""
    T = sc.control_period
    N = int(round(sc.duration / T))
    rng = np.random.default_rng(sc.seed)
    vmap = VoltageMap(sc.params)          # the controller's side of eq. (23): nominal parameters
    events = list(sc.events)

    t_grid = np.arange(N + 1) * T
    ref_all = sc.reference(t_grid)       # references are vectorized: sample the whole run at once
    log = {"t": t_grid, "q_ref": ref_all.q, "q_v_ref": ref_all.q_v}
    log.update({k: np.full((N + 1, 3), np.nan) for k in ("q", "q_hat", "q_v_hat", "q_v", "tau")})
    log.update({k: np.full((N + 1, 4), np.nan) for k in ("U", "wheel_speed")})
    q_log, qh_log, qvh_log, qv_log, tau_log, U_log, w_log = (
        log[k] for k in ("q", "q_hat", "q_v_hat", "q_v", "tau", "U", "wheel_speed"))
    internals: dict[str, np.ndarray] = {}

    plant.reset(sc.q0, sc.q_v0)
    controller.reset()
    q = plant.measure()
    noisy = bool(np.any(sc.noise_std > 0))
    est = observer.reset(q + rng.normal(0.0, sc.noise_std) if noisy else q, np.zeros(3))
    tau_applied = np.zeros(3)
    complete, message = True, "complete"
    wall0 = _time.perf_counter()
    k_last, k_sent = N, 0
    kinematic_wheels = False
    t, k = 0.0, 0
    try:
        for k in range(N + 1):
            t = k * T
            while events and events[0].time <= t + 1e-12:
                plant.set_payload(events.pop(0).mass)
            info = plant.info()
            q_meas = q + rng.normal(0.0, sc.noise_std) if noisy else q
            if k > 0:
                est = observer.update(q_meas, tau_applied, T, q_v_true=info.q_v)
            tau = controller.compute(t, q_meas, est, _RefAt(ref_all, k), T)
            U = vmap.voltage(q_meas[2], tau)
            if sc.U_max is not None:
                U = np.clip(U, -sc.U_max, sc.U_max)
                tau_applied = vmap.tau(q_meas[2], U)   # what the observer's model is told was applied
            else:
                tau_applied = tau
            q_log[k], qh_log[k], qvh_log[k], qv_log[k] = q, est.q, est.q_v, info.q_v
            tau_log[k], U_log[k] = tau, U
            if info.wheel_speed is not None:
                w_log[k] = info.wheel_speed
            else:
                kinematic_wheels = True
            if info.slip is not None:
                if "slip" not in log:
                    log["slip"] = np.full((N + 1, len(info.slip)), np.nan)
                log["slip"][k] = info.slip
            for name, val in controller.internals.items():
                arr = internals.get(name)
                if arr is None:
                    arr = internals[name] = log[name] = np.full((N + 1,) + np.shape(val), np.nan)
                arr[k] = val
            # one reduction catches NaN/inf (comparison is False) and blow-up
            if not np.abs(q).max() < BLOWUP_LIMIT or not math.isfinite(U.sum()):
                complete = False
                message = f"diverged at t = {t:.3f} s (state non-finite or beyond {BLOWUP_LIMIT:g}); stopped"
                k_last = k
                break
            if monitors and k + 1 - k_sent >= CHUNK_STEPS:
                if kinematic_wheels:
                    w_log[k_sent : k + 1] = wheel_speeds(plant.params, q_log[k_sent : k + 1, 2], qv_log[k_sent : k + 1])
                for m in monitors:
                    m.on_chunk(log, k_sent, k + 1)
                k_sent = k + 1
            if k == N:
                break
            plant.step(U, t, T)
            q = plant.measure()
            if progress is not None:
                progress(k + 1, N)
    except KeyboardInterrupt:   # Ctrl-C: keep what was computed, marked incomplete
        complete, message = False, f"interrupted at t = {t:.3f} s"
        k_last = k - 1 if np.isnan(U_log[k]).any() else k
    wall = _time.perf_counter() - wall0
    n = k_last + 1
    if kinematic_wheels:   # no-slip plant: omega = E R^-1 qdot, derived for the whole run at once
        w_log[k_sent:n] = wheel_speeds(plant.params, q_log[k_sent:n, 2], qv_log[k_sent:n])
    if monitors and n > k_sent:
        for m in monitors:
            m.on_chunk(log, k_sent, n)

    res = Result(
        t=t_grid[:n], q=q_log[:n], q_ref=ref_all.q[:n], q_v_ref=ref_all.q_v[:n], q_hat=qh_log[:n],
        q_v_hat=qvh_log[:n], q_v=qv_log[:n], tau=tau_log[:n], U=U_log[:n],
        wheel_speed=w_log[:n], internals={k: v[:n] for k, v in internals.items()},
        slip=log["slip"][:n] if "slip" in log else None, complete=complete, message=message,
        method=method_label(controller, observer), plant=sc.plant,
        wall_time_s=wall, scenario=sc,
    )
    res.metrics = compute_metrics(res)
    return res


def method_label(controller: Controller, observer: Observer) -> str:
    """The preset name (``rstsm-hgo``) when the blocks are a preset's, else ``controller+observer``."""
    from .scenario import METHODS

    for name, pair in METHODS.items():
        if pair == (controller.name, observer.name):
            return name
    return f"{controller.name}+{observer.name}"


class _RefAt:
    """Row k of a pre-sampled reference, with the :class:`RefSample` attribute names."""

    __slots__ = ("q", "q_v", "q_a")

    def __init__(self, ref, k):
        self.q, self.q_v, self.q_a = ref.q[k], ref.q_v[k], ref.q_a[k]


class BatchResult(list):
    """The results of :func:`simulate_batch`, one :class:`Result` per scenario, in order."""


def simulate_batch(scenarios, *, keep=None, progress=None) -> BatchResult:
    """Run many scenarios; ``batch[i]`` is what ``simulate(scenarios[i])`` returns.

    ``keep``: indices of the runs whose full time series are kept (default: all); the others carry
    metrics only. (First version: the runs one after another; the batched loop replaces it.)
    """
    out = BatchResult()
    for i, sc in enumerate(scenarios):
        out.append(simulate(sc))
        if progress is not None:
            progress(i + 1, len(scenarios))
    return out
