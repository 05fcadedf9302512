"""Sweep files (TOML): read and validate one into a :class:`Sweep` (docs/sweeps.md lists every key).

A sweep names a base scenario, the methods and plants, and the scenario keys to vary:

* ``[set]``: keys fixed for every run (e.g. a shorter ``duration``);
* ``[grid]``: one axis per key (a list, or a range ``{start, stop, step}`` / ``{start, stop, num, log}``);
  the axes are crossed;
* ``[zip]`` (or ``[[zip]]`` for several groups): keys whose lists advance together, one axis per group,
  crossed with the grid;
* ``[monte_carlo]``: ``count`` draws of the keys in ``[monte_carlo.draws]`` (uniform, normal, log-uniform;
  ``relative = true`` multiplies the base scenario's value) at every grid point.

Keys are the scenario's dotted keys (``params.eps``, ``plant_params.k_a``) with list indices where the base
scenario has a list (``events[0].mass``). Errors are :class:`SweepError`, one line naming the file and the key.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mecanum_twin.data import SCENARIO_DIR
from mecanum_twin.io.tomlfile import (MAX_RUNS, InputError, check_bool, check_int, check_name, check_number,
    check_plan_size, check_str, flatten)
from mecanum_twin.io.tomlfile import read_toml as _read_toml
from mecanum_twin.plants import PLANTS
from mecanum_twin.blocks.methods import METHODS as PRESET_METHODS
from mecanum_twin.sim.scenario import METHODS, scenario_path

SWEEP_DIR = SCENARIO_DIR / "sweeps"   # the shipped sweep files

# The pose-measurement noise key, the one place sweeps, tests and benchmarks name it.
POSE_NOISE_KEY = "sensing.noise_std"

# Batches when the file gives no batch_size: at most MAX_BATCH runs, and at least MIN_BATCHES batches in all
# where the sweep has that many runs, so that many workers share even a small sweep. A rule of the sweep alone
# (not of the machine's cores), so the plan is the same wherever it runs or resumes.
MAX_BATCH, MIN_BATCHES = 250, 8
DISTRIBUTIONS = {"uniform": ("low", "high"), "normal": ("mean", "std"), "log-uniform": ("low", "high")}
_RANGE_KEYS = {"start", "stop", "step", "num", "log"}
_TOP = {"name", "description", "base", "methods", "plants", "seed", "batch_size", "set", "grid", "zip",
        "monte_carlo"}
# set by the sweep itself, per run: varying them would fight it
_RESERVED = {"method": "methods", "plant": "plants", "seed": "seed"}
_KEY_RE = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\[\d+\])*(\.[A-Za-z_][A-Za-z0-9_]*(\[\d+\])*)*")


class SweepError(InputError):
    """Bad sweep input; ``str()`` is the one-line message for the user."""


@dataclass(frozen=True)
class Draw:
    """One Monte Carlo key: ``dist`` with its two parameters (``a``, ``b`` = low, high or mean, std)."""

    key: str
    dist: str
    a: float
    b: float
    relative: bool = False


@dataclass
class Sweep:
    name: str
    source: str                  # the sweep file, as the user named it (error messages)
    text: str                    # the file itself (sweep.json keeps it)
    base: str                    # as written in the file
    base_path: Path
    base_raw: dict               # the base scenario's TOML table
    methods: list[str]
    plants: list[str]
    seed: int
    batch_size: int | None      # None: the MAX_BATCH / MIN_BATCHES rule
    set: dict[str, Any]          # dotted key -> value
    axes: list[dict[str, list]]  # one dict per axis (a grid key, or a zip group): key -> values, equal lengths
    mc_count: int                # Monte Carlo draws per grid point (1 when there are none)
    draws: list[Draw]
    description: str = ""
    origin: dict[str, str] = field(default_factory=dict)   # key -> where the file gives it (grid.params.eps)
    raw: dict = field(default_factory=dict, repr=False)
    max_runs: int = field(default=MAX_RUNS, repr=False)   # the plan-size limit it was loaded with (expand keeps it)

    def fix(self, key: str, value, where: str = "--set") -> None:
        """Fix ``key`` for every run, as ``[set]`` does (``--set KEY=VALUE``); a key the file varies is an error."""
        _check_key(where, key, key)
        if key in self.origin and not self.origin[key].startswith(("set.", "--set")):
            raise SweepError(f"{where}: {key}: the sweep file varies it ({self.origin[key]}); fix it there instead")
        self.set[key] = value
        self.origin[key] = f"{where} {key}"

    @property
    def varied(self) -> list[str]:
        """The varied keys in column order: grid and zip keys (axis order), then the Monte Carlo keys."""
        return [k for ax in self.axes for k in ax] + [d.key for d in self.draws]


def _err(src, key, msg) -> SweepError:
    return SweepError(f"{src}: {key}: {msg}" if key else f"{src}: {msg}")


# ------------------------------------------------------------------ lookups
def resolve_sweep(name: str | Path) -> Path:
    """A sweep file: a path, or the name of a shipped one (``payload_mass`` -> SWEEP_DIR/payload_mass.toml)."""
    p = Path(name)
    if p.is_file() or "/" in str(name) or str(name).endswith(".toml"):
        return p
    shipped = SWEEP_DIR / f"{name}.toml"
    return shipped if shipped.is_file() else p


def shipped_sweeps() -> list[str]:
    return sorted(p.stem for p in SWEEP_DIR.glob("*.toml"))


def resolve_base(src: str, base: str, sweep_dir: Path) -> Path:
    """The base scenario: a shipped name (``circle``, via :func:`mecanum_twin.sim.scenario.scenario_path`) or a
    path, relative to the sweep file's folder."""
    if "/" in base or base.endswith(".toml"):
        p = Path(base)
        p = p if p.is_absolute() else sweep_dir / p
        if not p.is_file():
            raise _err(src, "base", f"scenario file {p} not found")
        return p
    p = scenario_path(base)
    if not p.is_file():
        names = sorted(q.stem for q in SCENARIO_DIR.glob("*.toml"))
        raise _err(src, "base", f"unknown scenario {base!r}; allowed: a path to a .toml file or one of "
                                f"{', '.join(names)}")
    return p


def read_toml(path: Path, what: str) -> tuple[dict, str]:
    return _read_toml(path, SweepError, what)


# ------------------------------------------------------------------ validation helpers (tomlfile's shared checks)
def _number(src, key, v, positive=False):
    """``v`` itself (an integer stays one: an integer range gives integers) once it is a finite number."""
    check_number(SweepError, src, key, v, lo=0.0 if positive else None, lo_open=positive)
    return v


def _int(src, key, v, lo) -> int:
    return check_int(SweepError, src, key, v, lo=lo)


def _check_key(src, where, key) -> str:
    if not _KEY_RE.fullmatch(key):
        raise _err(src, where, "not a scenario key; allowed: dotted names with list indices, e.g. params.eps, "
                               "events[0].mass")
    top = re.split(r"[.\[]", key, maxsplit=1)[0]
    if top in _RESERVED:
        raise _err(src, where, f"set by the sweep itself; use the sweep's {_RESERVED[top]!r} key")
    return key


def _flatten(src, where, table: dict, is_leaf) -> dict[str, Any]:
    """Nested TOML tables -> dotted keys (``[grid.params] eps = [...]`` is ``"params.eps"``); ``is_leaf(v)``
    says which tables are values (a range, a draw), not namespaces. A key given twice (quoted and nested) is an
    error: a key may appear once."""
    return flatten(SweepError, src, where, table, is_leaf)


def _range(src, where, spec: dict, max_runs: int = MAX_RUNS) -> list:
    """``{start, stop, step}`` (stop included when on the grid) or ``{start, stop, num[, log]}``; its length is
    checked against ``max_runs`` before the list is built."""
    bad = set(spec) - _RANGE_KEYS
    if bad:
        raise _err(src, f"{where}.{sorted(bad)[0]}", f"unknown key; allowed: {', '.join(sorted(_RANGE_KEYS))}")
    for req in ("start", "stop"):
        if req not in spec:
            raise _err(src, f"{where}.{req}", "required in a range (start, stop and step or num)")
    a, b = _number(src, f"{where}.start", spec["start"]), _number(src, f"{where}.stop", spec["stop"])
    if ("step" in spec) == ("num" in spec):
        raise _err(src, where, "a range needs exactly one of step and num")
    log = check_bool(SweepError, src, f"{where}.log", spec.get("log", False))
    if "step" in spec:
        if log:
            raise _err(src, f"{where}.log", "only with num (num values spaced evenly on a log scale)")
        h = _number(src, f"{where}.step", spec["step"], positive=True)
        if b < a:
            raise _err(src, f"{where}.stop", f"{b!r} is below start {a!r}")
        n = int(math.floor((b - a) / h + 1e-9)) + 1
        check_plan_size(SweepError, src, where, n, max_runs, "values in this range (each a run or more)")
        ints = all(isinstance(x, int) for x in (spec["start"], spec["step"]))
        return [a + i * h if ints else float(a + i * h) for i in range(n)]
    n = check_plan_size(SweepError, src, f"{where}.num", _int(src, f"{where}.num", spec["num"], 1), max_runs,
                        "values in this range (each a run or more)")
    if log and (a <= 0 or b <= 0):
        raise _err(src, where, f"a log range needs start and stop > 0, got {a!r}, {b!r}")
    return [float(x) for x in (np.geomspace if log else np.linspace)(a, b, n)]   # both ends exact


def _values(src, where, v, max_runs: int = MAX_RUNS) -> list:
    if isinstance(v, dict):
        return _range(src, where, v, max_runs)
    if not isinstance(v, list) or not v:
        raise _err(src, where, f"expected a non-empty list of values or a range table {{start, stop, step}}, "
                               f"got {v!r}")
    return v


def _draw(src, where, key, spec) -> Draw:
    if not isinstance(spec, dict):
        raise _err(src, where, f"expected a table {{dist = ..., ...}}, got {spec!r}")
    dist = spec.get("dist")
    if dist not in DISTRIBUTIONS:
        raise _err(src, f"{where}.dist", f"unknown value {dist!r}; allowed: {', '.join(DISTRIBUTIONS)}")
    pa, pb = DISTRIBUTIONS[dist]
    allowed = {"dist", "relative", pa, pb}
    for k in spec:
        if k not in allowed:
            raise _err(src, f"{where}.{k}", f"not a key of a {dist} draw; allowed: {', '.join(sorted(allowed))}")
    for req in (pa, pb):
        if req not in spec:
            raise _err(src, f"{where}.{req}", f"required for a {dist} draw")
    a, b = _number(src, f"{where}.{pa}", spec[pa]), _number(src, f"{where}.{pb}", spec[pb])
    if dist == "normal" and b < 0:
        raise _err(src, f"{where}.std", f"expected a number >= 0, got {b!r}")
    if dist != "normal" and not a < b:
        raise _err(src, f"{where}.high", f"{b!r} must be above low {a!r}")
    if dist == "log-uniform" and a <= 0:
        raise _err(src, f"{where}.low", f"a log-uniform draw needs low > 0, got {a!r}")
    rel = check_bool(SweepError, src, f"{where}.relative", spec.get("relative", False))
    return Draw(key, dist, float(a), float(b), rel)


def _names(src, key, v, allowed, default, every=None) -> list[str]:
    """``v`` as a list of names from ``allowed``; ``"all"``: ``every`` (default ``allowed``)."""
    if v is None:
        return [default]
    if v == "all":
        return list(allowed if every is None else every)
    if isinstance(v, str):
        v = [v]
    if not isinstance(v, list) or not v:
        raise _err(src, key, f"expected a non-empty list or \"all\"; allowed: {', '.join(allowed)}")
    for x in v:
        if x not in allowed:
            raise _err(src, key, f"unknown value {x!r}; allowed: {', '.join(allowed)} (or \"all\")")
    if len(set(v)) != len(v):
        raise _err(src, key, "lists a value twice")
    return list(v)


# ------------------------------------------------------------------ the file
def plan_size(sweep: Sweep) -> int:
    """The number of runs of ``sweep`` (plants x methods x grid points x draws), counted without building them."""
    return len(sweep.plants) * len(sweep.methods) * math.prod(len(next(iter(ax.values()))) for ax in sweep.axes) \
        * sweep.mc_count


def check_size(sweep: Sweep, max_runs: int | None = None) -> int:
    """:func:`plan_size`, or a :class:`SweepError` naming the count when it is above ``max_runs`` (default: the
    limit the sweep was loaded with)."""
    max_runs = sweep.max_runs if max_runs is None else max_runs
    lens = [len(next(iter(ax.values()))) for ax in sweep.axes]
    parts = [f"{len(sweep.plants)} plant(s)", f"{len(sweep.methods)} method(s)"]
    parts += [" x ".join(map(str, lens)) + " grid point(s)"] if lens else []
    parts += [f"{sweep.mc_count} draw(s)"] if sweep.draws else []
    return check_plan_size(SweepError, sweep.source, "", plan_size(sweep), max_runs, f"runs ({' x '.join(parts)})")


def load_sweep(path: str | Path, *, max_runs: int = MAX_RUNS) -> Sweep:
    """Read and validate a sweep file (a path or a shipped name). Raises :class:`SweepError`.

    This checks the sweep's own keys and counts its runs: more than ``max_runs`` (:data:`MAX_RUNS` unless
    raised, e.g. for a cluster) is refused before anything is built. :func:`mecanum_twin.studies.sweep.expand.expand`
    then builds every run's scenario, so a value the scenario rejects is reported before anything runs."""
    path = resolve_sweep(path)
    src = str(path)
    if not path.is_file() and not path.exists():
        raise SweepError(f"{src}: sweep file not found (shipped sweeps: {', '.join(shipped_sweeps())})")
    raw, text = read_toml(path, "sweep file")
    head = _head(src, raw, path)
    origins: list[tuple[str, str]] = []     # (where in the file, key), in file order
    fixed = _fixed(src, raw, origins)
    axes = _grid_axes(src, raw, max_runs, origins) + _zip_axes(src, raw, max_runs, origins)
    count, draws = _monte_carlo(src, raw.get("monte_carlo"), max_runs, origins)
    sweep = Sweep(**head, source=src, text=text, set=fixed, axes=axes, mc_count=count, draws=draws,
                  origin=_origin(src, origins), raw=raw, max_runs=max_runs)
    check_size(sweep, max_runs)
    return sweep


def _head(src: str, raw: dict, path: Path) -> dict[str, Any]:
    """The sweep's own keys (name, description, base, methods, plants, seed, batch_size), as :class:`Sweep`'s
    keyword arguments."""
    for k in raw:
        if k not in _TOP:
            raise _err(src, k, f"unknown key; allowed: {', '.join(sorted(_TOP))}")
    name = check_name(SweepError, src, "name", raw.get("name", path.stem))
    desc = check_str(SweepError, src, "description", raw.get("description", ""))
    if "base" not in raw:
        raise _err(src, "base", "required: the base scenario (a shipped name such as circle, or a path)")
    check_str(SweepError, src, "base", raw["base"])
    base_path = resolve_base(src, raw["base"], path.parent)
    base_raw, _ = read_toml(base_path, "scenario file")
    # "all": the paper's methods; kinematic when named (on a speed drive, expand.py)
    methods = _names(src, "methods", raw.get("methods"), list(PRESET_METHODS), base_raw.get("method", "rstsm-hgo"),
                     list(METHODS))
    plants = _names(src, "plants", raw.get("plants"), list(PLANTS), base_raw.get("plant", "ideal"))
    seed = _int(src, "seed", raw.get("seed", 0), 0)
    batch_size = _int(src, "batch_size", raw["batch_size"], 1) if "batch_size" in raw else None
    return dict(name=name, description=desc, base=raw["base"], base_path=base_path, base_raw=base_raw,
                methods=methods, plants=plants, seed=seed, batch_size=batch_size)


def _fixed(src: str, raw: dict, origins: list) -> dict[str, Any]:
    """``[set]``: the keys every run gets."""
    fixed = raw.get("set", {})
    if not isinstance(fixed, dict):
        raise _err(src, "set", "expected a table of scenario keys")
    fixed = _flatten(src, "set", fixed, lambda v: False)
    for k in fixed:
        origins.append((f"set.{_check_key(src, f'set.{k}', k)}", k))
    return fixed


def _grid_axes(src: str, raw: dict, max_runs: int, origins: list) -> list[dict[str, list]]:
    """``[grid]``: one axis per key."""
    axes: list[dict[str, list]] = []
    grid = raw.get("grid", {})
    if not isinstance(grid, dict):
        raise _err(src, "grid", "expected a table: scenario key = list of values or range")
    for k, v in _flatten(src, "grid", grid, lambda v: "start" in v).items():
        axes.append({_check_key(src, f"grid.{k}", k): _values(src, f"grid.{k}", v, max_runs)})
        origins.append((f"grid.{k}", k))
    return axes


def _zip_axes(src: str, raw: dict, max_runs: int, origins: list) -> list[dict[str, list]]:
    """``[zip]`` or ``[[zip]]``: one axis per group, whose keys have lists of one length."""
    axes: list[dict[str, list]] = []
    zips = raw.get("zip", [])
    groups = [zips] if isinstance(zips, dict) else zips
    if not isinstance(groups, list):
        raise _err(src, "zip", "expected a table (one group) or an array of tables ([[zip]], several groups)")
    for gi, group in enumerate(groups):
        where = "zip" if isinstance(zips, dict) else f"zip[{gi}]"
        if not isinstance(group, dict) or not group:
            raise _err(src, where, "expected a non-empty table: scenario key = list of values")
        ax = {}
        for k, v in _flatten(src, where, group, lambda v: "start" in v).items():
            ax[_check_key(src, f"{where}.{k}", k)] = _values(src, f"{where}.{k}", v, max_runs)
            origins.append((f"{where}.{k}", k))
        n0 = len(next(iter(ax.values())))
        for k, vals in ax.items():
            if len(vals) != n0:
                raise _err(src, f"{where}.{k}", f"has {len(vals)} values, the group's first key {n0}: zipped "
                                                "keys need lists of the same length")
        axes.append(ax)
    return axes


def _monte_carlo(src: str, mc, max_runs: int, origins: list) -> tuple[int, list[Draw]]:
    """``[monte_carlo]``: the draws per grid point and the keys drawn (1 and none without the table)."""
    count, draws = 1, []
    if mc is None:
        return count, draws
    if not isinstance(mc, dict):
        raise _err(src, "monte_carlo", "expected a table with count and draws")
    for k in mc:
        if k not in ("count", "draws"):
            raise _err(src, f"monte_carlo.{k}", "unknown key; allowed: count, draws")
    if "count" not in mc:
        raise _err(src, "monte_carlo.count", "required: the number of draws per grid point")
    count = check_plan_size(SweepError, src, "monte_carlo.count", _int(src, "monte_carlo.count", mc["count"], 1),
                            max_runs, "draws per grid point (each a run or more)")
    table = mc.get("draws")
    if not isinstance(table, dict) or not table:
        raise _err(src, "monte_carlo.draws", "required: a table of scenario key = {dist = ..., ...}")
    for k, spec in _flatten(src, "monte_carlo.draws", table, lambda v: "dist" in v).items():
        draws.append(_draw(src, f"monte_carlo.draws.{k}", _check_key(src, f"monte_carlo.draws.{k}", k), spec))
        origins.append((f"monte_carlo.draws.{k}", k))
    return count, draws


def _origin(src: str, origins: list[tuple[str, str]]) -> dict[str, str]:
    """Where each key is given (``grid.params.eps``), refusing a key given twice."""
    origin: dict[str, str] = {}
    for where, k in origins:
        if k in origin:
            raise _err(src, where, f"{k} is given twice (also as {origin[k]}); give each key once")
        origin[k] = where
    return origin
