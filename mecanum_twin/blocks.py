"""What every block (plant, observer, controller) shares: its runs' parameters and its declared options.

A block is built for a batch of B runs from B parameter sets; a single run is a batch of one. Each block class
declares its options in ``OPTIONS`` (name -> :class:`Option`): the scenario validator reads those declarations,
so a block's options, their types, defaults and ranges are written in one place.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .params import Params


@dataclass(frozen=True)
class Option:
    """A block option: ``kind`` is "bool", "number", "int" or "choice"; numbers and ints may have bounds
    (``lo_open``: strictly greater than ``lo``); a choice lists its allowed strings."""

    kind: str
    default: Any
    doc: str
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    choices: tuple[str, ...] = ()


def as_batch(params: Params | Sequence[Params]) -> tuple[Params, ...]:
    """One parameter set or a sequence of them, as a tuple (a single run is a batch of one)."""
    ps = (params,) if isinstance(params, Params) else tuple(params)
    if not ps or not all(isinstance(p, Params) for p in ps):
        raise TypeError("expected a Params or a non-empty sequence of Params")
    return ps


def stacked(ps: Sequence[Params], name: str, width: int = 3) -> np.ndarray:
    """Field ``name`` of every run as a (B, width) array (a scalar field is repeated across the width)."""
    return np.array([np.broadcast_to(np.asarray(getattr(p, name), float), (width,)) for p in ps])


def check_options(cls, options: dict) -> dict:
    """``options`` completed with the declared defaults; a ValueError names an unknown option."""
    declared = getattr(cls, "OPTIONS", {})
    unknown = set(options) - set(declared)
    if unknown:
        allowed = ", ".join(sorted(declared)) or "none"
        raise ValueError(f"unknown option(s) {sorted(unknown)} for {cls.__name__}; allowed: {allowed}")
    return {k: options.get(k, o.default) for k, o in declared.items()}
