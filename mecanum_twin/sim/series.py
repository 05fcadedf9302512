"""The logged series, declared once: what the loop records per control step, and where each goes.

Every entry of :data:`SERIES` says what a series is (name, components' units, meaning), where the loop reads
it (``source``, and ``read``: the attribute of the loop's step that holds it) and where it goes: its
``timeseries.csv`` columns (none: not written), its recording panel (none: not plotted). From it come the
loop's buffers
(:mod:`mecanum_twin.sim.loop`), the :class:`~mecanum_twin.sim.results.Result` attributes, the CSV columns
(:mod:`mecanum_twin.sim.outputs`), the CSV table of docs/outputs.md (:func:`csv_table`, checked by a test) and the
recording's panels (:mod:`mecanum_twin.recording.panels`). Adding a logged signal is one entry here.

Rows are control steps ``k`` at ``t = k T``; ``tau`` and ``U`` of row ``k`` are held over ``[t_k, t_k+1)``.
Sources:

* ``time``: the control-step grid; ``reference``: the chunk's reference sample (:class:`RefSample` field);
* ``loop``: the step's own values, for every run of the batch (the metrics read them);
* ``plant``: :class:`~mecanum_twin.plants.base.PlantInfo`, read for the kept runs only, before the step;
  an ``optional`` one is absent (``None``) on plants that do not report it.

A :class:`Group` is a dict of named series (the controller's ``internals``, the plant's ``diagnostics``),
logged whatever its names are; its ``members`` document (and plot) the names known here.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from mecanum_twin.sim.metrics import tracking_error

XYT = ("x", "y", "θ")
WHEELS = ("1", "2", "3", "4")
POSE_UNITS = ("m", "m", "rad")
VELOCITY_UNITS = ("m/s", "m/s", "rad/s")
FORCE_UNITS = ("N", "N", "N m")


@dataclass(frozen=True)
class Panel:
    """How the recording plots a series: one entity (``/runs/<label>/plots/<entity>``) with one panel per
    component, in layout tab ``tab`` (the panels of one tab side by side: they have as many components).
    ``value``: (rows, components) from the log's rows (default: the series)."""

    entity: str
    tab: str
    about: str                        # one line of the recording's about text
    symbols: tuple[str, ...]          # panel titles' symbols, one per component
    units: tuple[str, ...]
    value: Callable[[dict], np.ndarray] | None = None


@dataclass(frozen=True)
class Series:
    """One logged series: ``len(units)`` components per row (``t``: a scalar per row)."""

    name: str                         # Result attribute, log key
    units: tuple[str, ...]
    source: str                       # where it comes from (time, reference, loop, plant), see the module doc
    about: str                        # its meaning (docs/outputs.md)
    columns: tuple[str, ...] = ()     # timeseries.csv columns; () = not written
    read: str = ""                    # attribute path: on the loop (``est.q``: ClosedLoop.est.q, (B, width)),
                                      # on the chunk's RefSample for ``reference`` ((K, B, width))
    panel: Panel | None = None
    optional: bool = False            # absent where the plant does not report it
    unit_note: str = ""               # the units as docs/outputs.md writes them, where the list says too little
    drive: str = ""                   # "speed": logged by a speed-driven run only (absent, None, from the others)

    @property
    def width(self) -> int:
        return len(self.units)


@dataclass(frozen=True)
class Group:
    """A dict of named series from one source (name -> (B, n)), logged for the kept runs."""

    name: str                         # Result attribute (a dict)
    source: str
    read: str                         # attribute path on the loop: a dict (name -> (B, n)) or None
    about: str
    prefix: str                       # key prefix of its members in the monitors' flat log
    csv: bool                         # members written to timeseries.csv (``e`` (n, 3) -> e1, e2, e3)
    members: tuple[Series, ...] = ()  # the names known here (units, docs, panels); others are logged too


def _errors(d):
    return tracking_error(d["q_ref"], d["q"])


SERIES: tuple[Series | Group, ...] = (
    Series("t", ("s",), "time", "time", ("t",)),
    Series("q", POSE_UNITS, "loop", "pose of the plant (what the controller measures, before measurement noise)",
           ("x", "y", "theta"), read="q",
           panel=Panel("error", "e", "tracking error e = q_d − q (θ wrapped)", tuple(f"e_{a}" for a in XYT),
                       POSE_UNITS, _errors)),
    Series("y", POSE_UNITS, "loop", "measured pose the observer and controller see: `q` with `[sensing]` applied "
           "(noise, quantization, sample-and-hold, delay); not in timeseries.csv (`run --log-out` writes it)",
           read="y"),
    Series("q_ref", POSE_UNITS, "reference", "reference `q_d(t)`", ("x_d", "y_d", "theta_d"), read="q"),
    Series("q_v_ref", VELOCITY_UNITS, "reference", "reference velocity `qdot_d(t)` (world frame)",
           read="q_v"),
    Series("q_hat", POSE_UNITS, "loop", "observer's pose estimate", ("x_hat", "y_hat", "theta_hat"),
           read="est.q",
           panel=Panel("observer_position", "q−q̂", "the observer's position estimation error q − q̂",
                       tuple(f"{a}−{a}̂" for a in XYT), POSE_UNITS, lambda d: tracking_error(d["q"], d["q_hat"]))),
    Series("q_v_hat", VELOCITY_UNITS, "loop", "observer's velocity estimate `qhat_v` (world frame)",
           ("vx_hat", "vy_hat", "omega_hat"), read="est.q_v",
           panel=Panel("observer_velocity", "q−q̂", "the observer's velocity estimation error q̇ − q̇̂",
                       tuple(f"v{a}−v̂{a}" for a in XYT), VELOCITY_UNITS, lambda d: d["q_v"] - d["q_v_hat"])),
    Series("q_v", VELOCITY_UNITS, "loop",
           "true velocity `q_v` of the plant (world frame; not seen by the controller)", ("vx", "vy", "omega"),
           read="info.q_v"),
    Series("tau", FORCE_UNITS, "loop",
           "generalized force asked for by the controller (world frame), before any supply limit",
           ("tau_x", "tau_y", "tau_theta"), read="tau",
           panel=Panel("tau", "τ", "generalized force τ", tuple(f"τ_{a}" for a in XYT), FORCE_UNITS)),
    Series("U", ("V",) * 4, "loop", "motor voltages applied (after the `supply.U_max` clip), eq. (23)",
           ("U1", "U2", "U3", "U4"), read="U",
           panel=Panel("voltage", "U", "motor voltages U, with the supply limit ±U_max (grey) where the scenario "
                       "sets one", tuple(f"U_{w}" for w in WHEELS), ("V",) * 4)),
    Series("w_cmd", ("rad/s",) * 4, "loop", "wheel-speed setpoints the drivers track, `E` times the twist "
           "command (eq. 4; speed drive only), held over the step", ("w_cmd1", "w_cmd2", "w_cmd3", "w_cmd4"),
           read="w_cmd", optional=True, drive="speed"),
    Series("twist_cmd", VELOCITY_UNITS, "loop", "body twist the controller commands, robot frame (speed drive "
           "only; `tau` is then the force of the drivers' voltages at the step's first tick)",
           ("vx_cmd", "vy_cmd", "wz_cmd"), read="twist", optional=True, drive="speed"),
    Series("wheel_speed", ("rad/s",) * 4, "plant",
           "wheel angular speeds, in the order of the rows of `E` (eq. 4)", ("w1", "w2", "w3", "w4"),   # the loop
           # derives it from q, q_v by eq. (4) where the plant reports none (no slip)
           read="info.wheel_speed",
           panel=Panel("wheel_speed", "ω", "wheel speeds ω", tuple(f"ω_{w}" for w in WHEELS), ("rad/s",) * 4)),
    Group("internals", "controller", "controller.internals",
          "the controller's own per-step values (`Controller.internals`)", "", True, (
              Series("s", VELOCITY_UNITS, "controller",
                     "sliding variable: eq. (14) for STSM, eq. (20) for RSTSM (whose powers `beta` mix the units) "
                     "(STSM and RSTSM only)", ("s1", "s2", "s3"), unit_note="m/s, m/s, rad/s for (14)",
                     panel=Panel("s", "s, ĉ", "sliding variables s (controllers that have them)",
                                 tuple(f"s_{a}" for a in XYT), ("",) * 3)),
              Series("c_hat", ("1/s",) * 3, "controller",
                     "adaptive surface coefficient `chat` of eq. (21) (RSTSM only; starts at `c`)",
                     ("c_hat1", "c_hat2", "c_hat3"), unit_note="1/s (as `c`)",
                     panel=Panel("c_hat", "s, ĉ", "adaptive gains ĉ (RSTSM)", tuple(f"ĉ_{a}" for a in XYT),
                                 ("",) * 3)))),
    Series("slip", ("m/s",) * 4, "plant", "contact slip speed of each wheel (MuJoCo plant only)",
           ("slip1", "slip2", "slip3", "slip4"), read="info.slip", optional=True,
           panel=Panel("slip", "slip", "each wheel's contact slip speed (MuJoCo twin)",
                       tuple(f"slip_{w}" for w in WHEELS), ("m/s",) * 4)),
    Group("diagnostics", "plant", "info.diagnostics",
          "the plant's own figures (`PlantInfo.diagnostics`; twin: chassis_height, chassis_tilt)", "plant:", False),
)

ARRAYS: tuple[Series, ...] = tuple(s for s in SERIES if isinstance(s, Series))
GROUPS: tuple[Group, ...] = tuple(s for s in SERIES if isinstance(s, Group))
BY_NAME: dict[str, Series] = {s.name: s for s in ARRAYS}


def of_source(source: str) -> tuple[Series, ...]:
    """The array series read from ``source`` (time, reference, loop, plant), in declaration order."""
    return tuple(s for s in ARRAYS if s.source == source)


def loop_series(drive: str = "voltage") -> tuple[Series, ...]:
    """The ``loop`` series a run on ``drive`` (``voltage``, ``speed``) logs: :func:`of_source` ``("loop")`` less
    those of the other drive."""
    return tuple(s for s in of_source("loop") if s.drive in ("", drive))


def estimated_bytes(runs: int, rows: int, drive: str = "voltage") -> int:
    """Memory of ``runs`` kept runs' array series of ``rows`` rows on ``drive`` (float64; groups not counted)."""
    return 8 * runs * rows * sum(s.width for s in ARRAYS if s.drive in ("", drive))


# ------------------------------------------------------------------ timeseries.csv
def _named_columns(prefix: str, arr: np.ndarray) -> list[tuple[str, np.ndarray]]:
    """A group member ``e`` of shape (n, 3) -> e1, e2, e3; a scalar series keeps its bare name."""
    arr = np.asarray(arr, float)
    if arr.ndim == 1:
        return [(prefix, arr)]
    arr = arr.reshape(len(arr), -1)
    return [(f"{prefix}{i + 1}", arr[:, i]) for i in range(arr.shape[1])]


def csv_columns(result) -> list[tuple[str, np.ndarray]]:
    """timeseries.csv's columns in declaration order: the written array series (an absent optional one
    skipped), each group's members as ``name1``, ``name2``, ..."""
    cols: list[tuple[str, np.ndarray]] = []
    for s in SERIES:
        if isinstance(s, Group):
            if s.csv:
                for name, arr in getattr(result, s.name).items():
                    cols += _named_columns(name, arr)
            continue
        arr = getattr(result, s.name)
        if not s.columns or arr is None:
            continue
        arr = np.asarray(arr, float)
        if arr.ndim == 1:
            cols.append((s.columns[0], arr))
        else:
            cols += [(name, arr[:, i]) for i, name in enumerate(s.columns)]
    return cols


def _doc_row(s: Series) -> str:
    names = (", ".join(f"`{c}`" for c in s.columns) if len(s.columns) <= 3 else
             f"`{s.columns[0]}` .. `{s.columns[-1]}`")
    units = s.unit_note or (s.units[0] if len(set(s.units)) == 1 else ", ".join(s.units))
    return f"| {names} | {units} | {s.about} |"


def csv_table() -> str:
    """docs/outputs.md's table of the timeseries.csv columns, from :data:`SERIES`."""
    rows = ["| column | unit | meaning |", "|---|---|---|"]
    for s in SERIES:
        for x in (s.members if isinstance(s, Group) else (s,)):
            if x.columns:
                rows.append(_doc_row(x))
    return "\n".join(rows)
