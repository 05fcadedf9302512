"""The closed loop of Fig. 2 for a batch of runs, one control period at a time (:class:`ClosedLoop`).

    plant.measure() -> sensor -> observer.update() -> controller.compute() -> voltage map (23) -> plant.step(U)

and on a speed drive (``[drive] kind = "speed"``) the controller's twist goes to the setpoint map (eq. 4) and the
plant-side motor drivers instead (:class:`SpeedDrive`), which tick inside the plant's step.

:meth:`ClosedLoop.step` is that line; events, the supply limit, divergence, logging and Ctrl-C are its named
helpers. Time runs in chunks of :data:`CHUNK_STEPS` control steps: the reference is sampled per chunk, and the
metrics, the kept runs' series, the monitors and the progress hook are updated per chunk (:class:`SeriesLog`).

When every block is a built-in with a kernel (the built-in controllers and observers, the ideal plant with
built-in disturbances, the twin on one thread), each chunk's steps run instead in one compiled call of the same
kernels in the same order (:mod:`mecanum_twin.sim.chunk`, driven by :class:`_CompiledChunks`): the same bits.
The per-chunk work is the same on both paths: the reference sampled once per path, the metrics' one compiled
update (:mod:`mecanum_twin.sim.metrics_kernel`), the kept runs' series. ``ClosedLoop(..., compiled=False)`` or
``MECANUM_TWIN_COMPILED=0`` in the environment keeps every batch on the Python loop (a block of the user's own
always runs there).
"""
from __future__ import annotations

import math
import time as _time
from contextlib import nullcontext
from operator import attrgetter

import numpy as np

from mecanum_twin import compiled as kernels
from mecanum_twin.sim import chunk as _chunk
from mecanum_twin.sim.entries import entry
from mecanum_twin.model.vmap import supply_limit
from mecanum_twin.model.kinematics import SetpointMap, VoltageMap, wheel_speeds
from mecanum_twin.blocks.drivers import Driver
from mecanum_twin.plants.driven import driven_step
from mecanum_twin.sim.metrics import RunningMetrics
from mecanum_twin.model.references import RefSample
from mecanum_twin.sim.results import BatchResult, Result
from mecanum_twin.blocks.sensing import PoseSensor
from mecanum_twin.sim.series import ARRAYS, GROUPS, loop_series, of_source

BLOWUP_LIMIT = _chunk.BLOWUP_LIMIT   # |pose| [m, rad] beyond which a run is declared diverged (NaN fails it too)
CHUNK_STEPS = 100    # control steps per chunk: metrics, kept series, monitors and progress update per chunk
COMPILED_ENV = kernels.COMPILED_ENV   # "0": every batch on the Python loop (ClosedLoop's compiled=False)


class ClosedLoop:
    """B runs of Fig. 2 sharing timing and block kinds: ``ClosedLoop(...).run(progress, method)``."""

    def __init__(self, scs, plant, observer, controller, keep, monitors, compiled: bool = True):  # noqa: PLR0913
        """``compiled``: run the chunks compiled where every block has a kernel (False: the Python loop)."""
        self.scs, self.plant, self.observer, self.controller = scs, plant, observer, controller
        self.compiled = compiled and kernels.enabled()
        B, base = len(scs), scs[0]
        self.T = base.control_period
        self.N = int(round(base.duration / self.T))
        self.vmap = VoltageMap([s.params for s in scs])     # the controller's side of eq. (23): nominal parameters
        self.supply = SupplyLimit([s.U_max for s in scs])
        self.sensor = PoseSensor([s.sensing for s in scs], [s.seed for s in scs])
        self.refs = _References([s.reference for s in scs])
        self.drive_kind = getattr(base, "drive", "voltage")
        if getattr(controller, "DRIVE", "voltage") != self.drive_kind:
            raise ValueError(f"controller {getattr(controller, 'name', type(controller).__name__)!r} commands a "
                             f"{getattr(controller, 'DRIVE', 'voltage')} drive, the scenario's drive is "
                             f"{self.drive_kind!r} ([drive] kind)")
        self.drive = SpeedDrive(scs, plant) if self.drive_kind == "speed" else None   # None: the voltage map
        self.events = events_by_step(scs, self.T)
        self.metrics = RunningMetrics(B, self.N, self.T)
        self.t_grid = np.arange(self.N + 1) * self.T
        self.log = SeriesLog(B, self.t_grid, keep, plant, monitors, self.drive_kind)
        self.alive = np.ones(B, bool)
        self.all_alive = True
        self.k_last = np.full(B, self.N)     # each run's last row
        self.stop = [("complete", "complete")] * B   # (status, message) per run
        self.k0 = self.k = 0                 # the chunk's first step, the step being computed
        self.compile_s = 0.0                 # of compute()'s time, compiling or loading kernels (not the run's)
        self.done, self.flushed = -1, 0      # the last step whose row is whole; rows before `flushed` are flushed
        # the step's values, (B, ...) each (what the logged series read, mecanum_twin.sim.series): true pose q,
        # measurement y, estimate est, plant info, controller force tau, voltages U, the force applied; and
        # the chunk's reference sample
        self.q = self.y = self.est = self.info = self.tau = self.U = self.tau_applied = self.ref = None
        self.twist = self.w_cmd = None       # a speed drive's twist command and wheel-speed setpoints

    # ------------------------------------------------------------------ Fig. 2, one control period
    def step(self, k: int, j: int) -> bool:
        """Control period ``k`` (row ``j`` of the chunk); False when the batch stops after it."""
        self.apply_events(k)
        self.info = self.plant.info()                                  # true velocities, wheel diagnostics
        if k > 0:
            self.y = self.sensor.measure(self.q, k)                    # pose measurement (noise, delay, ...)
            self.est = self.observer.update(self.y, self.tau_applied, self.T, q_v_true=self.info.q_v)  # observer
        self.tau = self.controller.compute(self.y, self.est, _Row(self.ref, j), self.T)            # controller
        if self.drive is None:
            U = self.vmap.voltage(self.y[:, 2], self.tau)              # voltage map (23)
            self.U, self.tau_applied = self.supply.apply(self.vmap, self.y, self.tau, U)   # [supply] U_max
        else:
            self.drive.command(self, k)                                # setpoint map (4), the drivers' tick
        self.log.step(j, self)                                         # row j of every logged series
        if self.diverged(k) and not self.alive.any():
            return False
        if k == self.N:
            return False
        active = None if self.all_alive else self.alive
        if self.drive is None:
            self.plant.step(self.U, self.t_grid[k], self.T, active=active)                          # plant
        else:
            driven_step(self.plant, self.drive.driver, self.w_cmd, self.U, self.t_grid[k], self.T, active)  # plant,
            # its motor drivers ticking inside the step
        self.measure()                                                 # plant.measure() for step k + 1
        return True

    def start(self) -> None:
        scs = self.scs
        self.plant.reset(np.array([s.q0 for s in scs], float), np.array([s.q_v0 for s in scs], float))
        self.controller.reset()
        if self.drive is not None:
            self.drive.driver.reset(self.plant)
        self.q = self.plant.measure()
        self.y = self.sensor.measure(self.q, 0)
        self.est = self.observer.reset(self.y, np.zeros_like(self.y))
        self.tau_applied = np.zeros((len(scs), 3))

    def measure(self) -> None:
        """The plant's pose; stopped runs read 0, so the divergence check is about the live runs."""
        self.q = self.plant.measure()
        if not self.all_alive:
            self.q = np.where(self.alive[:, None], self.q, 0.0)

    def apply_events(self, k: int) -> None:
        ev = self.events.get(k)
        if ev is not None:
            self.plant.set_payload(*ev)

    def diverged(self, k: int) -> bool:
        """Stop the runs whose pose left :data:`BLOWUP_LIMIT` or whose voltages are not finite."""
        q, U = self.q, self.U
        # one reduction catches NaN/inf (comparison is False) and blow-up, for the runs still going
        if np.abs(q).max() < BLOWUP_LIMIT and math.isfinite(U.sum()):
            return False
        bad = self.alive & ~((np.abs(q).max(1) < BLOWUP_LIMIT) & np.isfinite(U.sum(1)))
        for i in np.nonzero(bad)[0]:
            self.k_last[i] = k
            self.stop[i] = ("diverged", self.diverged_message(k))
        self.alive &= ~bad
        self.all_alive = bool(self.alive.all())
        self.q = np.where(self.alive[:, None], q, 0.0)     # keep the check about the live runs
        return True

    def diverged_message(self, k: int) -> str:
        return f"diverged at t = {self.t_grid[k]:.3f} s (state non-finite or beyond {BLOWUP_LIMIT:g}); stopped"

    # ------------------------------------------------------------------ time in chunks
    def run(self, progress, method: str) -> BatchResult:
        self.start()
        wall0 = _time.perf_counter()
        self.compute(progress)
        return self.results(_time.perf_counter() - wall0, method)

    def compute(self, progress, cancel=None) -> None:
        """Every chunk after :meth:`start`; ``cancel`` (a ``threading.Event``, :mod:`mecanum_twin.sim.threads`):
        once set, stop after the chunk as Ctrl-C does. :attr:`compile_s`: the part of it the process spent
        compiling kernels or loading them from numba's cache (:func:`mecanum_twin.compiled.compile_seconds`)."""
        c0 = kernels.compile_seconds()
        with np.errstate(all="ignore"):          # a diverging run overflows; it is detected and stopped
            try:
                self.run_chunks(progress, cancel)
            except KeyboardInterrupt:            # Ctrl-C: keep what was computed, marked incomplete
                self.interrupted()
            finally:
                self.compile_s = kernels.compile_seconds() - c0

    @property
    def runs_compiled(self) -> bool:
        """Whether the chunks run compiled (:class:`_CompiledChunks`), not on the Python loop."""
        return self.compiled and _CompiledChunks.entry(self) is not None

    def run_chunks(self, progress, cancel=None) -> None:
        k0, N = 0, self.N
        fast = _CompiledChunks.of(self) if self.compiled else None
        names = "-".join(getattr(b, "name", type(b).__name__) for b in (self.controller, self.observer))
        names += f" on the {self.scs[0].plant} plant"
        what = f"the chunk loop for {names}" if fast is not None else f"the kernels of {names}"
        while k0 <= N:
            # the first chunk's first calls compile what the process has not: said on stderr, before the progress
            with kernels.compile_notice(what, kernels.COMPILE_S if fast else None) if k0 == 0 else nullcontext():
                k1 = min(N + 1, k0 + CHUNK_STEPS)
                self.ref = self.refs.sample(self.t_grid[k0:k1])
                self.log.reference(self.ref)
                if fast is not None:
                    fast.chunk(k0, k1)
                else:
                    for k in range(k0, k1):
                        self.k = k
                        going = self.step(k, k - k0)
                        self.done = k
                        if not going:
                            break
                self.flush(k0, self.k + 1)
            if progress is not None:
                progress(min(self.k + 1, N), N)
            if not self.alive.any() or self.k == N:
                break
            if cancel is not None and cancel.is_set():
                self.interrupted()
                break
            self.k0 = k0 = self.k + 1

    def flush(self, k0: int, k1: int) -> None:
        """Rows ``k0 .. k1-1``, ``k0`` the chunk's first step."""
        self.log.flush(self.metrics, k0, k1, self.k_last)
        self.flushed = k1

    def interrupted(self) -> None:
        """Mark the live runs interrupted after their last whole row and flush the rows not flushed yet (an
        interrupt after the chunk's flush, in the progress hook, flushes nothing again)."""
        done = self.done        # a step being computed may be half-written: the step before it
        msg = f"interrupted at t = {max(done, 0) * self.T:.3f} s"
        # the live runs, and a run that stopped in the step cut short (its row not whole; or, compiled, in the
        # call whose return the interrupt pre-empted)
        for i in np.nonzero(self.alive | (self.k_last > done))[0]:
            self.k_last[i] = max(done, -1)
            self.stop[i] = ("interrupted", msg)
        if done >= self.flushed:
            self.flush(self.flushed, done + 1)

    def results(self, wall: float, method: str) -> BatchResult:
        """The runs' results; ``wall``: the time of :meth:`compute` (a batch on threads: of all its parts), of
        which :attr:`compile_s` is left out of every figure of speed (``wall_time_s``, ``realtime_factor``)."""
        wall = max(wall - self.compile_s, 0.0)
        out = BatchResult()
        out.wall_time_s, out.compile_s = wall, self.compile_s
        for i, sc in enumerate(self.scs):
            status, message = self.stop[i]
            n = self.k_last[i] + 1
            kw = dict(status=status, message=message, method=method, plant=sc.plant, wall_time_s=wall,
                      compile_s=self.compile_s, scenario=sc)
            res = Result(series=self.log.series(i, n), **kw) if i in self.log.logs else Result.empty(**kw)
            res.metrics = (self.metrics.result(i, int(self.k_last[i]), res.complete, wall, method, sc.plant)
                           if n > 0 else {})
            out.append(res)
        return out


class SpeedDrive:
    """A speed drive's two blocks: the setpoint map of eq. (4) on the controller's side (nominal ``r``,
    ``l_1 + l_2``) and the motor drivers on the plant's (the plants' parameters, the scenario's supply limit,
    :class:`~mecanum_twin.blocks.drivers.Driver`)."""

    def __init__(self, scs, plant):
        self.setpoints = SetpointMap([s.params for s in scs])
        self.driver = Driver(plant.params, [s.U_max for s in scs])

    def command(self, loop: ClosedLoop, k: int) -> None:
        """The controller's output ``loop.tau`` is a body twist: ``loop.twist``; its setpoints ``loop.w_cmd``; the
        drivers' tick at ``t_k`` gives ``loop.U``, and ``loop.tau``, ``loop.tau_applied`` become the force those
        voltages apply (eq. 23 inverted, at the measured heading), what the observer is told."""
        loop.twist = loop.tau
        loop.w_cmd = self.setpoints.wheels(loop.twist)
        loop.U = self.driver.tick(loop.plant, loop.t_grid[k], loop.w_cmd)
        loop.tau = loop.tau_applied = loop.vmap.tau(loop.y[:, 2], loop.U)


class SupplyLimit:
    """``[supply] U_max``: each voltage clipped to ``[-U_max, U_max]``; the observer is told the force the
    clipped voltages apply (eq. (23) inverted), the unlimited runs' ``tau`` as asked."""

    def __init__(self, U_max):
        U_max = np.array([np.inf if u is None else u for u in U_max])
        self.limited = np.isfinite(U_max)
        self.U_max = U_max
        self.any = bool(self.limited.any())

    def apply(self, vmap: VoltageMap, y, tau, U):
        """``(U applied, tau applied)`` (the kernel :func:`~mecanum_twin.model.vmap.supply_limit`)."""
        if not self.any:
            return U, tau
        U_out, tau_out = np.empty_like(U), np.empty_like(tau)
        supply_limit(vmap.Eg_cols, self.limited, self.U_max, np.ascontiguousarray(y[:, 2]), tau, U, U_out,
                     tau_out)
        return U_out, tau_out


class SeriesLog:
    """The logged series of :data:`mecanum_twin.sim.series.SERIES`: per-chunk buffers for the batch, full-length
    arrays for the kept runs, and the metrics fed per chunk.

    Chunk buffers are (K, B, width): one contiguous row write per step, read in that layout by the metrics'
    kernel. ``loop`` series are buffered for every run (the metrics read them); ``reference`` series per group
    of runs on the same path, (K, G, width), run i's column ``ref_index[i]``; ``plant`` series and the groups for
    the kept runs only, as (K, kept, width), created when a value is first seen. With no run kept, only the
    ``loop`` series the metrics read are written (:attr:`written`): the others would never be read."""

    METRICS_READ = ("q", "q_v", "q_v_hat", "U", "tau")    # the loop series :meth:`feed_metrics` passes on

    def __init__(self, B: int, t_grid, keep, plant, monitors, drive: str = "voltage"):  # noqa: PLR0913
        """``drive``: the runs' drive (``voltage``, ``speed``), whose ``loop`` series are logged
        (:func:`~mecanum_twin.sim.series.loop_series`)."""
        self.plant, self.monitors = plant, monitors
        self.kept = np.array(keep, int)
        self.slots = None if len(self.kept) == B else self.kept    # None: every run is kept
        self.loop_arrays = loop_series(drive)
        self.written = {s.name for s in self.loop_arrays if len(self.kept) or s.name in self.METRICS_READ}
        self.loop_series = [(s.name, attrgetter(s.read)) for s in self.loop_arrays if s.name in self.written]
        self.plant_series = [(s.name, attrgetter(s.read)) for s in of_source("plant")]
        self.groups = [(g.name, g.prefix, attrgetter(g.read)) for g in GROUPS]
        self.buf = {s.name: np.zeros((CHUNK_STEPS, B, s.width)) for s in self.loop_arrays}
        self.ref_names = {s.name for s in of_source("reference")}   # buffers of the reference's groups, (K, G, w)
        self.ref_index = np.arange(B, dtype=np.int64)                  # run b's column of those
        self.sparse: dict[str, np.ndarray] = {}      # kept runs only: plant series, group members (by log key)
        self.members = {g.name: [] for g in GROUPS}   # each group's members seen, by log key, in order
        n = len(t_grid)
        self.logs = {i: {"t": t_grid, **{s.name: np.full((n, s.width), np.nan) for s in ARRAYS
                                         if s.source != "time" and (not s.optional or s in self.loop_arrays)}}
                     for i in keep}

    def reference(self, ref: "_Sample") -> None:
        """The chunk's reference sample, per group of runs."""
        for s in of_source("reference"):
            self.buf[s.name] = getattr(ref.grouped, s.read)
        self.ref_index = ref.index

    def step(self, j: int, loop) -> None:
        """Row ``j`` of the chunk from the loop's values of this step."""
        for name, read in self.loop_series:
            self.buf[name][j] = read(loop)
        if not self.kept.size:
            return
        for name, read in self.plant_series:
            val = read(loop)
            if val is not None:
                self._sparse(name, val, j)
        for group, prefix, read in self.groups:
            for name, val in (read(loop) or {}).items():
                key = prefix + name
                if key not in self.sparse:
                    self.members[group].append((key, name))
                self._sparse(key, val, j)

    def filled(self, group: str, names, arrays) -> None:
        """Chunk buffers of group members that a compiled loop fills itself: ``arrays[i]`` (K, kept, width) for
        member ``names[i]`` (the layout :meth:`step` gives them)."""
        if not self.kept.size:
            return
        prefix = next(g.prefix for g in GROUPS if g.name == group)
        for name, arr in zip(names, arrays):
            self.members[group].append((prefix + name, name))
            self.sparse[prefix + name] = arr

    def plant_buffers(self, spec) -> tuple:
        """Chunk buffers (K, kept, width) that a compiled loop fills with the plant's series, ``spec`` its
        ``(series or group, member or None, width)`` (the twin's ``KERNEL_SERIES``), registered as :meth:`step`
        would register them."""
        arrays = tuple(np.full((CHUNK_STEPS, len(self.kept), w), np.nan) for _, _, w in spec)
        for (name, member, _), arr in zip(spec, arrays):
            if member is None:
                if self.kept.size:
                    self.sparse[name] = arr
            else:
                self.filled(name, [member], [arr])
        return arrays

    def _sparse(self, key: str, val, j: int) -> None:
        arr = self.sparse.get(key)
        if arr is None:
            rows = len(val) if self.slots is None else len(self.slots)
            arr = self.sparse[key] = np.full((CHUNK_STEPS, rows, np.shape(val)[-1]), np.nan)
        arr[j] = val if self.slots is None else val[self.slots]

    def flush(self, metrics: RunningMetrics, k0: int, k1: int, k_last) -> None:
        """Rows ``k0 .. k1-1`` of the chunk buffers into the metrics, the kept runs' series, the monitors."""
        n = k1 - k0
        if n <= 0:
            return
        self.feed_metrics(metrics, k0, n, k_last)
        for slot, i in enumerate(self.kept):
            m = int(np.clip(k_last[i] + 1 - k0, 0, n))
            if m > 0:
                self.write_kept(self.logs[i], slot, i, k0, m)
        if self.monitors and self.kept.size:
            i = self.kept[0]
            for mon in self.monitors:
                mon.on_chunk(self.logs[i], k0, k0 + max(0, min(n, int(k_last[i]) + 1 - k0)))

    def feed_metrics(self, metrics: RunningMetrics, k0: int, n: int, k_last) -> None:
        """The chunk's first ``n`` rows into the metrics, read in the buffers' own (K, B, width) layout."""
        buf = self.buf
        metrics.update(k0, n, buf["q_ref"], self.ref_index, *(buf[name] for name in self.METRICS_READ), k_last)

    def write_kept(self, log: dict, slot: int, i: int, k0: int, m: int) -> None:
        """Run ``i``'s (kept slot ``slot``) rows ``k0 .. k0+m-1``."""
        for name, arr in self.buf.items():
            log[name][k0:k0 + m] = arr[:m, self.ref_index[i] if name in self.ref_names else i]
        for key, arr in self.sparse.items():
            if key not in log:
                log[key] = np.full((len(log["t"]), arr.shape[2]), np.nan)
            log[key][k0:k0 + m] = arr[:m, slot]
        if "wheel_speed" not in self.sparse:   # no-slip plant: omega = E R^-1 qdot (4), derived per chunk
            log["wheel_speed"][k0:k0 + m] = wheel_speeds(self.plant.params[i], log["q"][k0:k0 + m, 2],
                                                         log["q_v"][k0:k0 + m])

    def series(self, i: int, n: int) -> dict:
        """Run ``i``'s first ``n`` rows: the ``series`` of its :class:`Result`."""
        log = self.logs[i]
        out = {s.name: log[s.name][:n] for s in ARRAYS if s.name in log}
        for g in GROUPS:       # (a member not in the log: nothing of it flushed, an interrupt in the first chunk)
            out[g.name] = {name: log[key][:n] if key in log else np.empty((0, self.sparse[key].shape[-1]))
                           for key, name in self.members[g.name]}
        return out


class _CompiledChunks:
    """A chunk's steps in compiled calls (:mod:`mecanum_twin.sim.chunk`): one call per chunk, or per part of
    it between payload events (applied in Python before their step). The loop's values of a step live in
    arrays carried from call to call (:class:`~mecanum_twin.sim.chunk.Step`); the calls write the
    :class:`SeriesLog` chunk buffers (and the kept runs' controller internals) and the per-run stop state. Ctrl-C
    arrives between calls (``python -m benchmarks speed loop`` gives the share in the compiled calls), and the
    rows of the calls done are kept."""

    @staticmethod
    def entry(loop: ClosedLoop):
        """The compiled entry point for ``loop``'s blocks, or None where some block has no kernel the chunk loop
        knows (a user's own block, a subclass overriding a kernel's method, a user's own disturbance on the ideal
        plant, the twin on several threads or with its viewer) or a loop series reads what it does not carry."""
        if not (getattr(loop.plant, "compiled", False) and all(_chunk.carries(s.read) for s in loop.log.loop_arrays)):
            return None
        return entry(loop.controller, loop.observer, loop.plant)

    @staticmethod
    def of(loop: ClosedLoop) -> "_CompiledChunks | None":
        """The compiled driver of ``loop``, or None (:meth:`entry`)."""
        fn = _CompiledChunks.entry(loop)
        return None if fn is None else _CompiledChunks(loop, fn)

    def __init__(self, loop: ClosedLoop, fn):
        self.lp, self.fn = loop, fn
        B, ctrl = len(loop.scs), loop.controller
        names = ctrl.INTERNALS
        own = lambda x: np.array(x, float)      # noqa: E731  (a C-contiguous copy the calls write into)
        step = _chunk.Step(
            q=own(loop.q), info=_chunk.StepInfo(q_v=np.zeros((B, 3))), y=own(loop.y),
            est=_chunk.StepEstimate(q=own(loop.est.q), q_v=own(loop.est.q_v)), tau_applied=own(loop.tau_applied),
            tau=np.zeros((B, 3)), U=np.zeros((B, 4)), theta=np.zeros(B), U_asked=np.zeros((B, 4)),
            internals=np.zeros((len(names), B, 3)), twist=np.zeros((B, 3)), w_cmd=np.zeros((B, 4)))
        loop.k_last = loop.k_last.astype(np.int64)
        drive = loop.drive
        self.driver = (drive.driver.args if drive is not None else _chunk.no_driver(B))
        speed = _chunk.Speed(on=drive is not None, ticks=drive.driver.ticks(loop.T) if drive is not None else 1,
                             h=float(drive.driver.period if drive is not None else loop.T),
                             E_cols=drive.setpoints.E_cols if drive is not None else np.zeros((3, 4, 1)),
                             U_tick=np.zeros((B, 4)))
        self.dt_plant = speed.h       # the plant's step per call: the drivers' period on a speed drive
        self.loop = _chunk.Loop(EpT_cols=loop.vmap.EpT_cols, Eg_cols=loop.vmap.Eg_cols, limited=loop.supply.limited,
                                U_max=loop.supply.U_max, T=float(loop.T), t_grid=loop.t_grid, alive=loop.alive,
                                k_last=loop.k_last, step=step, speed=speed)
        log = loop.log
        internals = np.full((len(names), CHUNK_STEPS, len(log.kept), 3), np.nan)
        log.filled("internals", names, list(internals))
        series = log.loop_arrays
        self.bufs = _chunk.Bufs(logged=tuple(attrgetter(s.read)(step) for s in series),   # by the series' paths
                                rows=tuple(log.buf[s.name] for s in series),
                                write=np.array([s.name in log.written for s in series], bool),  # others: never read
                                internals=internals, slots=np.ascontiguousarray(log.kept, np.int64))
        self.event_steps = sorted(loop.events)
        # the series a plant logs itself in the compiled loop (the twin's): their chunk buffers, kept runs only
        self.plant_logged = log.plant_buffers(loop.plant.KERNEL_SERIES)
        self.loaded = False                   # fn compiled (or loaded from the cache) for its arguments

    def chunk(self, k0: int, k1: int) -> None:
        """Steps ``k0 .. k1-1`` (one chunk); ``loop.k``/``loop.done``: the last step computed."""
        lp, T, plant = self.lp, self.lp.T, self.lp.plant
        ref = lp.ref.kernel_args()
        ka = k0
        while ka < k1:
            lp.apply_events(ka)
            kb = plant.kernel_span(lp.t_grid, ka, next((e for e in self.event_steps if ka < e < k1), k1), T)
            lp.sensor.ready(kb - ka)
            was = lp.alive.copy()
            blocks = _chunk.Blocks(controller=lp.controller.kernel_args(T), observer=lp.observer.kernel_args(T),
                                   plant=plant.kernel_args(self.dt_plant, self.plant_logged),
                                   sensor=lp.sensor.kernel_args(), driver=self.driver)
            try:
                args = (blocks, self.loop, ref, self.bufs, ka, kb, k0, lp.N)
                if not self.loaded:           # on the compile clock, apart from the steps' time
                    kernels.load(self.fn, args)
                    self.loaded = True
                k = self.fn(*args)
            finally:
                plant.kernel_done()
            lp.k = lp.done = k
            if not lp.alive.all():
                for i in np.nonzero(was & ~lp.alive)[0]:
                    lp.stop[i] = ("diverged", lp.diverged_message(int(lp.k_last[i])))
                lp.all_alive = False
            if k < kb - 1 or k == lp.N:
                return
            ka = kb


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
    """Each run's reference sampled per chunk: one evaluation per group of runs on the same path
    (:meth:`sample`: a :class:`_Sample`)."""

    def __init__(self, refs):
        self.groups, index = _grouped(refs, lambda r: getattr(r, "key", None) or id(r))
        self.index = index.astype(np.int64)

    def sample(self, t: np.ndarray) -> "_Sample":
        s = [g(t) for g in self.groups]

        def columns(f):     # (K, G, 3); one path (a run alone, a batch on one path): a view, no copy
            return (np.ascontiguousarray(getattr(s[0], f)[:, None]) if len(s) == 1 else
                    np.stack([getattr(x, f) for x in s], 1))
        return _Sample(RefSample(columns("q"), columns("q_v"), columns("q_a")), self.index)


class _Sample:
    """A chunk's reference sample: ``grouped`` (a :class:`RefSample` of (K, G, 3) arrays, one column per group of
    runs on the same path) and ``index`` (B,) int64, run b's column. ``q``, ``q_v``, ``q_a`` are per run,
    (K, B, 3) C-contiguous (row j a contiguous (B, 3): numpy runs a strided operand several times slower), made
    on first use: the Python loop's controller reads them; the compiled loop and the metrics read the groups."""

    def __init__(self, grouped: RefSample, index: np.ndarray):
        self.grouped, self.index = grouped, index
        self._runs: dict[str, np.ndarray] = {}

    def _per_run(self, f: str) -> np.ndarray:
        x = self._runs.get(f)
        if x is None:
            g = getattr(self.grouped, f)
            # np.take gives a C-contiguous (K, B, 3); x[:, index] would give a transposed layout
            x = self._runs[f] = g if g.shape[1] == len(self.index) else np.take(g, self.index, axis=1)
        return x

    q = property(lambda self: self._per_run("q"))
    q_v = property(lambda self: self._per_run("q_v"))
    q_a = property(lambda self: self._per_run("q_a"))

    def kernel_args(self) -> tuple:
        """The compiled chunk loop's ``ref`` argument (:class:`mecanum_twin.sim.chunk.Ref`)."""
        g, c = self.grouped, np.ascontiguousarray
        return _chunk.Ref(q=c(g.q), q_v=c(g.q_v), q_a=c(g.q_a), index=self.index)


class _Row:
    """Row j of a chunk's reference, per run, with the :class:`RefSample` attribute names."""

    __slots__ = ("q", "q_v", "q_a")

    def __init__(self, ref: "_Sample", j: int):
        self.q, self.q_v, self.q_a = ref.q[j], ref.q_v[j], ref.q_a[j]


def events_by_step(scs, T: float) -> dict[int, tuple[np.ndarray, np.ndarray]]:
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
