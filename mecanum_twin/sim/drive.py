"""A rollout's grid steps in one compiled call: the ideal plant driven open loop by held voltages
(:func:`mecanum_twin.sim.rollout.rollout`, which replay and identification use), calling the plant's own
kernel :func:`~mecanum_twin.plants.ideal_kernels.ideal_step` (the one copy). The rollout's Python loop is the
reference and runs for every other plant (the twin) and whenever the ideal plant's methods are not its kernel's.

One call covers a stretch of grid steps of one control period ``dt`` (the coefficients of ``pargs`` are
``dt``'s) with no payload change inside it (the caller applies a change in Python before its step); the
caller bounds its length, so Ctrl-C lands between calls.

Arguments (C-contiguous; B runs, J grid points):

* ``pargs = plant.kernel_args(dt)`` (:class:`~mecanum_twin.plants.ideal_kernels.IdealArgs`);
* ``U`` (J, B, 4): the voltages held over each step; ``t`` (J,): each step's start time; ``active`` (J, B) bool:
  which runs still run;
* ``dvals`` (jb - ja, S, 3, G): delta at the stages of each step of the stretch, copied into ``pargs``' own
  before the step where the plant does not evaluate its disturbances itself (``fill``: a disturbance of numpy,
  such as a replay piece's shifted one); else unused (shape (0, 0, 0, 0) will do);
* ``qb``, ``vb`` (J, B, 3): receive the plant's pose and velocity after each step, at row ``j + 1``;
* ``ja, jb``: the steps ``ja .. jb-1`` (grid point ``j`` to ``j + 1``).
"""
from __future__ import annotations

from mecanum_twin.compiled import jit
from mecanum_twin.blocks.kernels import plant_kernel
from mecanum_twin.plants.ideal_kernels import ideal_step


def accepts(plant) -> bool:
    """Whether :func:`drive` may stand in for ``plant``'s Python steps: its ``step``/``measure``/``info`` are the
    ideal plant's (:func:`~mecanum_twin.blocks.kernels.plant_kernel`)."""
    return plant_kernel(plant) is ideal_step


@jit
def drive(pargs, U, t, active, dvals, fill, qb, vb, ja, jb):
    """Steps ``ja .. jb-1`` of a replay on the ideal plant (the module docstring: the arguments)."""
    X = pargs.state.X                    # the plant's state (6, B): rows q_p, q_v
    own = pargs.coef.dvals               # the plant's delta at the stages (S, 3, G)
    for j in range(ja, jb):
        if fill:
            own[...] = dvals[j - ja]
        ideal_step(pargs, U[j], t[j], active[j])
        for b in range(X.shape[1]):      # plant.measure() and plant.info().q_v after the step
            for a in range(3):
                qb[j + 1, b, a] = X[a, b]
                vb[j + 1, b, a] = X[3 + a, b]
