"""The robot log format (docs/logs.md): a CSV of time, what drove the robot (motor voltages, wheel-speed
setpoints or a body-twist command) and what was measured, with its metadata in leading ``# key = value``
lines (TOML values); :func:`read_log` and :func:`write_log`.

Conventions are the paper's: wheels numbered and signed as the rows of eq. (4)'s ``E``, pose ``(x, y,
theta)`` with ``theta`` the heading of the robot's ``y_c`` axis (eq. 1), a twist ``(v_x, v_y, omega)`` in the
robot frame ``(x_c, y_c)`` of eq. (1). Row ``k``'s inputs are held over ``[t_k, t_{k+1})``. Optional
(measured) columns may be empty or ``nan`` where a signal was not sampled; an input group is finite in every
row.
"""
from __future__ import annotations

import csv
import json
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from mecanum_twin.io.files import atomic_write, float_table_csv, toml_value
from mecanum_twin.io.tomlfile import InputError

MAX_VOLTAGE_V = 1000.0      # |U| above this is plainly wrong (a unit mix-up: mV, raw PWM counts)
GAP_THRESHOLD_S = 0.5       # a time step longer than this splits the log into segments (metadata gap_threshold)
ABSOLUTE_TIME_S = 1e8       # a first t at or above this (1973 as a Unix time) is an absolute timestamp
POSE_OFFSETS = {"paper": 0.0, "x_axis": math.pi / 2}   # theta (eq. 1) = logged angle + offset

REQUIRED = ("t",)
# The held inputs: Log attribute -> its columns, in the order they are written; finite in every row
INPUTS = {
    "U": ("U1", "U2", "U3", "U4"),                    # motor voltages [V]
    "w_cmd": ("w_cmd1", "w_cmd2", "w_cmd3", "w_cmd4"),  # wheel-speed setpoints [rad/s]
    "twist_cmd": ("vx_cmd", "vy_cmd", "wz_cmd"),      # body twist in the robot frame [m/s, m/s, rad/s]
}
# Log.inputs: what drives the log's robot, by its input group (the first given wins), or "none"
INPUT_KINDS = {"U": "voltage", "w_cmd": "wheel_speed", "twist_cmd": "twist"}
INPUT_NAMES = {"voltage": "voltages", "wheel_speed": "wheel-speed commands", "twist": "twist commands",
               "none": "no inputs, only wheel motion"}
WHEEL_MOTION = ("w", "phi")       # what an encoder-only log (no input group) must have
# Measured signals: Log attribute -> its columns, in the order they are written; a group is given whole or not at all
GROUPS = {
    "w": ("w1", "w2", "w3", "w4"),
    "phi": ("phi1", "phi2", "phi3", "phi4"),
    "pose": ("x", "y", "theta"),
    "i": ("i1", "i2", "i3", "i4"),
    "payload_mass": ("payload_mass",),
}
UNITS = {"t": "s", "U": "V", "w_cmd": "rad/s", "twist_cmd": "m/s, m/s, rad/s", "w": "rad/s", "phi": "rad", "x": "m", "y": "m", "theta": "rad", "i": "A",
         "payload_mass": "kg"}
ALL_GROUPS = {**INPUTS, **GROUPS}
COLUMNS = REQUIRED + tuple(c for cols in ALL_GROUPS.values() for c in cols)
ALLOWED_INPUTS = ("voltages U1..U4, wheel-speed commands w_cmd1..w_cmd4, a twist command vx_cmd, vy_cmd, wz_cmd, "
                  "or (an encoder-only log) wheel motion w1..w4 or phi1..phi4")


def input_kinds(given) -> tuple[str, ...]:
    """The input kinds (:data:`INPUT_KINDS`) whose group is among ``given`` (group names), in their order."""
    return tuple(kind for name, kind in INPUT_KINDS.items() if name in given)


def check_groups(src: str, given) -> None:
    """One line unless the groups ``given`` (names of :data:`ALL_GROUPS`) drive or at least show wheel motion."""
    if not input_kinds(given) and not any(g in given for g in WHEEL_MOTION):
        raise LogError(f"{src}: neither voltages, commands nor wheel motion; allowed: {ALLOWED_INPUTS}")


class LogError(InputError):
    """A bad log, topic map or bag; ``str()`` is the one-line message (file, row or column, what is allowed)."""


# --- metadata: one declaration per key ----------------------------------------------------------------
@dataclass(frozen=True)
class MetaKey:
    kind: type                 # str, float, int, dict or list (a float key takes an integer too)
    doc: str
    choices: tuple = ()
    positive: bool = False


METADATA = {
    "robot": MetaKey(str, "the robot's name"),
    "notes": MetaKey(str, "free text"),
    "pose_convention": MetaKey(str, "what the logged angle is: `paper` (heading of y_c, eq. 1) or `x_axis` "
                                    "(heading of the robot's x axis, as ROS yaw); read as theta = angle + pi/2",
                               choices=tuple(POSE_OFFSETS)),
    "voltage_source": MetaKey(str, "whether U is the measured terminal voltage or the commanded one",
                              choices=("measured", "commanded")),
    "gap_threshold": MetaKey(float, "s; a time step longer than this splits the log (default 0.5)",
                             positive=True),
    "t_offset": MetaKey(float, "s; the absolute (Unix) time of t = 0, set when absolute times are shifted"),
    "ignore_columns": MetaKey(list, "extra columns to skip (any other unknown column is an error)"),
    "bag": MetaKey(str, "the ROS 2 bag the log was converted from (log convert)"),
    # provenance of a log the twin writes (run --log-out); replay applies disturbance and events when present
    "scenario": MetaKey(str, "the scenario's name"),
    "scenario_file": MetaKey(str, "the scenario's file"),
    "plant": MetaKey(str, "the plant that made the log", choices=("ideal", "mujoco")),
    "method": MetaKey(str, "the controller preset"),
    "seed": MetaKey(int, "the scenario's seed"),
    "control_period": MetaKey(float, "s", positive=True),
    "integration_step": MetaKey(float, "s; the scenario's plant step (replay steps the plant at it)", positive=True),
    "plant_options": MetaKey(dict, "the scenario's [plant_options] table (replay passes the replayed plant's on)"),
    "params": MetaKey(dict, "the plant's parameters (a Params table)"),
    "sensing": MetaKey(dict, "the scenario's [sensing] table"),
    "disturbance": MetaKey(dict, "the scenario's [disturbance] table"),
    "events": MetaKey(list, "the scenario's events (disturbance and payload changes)"),
    "status": MetaKey(str, "how the twin's run ended (run --log-out): its rows are what it computed",
                      choices=("complete", "diverged", "interrupted")),
    "excitation": MetaKey(dict, "how an identification program was made (logs.excite): mode, kind, band or clock, "
                                "amplitudes, parts, supply, bounds"),
}


def check_metadata(src: str, key: str, value, where: str = "") -> None:
    """Raise a one-line :class:`LogError` unless ``key = value`` is a known metadata key with a good value."""
    at = f"{src}: {where + ': ' if where else ''}metadata key {key!r}"
    spec = METADATA.get(key)
    if spec is None:
        raise LogError(f"{src}: {where + ': ' if where else ''}unknown metadata key {key!r}; allowed: "
                       f"{', '.join(METADATA)}")
    kinds = (int, float) if spec.kind is float else (spec.kind,)
    if isinstance(value, bool) or not isinstance(value, kinds):
        raise LogError(f"{at}: expected {'a number' if spec.kind is float else spec.kind.__name__}, "
                       f"got {type(value).__name__} {value!r}")
    if spec.choices and value not in spec.choices:
        raise LogError(f"{at}: unknown value {value!r}; allowed: {', '.join(spec.choices)}")
    if spec.kind is float and not math.isfinite(value):
        raise LogError(f"{at}: {value!r}; allowed: a finite number")
    if spec.positive and not value > 0:
        raise LogError(f"{at}: {value!r}; allowed: a number > 0")
    if key == "ignore_columns" and not all(isinstance(c, str) for c in value):
        raise LogError(f"{at}: {value!r}; allowed: a list of column names")


def _parse_metadata(src: str, lines: list[str]) -> dict:
    meta: dict = {}
    for n, line in enumerate(lines, 1):
        body = line.strip()[1:].strip()
        if not body:
            continue
        try:
            entry = tomllib.loads(body)
        except tomllib.TOMLDecodeError as exc:
            raise LogError(f"{src}: line {n}: metadata is not `# key = value` with a TOML value: {exc}") from None
        for key, value in entry.items():
            if key in meta:
                raise LogError(f"{src}: line {n}: metadata key {key!r} given twice; allowed: once")
            check_metadata(src, key, value, f"line {n}")
            meta[key] = value
    return meta


# --- the Log ------------------------------------------------------------------------------------------
def derive_speeds(t: np.ndarray, phi: np.ndarray, segments=None) -> np.ndarray:
    """Wheel speeds [rad/s] from encoder angles [rad], (N, 4): per wheel and per segment (row ranges; no
    difference spans a gap), ``np.gradient`` over the sample times where that wheel's angle was sampled
    (second-order central differences for irregular spacing, second-order one-sided at the ends; first order
    with two samples), so a quadratic ``phi(t)`` gives its exact derivative. Rows without an angle, or alone
    in their segment, get NaN."""
    w = np.full(phi.shape, np.nan)
    for a, b in segments or ((0, len(t)),):
        for j in range(phi.shape[1]):
            ok = np.flatnonzero(np.isfinite(phi[a:b, j])) + a
            if ok.size >= 2:
                w[ok, j] = np.gradient(phi[ok, j], t[ok], edge_order=2 if ok.size >= 3 else 1)
    return w


def unwrap_heading(theta: np.ndarray) -> np.ndarray:
    """``np.unwrap`` over the sampled (finite) headings: a step between consecutive samples larger than pi in
    size is a wrapped angle, and a multiple of 2 pi is added from there on. NaN rows stay NaN."""
    out = np.array(theta, float)
    ok = np.isfinite(out)
    out[ok] = np.unwrap(out[ok])
    return out


def split_segments(t: np.ndarray, gap: float) -> tuple[tuple[int, int], ...]:
    """Row ranges ``[start, stop)`` between time steps longer than ``gap`` [s]."""
    cuts = (np.flatnonzero(np.diff(t) > gap) + 1).tolist()
    bounds = [0, *cuts, len(t)]
    return tuple((a, b) for a, b in zip(bounds[:-1], bounds[1:]))


_HELD_RULE = "t and every input column given, U1..U4, w_cmd1..w_cmd4 or vx_cmd, vy_cmd, wz_cmd, are required"


def _held(cols) -> list[str]:
    """The columns among ``cols`` that must be finite in every row: ``t`` and the input groups'."""
    return [c for c in REQUIRED + tuple(c for g in INPUTS.values() for c in g) if c in cols]


def check_values(src: str, cols: dict, where: Callable[[int], str]) -> None:
    """The value checks every log passes, on its columns by name; ``where(k)`` names row ``k``."""
    t = cols["t"]
    if len(t) < 2:
        raise LogError(f"{src}: {len(t)} sample{'s' * (len(t) != 1)}; allowed: at least 2 rows")
    for name in _held(cols):
        bad = np.flatnonzero(~np.isfinite(cols[name]))
        if bad.size:
            raise LogError(f"{src}: {where(bad[0])}: column {name} is {float(cols[name][bad[0]])!r}; allowed: a finite "
                           f"number in every row ({_HELD_RULE})")
    back = np.flatnonzero(~(np.diff(t) > 0))
    if back.size:
        k = back[0] + 1
        raise LogError(f"{src}: {where(k)}: t = {float(t[k])!r} after t = {float(t[k - 1])!r}; allowed: strictly "
                       "increasing times")
    for name, v in cols.items():
        bad = np.flatnonzero(np.isinf(v))
        if bad.size:
            raise LogError(f"{src}: {where(bad[0])}: column {name} is {float(v[bad[0]])!r}; allowed: a finite number "
                           "(or empty/nan where not sampled)")
    for name in (c for c in INPUTS["U"] if c in cols):
        bad = np.flatnonzero(np.abs(cols[name]) > MAX_VOLTAGE_V)
        if bad.size:
            raise LogError(f"{src}: {where(bad[0])}: column {name} = {float(cols[name][bad[0]])!r} V; allowed: "
                           f"|U| <= {MAX_VOLTAGE_V:g} V")
    if "payload_mass" in cols:
        bad = np.flatnonzero(cols["payload_mass"] < 0)
        if bad.size:
            raise LogError(f"{src}: {where(bad[0])}: column payload_mass = {float(cols['payload_mass'][bad[0]])!r} kg; "
                           "allowed: >= 0")


@dataclass
class Log:
    """A robot log in the paper's conventions. ``t`` (N,) [s]; its inputs, each held over ``[t_k, t_{k+1})`` and
    each optional: ``U`` (N, 4) motor voltages [V], ``w_cmd`` (N, 4) wheel-speed setpoints [rad/s],
    ``twist_cmd`` (N, 3) a body twist ``(v_x, v_y, omega)`` in the robot frame of eq. (1) [m/s, m/s, rad/s]
    (:attr:`inputs` says which drives it; a log without any has wheel motion). Measured, optional: ``w`` (N, 4) [rad/s], ``phi`` (N, 4) [rad], ``pose`` (N, 3) ``x, y, theta`` [m, m, rad] (eq. 1),
    ``i`` (N, 4) [A], ``payload_mass`` (N,) [kg], NaN where not sampled. ``segments``: row ranges
    ``[start, stop)`` split at gaps longer than ``metadata["gap_threshold"]`` (default
    :data:`GAP_THRESHOLD_S`), computed when not given. ``w_derived``: ``w`` was derived from ``phi``
    (:func:`derive_speeds`), so it is not written."""

    t: np.ndarray
    U: np.ndarray | None = None
    w: np.ndarray | None = None
    phi: np.ndarray | None = None
    pose: np.ndarray | None = None
    i: np.ndarray | None = None
    payload_mass: np.ndarray | None = None
    metadata: dict = field(default_factory=dict)
    segments: tuple[tuple[int, int], ...] | None = None
    w_derived: bool = False
    w_cmd: np.ndarray | None = None
    twist_cmd: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.t = np.asarray(self.t, float).reshape(-1)
        n = len(self.t)
        for name, cols in ALL_GROUPS.items():
            v = getattr(self, name)
            if v is None:
                continue
            v = np.asarray(v, float)
            shape = (n,) if len(cols) == 1 else (n, len(cols))
            if v.shape != shape:
                raise LogError(f"log: {name} has shape {v.shape}; allowed: {shape} for {n} times")
            setattr(self, name, v)
        check_groups("log", [name for name in ALL_GROUPS if getattr(self, name) is not None])
        for key, value in self.metadata.items():
            check_metadata("log", key, value)
        check_values("log", self.columns(), lambda k: f"row {k}")
        if self.segments is None:
            self.segments = split_segments(self.t, self.metadata.get("gap_threshold", GAP_THRESHOLD_S))

    def __len__(self) -> int:
        return len(self.t)

    @property
    def input_kinds(self) -> tuple[str, ...]:
        """Every input the log holds, of ``voltage``, ``wheel_speed``, ``twist`` (in that order)."""
        return input_kinds([name for name in INPUTS if getattr(self, name) is not None])

    @property
    def inputs(self) -> str:
        """What drives the log's robot: ``voltage`` (``U``), else ``wheel_speed`` (``w_cmd``), else ``twist``
        (``twist_cmd``), else ``none`` (an encoder-only log: wheel motion, nothing commanding it)."""
        kinds = self.input_kinds
        return kinds[0] if kinds else "none"

    @property
    def command(self) -> str | None:
        """The command group a speed-commanded replay would use: ``wheel_speed`` where ``w_cmd`` is given (a
        twist beside it is checked against it), else ``twist``, else None."""
        return next((k for k in self.input_kinds if k != "voltage"), None)

    @property
    def voltage_and_command(self) -> bool:
        """Both voltages and a command group are given (replay may use either)."""
        return self.U is not None and self.command is not None

    def require_voltage(self, src: str, what: str) -> None:
        """One line (:class:`LogError`) unless the log has voltages: ``what`` (e.g. ``replay``) needs them."""
        if self.U is None:
            raise LogError(f"{src}: has no voltages (it has {INPUT_NAMES[self.inputs]}); {what} drives the plant "
                           "by the voltages U1..U4, and wheel-speed or twist commands need a motor driver this "
                           "version does not have; allowed: a log with U1..U4")

    def columns(self, written: bool = False) -> dict[str, np.ndarray]:
        """Column name -> values, in the file's order (``written``: without a derived ``w``)."""
        cols = {"t": self.t}
        for name, names in ALL_GROUPS.items():
            v = getattr(self, name)
            if v is None or (written and name == "w" and self.w_derived):
                continue
            cols.update({c: (v if v.ndim == 1 else v[:, j]) for j, c in enumerate(names)})
        return cols

    def slice(self, start: int, stop: int) -> "Log":
        """Rows ``[start, stop)`` as a log of their own (one segment, its own derived speeds kept)."""
        opt = {name: (None if getattr(self, name) is None else getattr(self, name)[start:stop]) for name in ALL_GROUPS}
        return Log(self.t[start:stop], metadata=dict(self.metadata), segments=((0, stop - start),),
                   w_derived=self.w_derived, **opt)


# --- reading and writing ------------------------------------------------------------------------------
def _read_text(path: Path) -> str:
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise LogError(f"{path}: log not found") from None
    except OSError as exc:
        raise LogError(f"{path}: cannot read: {exc.strerror or exc}") from None
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise LogError(f"{path}: not a CSV log: not UTF-8 text ({exc.reason} at byte {exc.start})") from None


def _column(src: str, name: str, cells: list[str], line_of: list[int], required: bool) -> np.ndarray:
    try:
        return np.array(cells, dtype=float)       # numpy's parse is correctly rounded: repr round-trips
    except ValueError:
        pass
    out = np.empty(len(cells))
    for k, cell in enumerate(cells):
        s = cell.strip()
        if not s:
            if required:
                raise LogError(f"{src}: line {line_of[k]}: column {name} is empty; allowed: a finite number in "
                               f"every row ({_HELD_RULE})")
            out[k] = np.nan
            continue
        try:
            out[k] = float(s)
        except ValueError:
            raise LogError(f"{src}: line {line_of[k]}: column {name}: {s!r} is not a number") from None
    return out


def read_log(path, *, gap_threshold: float | None = None) -> Log:
    """Read a CSV log (docs/logs.md). Absolute times are shifted to start at 0 (``t_offset`` keeps the shift);
    an ``x_axis`` pose is turned into the paper's ``theta`` (and ``pose_convention`` set to ``paper``); the
    heading is unwrapped; ``w`` is derived from ``phi`` when only angles are given. ``gap_threshold`` [s]
    overrides the metadata's (and is kept in it). Every problem is a one-line :class:`LogError`."""
    path = Path(path)
    src = str(path)
    lines = _read_text(path).splitlines()
    n_meta = 0          # the leading block of metadata (and blank) lines
    while n_meta < len(lines) and (not lines[n_meta].strip() or lines[n_meta].lstrip().startswith("#")):
        n_meta += 1
    meta = _parse_metadata(src, lines[:n_meta])
    if gap_threshold is not None:
        check_metadata(src, "gap_threshold", gap_threshold, "gap_threshold option")
        meta["gap_threshold"] = gap_threshold
    body = lines[n_meta:]
    first = next((k for k, line in enumerate(body) if line.strip()), None)
    if first is None:
        raise LogError(f"{src}: no header row; allowed: a header naming t, U1..U4 (or a command group, or wheel "
                       "motion) and optional columns")
    header_line, data = n_meta + first + 1, body[first + 1:]
    header = [h.strip() for h in next(csv.reader([body[first]]))]
    cols_at = _header_columns(src, header, header_line, meta.get("ignore_columns", []))
    table = _fast_table(data, len(header))
    if table is not None:
        line_of = [n for n, line in enumerate(data, header_line + 1) if line.strip()]
        cols = {name: table[:, j].copy() for name, j in cols_at.items()}
    else:                # the careful path: finds the first bad cell, reads empty optional cells as NaN
        cols, line_of = _slow_columns(src, data, header_line, header, cols_at)
    check_values(src, cols, lambda k: f"line {line_of[k]}")
    return _log_from_columns(src, cols, meta)


def _fast_table(data: list[str], width: int) -> np.ndarray | None:
    """The numbers of a well-formed body through numpy's C reader (correctly rounded, as ``float``), or None
    when anything is unusual (an empty or quoted cell, a short row, text): the careful path then says where."""
    if not any(line.strip() for line in data):
        return np.empty((0, width))
    try:
        table = np.loadtxt(data, delimiter=",", comments=None, ndmin=2, dtype=float)
    except ValueError:
        return None
    return table if table.shape[1] == width else None


def _slow_columns(src, data, header_line, header, cols_at):
    rows, line_of = [], []
    for n, row in enumerate(csv.reader(data), header_line + 1):
        if row and any(c.strip() for c in row):
            rows.append(row)
            line_of.append(n)
    for row, n in zip(rows, line_of):
        if len(row) != len(header):
            raise LogError(f"{src}: line {n}: {len(row)} cells; allowed: {len(header)}, one per header column")
    held = _held(cols_at)
    cols = {name: _column(src, name, [r[j] for r in rows], line_of, name in held) for name, j in cols_at.items()}
    return cols, line_of


def _header_columns(src: str, header: list[str], line: int, ignore: list) -> dict[str, int]:
    at = {}
    for j, name in enumerate(header):
        if name in at:
            raise LogError(f"{src}: line {line}: column {name!r} appears twice; allowed: once")
        if name not in COLUMNS and name not in ignore:
            raise LogError(f"{src}: line {line}: unknown column {name!r}; allowed: {', '.join(COLUMNS)} (list "
                           "others in the metadata's ignore_columns to skip them)")
        if name in COLUMNS:
            at[name] = j
    if "t" not in at:
        raise LogError(f"{src}: line {line}: no column t; required: t, U1..U4 (or a command group, or wheel motion)")
    for group in INPUTS.values():
        given = [c for c in group if c in at]
        if given and len(given) != len(group):
            missing = [c for c in group if c not in at]
            raise LogError(f"{src}: line {line}: no column {', '.join(missing)} ({', '.join(given)} given); "
                           f"required: all of {', '.join(group)} or none")
    for group in GROUPS.values():
        given = [c for c in group if c in at]
        if given and len(given) != len(group):
            raise LogError(f"{src}: line {line}: columns {', '.join(given)} without "
                           f"{', '.join(c for c in group if c not in at)}; allowed: all of {', '.join(group)} or none")
    check_groups(f"{src}: line {line}", [name for name, group in ALL_GROUPS.items() if group[0] in at])
    return {c: at[c] for c in COLUMNS if c in at}     # the canonical order


def _log_from_columns(src: str, cols: dict, meta: dict) -> Log:
    t = cols["t"]
    if t[0] >= ABSOLUTE_TIME_S:      # an absolute timestamp: t - t0 is exact (Sterbenz) for t0 <= t <= 2 t0
        meta["t_offset"] = meta.get("t_offset", 0.0) + float(t[0])
        t = t - t[0]

    def group(name):
        names = ALL_GROUPS[name]
        if names[0] not in cols:
            return None
        return cols[names[0]] if len(names) == 1 else np.column_stack([cols[c] for c in names])

    pose = group("pose")
    if pose is not None:
        offset = POSE_OFFSETS[meta.get("pose_convention", "paper")]
        pose[:, 2] = unwrap_heading(pose[:, 2] + offset if offset else pose[:, 2])
    if "pose_convention" in meta:
        meta["pose_convention"] = "paper"
    w, phi = group("w"), group("phi")
    derived = w is None and phi is not None
    if derived:
        w = derive_speeds(t, phi, split_segments(t, meta.get("gap_threshold", GAP_THRESHOLD_S)))
    return Log(t, group("U"), w=w, phi=phi, pose=pose, i=group("i"), payload_mass=group("payload_mass"),
               metadata=meta, w_derived=derived, w_cmd=group("w_cmd"), twist_cmd=group("twist_cmd"))


def log_text(log: Log) -> str:
    """The file's text: metadata lines (known keys in their declared order), header, rows at full precision."""
    keys = [k for k in METADATA if k in log.metadata]
    head = "".join(f"# {k} = {toml_value(log.metadata[k])}\n" for k in keys)
    cols = log.columns(written=True)
    return head + float_table_csv(list(cols), np.column_stack(list(cols.values())))


def write_log(path, log: Log) -> None:
    """Write ``log`` atomically (``files.atomic_write``): :func:`read_log` gives back the same doubles."""
    atomic_write(path, log_text(log))
