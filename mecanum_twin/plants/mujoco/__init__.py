"""The MuJoCo twin: the model builder (``model.py``, MJCF from ``Params``), the plant (``plant.py``) and its
options (``options.py``, declared without MuJoCo). Importing this package imports neither MuJoCo nor the
plant: ``MujocoPlant`` is loaded on first access (``from mecanum_twin.plants.mujoco import MujocoPlant``)."""

__all__ = ["MujocoPlant"]


def __getattr__(name: str):
    if name == "MujocoPlant":
        from mecanum_twin.plants.mujoco.plant import MujocoPlant  # noqa: PLC0415  (imports MuJoCo)

        return MujocoPlant
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
