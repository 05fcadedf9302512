"""The closed loop of Fig. 2 for a batch of runs, and the :class:`Result` of each.

    plant.measure() -> sensor -> observer.update() -> controller.compute() -> voltage map (23) -> plant.step(U)

The loop owns time, events, logging and metrics; the blocks own their state. Every block carries a leading
batch axis (B runs; a single run is a batch of one), so :func:`simulate` and :func:`simulate_batch` are the same
code. Observer and controller are built from each scenario's nominal parameters, the plant from its (possibly
different) true ones. Runs of one batch share the timing (duration, control period, plant and physics step)
and the block kinds and options (:func:`batch_key`); everything else may differ.
"""
from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass, field

import numpy as np

from .controllers import Controller, make_controller
from .kinematics import VoltageMap, wheel_speeds
from .metrics import RunningMetrics, tracking_error
from .observers import Observer, make_observer
from .plants import Plant, make_plant
from .references import RefSample
from .scenario import METHODS, Scenario, physics_step
from .sensing import PoseSensor

BLOWUP_LIMIT = 1e3   # |pose| [m, rad] beyond which a run is declared diverged (NaN fails the test too)
CHUNK_STEPS = 100    # control steps per chunk: metrics, kept series, monitors and progress update per chunk
SERIES_3 = ("q", "q_hat", "q_v_hat", "q_v", "tau")
DIAG = "plant:"      # log-key prefix of the plant's own diagnostics (PlantInfo.extra)


@dataclass
class Result:
    """One run: its time series (row k is time t[k]; ``tau``/``U`` are the inputs held over [t_k, t_k+1)) and
    ``metrics``. Runs a batch did not keep have empty (0-row) series and their metrics only."""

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
    diagnostics: dict[str, np.ndarray]   # the plant's own per-step figures (twin: chassis_height, chassis_tilt)
    complete: bool
    message: str              # "complete", or why not: "diverged at t = ...", "interrupted at t = ..."
    method: str
    plant: str
    wall_time_s: float
    scenario: Scenario | None = field(default=None, repr=False)
    metrics: dict = field(default_factory=dict)
    engine_time_s: float = 0.0   # this run's share (1/B) of the batch's time inside the physics engine

    @property
    def status(self) -> str:
        """``complete``, ``diverged`` or ``interrupted`` (the first word of an incomplete run's message)."""
        return "complete" if self.complete else self.message.split(" ", 1)[0]

    @property
    def error(self) -> np.ndarray:
        return tracking_error(self.q_ref, self.q)


class BatchResult(list):
    """The results of :func:`simulate_batch`, one :class:`Result` per scenario, in order. ``engine_time_s``:
    the batch's wall time inside the plant's physics engine (:attr:`Plant.engine_time_s`; 0 on the ideal
    plant), the floor that the loop's own work is measured against."""

    wall_time_s: float = 0.0
    engine_time_s: float = 0.0


def batch_key(sc: Scenario) -> tuple:
    """What the runs of one batch must share: timing, plant kind and options, block kinds and options."""
    def frozen(d):
        return tuple(sorted((k, repr(v)) for k, v in d.items()))
    return (sc.plant, sc.duration, sc.control_period, physics_step(sc), frozen(sc.plant_options),
            sc.controller, frozen(sc.controller_options), sc.observer, frozen(sc.observer_options))


def group_batches(scenarios, max_size: int | None = None) -> list[list[int]]:
    """Indices of ``scenarios`` grouped into batches (same :func:`batch_key`), in first-seen order, each at
    most ``max_size`` runs."""
    groups: dict[tuple, list[int]] = {}
    for i, sc in enumerate(scenarios):
        groups.setdefault(batch_key(sc), []).append(i)
    out = []
    for idx in groups.values():
        step = max_size or len(idx)
        out += [idx[j:j + step] for j in range(0, len(idx), step)]
    return out


def build_blocks(scenarios, plant: Plant | None = None, observer: Observer | None = None,
                 controller: Controller | None = None, **plant_options):
    """The plant, observer and controller of a batch of scenarios (any of them may be the caller's own)."""
    scs = [scenarios] if isinstance(scenarios, Scenario) else list(scenarios)
    base = scs[0]
    if plant is None:
        opts = {**base.plant_options, **plant_options}
        plant = make_plant(base.plant, [s.plant_params for s in scs], [s.disturbance for s in scs],
                           integration_step=physics_step(base), **opts)
    if observer is None:
        observer = make_observer(base.observer, [s.params for s in scs], **base.observer_options)
    if controller is None:
        controller = make_controller(base.controller, [s.params for s in scs], **base.controller_options)
    return plant, observer, controller


def simulate(sc: Scenario, *, plant: Plant | None = None, observer: Observer | None = None,
             controller: Controller | None = None, progress=None, monitors=(), **plant_options) -> Result:
    """Run one scenario (a batch of one); any block can be replaced by the caller's own.

    ``progress(k, N)`` is called after each chunk of control steps; each of ``monitors`` gets
    ``on_chunk(log, k0, k1)`` every :data:`CHUNK_STEPS` steps and at the end, with ``log`` a dict of the
    run's preallocated arrays (rows ``k0:k1`` are new), for live streaming.
    """
    return simulate_batch([sc], plant=plant, observer=observer, controller=controller, progress=progress,
                          monitors=monitors, **plant_options)[0]


def simulate_batch(scenarios, *, keep=None, plant: Plant | None = None, observer: Observer | None = None,
                   controller: Controller | None = None, progress=None, monitors=(), **plant_options) -> BatchResult:
    """Run B scenarios together; ``batch[i]`` has the numbers ``simulate(scenarios[i])`` gives.

    ``keep``: indices of the runs whose full time series are kept (default: all). The others carry their
    metrics only, so a large batch needs memory for its state, not for B time series. The scenarios must
    share :func:`batch_key` (use :func:`group_batches` to split a mixed list). ``monitors`` see run
    ``keep[0]``.
    """
    scs = list(scenarios)
    if not scs:
        return BatchResult()
    key = batch_key(scs[0])
    for i, sc in enumerate(scs[1:], 1):
        if batch_key(sc) != key:
            raise ValueError(f"scenario {i} ({sc.name}) differs from scenario 0 ({scs[0].name}) in timing, plant "
                             "or block kinds; split the list with mecanum_twin.simulate.group_batches")
    plant, observer, controller = build_blocks(scs, plant, observer, controller, **plant_options)
    for block in (plant, observer, controller):
        n = getattr(block, "batch_size", None)
        if n != len(scs):
            raise ValueError(f"{type(block).__name__} was built for {n} run(s) but the batch has {len(scs)}: "
                             "build it from the list of the runs' parameters")
    keep = list(range(len(scs))) if keep is None else sorted({int(i) for i in keep})
    try:
        out = _run(scs, plant, observer, controller, keep, progress, monitors)
    finally:
        plant.close()
    out.engine_time_s = float(getattr(plant, "engine_time_s", 0.0))
    for res in out:
        res.engine_time_s = out.engine_time_s / len(out)
    return out


def method_label(controller: Controller, observer: Observer) -> str:
    """The preset name (``rstsm-hgo``) when the blocks are a preset's, else ``controller+observer``."""
    for name, pair in METHODS.items():
        if pair == (controller.name, observer.name):
            return name
    return f"{controller.name}+{observer.name}"


def _grouped(objs, key):
    """Distinct objects (by ``key``) and each object's group index."""
    seen: dict = {}
    index = []
    for o in objs:
        index.append(seen.setdefault(key(o), len(seen)))
    firsts = {}
    for o, g in zip(objs, index):
        firsts.setdefault(g, o)
    return [firsts[g] for g in range(len(firsts))], np.array(index)


class _References:
    """Each run's reference sampled per chunk, laid out per step: (K, B, 3), so row j is a contiguous (B, 3)
    array (numpy runs a (1, 3) or strided operand against (B, 3) several times slower). Runs on the same path
    share one evaluation."""

    def __init__(self, refs):
        self.groups, self.index = _grouped(refs, lambda r: getattr(r, "key", None) or id(r))

    def sample(self, t: np.ndarray) -> RefSample:
        s = [g(t) for g in self.groups]
        # np.take gives a C-contiguous (K, B, 3); x[:, index] would give a transposed layout
        return RefSample(*(np.take(np.stack([getattr(x, f) for x in s], 1), self.index, axis=1)
                           for f in ("q", "q_v", "q_a")))


class _Row:
    """Row j of a chunk's reference, with the :class:`RefSample` attribute names."""

    __slots__ = ("q", "q_v", "q_a")

    def __init__(self, ref: RefSample, j: int):
        self.q, self.q_v, self.q_a = ref.q[j], ref.q_v[j], ref.q_a[j]


def _events(scs, T: float) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Payload events by control step: ``{k: (mass (B,), which (B,))}``; an event at ``time`` acts from the
    first step with ``k T >= time`` (to 1e-12 s)."""
    B = len(scs)
    out: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    for i, sc in enumerate(scs):
        for ev in sc.events:
            k = max(0, math.ceil((ev.time - 1e-12) / T) - 1)
            while k * T < ev.time - 1e-12:
                k += 1
            mass, which = out.setdefault(k, (np.zeros(B), np.zeros(B, bool)))
            mass[i], which[i] = ev.mass, True
    return out


def _run(scs, plant, observer, controller, keep, progress, monitors) -> BatchResult:
    B, base = len(scs), scs[0]
    T = base.control_period
    N = int(round(base.duration / T))
    vmap = VoltageMap([s.params for s in scs])         # the controller's side of eq. (23): nominal parameters
    U_max = np.array([np.inf if s.U_max is None else s.U_max for s in scs])
    limited = np.isfinite(U_max)
    lim_col = U_max[:, None]
    sensor = PoseSensor([s.sensing for s in scs], [s.seed for s in scs])
    refs = _References([s.reference for s in scs])
    events = _events(scs, T)
    acc = RunningMetrics(B, N, T)

    t_grid = np.arange(N + 1) * T
    logs = {i: _new_log(t_grid) for i in keep}
    K = CHUNK_STEPS
    # chunk buffers (K, B, axes): one contiguous row write per step; transposed once per chunk for the metrics
    # (the reference's are the chunk's own sample)
    buf = {k: np.zeros((K, B, 3)) for k in ("q", "q_hat", "q_v_hat", "q_v", "tau")}
    buf["U"] = np.zeros((K, B, 4))
    b_q, b_qh, b_vh, b_v, b_tau, b_U = (buf[k] for k in ("q", "q_hat", "q_v_hat", "q_v", "tau", "U"))
    extra: dict[str, np.ndarray] = {}                 # controller internals, wheel speeds, slip: kept runs only
    alive = np.ones(B, bool)
    all_alive, any_limited = True, bool(limited.any())
    k_last = np.full(B, N)
    stop_msg = [""] * B

    plant.reset(np.array([s.q0 for s in scs], float), np.array([s.q_v0 for s in scs], float))
    controller.reset()
    q = plant.measure()
    y = sensor.measure(q, 0)
    est = observer.reset(y, np.zeros_like(y))
    tau_applied = np.zeros((B, 3))
    kept = np.array(keep, int)
    all_kept = len(kept) == B
    wall0 = _time.perf_counter()
    k0, k = 0, 0
    with np.errstate(all="ignore"):          # a diverging run overflows; it is detected and stopped below
        try:
            while k0 <= N:
                k1 = min(N + 1, k0 + K)
                ref = refs.sample(t_grid[k0:k1])
                buf["q_ref"], buf["q_v_ref"] = ref.q, ref.q_v
                for k in range(k0, k1):
                    j = k - k0
                    t = t_grid[k]
                    ev = events.get(k)
                    if ev is not None:
                        plant.set_payload(*ev)
                    info = plant.info()
                    if k > 0:
                        y = sensor.measure(q, k)
                        est = observer.update(y, tau_applied, T, q_v_true=info.q_v)
                    r = _Row(ref, j)
                    tau = controller.compute(y, est, r, T)
                    U = vmap.voltage(y[:, 2], tau)
                    if any_limited:
                        U = np.clip(U, -lim_col, lim_col)
                        tau_applied = np.where(limited[:, None], vmap.tau(y[:, 2], U), tau)  # what the observer is told
                    else:
                        tau_applied = tau
                    b_q[j], b_qh[j] = q, est.q
                    b_vh[j], b_v[j], b_tau[j], b_U[j] = est.q_v, info.q_v, tau, U
                    if kept.size:
                        _log_extra(extra, controller.internals, info, None if all_kept else kept, j, K)
                    # one reduction catches NaN/inf (comparison is False) and blow-up, for the runs still going
                    if not (np.abs(q).max() < BLOWUP_LIMIT and math.isfinite(U.sum())):
                        bad = alive & ~((np.abs(q).max(1) < BLOWUP_LIMIT) & np.isfinite(U.sum(1)))
                        for i in np.nonzero(bad)[0]:
                            k_last[i] = k
                            stop_msg[i] = f"diverged at t = {t:.3f} s (state non-finite or beyond {BLOWUP_LIMIT:g}); stopped"
                        alive &= ~bad
                        all_alive = bool(alive.all())
                        q = np.where(alive[:, None], q, 0.0)     # keep the check about the live runs
                        if not alive.any():
                            break
                    if k == N:
                        break
                    plant.step(U, t, T, active=None if all_alive else alive)
                    q = plant.measure()
                    if not all_alive:
                        q = np.where(alive[:, None], q, 0.0)
                _flush(acc, buf, extra, logs, plant, kept, k0, k + 1, k_last, monitors)
                if progress is not None:
                    progress(min(k + 1, N), N)
                if not alive.any() or k == N:
                    break
                k0 = k + 1
        except KeyboardInterrupt:    # Ctrl-C: keep what was computed, marked incomplete
            done = k - 1 if k > k0 else k0 - 1       # the row being computed may be half-written
            for i in np.nonzero(alive)[0]:
                k_last[i] = max(done, -1)
                stop_msg[i] = f"interrupted at t = {max(done, 0) * T:.3f} s"
            if done >= k0:
                _flush(acc, buf, extra, logs, plant, kept, k0, done + 1, k_last, monitors)
    wall = _time.perf_counter() - wall0
    method = method_label(controller, observer)
    out = BatchResult()
    out.wall_time_s = wall
    for i, sc in enumerate(scs):
        complete = not stop_msg[i]
        n = k_last[i] + 1
        log = logs.get(i)
        res = _result(log, n, sc, complete, stop_msg[i] or "complete", method, wall)
        res.metrics = acc.result(i, int(k_last[i]), complete, wall, method, sc.plant) if n > 0 else {}
        out.append(res)
    return out


def _new_log(t_grid) -> dict:
    n = len(t_grid)
    log = {"t": t_grid}
    log.update({k: np.full((n, 3), np.nan) for k in ("q", "q_ref", "q_v_ref") + SERIES_3[1:]})
    log.update({k: np.full((n, 4), np.nan) for k in ("U", "wheel_speed")})
    return log


def _log_extra(extra, internals, info, kept, j, K) -> None:  # noqa: PLR0913
    """Per-step values only the kept runs log: controller internals, the plant's wheel speeds and slip."""
    items = list(internals.items())
    if info.wheel_speed is not None:
        items.append(("wheel_speed", info.wheel_speed))
    if info.slip is not None:
        items.append(("slip", info.slip))
    if info.extra:
        items += [(DIAG + name, val) for name, val in info.extra.items()]
    for name, val in items:
        arr = extra.get(name)
        if arr is None:
            arr = extra[name] = np.full((K, len(val) if kept is None else len(kept), np.shape(val)[-1]), np.nan)
        arr[j] = val if kept is None else val[kept]


def _flush(acc, buf, extra, logs, plant, kept, k0, k1, k_last, monitors) -> None:
    """Rows ``k0 .. k1-1`` of the chunk buffers into the metrics and the kept runs' series."""
    n = k1 - k0
    if n <= 0:
        return
    rows = np.arange(k0, k1)
    valid = rows[None, :] <= k_last[:, None]
    # (B, axes, n), contiguous: every metric reduction runs along the last axis, the same for any B (the
    # element-wise differences are taken before the transpose: one transpose each instead of two)
    def per_run(x):
        return np.ascontiguousarray(x.transpose(1, 2, 0))
    e = per_run(tracking_error(buf["q_ref"][:n], buf["q"][:n]))
    v_err = per_run(buf["q_v"][:n] - buf["q_v_hat"][:n])
    acc.update(k0, e, per_run(buf["U"][:n]), per_run(buf["tau"][:n]), v_err, valid)
    for slot, i in enumerate(kept):
        log = logs[i]
        m = int(np.clip(k_last[i] + 1 - k0, 0, n))
        if m == 0:
            continue
        for name in ("q", "q_ref", "q_v_ref", "q_hat", "q_v_hat", "q_v", "tau", "U"):
            log[name][k0:k0 + m] = buf[name][:m, i]
        for name, arr in extra.items():
            if name not in log:
                log[name] = np.full((len(log["t"]), arr.shape[2]), np.nan)
            log[name][k0:k0 + m] = arr[:m, slot]
        if "wheel_speed" not in extra:   # no-slip plant: omega = E R^-1 qdot, derived per chunk
            log["wheel_speed"][k0:k0 + m] = wheel_speeds(plant.params[i], log["q"][k0:k0 + m, 2],
                                                         log["q_v"][k0:k0 + m])
    if monitors and kept.size:
        for mon in monitors:
            mon.on_chunk(logs[kept[0]], k0, k0 + max(0, min(n, int(k_last[kept[0]]) + 1 - k0)))


def _result(log, n, sc, complete, message, method, wall) -> Result:
    if log is None:   # not kept: metrics only
        e3, e4 = np.zeros((0, 3)), np.zeros((0, 4))
        return Result(t=np.zeros(0), q=e3, q_ref=e3, q_v_ref=e3, q_hat=e3, q_v_hat=e3, q_v=e3, tau=e3, U=e4,
                      wheel_speed=e4, internals={}, slip=None, diagnostics={}, complete=complete, message=message, method=method,
                      plant=sc.plant, wall_time_s=wall, scenario=sc)
    core = set(SERIES_3) | {"t", "q_ref", "q_v_ref", "U", "wheel_speed", "slip"}
    return Result(
        t=log["t"][:n], q=log["q"][:n], q_ref=log["q_ref"][:n], q_v_ref=log["q_v_ref"][:n],
        q_hat=log["q_hat"][:n], q_v_hat=log["q_v_hat"][:n], q_v=log["q_v"][:n], tau=log["tau"][:n], U=log["U"][:n],
        wheel_speed=log["wheel_speed"][:n],
        internals={k: v[:n] for k, v in log.items() if k not in core and not k.startswith(DIAG)},
        diagnostics={k[len(DIAG):]: v[:n] for k, v in log.items() if k.startswith(DIAG)},
        slip=log["slip"][:n] if "slip" in log else None, complete=complete, message=message, method=method,
        plant=sc.plant, wall_time_s=wall, scenario=sc)
