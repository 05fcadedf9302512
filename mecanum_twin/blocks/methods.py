"""The method presets: the paper's four methods (Section 5) as a controller and an observer, with the name and
colour tables and figures show them by. One entry per preset: the scenario's ``method`` key, the run's label,
the reproduction matrix, its claims' wording and its figures all read :data:`PRESETS`, so a new preset is one
line here.

PID gets the HGO, the paper's own observer (a documented choice: the paper names no observer for its PID).
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Preset:
    controller: str      # a key of controllers.CONTROLLERS
    observer: str        # a key of observers.OBSERVERS
    label: str           # the display name (tables, figure legends, claims)
    color: str           # the matplotlib colour of its curves in the reproduction figures


PRESETS: dict[str, Preset] = {
    "pid": Preset("pid", "hgo", "PID", "tab:orange"),
    "stsm-hosmo": Preset("stsm", "hosmo", "STSM-HOSMO", "tab:green"),
    "rstsm-hosmo": Preset("rstsm", "hosmo", "RSTSM-HOSMO", "tab:blue"),
    "rstsm-hgo": Preset("rstsm", "hgo", "RSTSM-HGO", "tab:red"),
}

# preset name -> (controller, observer): what a scenario's ``method`` key selects
METHODS: dict[str, tuple[str, str]] = {name: (p.controller, p.observer) for name, p in PRESETS.items()}


def method_label(controller: str, observer: str) -> str:
    """A run's method: the preset's name (``rstsm-hgo``) when the blocks are a preset's pair, else
    ``controller+observer`` (a scenario file that overrides the preset's blocks, or a user's own block).
    The one answer for ``Result.method``, the CLI's output names and every table."""
    for name, pair in METHODS.items():
        if pair == (controller, observer):
            return name
    return f"{controller}+{observer}"


def display_name(method: str) -> str:
    """The preset's display name (``RSTSM-HGO``), or the method label itself for a non-preset pair."""
    preset = PRESETS.get(method)
    return preset.label if preset else method
