"""The compiled chunk loop (issue 19): the steps of one chunk of the closed loop in one compiled call, when
every block of the batch is a built-in with a kernel. :class:`mecanum_twin.sim.loop.ClosedLoop` drives it; its
``step`` (the Python loop) is the reference and runs whenever some block has no kernel.

Per control step ``k`` (row ``j = k - k0`` of the chunk), in :meth:`ClosedLoop.step`'s order and with its
kernels: the plant's true velocity; for ``k > 0`` the pose sensor and the observer; the controller; the
voltage map (23); the supply limit; row ``j`` of the chunk buffers; divergence per run (the alive mask); then,
unless the batch stops, the plant step and its pose (stopped runs read 0), through the plant's four kernels
(``info``, ``step``, ``measure``, and ``log`` for its kept runs' own series: the ideal plant's in
:mod:`~mecanum_twin.plants.ideal_kernels`, the twin's in :mod:`~mecanum_twin.plants.mujoco.kernels`, whose entries are in
:mod:`~mecanum_twin.sim.twin_chunk`). Payload events stay Python: a call ends before an event step. The same functions in the same order give the same bits as the Python loop.

Cache: numba never caches a compiled function that takes a kernel as an argument or closes over one, so each
(controller, observer) pair has a module-level entry point (:data:`ENTRIES`) naming its kernels as other modules' attributes and
which passes them to the shared body; each compiles on its first call (tens of seconds on a loaded 2-core
machine, the body and every kernel it calls compiled into it) and is then read from the on-disk cache of
:mod:`mecanum_twin.compiled` (a directory per state of the package's sources), about 0.2 s per process.

Arguments (every array C-contiguous float64 unless said; B runs, K = the chunk's rows):

* ``loop = (EpT_cols, Eg_cols, limited (B,) bool, U_max (B,), T, t_grid (N+1,), alive (B,) bool, k_last (B,)
  int64, q, q_v, y, q_hat, q_v_hat, tau_applied, tau, U (B, 4), theta (B,), U_asked (B, 4), internals (n, B,
  3))``: the voltage map's and supply limit's matrices, the timing, the per-run stop state (updated in place:
  a run that diverges at step ``k`` gets ``alive`` False and ``k_last = k``) and the step's values, carried
  from one call to the next (``q`` the pose for the first step, ``y``, the estimate and ``tau_applied`` from
  the step before);
* ``ref = (q, q_v, q_a, index)``: the chunk's reference sample per group of runs on the same path, each
  (K, G, 3), and run b's group ``index[b]`` (B,) int64 (one evaluation per path; row ``j`` is expanded to the
  runs for the controller, unless G = B and the groups are the runs);
* ``bufs = (logged, rows, write, internals, slots)``: ``rows[i]`` (K, B, width) the
  :class:`~mecanum_twin.sim.loop.SeriesLog` chunk buffer of a ``loop`` series, which gets row ``j`` from
  ``logged[i]``, one of the step's arrays above, where ``write[i]`` (bool: a series nobody reads is not copied)
  (equal-typed tuples, so any number of declared series); ``internals`` (n, K, kept, 3) the controller's
  internals of the kept runs ``slots`` (int64);
* ``ka, kb, k0, N``: the steps ``ka .. kb-1`` of the chunk starting at ``k0``, of a run of ``N`` steps.

Returns the last step computed: ``kb - 1``, or the step after which the batch stops (step ``N``, or every
run stopped).
"""
from __future__ import annotations

import math

import numpy as np

from mecanum_twin.blocks import controller_kernels as _kc
from mecanum_twin.compiled import jit
from mecanum_twin.blocks import observer_kernels as _ko
from mecanum_twin.plants import ideal_kernels as _ki
from mecanum_twin.plants.ideal_kernels import ideal_step
from mecanum_twin.blocks.sensing_kernels import pose_measure
from mecanum_twin.model.vmap import supply_limit, voltage

BLOWUP_LIMIT = 1e3   # |pose| beyond which a run has diverged: mecanum_twin.sim.loop.BLOWUP_LIMIT is this one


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


@jit
def chunk_body(ctrl, obs, plant_info, plant_step, plant_measure, plant_log, cargs, oargs, pargs, sargs, loop, ref,
               bufs, ka, kb, k0, N):
    """Steps ``ka .. kb-1`` (the module docstring: the arguments); ``plant_*`` the plant's kernels (the ideal
    plant's, :mod:`mecanum_twin.plants.ideal_kernels`, or the twin's, :mod:`mecanum_twin.plants.mujoco.kernels`)."""
    EpT, Eg, limited, U_max, T, t_grid, alive, k_last, q, q_v, y, qh, qvh, tau_app, tau, U, theta, U_asked, \
        internals = loop
    ref_q, ref_qv, ref_qa, ref_index = ref
    logged, rows, write, bint, slots = bufs
    B = q.shape[0]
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
            obs(oargs, y, tau_app, q_v, T, qh, qvh)
        ctrl(cargs, y, qvh, rq, rqv, rqa, T, tau, internals)
        for b in range(B):
            theta[b] = y[b, 2]
        voltage(EpT, theta, tau, U_asked)                                   # (23)
        supply_limit(Eg, limited, U_max, theta, tau, U_asked, U, tau_app)   # [supply] U_max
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
        plant_measure(pargs, q, alive)    # plant.measure() for step k + 1; stopped runs read 0
    return kb - 1


# ------------------------------------------------------------------ one entry point per (controller, observer)
# (the kernels as other modules' attributes, so that numba caches each entry: kernels passed from this module's
# own globals were lowered as object addresses, which numba does not cache; the body is compiled into each entry)
@jit
def _pid_hgo(cargs, oargs, pargs, sargs, loop, ref, bufs, ka, kb, k0, N):
    return chunk_body(_kc.pid_step, _ko.hgo_step, _ki.ideal_info, _ki.ideal_step, _ki.ideal_measure, _ki.ideal_log,
                      cargs, oargs, pargs, sargs, loop, ref, bufs, ka, kb, k0, N)


@jit
def _pid_hosmo(cargs, oargs, pargs, sargs, loop, ref, bufs, ka, kb, k0, N):
    return chunk_body(_kc.pid_step, _ko.hosmo_step, _ki.ideal_info, _ki.ideal_step, _ki.ideal_measure, _ki.ideal_log,
                      cargs, oargs, pargs, sargs, loop, ref, bufs, ka, kb, k0, N)


@jit
def _pid_exact(cargs, oargs, pargs, sargs, loop, ref, bufs, ka, kb, k0, N):
    return chunk_body(_kc.pid_step, _ko.exact_step, _ki.ideal_info, _ki.ideal_step, _ki.ideal_measure, _ki.ideal_log,
                      cargs, oargs, pargs, sargs, loop, ref, bufs, ka, kb, k0, N)


@jit
def _stsm_hgo(cargs, oargs, pargs, sargs, loop, ref, bufs, ka, kb, k0, N):
    return chunk_body(_kc.stsm_step, _ko.hgo_step, _ki.ideal_info, _ki.ideal_step, _ki.ideal_measure, _ki.ideal_log,
                      cargs, oargs, pargs, sargs, loop, ref, bufs, ka, kb, k0, N)


@jit
def _stsm_hosmo(cargs, oargs, pargs, sargs, loop, ref, bufs, ka, kb, k0, N):
    return chunk_body(_kc.stsm_step, _ko.hosmo_step, _ki.ideal_info, _ki.ideal_step, _ki.ideal_measure, _ki.ideal_log,
                      cargs, oargs, pargs, sargs, loop, ref, bufs, ka, kb, k0, N)


@jit
def _stsm_exact(cargs, oargs, pargs, sargs, loop, ref, bufs, ka, kb, k0, N):
    return chunk_body(_kc.stsm_step, _ko.exact_step, _ki.ideal_info, _ki.ideal_step, _ki.ideal_measure, _ki.ideal_log,
                      cargs, oargs, pargs, sargs, loop, ref, bufs, ka, kb, k0, N)


@jit
def _rstsm_hgo(cargs, oargs, pargs, sargs, loop, ref, bufs, ka, kb, k0, N):
    return chunk_body(_kc.rstsm_step, _ko.hgo_step, _ki.ideal_info, _ki.ideal_step, _ki.ideal_measure, _ki.ideal_log,
                      cargs, oargs, pargs, sargs, loop, ref, bufs, ka, kb, k0, N)


@jit
def _rstsm_hosmo(cargs, oargs, pargs, sargs, loop, ref, bufs, ka, kb, k0, N):
    return chunk_body(_kc.rstsm_step, _ko.hosmo_step, _ki.ideal_info, _ki.ideal_step, _ki.ideal_measure, _ki.ideal_log,
                      cargs, oargs, pargs, sargs, loop, ref, bufs, ka, kb, k0, N)


@jit
def _rstsm_exact(cargs, oargs, pargs, sargs, loop, ref, bufs, ka, kb, k0, N):
    return chunk_body(_kc.rstsm_step, _ko.exact_step, _ki.ideal_info, _ki.ideal_step, _ki.ideal_measure, _ki.ideal_log,
                      cargs, oargs, pargs, sargs, loop, ref, bufs, ka, kb, k0, N)


CONTROLLER_KERNELS = {_kc.pid_step: "pid", _kc.stsm_step: "stsm", _kc.rstsm_step: "rstsm"}
OBSERVER_KERNELS = {_ko.hgo_step: "hgo", _ko.hosmo_step: "hosmo", _ko.exact_step: "exact"}
ENTRIES = {("pid", "hgo"): _pid_hgo, ("pid", "hosmo"): _pid_hosmo, ("pid", "exact"): _pid_exact,
           ("stsm", "hgo"): _stsm_hgo, ("stsm", "hosmo"): _stsm_hosmo, ("stsm", "exact"): _stsm_exact,
           ("rstsm", "hgo"): _rstsm_hgo, ("rstsm", "hosmo"): _rstsm_hosmo, ("rstsm", "exact"): _rstsm_exact}
