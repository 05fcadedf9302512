"""The study's data: one :class:`CaseRow` per case, the report's :class:`Meta`, and the public files
``results.csv`` / ``results.json`` written from them (and read back by :func:`rows_from_json`).

A row says what ran (path, method, plant, diagnostic variant, overrides), how it ended (complete, message), the
run's metrics (``Result.metrics``, as in ``metrics.json``) and the study's own
figures (:class:`Figures`, :class:`LoadEffect`). In the public files a case is named by its ``label``: the
path, or ``path/variant`` for a diagnostic variant (:func:`label_of`, :func:`parse_label`).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from mecanum_twin.io.files import csv_cell

LABEL_SEP = "/"


def label_of(path: str, variant: str | None) -> str:
    """The public name of a case: ``circle``, or ``circle/noC`` for a diagnostic variant."""
    return path if variant is None else f"{path}{LABEL_SEP}{variant}"


def parse_label(label: str) -> tuple[str, str | None]:
    """``(path, variant)`` of a public label (the inverse of :func:`label_of`)."""
    path, sep, variant = label.partition(LABEL_SEP)
    return path, (variant if sep else None)


@dataclass
class Figures:
    """The study's figures of one run beyond ``metrics.py``'s (:func:`~.cases.extra_figures` computes them).

    ``None``: not measured for this run (no c_hat on PID, no slip on the ideal model, no load on the circle).
    "last 10 s" is :data:`mecanum_twin.sim.metrics.LAST_WINDOW_S`; the field order is the column order of
    ``results.csv``."""

    pos_max_last_10s: float | None = None          # the accuracy figure: metrics.max_xy_error [m]
    load_time_s: float | None = None               # the payload step, if the scenario has one
    pose_estimation_max_last_10s: float | None = None       # larger of |x_hat - x|, |y_hat - y| [m]
    velocity_estimation_rms_last_10s: list[float] | None = None
    reference_velocity_rms_last_10s: list[float] | None = None
    peak_voltage_last_10s_V: float | None = None
    time_above_supply_frac: float | None = None    # share of the run with some |U_i| > cases.SUPPLY_V
    time_above_12V_frac: float | None = None       # ... > cases.SMALL_SUPPLY_V
    chattering_last_10s_V: float | None = None     # metrics.chattering_index over the window
    surface_reaching_time_s: float | None = None   # sliding-mode methods
    c_hat_start: list[float] | None = None         # RSTSM methods
    c_hat_end: list[float] | None = None
    c_hat_abs_max: float | None = None
    c_hat_ptp_last_10s_rel: float | None = None
    slip_median_last_10s: float | None = None      # twin only [m/s]
    slip_p99_last_10s: float | None = None
    slip_max: float | None = None
    slip_p99: float | None = None
    chassis_height_mean_m: float | None = None     # twin only
    chassis_height_ptp_last_10s_m: float | None = None
    tilt_max_last_10s_deg: float | None = None
    tilt_max_deg: float | None = None


@dataclass
class LoadEffect:
    """The load step's measured effect on a ``circle_load`` row, against the same method and plant on
    ``circle`` (:func:`~.cases.add_load_effects`)."""

    load_window_s: float                  # the windows either side of the step [s]
    load_effect_m: float                  # max over the window after the step of max_xy(e_load - e_circle)
    load_effect_before_m: float           # the same before the step (0: identical runs until then)
    pos_max_after_load_m: float           # max_xy(e_load) over the window after the step
    pos_max_same_window_no_load_m: float  # max_xy(e_circle) over the same window
    c_hat_load_change_rel: float | None = None   # max |c_hat_load - c_hat_circle| / |c_hat_circle| there


@dataclass
class CaseRow:
    """One case of the study: what ran, how it ended, its metrics and figures (and, off the public files,
    the decimated series the figures draw and the full-rate error the load effect needs)."""

    path: str                        # cases.PATHS
    method: str
    plant: str
    variant: str | None              # a key of cases.VARIANTS; None for the experiment matrix
    scenario: str                    # the scenario's name
    overrides: tuple[str, ...]       # --duration, --set and the variant's own, as for --set
    complete: bool
    message: str
    metrics: dict                    # Result.metrics (metrics.RunningMetrics.result)
    figures: Figures
    voltage_limit_V: float | None    # the scenario's supply limit (None: unlimited)
    load: LoadEffect | None = None
    engine_time_s: float = 0.0       # the run's share of its batch's time inside the physics engine
    series: dict | None = field(default=None, repr=False)        # cases.figure_series (matrix runs)
    load_series: dict | None = field(default=None, repr=False)   # full-rate error, c_hat (cases.LOAD_PAIR)

    @property
    def label(self) -> str:
        return label_of(self.path, self.variant)

    @property
    def accuracy(self) -> float:
        """The accuracy figure [m] (:attr:`Figures.pos_max_last_10s`); inf for a diverged run."""
        return float(self.figures.pos_max_last_10s) if self.complete else math.inf

    def public(self) -> dict:
        """The row as results.json holds it (and results.csv, flattened)."""
        out = {"scenario": self.scenario, "label": self.label, "method": self.method, "plant": self.plant,
               "overrides": list(self.overrides), "message": self.message, **self.metrics}
        out.setdefault("complete", self.complete)
        out.update(_present(self.figures))
        out["voltage_limit_V"] = self.voltage_limit_V
        if self.load is not None:
            out.update(_present(self.load))
        return out

    @classmethod
    def from_public(cls, d: dict) -> "CaseRow":
        """A row read back from results.json (null, i.e. non-finite, reads as NaN)."""
        path, variant = parse_label(d["label"])
        fig = {f: _nan(d[f]) for f in _FIGURE_FIELDS if f in d}
        load = ({f: _nan(d[f]) for f in _LOAD_FIELDS if f in d} if "load_effect_m" in d else None)
        metrics = {k: v for k, v in d.items() if k not in _ROW_KEYS}
        return cls(path=path, method=d["method"], plant=d["plant"], variant=variant, scenario=d["scenario"],
                   overrides=tuple(d["overrides"]), complete=bool(d["complete"]), message=d["message"],
                   metrics=metrics, figures=Figures(**fig), voltage_limit_V=d.get("voltage_limit_V"),
                   load=LoadEffect(**load) if load is not None else None)


_FIGURE_FIELDS = tuple(f.name for f in dataclasses.fields(Figures))
_LOAD_FIELDS = tuple(f.name for f in dataclasses.fields(LoadEffect))
_ROW_KEYS = {"scenario", "label", "method", "plant", "overrides", "message", "voltage_limit_V",
             *_FIGURE_FIELDS, *_LOAD_FIELDS}


def _present(obj) -> dict:
    """The fields of a figures dataclass that were measured (not None), in declaration order."""
    return {k: v for k, v in dataclasses.asdict(obj).items() if v is not None}


def _nan(v):
    if v is None:
        return math.nan
    return [_nan(x) for x in v] if isinstance(v, list) else v


# ------------------------------------------------------------------ the report's metadata
@dataclass
class Meta:
    """What the report says about the run itself (results.json ``meta``)."""

    command: str                  # the command line that reproduces the files
    date: str
    machine: str                  # :func:`machine`
    plants: list[str]
    methods: list[str]
    paths: list[str]
    jobs: int
    overrides: list[str]          # --set
    duration: float | None        # --duration
    n_cases: int                  # matrix + diagnostic variants
    n_matrix: int
    wall_runs_s: float            # the matrix and the diagnostic variants, run together in batches
    wall_figures_s: float
    wall_s: float
    cpu_s: float                  # the command and its worker processes
    engine_s: float               # the twin runs' time inside MuJoCo's step calls, all processes together
    load_note: str                # was the machine shared (measured)
    n_matrix_cpu_share: float     # the matrix's share of the runs' loop time
    versions: dict[str, str] = field(default_factory=dict)   # :func:`versions`

    @property
    def floor_s(self) -> float:
        """The command's floor: the twin's physics-engine time divided by the processes (no loop, no ideal
        runs, no figures could make it faster on these cores)."""
        return self.engine_s / self.jobs

    def floor_note(self) -> str:
        """One sentence: the floor and the wall time's ratio to it (empty without twin runs)."""
        if self.engine_s <= 0:
            return ""
        return (f"Floor {self.floor_s:.0f} s: the twin runs' time inside MuJoCo's step calls ({self.engine_s:.0f} s "
                f"in all) divided by the {self.jobs} processes; the wall time is {self.wall_s / self.floor_s:.2f}x "
                "the floor.")


# ------------------------------------------------------------------ results.csv / results.json
FIRST_COLUMNS = ("label", "scenario", "method", "plant", "complete")
CSV_SKIP = {"overrides", "message"}              # overrides: in results.json; message: the last column
AXIS_SUFFIX = {3: ("x", "y", "theta"), 4: ("1", "2", "3", "4")}


def _flat(public: dict) -> dict:
    out = {}
    for k, v in public.items():
        if k in CSV_SKIP:
            continue
        if isinstance(v, (list, tuple)) and len(v) in AXIS_SUFFIX:
            out.update({f"{k}_{s}": x for s, x in zip(AXIS_SUFFIX[len(v)], v)})
        else:
            out[k] = v
    return out


def results_csv(rows: list[CaseRow]) -> str:
    """One line per row; the columns are every figure some row has, in the order they first appear
    (a figure a row does not have reads ``nan``), then ``message``."""
    public = [r.public() for r in rows]
    flat = [_flat(p) for p in public]
    cols = list(FIRST_COLUMNS)
    seen = set(cols)
    for f in flat:
        for k in f:
            if k not in seen:
                cols.append(k)
                seen.add(k)
    cols.append("message")
    lines = [",".join(cols)]
    for p, f in zip(public, flat):
        lines.append(",".join(csv_cell(p["message"] if c == "message" else f.get(c)) for c in cols))
    return "\n".join(lines) + "\n"


def results_record(meta: Meta, outcomes: dict, rows: list[CaseRow]) -> dict:
    """What results.json holds: the metadata, every claim's outcome per plant, the rows."""
    return {"meta": {**dataclasses.asdict(meta), "floor_s": meta.floor_s},
            "claims": {pl: {k: vars(o) for k, o in oc.items()} for pl, oc in outcomes.items()},
            "rows": [r.public() for r in rows]}


def rows_from_json(record: dict) -> list[CaseRow]:
    """The rows of a results.json record."""
    return [CaseRow.from_public(d) for d in record["rows"]]
