"""What every block (plant, observer, controller) shares: its runs' parameters and its declared options.

A block is built for a batch of B runs from B parameter sets; a single run is a batch of one. Each block class
declares its options in ``OPTIONS`` (name -> :class:`Option`): the scenario validator reads those declarations,
so a block's options, their types, defaults and ranges are written in one place.
"""
from __future__ import annotations

from mecanum_twin.io.tomlfile import InputError, Option, check_declared

__all__ = ["Option", "check_options"]


def check_options(block, options: dict) -> dict:
    """``options`` of a block built from Python, checked against the block's declared ``OPTIONS`` (the
    declarations the scenario validator reads) and completed with their defaults. ``block``: the class or an
    instance. An unknown option or a bad value is an :class:`~mecanum_twin.io.tomlfile.InputError` (a
    ValueError) naming the block and the option."""
    cls = block if isinstance(block, type) else type(block)
    declared = getattr(cls, "OPTIONS", {})
    checked = check_declared(InputError, cls.__name__, "", options, declared, f"{cls.__name__}'s options")
    return {k: checked.get(k, o.default) for k, o in declared.items()}
