"""The MuJoCo twin: the model builder (``model.py``, MJCF from ``Params``) and the plant (``plant.py``)."""
from .plant import MujocoPlant

__all__ = ["MujocoPlant"]
