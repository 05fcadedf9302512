"""The compiled chunk loop (issue 19): the steps of one chunk of the closed loop in one compiled call, when
every block of the batch is a built-in with a kernel. :class:`mecanum_twin.sim.loop.ClosedLoop` drives it; its
``step`` (the Python loop) is the reference and runs whenever some block has no kernel.

Per control step ``k`` (row ``j = k - k0`` of the chunk), in :meth:`ClosedLoop.step`'s order and with its
kernels: the plant's true velocity; for ``k > 0`` the pose sensor and the observer; the controller; the
voltage map (23); the supply limit (on a speed drive instead: the setpoint map (4), the plant's wheel reading and
the motor drivers' tick at ``t_k``, and eq. (23) inverted for the force the observer is told); row ``j`` of the
chunk buffers; divergence per run (the alive mask); then,
unless the batch stops, the plant step (on a speed drive one per driver tick, each later tick's voltages from the
plant's state there, as :func:`mecanum_twin.plants.driven.driven_step`) and its pose (stopped runs read 0), through the plant's four kernels
(``info``, ``step``, ``measure``, and ``log`` for its kept runs' own series: the ideal plant's in
:mod:`~mecanum_twin.plants.ideal_kernels`, the twin's in :mod:`~mecanum_twin.plants.mujoco.kernels`). Payload
events stay Python: a call ends before an event step. The same functions in the same order give the same bits as
the Python loop.

Entry points: one per plant, :func:`ideal_chunks` here and :func:`~mecanum_twin.sim.twin_chunk.twin_chunks` (in
its own module, so that the ideal plant's never imports the twin's), each naming its plant's four kernels as
another module's attributes (``_ki.ideal_step``: numba caches a function taking kernels as arguments only when
they come so). The controller and the observer are not arguments:
:func:`~mecanum_twin.blocks.kernels.controller_step` and :func:`~mecanum_twin.blocks.kernels.observer_step`
compile in the kernel registered for the type of the block's arguments
(:class:`~mecanum_twin.blocks.controller_kernels.PidArgs`, ...), so an entry compiles once per (controller,
observer) it meets (the body and every kernel it calls compiled into it) and is then read from the on-disk cache
of :mod:`mecanum_twin.compiled` (a directory per state of the package's sources).

Arguments (every array C-contiguous float64 unless said; B runs, K = the chunk's rows), named tuples:

* ``blocks`` (:class:`Blocks`): each block's ``kernel_args``, ``controller``, ``observer`` (named tuples whose
  class picks the kernel), ``plant`` (the plant's kernels' ``pargs``) and ``sensor``;
* ``loop`` (:class:`Loop`): the voltage map's and the supply limit's matrices, the timing, the per-run stop
  state (updated in place: a run that diverges at step ``k`` gets ``alive`` False and ``k_last = k``) and the
  step's values ``step`` (:class:`Step`), carried from one call to the next;
* ``ref`` (:class:`Ref`): the chunk's reference sample per group of runs on the same path, each (K, G, 3), and
  run b's group ``index[b]`` (B,) int64 (one evaluation per path; row ``j`` is expanded to the runs for the
  controller, unless G = B and the groups are the runs);
* ``bufs`` (:class:`Bufs`): the :class:`~mecanum_twin.sim.loop.SeriesLog` chunk buffers and the kept runs'
  controller internals;
* ``ka, kb, k0, N``: the steps ``ka .. kb-1`` of the chunk starting at ``k0``, of a run of ``N`` steps.

Returns the last step computed: ``kb - 1``, or the step after which the batch stops (step ``N``, or every
run stopped).
"""
from __future__ import annotations

import math
from typing import NamedTuple, get_type_hints

import numpy as np

from mecanum_twin.blocks import controller_kernels as _kc  # noqa: F401  (registers the controllers' kernels)
from mecanum_twin.blocks import observer_kernels as _ko  # noqa: F401  (registers the observers' kernels)
from mecanum_twin.blocks.kernels import controller_step, observer_step
from mecanum_twin.blocks.driver_kernels import DriverArgs, drive_tick
from mecanum_twin.blocks.sensing_kernels import pose_measure
from mecanum_twin.compiled import jit
from mecanum_twin.model.vmap import force, setpoints, supply_limit, voltage
from mecanum_twin.plants import ideal_kernels as _ki

BLOWUP_LIMIT = 1e3   # |pose| beyond which a run has diverged: mecanum_twin.sim.loop.BLOWUP_LIMIT is this one


class Blocks(NamedTuple):
    """Each block's ``kernel_args``: the controller's and the observer's name their kernels by their type; the
    speed drive's drivers' (:class:`~mecanum_twin.blocks.driver_kernels.DriverArgs`; :func:`no_driver` on a
    voltage drive)."""
    controller: tuple
    observer: tuple
    plant: tuple
    sensor: tuple
    driver: tuple


class StepInfo(NamedTuple):
    """The plant's info the loop reads: ``q_v`` (B, 3), the true velocity before the step."""
    q_v: np.ndarray


class StepEstimate(NamedTuple):
    """The observer's estimate ``q``, ``q_v`` (B, 3)."""
    q: np.ndarray
    q_v: np.ndarray


class Step(NamedTuple):
    """The step's values, carried from one call to the next, named as :class:`~mecanum_twin.sim.loop.ClosedLoop`'s
    attributes, so a logged series' ``read`` path (``est.q``, ``info.q_v``) names its array here too: ``q`` the
    pose for the first step; ``y``, ``est`` and ``tau_applied`` from the step before; ``tau`` (B, 3), ``U``
    (B, 4), and the scratch ``theta`` (B,), ``U_asked`` (B, 4) (the voltages before the supply limit) and
    ``internals`` (n, B, 3) (the controller's ``INTERNALS``); on a speed drive ``twist`` (B, 3) the controller's
    output and ``w_cmd`` (B, 4) the setpoints (``tau`` then the force of the drivers' voltages ``U``)."""
    q: np.ndarray
    info: StepInfo
    y: np.ndarray
    est: StepEstimate
    tau_applied: np.ndarray
    tau: np.ndarray
    U: np.ndarray
    theta: np.ndarray
    U_asked: np.ndarray
    internals: np.ndarray
    twist: np.ndarray
    w_cmd: np.ndarray


class Speed(NamedTuple):
    """A speed drive's side of the loop: ``on`` (False: the voltage map), the drivers' ``ticks`` per control
    period of ``h`` [s] each, the setpoint map's ``E_cols`` (3, 4, P), ``U_tick`` (B, 4) a later tick's voltages."""
    on: bool
    ticks: int
    h: float
    E_cols: np.ndarray
    U_tick: np.ndarray


def no_driver(B: int) -> DriverArgs:
    """The ``driver`` of a voltage drive's :class:`Blocks` (never read)."""
    z = np.zeros((B, 4))
    return DriverArgs(kp=z, ki=z, kff=z, counts=np.zeros(B), U_max=np.zeros(B), h=np.zeros(1), integral=z, count=z,
                      phi=z, w=z, t_last=np.zeros(1), w_meas=z, E=np.zeros((4, 3, B)))


def carries(path: str) -> bool:
    """Whether :class:`Step` holds an array at the attribute path ``path`` (a series' ``read``, ``est.q``): else a
    series reading it runs its batch on the Python loop."""
    t = Step
    for name in path.split("."):
        if name not in getattr(t, "_fields", ()):
            return False
        t = get_type_hints(t)[name]
    return t is np.ndarray


class Loop(NamedTuple):
    """The batch's side of the loop: the voltage map's ``EpT_cols`` and the supply limit's ``Eg_cols``,
    ``limited`` (B,) bool, ``U_max`` (B,); the period ``T``, ``t_grid`` (N+1,); the stop state ``alive`` (B,)
    bool and ``k_last`` (B,) int64; the step's values ``step``; the speed drive's ``speed`` (:class:`Speed`)."""
    EpT_cols: np.ndarray
    Eg_cols: np.ndarray
    limited: np.ndarray
    U_max: np.ndarray
    T: float
    t_grid: np.ndarray
    alive: np.ndarray
    k_last: np.ndarray
    step: Step
    speed: Speed


class Ref(NamedTuple):
    """A chunk's reference sample per group of runs on the same path, ``q``, ``q_v``, ``q_a`` (K, G, 3), and run
    b's group ``index[b]`` (B,) int64."""
    q: np.ndarray
    q_v: np.ndarray
    q_a: np.ndarray
    index: np.ndarray


class Bufs(NamedTuple):
    """The chunk buffers: ``rows[i]`` (K, B, width) the :class:`~mecanum_twin.sim.loop.SeriesLog` buffer of a
    ``loop`` series, which gets row ``j`` from ``logged[i]``, the array of :class:`Step` the series reads, where
    ``write[i]`` (bool: a series nobody reads is not copied) (equal-typed tuples, so any number of declared
    series); ``internals`` (n, K, kept, 3) the controller's internals of the kept runs ``slots`` (int64)."""
    logged: tuple
    rows: tuple
    write: np.ndarray
    internals: np.ndarray
    slots: np.ndarray


@jit
def stopped(q, U, b):
    """Run ``b``'s divergence test: ``|q| < BLOWUP_LIMIT`` on every axis (NaN fails it) and a finite sum of its
    voltages (numpy's ``U.sum(1)`` order for four: from 0.0, in index order)."""
    for a in range(q.shape[1]):
        if not abs(q[b, a]) < BLOWUP_LIMIT:
            return True
    s = 0.0
    for i in range(U.shape[1]):
        s += U[b, i]
    return not math.isfinite(s)


@jit
def _copy_row(src, dst, j):
    for b in range(src.shape[0]):
        for a in range(src.shape[1]):
            dst[j, b, a] = src[b, a]


@jit
def _expand(ref_q, ref_qv, ref_qa, index, j, rq, rqv, rqa):
    """Row ``j`` of the groups' reference into the runs' rows (B, 3)."""
    for b in range(rq.shape[0]):
        g = index[b]
        for a in range(3):
            rq[b, a], rqv[b, a], rqa[b, a] = ref_q[j, g, a], ref_qv[j, g, a], ref_qa[j, g, a]


@jit(inline="always")
def chunk_body(plant_info, plant_step, plant_measure, plant_log, plant_wheels, blocks, loop, ref, bufs, ka, kb,  # noqa: PLR0913
               k0, N):
    """Steps ``ka .. kb-1`` (the module docstring: the arguments); ``plant_*`` the plant's kernels (the ideal
    plant's, :mod:`mecanum_twin.plants.ideal_kernels`, or the twin's, :mod:`mecanum_twin.plants.mujoco.kernels`;
    ``plant_wheels`` the wheel reading of a speed drive's drivers)."""
    cargs, oargs, pargs, sargs, dargs = blocks.controller, blocks.observer, blocks.plant, blocks.sensor, blocks.driver
    sp = loop.speed
    speed, ticks, hd, Es, U_tick, twist, w_cmd = sp.on, sp.ticks, sp.h, sp.E_cols, sp.U_tick, loop.step.twist, \
        loop.step.w_cmd
    st, T, alive, k_last = loop.step, loop.T, loop.alive, loop.k_last
    EpT, Eg, limited, U_max, t_grid = loop.EpT_cols, loop.Eg_cols, loop.limited, loop.U_max, loop.t_grid
    ref_q, ref_qv, ref_qa, ref_index = ref.q, ref.q_v, ref.q_a, ref.index
    q, q_v, y, qh, qvh = st.q, st.info.q_v, st.y, st.est.q, st.est.q_v
    tau_app, tau, U, theta, U_asked, internals = st.tau_applied, st.tau, st.U, st.theta, st.U_asked, st.internals
    logged, rows, write, bint, slots = bufs.logged, bufs.rows, bufs.write, bufs.internals, bufs.slots
    B = q.shape[0]
    out = twist if speed else tau
    shared = ref_q.shape[1] < B           # runs share a path: row j expanded into these per step
    rq, rqv, rqa = np.empty((B, 3)), np.empty((B, 3)), np.empty((B, 3))
    for k in range(ka, kb):
        j = k - k0
        if shared:
            _expand(ref_q, ref_qv, ref_qa, ref_index, j, rq, rqv, rqa)
        else:
            rq, rqv, rqa = ref_q[j], ref_qv[j], ref_qa[j]
        plant_info(pargs, q_v)            # PlantInfo.q_v: the true velocity before the step
        if k > 0:
            pose_measure(sargs, q, k, y)
            observer_step(oargs, y, tau_app, q_v, T, qh, qvh)
        controller_step(cargs, y, qvh, rq, rqv, rqa, T, out, internals)   # tau, or a speed drive's twist
        if not speed:
            for b in range(B):
                theta[b] = y[b, 2]
            voltage(EpT, theta, tau, U_asked)                                   # (23)
            supply_limit(Eg, limited, U_max, theta, tau, U_asked, U, tau_app)   # [supply] U_max
        else:                                 # loop.SpeedDrive.command
            setpoints(Es, twist, w_cmd)                                         # (4)
            plant_wheels(pargs, dargs, t_grid[k])
            drive_tick(dargs, w_cmd, U)                                         # the drivers' tick at t_k
            for b in range(B):
                theta[b] = y[b, 2]
            force(Eg, theta, U, tau)                                            # (23) inverted
            for b in range(B):
                for a in range(3):
                    tau_app[b, a] = tau[b, a]
        for i in range(len(logged)):
            if write[i]:
                _copy_row(logged[i], rows[i], j)
        for m in range(internals.shape[0]):
            for s in range(slots.shape[0]):
                for a in range(3):
                    bint[m, j, s, a] = internals[m, slots[s], a]
        plant_log(pargs, slots, j)        # the kept runs' plant series (read before the step)
        live = False
        for b in range(B):
            if alive[b] and stopped(q, U, b):
                alive[b] = False
                k_last[b] = k
            live = live or alive[b]
        if not live or k == N:
            return k
        plant_step(pargs, U, t_grid[k], alive)
        for i in range(1, ticks if speed else 1):   # plants.driven.driven_step: the drivers' later ticks
            ti = t_grid[k] + i * hd
            plant_wheels(pargs, dargs, ti)
            drive_tick(dargs, w_cmd, U_tick)
            plant_step(pargs, U_tick, ti, alive)
        plant_measure(pargs, q, alive)    # plant.measure() for step k + 1; stopped runs read 0
    return kb - 1


@jit
def ideal_chunks(blocks, loop, ref, bufs, ka, kb, k0, N):
    """:func:`chunk_body` on the ideal plant (its kernels named as :mod:`~mecanum_twin.plants.ideal_kernels`'
    attributes, so numba caches this entry)."""
    return chunk_body(_ki.ideal_info, _ki.ideal_step, _ki.ideal_measure, _ki.ideal_log, _ki.ideal_wheels, blocks,
                      loop, ref, bufs, ka, kb, k0, N)
