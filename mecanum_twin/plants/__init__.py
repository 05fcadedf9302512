"""Plants: one interface (:class:`Plant`), the ideal model of eq. (2) and the MuJoCo twin."""
from ..params import Params
from .base import Plant, PlantInfo
from .ideal import IdealPlant

__all__ = ["Plant", "PlantInfo", "IdealPlant", "make_plant", "PLANTS"]

PLANTS = ("ideal", "mujoco")


def make_plant(kind: str, params, disturbance, *, integration_step: float, **options) -> Plant:
    """Build a plant by name. The MuJoCo twin is imported lazily so the ideal model runs without it."""
    if kind == "ideal":
        return IdealPlant(params, disturbance, integration_step=integration_step, **options)
    if kind == "mujoco":
        from .mujoco import MujocoPlant  # noqa: PLC0415  (optional heavy import)

        if isinstance(params, Params):   # one run, unbatched shapes: the loop before the batched one
            from .mujoco.plant import SingleRun  # noqa: PLC0415

            return SingleRun(MujocoPlant([params], [disturbance], integration_step=integration_step, **options))
        return MujocoPlant(params, disturbance, integration_step=integration_step, **options)
    raise ValueError(f"unknown plant {kind!r}; allowed: {', '.join(PLANTS)}")
