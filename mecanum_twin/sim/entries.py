"""The compiled chunk loop's entry point for a (controller, observer, plant) of built-in kernels: the ideal plant's
entries are :mod:`mecanum_twin.sim.chunk`'s, the twin's :mod:`mecanum_twin.sim.twin_chunk`'s (imported only once the
twin plant has loaded its kernels)."""
from __future__ import annotations

import sys

from mecanum_twin.plants.ideal_kernels import ideal_step
from mecanum_twin.sim.chunk import CONTROLLER_KERNELS, OBSERVER_KERNELS
from mecanum_twin.sim.chunk import ENTRIES as IDEAL

TWIN_KERNELS = "mecanum_twin.plants.mujoco.kernels"   # the twin plant's kernels (it imports them)


def entry(controller_kernel, observer_kernel, plant_kernel):
    """The entry point of a controller's and an observer's kernel on the plant whose step kernel is
    ``plant_kernel`` (the ideal plant's, or the twin's of :mod:`mecanum_twin.plants.mujoco.kernels`), or None (a kernel
    these tables do not know: a new block's kernel runs on the Python loop until it has an entry here)."""
    c, o = CONTROLLER_KERNELS.get(controller_kernel), OBSERVER_KERNELS.get(observer_kernel)
    if c is None or o is None:
        return None
    if plant_kernel is ideal_step:
        return IDEAL[(c, o)]
    twin = sys.modules.get(TWIN_KERNELS)     # imported by the twin plant, which holds its kernel
    if twin is None or plant_kernel is not twin.twin_step:
        return None
    from mecanum_twin.sim.twin_chunk import ENTRIES as TWIN  # noqa: PLC0415  (the twin's entries: only with the twin)
    return TWIN[(c, o)]
