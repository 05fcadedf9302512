"""The compiled chunk loop's entry point on the MuJoCo twin: :func:`~mecanum_twin.sim.chunk.chunk_body` with
the twin's plant kernels (:mod:`mecanum_twin.plants.mujoco.kernels`), named as that module's attributes so that
numba caches the entry; in a module of its own, imported only once the twin plant has loaded its kernels.
"""
from __future__ import annotations

from mecanum_twin.compiled import jit
from mecanum_twin.plants.mujoco import kernels as _kt
from mecanum_twin.sim.chunk import chunk_body


@jit
def twin_chunks(blocks, loop, ref, bufs, ka, kb, k0, N):
    """:func:`~mecanum_twin.sim.chunk.chunk_body` on the twin (the arguments: :mod:`mecanum_twin.sim.chunk`)."""
    return chunk_body(_kt.twin_info, _kt.twin_step, _kt.twin_measure, _kt.twin_log, _kt.twin_wheels, blocks, loop,
                      ref, bufs, ka, kb, k0, N)
