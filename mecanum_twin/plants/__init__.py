"""Plants: one interface (:class:`Plant`), the ideal model of eq. (2) and the MuJoCo twin, batched."""
from .base import Plant, PlantInfo
from .ideal import IdealPlant
from .mujoco.options import MUJOCO_OPTIONS

__all__ = ["Plant", "PlantInfo", "IdealPlant", "make_plant", "PLANTS", "PLANT_OPTIONS"]

PLANTS = ("ideal", "mujoco")
PLANT_OPTIONS = {"ideal": IdealPlant.OPTIONS, "mujoco": MUJOCO_OPTIONS}   # what a scenario may set per plant


def make_plant(kind: str, params, disturbances, *, integration_step: float, **options) -> Plant:
    """Build a plant for a batch: ``params`` and ``disturbances`` are per run (or one of each for one run).
    The MuJoCo twin is imported lazily so the ideal model runs without loading it."""
    if kind == "ideal":
        return IdealPlant(params, disturbances, integration_step=integration_step, **options)
    if kind == "mujoco":
        from .mujoco import MujocoPlant  # noqa: PLC0415  (heavy import, only when asked)

        return MujocoPlant(params, disturbances, integration_step=integration_step, **options)
    raise ValueError(f"unknown plant {kind!r}; allowed: {', '.join(PLANTS)}")
