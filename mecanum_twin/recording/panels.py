"""The time-series panels: what each plots, from which of the loop's log arrays, and how it is titled.

The panels are the series declaration's (each :class:`mecanum_twin.sim.series.Series` with a ``panel``), plus
the position-error summary; :data:`TABS` orders them in the layout.

A quantity is logged per run as one entity ``/runs/<label>/plots/<entity>`` holding all its components;
the layout shows one panel per component (the runs overlaid, each in its run colour), so a panel title is
one short symbol with its unit and fits a narrow panel.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from mecanum_twin.sim.metrics import position_error, tracking_error
from mecanum_twin.sim.series import SERIES, Group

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

# the layout's tabs, left to right (a series' panel in a tab not listed here comes after these)
TABS = ("e", "τ", "U", "ω", "s, ĉ", "q−q̂", "slip")


def _declared() -> list[Quantity]:
    """The panels of the series declaration (mecanum_twin.sim.series.SERIES), in declaration order."""
    out = []
    for s in SERIES:
        for x, key in ((m, s.prefix + m.name) for m in s.members) if isinstance(s, Group) else ((s, s.name),):
            p = x.panel
            if p is not None:
                out.append(Quantity(p.entity, p.tab, p.about, p.symbols, p.units, key,
                                    p.value or (lambda d, key=key: d[key])))
    return out


QUANTITIES = tuple(sorted(_declared(), key=lambda q: TABS.index(q.tab) if q.tab in TABS else len(TABS)))
LOGGED = (POSITION_ERROR, *QUANTITIES)


def result_log(res) -> dict[str, np.ndarray]:
    """A :class:`~mecanum_twin.sim.results.Result`'s arrays under the monitor hook's ``log`` keys (what the logger
    consumes): every declared series the run has, each group's members under their prefixed keys."""
    d = {}
    for s in SERIES:
        if isinstance(s, Group):
            d.update({s.prefix + name: arr for name, arr in getattr(res, s.name).items()})
        elif getattr(res, s.name) is not None:
            d[s.name] = getattr(res, s.name)
    return d


def quantities_for(keys) -> tuple[str, ...]:
    """Entities of the quantities a run with these log keys has."""
    return tuple(p.entity for p in LOGGED if p.key in keys)
