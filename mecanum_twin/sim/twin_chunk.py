"""The compiled chunk loop's entry points on the MuJoCo twin, one per (controller, observer) as in
:mod:`mecanum_twin.sim.chunk`: :func:`~mecanum_twin.sim.chunk.chunk_body` with the twin's plant
kernels (:mod:`mecanum_twin.plants.mujoco.kernels`), in their own module because every kernel an entry passes is
named as another module's attribute (``_kc.``, ``_ko.``, ``_kt.``): numba 0.68 lowered kernels passed from the
entry's own module globals as object addresses, and would not cache the entry.
"""
from __future__ import annotations

from mecanum_twin.blocks import controller_kernels as _kc
from mecanum_twin.compiled import jit
from mecanum_twin.blocks import observer_kernels as _ko
from mecanum_twin.plants.mujoco import kernels as _kt
from mecanum_twin.sim.chunk import chunk_body


# ------------------------------------------------------------------ one entry point per (controller, observer)
# (as in kernels/chunk.py: the kernels as globals, so that numba caches each)
@jit
def _pid_hgo(cargs, oargs, pargs, sargs, loop, ref, bufs, ka, kb, k0, N):
    return chunk_body(_kc.pid_step, _ko.hgo_step, _kt.twin_info, _kt.twin_step, _kt.twin_measure, _kt.twin_log,
                      cargs, oargs, pargs, sargs, loop, ref, bufs, ka, kb, k0, N)


@jit
def _pid_hosmo(cargs, oargs, pargs, sargs, loop, ref, bufs, ka, kb, k0, N):
    return chunk_body(_kc.pid_step, _ko.hosmo_step, _kt.twin_info, _kt.twin_step, _kt.twin_measure, _kt.twin_log,
                      cargs, oargs, pargs, sargs, loop, ref, bufs, ka, kb, k0, N)


@jit
def _pid_exact(cargs, oargs, pargs, sargs, loop, ref, bufs, ka, kb, k0, N):
    return chunk_body(_kc.pid_step, _ko.exact_step, _kt.twin_info, _kt.twin_step, _kt.twin_measure, _kt.twin_log,
                      cargs, oargs, pargs, sargs, loop, ref, bufs, ka, kb, k0, N)


@jit
def _stsm_hgo(cargs, oargs, pargs, sargs, loop, ref, bufs, ka, kb, k0, N):
    return chunk_body(_kc.stsm_step, _ko.hgo_step, _kt.twin_info, _kt.twin_step, _kt.twin_measure, _kt.twin_log,
                      cargs, oargs, pargs, sargs, loop, ref, bufs, ka, kb, k0, N)


@jit
def _stsm_hosmo(cargs, oargs, pargs, sargs, loop, ref, bufs, ka, kb, k0, N):
    return chunk_body(_kc.stsm_step, _ko.hosmo_step, _kt.twin_info, _kt.twin_step, _kt.twin_measure, _kt.twin_log,
                      cargs, oargs, pargs, sargs, loop, ref, bufs, ka, kb, k0, N)


@jit
def _stsm_exact(cargs, oargs, pargs, sargs, loop, ref, bufs, ka, kb, k0, N):
    return chunk_body(_kc.stsm_step, _ko.exact_step, _kt.twin_info, _kt.twin_step, _kt.twin_measure, _kt.twin_log,
                      cargs, oargs, pargs, sargs, loop, ref, bufs, ka, kb, k0, N)


@jit
def _rstsm_hgo(cargs, oargs, pargs, sargs, loop, ref, bufs, ka, kb, k0, N):
    return chunk_body(_kc.rstsm_step, _ko.hgo_step, _kt.twin_info, _kt.twin_step, _kt.twin_measure, _kt.twin_log,
                      cargs, oargs, pargs, sargs, loop, ref, bufs, ka, kb, k0, N)


@jit
def _rstsm_hosmo(cargs, oargs, pargs, sargs, loop, ref, bufs, ka, kb, k0, N):
    return chunk_body(_kc.rstsm_step, _ko.hosmo_step, _kt.twin_info, _kt.twin_step, _kt.twin_measure, _kt.twin_log,
                      cargs, oargs, pargs, sargs, loop, ref, bufs, ka, kb, k0, N)


@jit
def _rstsm_exact(cargs, oargs, pargs, sargs, loop, ref, bufs, ka, kb, k0, N):
    return chunk_body(_kc.rstsm_step, _ko.exact_step, _kt.twin_info, _kt.twin_step, _kt.twin_measure, _kt.twin_log,
                      cargs, oargs, pargs, sargs, loop, ref, bufs, ka, kb, k0, N)


ENTRIES = {("pid", "hgo"): _pid_hgo, ("pid", "hosmo"): _pid_hosmo, ("pid", "exact"): _pid_exact,
           ("stsm", "hgo"): _stsm_hgo, ("stsm", "hosmo"): _stsm_hosmo, ("stsm", "exact"): _stsm_exact,
           ("rstsm", "hgo"): _rstsm_hgo, ("rstsm", "hosmo"): _rstsm_hosmo, ("rstsm", "exact"): _rstsm_exact}
