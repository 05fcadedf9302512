"""The method presets: the paper's four methods (Section 5) as a controller and an observer, with the name and
colour tables and figures show them by. One entry per preset: the scenario's ``method`` key, the run's label,
the reproduction matrix, its claims' wording and its figures all read :data:`PRESETS`, so a new preset is one
line here.

PID gets the HGO, the paper's own observer (a documented choice: the paper names no observer for its PID).
``kinematic`` (a kinematic tracking law on a speed drive: the robot's motor drivers close the wheels' speed
loops) gets the HGO too: its law reads the measured pose only, so the observer only fills the logged estimates.
The paper's methods (:data:`PAPER_METHODS`) are the voltage-drive ones: the reproduction matrix runs those.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Preset:
    controller: str      # a key of controllers.CONTROLLERS
    observer: str        # a key of observers.OBSERVERS
    label: str           # the display name (tables, figure legends, claims)
    color: str           # the matplotlib colour of its curves in the reproduction figures
    drive: str = "voltage"   # the drive it commands: "voltage" (the paper's) or "speed" (the motor drivers')


PRESETS: dict[str, Preset] = {
    "pid": Preset("pid", "hgo", "PID", "tab:orange"),
    "stsm-hosmo": Preset("stsm", "hosmo", "STSM-HOSMO", "tab:green"),
    "rstsm-hosmo": Preset("rstsm", "hosmo", "RSTSM-HOSMO", "tab:blue"),
    "rstsm-hgo": Preset("rstsm", "hgo", "RSTSM-HGO", "tab:red"),
    "kinematic": Preset("kinematic", "hgo", "Kinematic", "tab:purple", drive="speed"),
}

# preset name -> (controller, observer): what a scenario's ``method`` key selects
METHODS: dict[str, tuple[str, str]] = {name: (p.controller, p.observer) for name, p in PRESETS.items()}
# the paper's methods (Section 5), on voltage drives: the reproduction matrix and compare's default
PAPER_METHODS: tuple[str, ...] = tuple(name for name, p in PRESETS.items() if p.drive == "voltage")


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
