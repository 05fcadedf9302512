"""The closed loop of Fig. 2 and the :class:`Result` it returns.

    plant.measure() -> observer.update() -> controller.compute() -> voltage map (23) -> plant.step(U)

The loop owns time and logging; the blocks own their state. Observer and controller are built from the
scenario's nominal parameters, the plant from its (possibly different) true ones.
"""
from __future__ import annotations

import time as _time
from dataclasses import dataclass, field

import numpy as np

from .controllers import Controller, make_controller
from .kinematics import VoltageMap
from .metrics import compute_metrics, tracking_error
from .observers import Observer, make_observer
from .plants import Plant, make_plant
from .scenario import Scenario

BLOWUP_LIMIT = 1e3   # |pose| [m, rad] or |velocity| beyond which a run is declared diverged


@dataclass
class Result:
    """Time series of one run (row k is time t[k]; ``tau``/``U`` are the inputs held over [t_k, t_k+1))."""

    t: np.ndarray
    q: np.ndarray
    q_d: np.ndarray
    qd_d: np.ndarray
    q_hat: np.ndarray
    qv_hat: np.ndarray
    q_v: np.ndarray
    tau: np.ndarray
    U: np.ndarray
    wheel_speed: np.ndarray
    internals: dict[str, np.ndarray]
    slip: np.ndarray | None
    complete: bool
    message: str
    method: str
    plant: str
    wall_time_s: float
    scenario: Scenario | None = field(default=None, repr=False)
    metrics: dict = field(default_factory=dict)

    @property
    def error(self) -> np.ndarray:
        return tracking_error(self.q_d, self.q)


def build_blocks(sc: Scenario, plant: Plant | None = None, **plant_options):
    """The scenario's plant, observer and controller (a user can also build their own and call :func:`run_loop`)."""
    if plant is None:
        opts = {**sc.plant_options, **plant_options}
        plant = make_plant(sc.plant, sc.plant_params, sc.disturbance, integration_step=_step(sc), **opts)
    observer = make_observer(sc.observer, sc.params, **sc.observer_options)
    controller = make_controller(sc.controller, sc.params, **sc.controller_options)
    return plant, observer, controller


def _step(sc: Scenario) -> float:
    if sc.integration_step is not None:
        return sc.integration_step
    return sc.control_period if sc.plant == "ideal" else min(1e-3, sc.control_period)


def simulate(sc: Scenario, *, plant: Plant | None = None, observer: Observer | None = None,
             controller: Controller | None = None, progress=None, **plant_options) -> Result:
    """Run a scenario; any block can be replaced by the caller's own."""
    p, o, c = build_blocks(sc, plant, **plant_options) if (plant is None or observer is None or controller is None) else (plant, observer, controller)
    try:
        return run_loop(sc, plant or p, observer or o, controller or c, progress=progress)
    finally:
        (plant or p).close()


def run_loop(sc: Scenario, plant: Plant, observer: Observer, controller: Controller, progress=None) -> Result:
    """Fig. 2's loop at the control period ``T``; the plant integrates in between."""
    T = sc.control_period
    N = int(round(sc.duration / T))
    rng = np.random.default_rng(sc.seed)
    vmap = VoltageMap(sc.params)          # the controller's side of eq. (23): nominal parameters
    events = list(sc.events)

    log = {k: np.full((N + 1, 3), np.nan) for k in ("q", "q_hat", "qv_hat", "q_v", "tau")}
    U_log = np.full((N + 1, 4), np.nan)
    wheel_log = np.full((N + 1, 4), np.nan)
    slip_log = None
    internals: dict[str, np.ndarray] = {}

    t_grid = np.arange(N + 1) * T
    ref_all = sc.reference(t_grid)       # references are vectorized: sample the whole run at once

    plant.reset(sc.q0, sc.q_v0)
    controller.reset()
    q = plant.measure()
    est = observer.reset(q + rng.normal(0.0, sc.noise_std), np.zeros(3))
    tau_applied = np.zeros(3)
    complete, message = True, "complete"
    noisy = bool(np.any(sc.noise_std > 0))
    wall0 = _time.perf_counter()
    k_last = N
    for k in range(N + 1):
        t = k * T
        while events and events[0].time <= t + 1e-12:
            plant.set_payload(events.pop(0).mass)
        info = plant.info()
        q_meas = q + rng.normal(0.0, sc.noise_std) if noisy else q
        if k > 0:
            est = observer.update(q_meas, tau_applied, T, q_v_true=info.q_v)
        ref = _RefAt(ref_all, k)
        tau = controller.compute(t, q_meas, est, ref, T)
        U = vmap.voltage(q_meas[2], tau)
        if sc.U_max is not None:
            U = np.clip(U, -sc.U_max, sc.U_max)
            tau_applied = vmap.tau(q_meas[2], U)   # what the observer's model is told was applied
        else:
            tau_applied = tau
        log["q"][k], log["q_hat"][k], log["qv_hat"][k], log["q_v"][k] = q, est.q, est.q_v, info.q_v
        log["tau"][k], U_log[k], wheel_log[k] = tau, U, info.wheel_speed
        if info.slip is not None:
            if slip_log is None:
                slip_log = np.full((N + 1, len(info.slip)), np.nan)
            slip_log[k] = info.slip
        for name, val in controller.internals.items():
            arr = internals.get(name)
            if arr is None:
                arr = internals[name] = np.full((N + 1,) + np.shape(val), np.nan)
            arr[k] = val
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(U)) and np.max(np.abs(q)) < BLOWUP_LIMIT
                and np.max(np.abs(info.q_v)) < BLOWUP_LIMIT):
            complete = False
            message = f"diverged at t = {t:.3f} s (state non-finite or beyond {BLOWUP_LIMIT:g}); stopped"
            k_last = k
            break
        if k == N:
            break
        plant.step(U, t, T)
        q = plant.measure()
        if progress is not None:
            progress(k + 1, N)
    wall = _time.perf_counter() - wall0

    n = k_last + 1
    res = Result(
        t=t_grid[:n], q=log["q"][:n], q_d=ref_all.q[:n], qd_d=ref_all.qd[:n], q_hat=log["q_hat"][:n],
        qv_hat=log["qv_hat"][:n], q_v=log["q_v"][:n], tau=log["tau"][:n], U=U_log[:n],
        wheel_speed=wheel_log[:n], internals={k: v[:n] for k, v in internals.items()},
        slip=None if slip_log is None else slip_log[:n], complete=complete, message=message,
        method=sc.method if _is_preset(sc) else f"{sc.controller}+{sc.observer}", plant=sc.plant,
        wall_time_s=wall, scenario=sc,
    )
    res.metrics = compute_metrics(res)
    return res


def _is_preset(sc: Scenario) -> bool:
    from .scenario import METHODS

    return METHODS[sc.method] == (sc.controller, sc.observer)


class _RefAt:
    """Row k of a pre-sampled reference, with the :class:`RefSample` attribute names."""

    __slots__ = ("q", "qd", "qdd")

    def __init__(self, ref, k):
        self.q, self.qd, self.qdd = ref.q[k], ref.qd[k], ref.qdd[k]
