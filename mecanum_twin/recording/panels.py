"""The time-series panels: what each plots, from which of the loop's log arrays, and how it is titled.

A quantity is logged per run as one entity ``/runs/<label>/plots/<entity>`` holding all its components;
the layout shows one panel per component (the runs overlaid, each in its run colour), so a panel title is
one short symbol with its unit and fits a narrow panel.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..metrics import position_error, tracking_error

XYT = ("x", "y", "θ")
WHEELS = ("1", "2", "3", "4")
POSE_UNITS = ("m", "m", "rad")
VELOCITY_UNITS = ("m/s", "m/s", "rad/s")
FORCE_UNITS = ("N", "N", "N m")

# Tableau 10: distinguishable runs (3-D deck, trail and every plot line of a run share its colour)
RUN_COLORS = [(31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189), (140, 86, 75),
              (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207)]
RUN_COLOR_NAMES = ["blue", "orange", "green", "red", "purple", "brown", "pink", "grey", "olive", "cyan"]
LIMIT_COLOR = (200, 200, 200)   # the supply limit: neutral, so it is not read as one of the runs


@dataclass(frozen=True)
class Quantity:
    """One logged quantity and its panels."""

    entity: str                     # /runs/<label>/plots/<entity>
    tab: str                        # the layout's tab holding its panels (quantities of one tab side by side)
    about: str                      # one line for the recording's about text
    components: tuple[str, ...]     # series names, one per component (e_x, ...)
    units: tuple[str, ...]
    key: str                        # the loop's log key it needs (absent: the run has no such panel)
    value: Callable[[dict], np.ndarray]   # (rows, components) from the log's row slice

    def title(self, i: int) -> str:
        """Component ``i``'s panel title: symbol and unit, short enough for a 200-point-wide panel."""
        return f"{self.components[i]} [{self.units[i]}]" if self.units[i] else self.components[i]


POSITION_ERROR = Quantity(
    "position_error", "", "the position error |e| = ‖(e_x, e_y)‖ [m] (metrics.position_error)", ("|e|",), ("m",),
    "q", lambda d: position_error(tracking_error(d["q_ref"], d["q"]))[:, None])

QUANTITIES = (
    Quantity("error", "e", "tracking error e = q_d − q (θ wrapped)", tuple(f"e_{a}" for a in XYT), POSE_UNITS,
             "q", lambda d: tracking_error(d["q_ref"], d["q"])),
    Quantity("tau", "τ", "generalized force τ", tuple(f"τ_{a}" for a in XYT), FORCE_UNITS, "tau",
             lambda d: d["tau"]),
    Quantity("voltage", "U", "motor voltages U, with the supply limit ±U_max (grey) where the scenario sets one",
             tuple(f"U_{w}" for w in WHEELS), ("V",) * 4, "U", lambda d: d["U"]),
    Quantity("wheel_speed", "ω", "wheel speeds ω", tuple(f"ω_{w}" for w in WHEELS), ("rad/s",) * 4, "wheel_speed",
             lambda d: d["wheel_speed"]),
    Quantity("s", "s, ĉ", "sliding variables s (controllers that have them)", tuple(f"s_{a}" for a in XYT),
             ("",) * 3, "s", lambda d: d["s"]),
    Quantity("c_hat", "s, ĉ", "adaptive gains ĉ (RSTSM)", tuple(f"ĉ_{a}" for a in XYT), ("",) * 3, "c_hat",
             lambda d: d["c_hat"]),
    Quantity("observer_position", "q−q̂", "the observer's position estimation error q − q̂",
             tuple(f"{a}−{a}̂" for a in XYT), POSE_UNITS, "q_hat", lambda d: tracking_error(d["q"], d["q_hat"])),
    Quantity("observer_velocity", "q−q̂", "the observer's velocity estimation error q̇ − q̇̂",
             tuple(f"v{a}−v̂{a}" for a in XYT), VELOCITY_UNITS, "q_v_hat", lambda d: d["q_v"] - d["q_v_hat"]),
    Quantity("slip", "slip", "each wheel's contact slip speed (MuJoCo twin)", tuple(f"slip_{w}" for w in WHEELS),
             ("m/s",) * 4, "slip", lambda d: d["slip"]),
)
LOGGED = (POSITION_ERROR, *QUANTITIES)
LOG_KEYS = ("t", "q", "q_ref", "q_v_ref", "q_hat", "q_v_hat", "q_v", "tau", "U", "wheel_speed", "s", "c_hat", "slip")


def result_log(res) -> dict[str, np.ndarray]:
    """A :class:`~mecanum_twin.simulate.Result`'s arrays under the monitor hook's ``log`` keys (what the
    logger consumes)."""
    d = {k: getattr(res, k) for k in LOG_KEYS[:10]}
    d.update(res.internals)
    if res.slip is not None:
        d["slip"] = res.slip
    return d


def quantities_for(keys) -> tuple[str, ...]:
    """Entities of the quantities a run with these log keys has."""
    return tuple(p.entity for p in LOGGED if p.key in keys)
