"""The compiled chunk loop's entry point for a batch's blocks: :func:`~mecanum_twin.sim.chunk.ideal_chunks` on the
ideal plant, :func:`~mecanum_twin.sim.twin_chunk.twin_chunks` on the twin (imported only once the twin plant has
loaded its kernels), when the controller's and the observer's kernels are registered
(:func:`~mecanum_twin.blocks.kernels.registered`)."""
from __future__ import annotations

import sys

from mecanum_twin.blocks.kernels import CONTROLLERS, OBSERVERS, kernel_of, plant_kernel, registered
from mecanum_twin.plants.ideal_kernels import ideal_step
from mecanum_twin.sim.chunk import ideal_chunks

TWIN_KERNELS = "mecanum_twin.plants.mujoco.kernels"   # the twin plant's kernels (it imports them)


def entry(controller, observer, plant):
    """The entry point for ``controller``, ``observer`` and ``plant``, or None: a block whose method is not its
    kernel's (:func:`~mecanum_twin.blocks.kernels.kernel_of`), a kernel not registered (a new block's kernel runs on
    the Python loop until its module registers it for its arguments' class), a plant other than the two."""
    if not (registered(CONTROLLERS, kernel_of(controller, "compute"))
            and registered(OBSERVERS, kernel_of(observer, "update"))):
        return None
    kernel = plant_kernel(plant)
    if kernel is ideal_step:
        return ideal_chunks
    twin = sys.modules.get(TWIN_KERNELS)     # imported by the twin plant, which holds its kernel
    if kernel is None or twin is None or kernel is not twin.twin_step:
        return None
    from mecanum_twin.sim.twin_chunk import twin_chunks  # noqa: PLC0415  (the twin's entry: only with the twin)
    return twin_chunks
