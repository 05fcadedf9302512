"""Plants: one interface (:class:`Plant`), the ideal model of eq. (2) and the MuJoCo twin, batched.

Importing this package does not import MuJoCo: the twin's options are declared in ``mujoco/options.py``
(no MuJoCo import), and its plant is imported by :func:`make_plant` only when asked for."""
from mecanum_twin.plants.base import Plant, PlantInfo
from mecanum_twin.plants.ideal import IdealPlant
from mecanum_twin.plants.mujoco.options import MUJOCO_OPTIONS

__all__ = ["Plant", "PlantInfo", "IdealPlant", "make_plant", "plant_class", "require_plant", "PLANTS", "PLANT_OPTIONS"]

PLANTS = ("ideal", "mujoco")
PLANT_OPTIONS = {"ideal": IdealPlant.OPTIONS, "mujoco": MUJOCO_OPTIONS}   # what a scenario may set per plant


def plant_class(kind: str) -> type[Plant]:
    """The class of the plant ``kind`` (the twin's imports MuJoCo: only when asked)."""
    if kind == "ideal":
        return IdealPlant
    if kind == "mujoco":
        from mecanum_twin.plants.mujoco.plant import MujocoPlant  # noqa: PLC0415

        return MujocoPlant
    raise ValueError(f"unknown plant {kind!r}; allowed: {', '.join(PLANTS)}")


def require_plant(kind: str, option: str) -> None:
    """Fail before running, in one line naming ``option``, if the plant ``kind`` cannot be imported (the MuJoCo
    twin's library is optional)."""
    from mecanum_twin.io.errors import UsageError  # noqa: PLC0415

    try:
        plant_class(kind)
    except ImportError as exc:
        raise UsageError(f"{option}: cannot import the MuJoCo plant: {exc}") from None


def make_plant(kind: str, params, disturbances, *, integration_step: float, **options) -> Plant:
    """Build a plant for a batch (``params``, ``disturbances``: see the batch convention in ``base.py``).

    ``integration_step`` is the scenario's (:func:`mecanum_twin.sim.scenario.physics_step`): the ideal plant's
    ``max_step`` (a maximum), the twin's ``physics_step`` (exact). ``options``: the plant's ``OPTIONS``."""
    cls = plant_class(kind)
    step = {"max_step": integration_step} if cls is IdealPlant else {"physics_step": integration_step}
    return cls(params, disturbances, **step, **options)
