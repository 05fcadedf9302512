"""The loop's blocks (Fig. 2): pose sensing, observers, controllers, the voltage map, each class beside its kernel.

The registries below are assembled here, above the modules that define the blocks (none of them imports this
package's face): a scenario's ``controller.kind`` and ``observer.kind`` name their keys. A block of your own is
a subclass of :class:`~mecanum_twin.blocks.controllers.Controller` or
:class:`~mecanum_twin.blocks.observers.Observer` (docs/extending.md); add it here to make it a scenario kind.
"""
from __future__ import annotations

from mecanum_twin.blocks.controllers import PID, Controller, Kinematic, RobustSuperTwisting, SuperTwisting
from mecanum_twin.blocks.observers import HOSMO, ExactObserver, HighGainObserver, Observer
from mecanum_twin.blocks.playback import VoltageProgram

CONTROLLERS = {"pid": PID, "stsm": SuperTwisting, "rstsm": RobustSuperTwisting, "program": VoltageProgram,
               "kinematic": Kinematic}
OBSERVERS = {"hgo": HighGainObserver, "hosmo": HOSMO, "exact": ExactObserver}


def _make(registry: dict, what: str, name: str, params, options: dict):
    try:
        cls = registry[name]
    except KeyError:
        raise ValueError(f"unknown {what} {name!r}; allowed: {', '.join(registry)}") from None
    return cls(params, **options)


def make_controller(name: str, params, **options) -> Controller:
    """The registered controller ``name`` for the runs ``params``, with its ``options``."""
    return _make(CONTROLLERS, "controller", name, params, options)


def make_observer(name: str, params, **options) -> Observer:
    """The registered observer ``name`` for the runs ``params``, with its ``options``."""
    return _make(OBSERVERS, "observer", name, params, options)
