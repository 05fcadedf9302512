"""Tune files (TOML): what to tune, on what, against which objective, with what budget (docs/tuning.md).

:func:`load_tune` reads and validates a file into a :class:`TuneSpec`; every error is a :class:`TuneError`
whose ``str()`` is one line naming the file, the key and what is allowed (the command prints it, exit 2).
The search space (:class:`Space`) maps DE's unit cube to gain values, linear or log, per axis or shared.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mecanum_twin.blocks import CONTROLLERS
from mecanum_twin.data import SCENARIO_DIR
from mecanum_twin.blocks import OBSERVERS
from mecanum_twin.io.tomlfile import (MAX_RUNS, InputError, check_choice, check_int, check_name, check_number,
    check_plan_size, check_str, check_table)
from mecanum_twin.io.tomlfile import flatten as _flatten
from mecanum_twin.io.tomlfile import read_toml as _read_toml
from mecanum_twin.model.params import VECTOR_PARAMS, Params
from mecanum_twin.blocks.drivers import GAINS as DRIVER_GAINS
from mecanum_twin.blocks.methods import PRESETS
from mecanum_twin.plants import PLANTS
from mecanum_twin.studies.reproduction.cases import PATHS   # the paper's experiment paths: the held-out default is those not tuned on
from mecanum_twin.blocks.methods import METHODS   # every preset, kinematic (on a speed drive) too
from mecanum_twin.sim.scenario import ScenarioError, duration_overrides, load_scenario, parse_value

# The gains a tune may change: the controllers' and observers' declared GAINS, never the robot's model (Table
# 1's masses, motor constants...), which is what the twin is for, not a knob. A method may change only its own
# blocks' (method_gains).
# A speed-driven method's tune may also change the motor drivers' gains (the lab's driver settings).
TUNABLE = tuple(dict.fromkeys([g for reg in (CONTROLLERS, OBSERVERS) for cls in reg.values() for g in cls.GAINS]
                              + list(DRIVER_GAINS)))
# How a 3-vector gain is tuned: one value for all axes, one for x and y plus one for theta, or one per axis.
AXES = {"shared": ((0, 1, 2),), "xy": ((0, 1), (2,)), "each": ((0,), (1,), (2,))}
AXIS_SUFFIX = {(0, 1, 2): "", (0, 1): "_xy", (2,): "_theta", (0,): "_x", (1,): "_y"}
SCALES = ("linear", "log")
AGGREGATES = ("mean", "max")
NOISE_DEFAULT = {"sensing.noise_std": [0.001, 0.001, 0.002]}   # 1 mm, 1 mm, 2 mrad (1 sigma)
TWIN_CHECK_S = 15.0   # s: the default length of a check on the MuJoCo twin (the last 10 s window starts at 5 s)

_TOP = {"name", "description", "method", "plant", "scenarios", "seed", "budget", "duration", "set", "parameters",
        "objective", "search", "validation"}
_PARAM_KEYS = {"name", "axes", "bounds", "scale"}
_SEARCH_KEYS = {"population", "strategy", "mutation", "recombination"}
_VALID_KEYS = {"held_out", "noise", "twin_duration"}
STRATEGIES = ("best1bin", "rand1bin", "currenttobest1bin", "best2bin", "rand2bin", "randtobest1bin")


class TuneError(InputError):
    """Bad tune input; ``str()`` is the one-line message for the user."""


@dataclass(frozen=True)
class Dim:
    """One coordinate of the search: the gain ``param`` on the axes ``axes`` (None: a scalar gain)."""

    param: str
    axes: tuple[int, ...] | None
    lo: float
    hi: float
    scale: str

    @property
    def label(self) -> str:
        return self.param + ("" if self.axes is None else AXIS_SUFFIX[self.axes])

    def value(self, u: float) -> float:
        """The gain at unit coordinate ``u`` in [0, 1]."""
        u = min(max(float(u), 0.0), 1.0)
        v = self.lo * (self.hi / self.lo) ** u if self.scale == "log" else self.lo + (self.hi - self.lo) * u
        return float(min(max(v, self.lo), self.hi))     # rounding must not step past a bound the scenario checks

    def unit(self, value: float) -> float:
        """The unit coordinate of ``value``, clipped to the bounds."""
        if self.scale == "log":
            u = math.log(value / self.lo) / math.log(self.hi / self.lo) if value > 0 else 0.0
        else:
            u = (value - self.lo) / (self.hi - self.lo)
        return min(max(u, 0.0), 1.0)


@dataclass(frozen=True)
class Space:
    dims: tuple[Dim, ...]

    @property
    def labels(self) -> list[str]:
        return [d.label for d in self.dims]

    def __len__(self) -> int:
        return len(self.dims)

    def values(self, u) -> list[float]:
        """Gain values (one per dim, the history's columns) at the unit point ``u``."""
        return [d.value(x) for d, x in zip(self.dims, u)]

    def param_values(self, values) -> dict[str, Any]:
        """``{param: value or 3-list}`` of a candidate's dim values (every axis of a tuned vector is set)."""
        out: dict[str, Any] = {}
        for d, v in zip(self.dims, values):
            if d.axes is None:
                out[d.param] = float(v)
            else:
                vec = out.setdefault(d.param, [math.nan] * 3)
                for a in d.axes:
                    vec[a] = float(v)
        return out

    def overrides(self, values) -> dict[str, Any]:
        """The candidate as scenario overrides (``{"params.c": [..], "params.eps": ..}``)."""
        return {f"params.{k}": v for k, v in self.param_values(values).items()}

    def start(self, params: Params) -> np.ndarray:
        """The unit point nearest ``params`` (a shared or xy dim takes the mean of its axes in its own scale)."""
        u = []
        for d in self.dims:
            v = getattr(params, d.param)
            if d.axes is not None:
                xs = [float(v[a]) for a in d.axes]
                v = math.exp(sum(map(math.log, xs)) / len(xs)) if d.scale == "log" and min(xs) > 0 else sum(xs) / len(xs)
            u.append(d.unit(float(v)))
        return np.array(u)


@dataclass(frozen=True)
class Objective:
    error: str = "max_xy_error"
    aggregate: str = "mean"
    effort: str = "chattering_index_V"
    effort_weight: float = 1e-5          # m per V
    voltage_limit: float | None = None   # V: a run whose peak voltage exceeds it is penalized


@dataclass(frozen=True)
class RunSpec:
    """One scenario of a tune: its file and the overrides every run of it gets (method, plant, [set])."""

    name: str
    path: str
    key: str                            # where the tune file names it (for error messages)


@dataclass
class TuneSpec:
    source: str
    name: str
    description: str
    method: str
    plant: str
    scenarios: list[RunSpec]
    seed: int
    budget: int
    population: int
    strategy: str
    mutation: tuple[float, float]
    recombination: float
    space: Space
    objective: Objective
    set_overrides: dict[str, Any]
    held_out: list[RunSpec]
    noise: dict[str, Any]
    twin_duration: float
    duration: float | None = None       # every run shortened to this (events move with it); None: as the files
    raw: dict = field(default_factory=dict, repr=False)

    @property
    def generations(self) -> int:
        return self.budget // self.population


# ------------------------------------------------------------------ validation helpers
def _err(src, key, msg) -> TuneError:
    return TuneError(f"{src}: {key}: {msg}")


def _num(src, key, v, *, lo=None, hi=None, lo_open=False, integer=False):
    """tomlfile's shared checks: an integer (``integer``) or a finite number, within the bounds."""
    if integer:
        return check_int(TuneError, src, key, v, lo=0 if lo is None else lo, hi=hi)
    return check_number(TuneError, src, key, v, lo=lo, hi=hi, lo_open=lo_open)


def _choice(src, key, v, allowed):
    return check_choice(TuneError, src, key, v, allowed)


def _table(src, key, v, allowed):
    return check_table(TuneError, src, key, v, allowed)


def _any_table(src, key, v) -> dict:
    if not isinstance(v, dict):
        raise _err(src, key, f"expected a table of scenario keys, got {type(v).__name__} {v!r}")
    return v


def flatten(table: dict, src: str = "", where: str = "") -> dict[str, Any]:
    """A nested TOML table as dotted keys (``{"sensing": {"noise_std": x}}`` -> ``sensing.noise_std``); a key
    given twice (quoted and nested) is a :class:`TuneError`: a key may appear once."""
    return _flatten(TuneError, src, where, table)


def scenario_path(name: str, base_dir: Path) -> Path:
    """A shipped scenario's name (``circle``) or a ``.toml`` path (relative to the tune file's folder)."""
    if name.endswith(".toml") or "/" in name:
        p = Path(name)
        return p if p.is_absolute() else base_dir / p
    return SCENARIO_DIR / f"{name}.toml"


def _scenario_list(src, key, v, base_dir, *, allow_empty=False) -> list[RunSpec]:
    if not isinstance(v, list) or (not v and not allow_empty) or not all(isinstance(s, str) for s in v):
        raise _err(src, key, f"expected a {'' if allow_empty else 'non-empty '}list of scenario names (shipped: "
                             f"{', '.join(sorted(p.stem for p in SCENARIO_DIR.glob('*.toml')))}) or .toml paths, "
                             f"got {v!r}")
    if len(set(v)) != len(v):
        raise _err(src, key, f"a scenario is named twice: {v!r}")
    out = []
    for i, s in enumerate(v):
        p = scenario_path(s, base_dir)
        if not p.is_file():
            raise _err(src, f"{key}[{i}]", f"scenario {s!r} not found ({p})")
        if any(o.name == p.stem for o in out):   # the name heads history.csv's columns
            raise _err(src, f"{key}[{i}]", f"two scenarios named {p.stem!r}; allowed: distinct file names")
        out.append(RunSpec(name=p.stem, path=str(p), key=f"{key}[{i}]"))
    return out


def _bounds(src, key, v, n, scale):
    """``[lo, hi]`` for all entries, or one ``[lo, hi]`` per entry."""
    rows = v if (isinstance(v, list) and v and all(isinstance(r, list) for r in v)) else [v] * n
    if len(rows) != n:
        raise _err(src, key, f"expected [lo, hi] or {n} pairs [[lo, hi], ...], got {v!r}")
    out = []
    for r in rows:
        if not isinstance(r, list) or len(r) != 2:
            raise _err(src, key, f"expected [lo, hi] or {n} pairs [[lo, hi], ...], got {v!r}")
        lo, hi = (_num(src, key, x) for x in r)
        if not lo < hi:
            raise _err(src, key, f"lower bound {lo!r} is not below the upper bound {hi!r}")
        if scale == "log" and lo <= 0:
            raise _err(src, key, f"log scale needs positive bounds, got lower bound {lo!r}")
        out.append((float(lo), float(hi)))
    return out


def method_gains(method: str) -> tuple[str, ...]:
    """The gains ``method``'s controller and observer read (their ``GAINS`` declarations; the observer's only where
    the controller reads its estimate), and a speed drive's the drivers': what a tune of it may change."""
    c, o = METHODS[method]
    ctrl = CONTROLLERS[c]
    return (ctrl.GAINS + (OBSERVERS[o].GAINS if ctrl.READS_ESTIMATE else ())
            + (DRIVER_GAINS if ctrl.DRIVE == "speed" else ()))


def _parameters(src, rows, method: str) -> Space:
    if not isinstance(rows, list) or not rows:
        raise _err(src, "parameters", "expected at least one [[parameters]] table (name, bounds, scale, axes)")
    dims, seen = [], set()
    for i, row in enumerate(rows):
        key = f"parameters[{i}]"
        _table(src, key, row, _PARAM_KEYS)
        if "name" not in row:
            raise _err(src, f"{key}.name", f"required; allowed: {', '.join(TUNABLE)}")
        name = _choice(src, f"{key}.name", row["name"], TUNABLE)
        used = method_gains(method)
        if name not in used:
            c, o = METHODS[method]
            raise _err(src, f"{key}.name", f"{name!r} is not used by method {method!r} (controller {c}, observer "
                                           f"{o}): it would not change a run; allowed: {', '.join(used)}")
        if name in seen:
            raise _err(src, f"{key}.name", f"{name!r} is tuned twice")
        seen.add(name)
        scale = _choice(src, f"{key}.scale", row.get("scale", "linear"), SCALES)
        if name in VECTOR_PARAMS:
            groups = AXES[_choice(src, f"{key}.axes", row.get("axes", "each"), list(AXES))]
        else:
            if "axes" in row:
                raise _err(src, f"{key}.axes", f"{name!r} is a scalar gain; axes applies to the 3-vector gains "
                                               f"({', '.join(n for n in TUNABLE if n in VECTOR_PARAMS)})")
            groups = (None,)
        if "bounds" not in row:
            raise _err(src, f"{key}.bounds", "required: [lo, hi], or one pair per tuned entry")
        bounds = _bounds(src, f"{key}.bounds", row["bounds"], len(groups), scale)
        dims += [Dim(name, g, lo, hi, scale) for g, (lo, hi) in zip(groups, bounds)]
    return Space(tuple(dims))


def _objective(src, table) -> Objective:
    from mecanum_twin.studies.tune.objective import EFFORTS, ERRORS

    t = _table(src, "objective", table, {"error", "aggregate", "effort", "effort_weight", "voltage_limit"})
    d = Objective()
    vl = t.get("voltage_limit")
    return Objective(
        error=_choice(src, "objective.error", t.get("error", d.error), list(ERRORS)),
        aggregate=_choice(src, "objective.aggregate", t.get("aggregate", d.aggregate), AGGREGATES),
        effort=_choice(src, "objective.effort", t.get("effort", d.effort), list(EFFORTS)),
        effort_weight=float(_num(src, "objective.effort_weight", t.get("effort_weight", d.effort_weight), lo=0.0)),
        voltage_limit=None if vl is None else float(_num(src, "objective.voltage_limit", vl, lo=0.0, lo_open=True)),
    )


# ------------------------------------------------------------------ the file
def read_toml(path: Path) -> dict:
    return _read_toml(path, TuneError)[0]


def load_tune(path: str | Path, *, plant: str | None = None, budget: int | None = None,
              max_runs: int = MAX_RUNS) -> TuneSpec:
    """Read and validate a tune file (a path, or a shipped tune's name: ``rstsm_hgo``); ``plant``/``budget``
    (the command's options) replace the file's. A search of more than ``max_runs`` runs (budget x scenarios;
    :data:`~mecanum_twin.io.tomlfile.MAX_RUNS` unless raised) is refused before anything is built."""
    path = Path(path)
    shipped = SCENARIO_DIR / "tune" / f"{path.name}.toml"
    if not path.exists() and len(path.parts) == 1 and path.suffix != ".toml" and shipped.is_file():
        path = shipped
    raw = read_toml(path)
    return build_tune(raw, str(path), path.resolve().parent, plant=plant, budget=budget, max_runs=max_runs)


def build_tune(raw: dict, src: str, base_dir: Path, *, plant=None, budget=None, max_runs: int = MAX_RUNS) -> TuneSpec:
    _table(src, "", raw, _TOP)
    name = check_name(TuneError, src, "name", raw.get("name", Path(src).stem))
    desc = check_str(TuneError, src, "description", raw.get("description", ""))
    if "method" not in raw:
        raise _err(src, "method", f"required; allowed: {', '.join(METHODS)}")
    method = _choice(src, "method", raw["method"], list(METHODS))
    plant = plant or _choice(src, "plant", raw.get("plant", "ideal"), list(PLANTS))   # --plant: argparse checks it
    if "scenarios" not in raw:
        raise _err(src, "scenarios", "required: the scenarios to tune on, e.g. [\"circle\", \"circle_load\"]")
    scenarios = _scenario_list(src, "scenarios", raw["scenarios"], base_dir)
    seed = _num(src, "seed", raw.get("seed", 0), lo=0, integer=True)
    space = _parameters(src, raw.get("parameters"), method)
    population, strategy, mutation, recombination = _search(src, raw.get("search", {}), len(space), len(scenarios),
                                                            max_runs)
    budget = _budget(src, raw, budget, population, len(scenarios), max_runs)
    duration = raw.get("duration")
    if duration is not None:
        duration = float(_num(src, "duration", duration, lo=0.0, lo_open=True))
    objective = _objective(src, raw.get("objective", {}))
    set_overrides = _set_overrides(src, raw.get("set", {}), space)
    held, noise, twin = _validation(src, raw.get("validation", {}), scenarios, base_dir)

    spec = TuneSpec(source=src, name=name, description=desc, method=method, plant=plant, scenarios=scenarios,
                    seed=int(seed), budget=int(budget), population=int(population), strategy=strategy,
                    mutation=mutation, recombination=recombination, space=space, objective=objective,
                    set_overrides=set_overrides, held_out=held, noise=noise, twin_duration=twin,
                    duration=duration, raw=raw)
    _check_scenarios(spec)
    return spec


def _search(src: str, table, n_dims: int, n_scenarios: int, max_runs: int) -> tuple:
    """``[search]``: population (its runs per generation within ``max_runs``), strategy, mutation (a dither
    range), recombination."""
    search = _table(src, "search", table, _SEARCH_KEYS)
    population = _num(src, "search.population", search.get("population", max(5, 4 * n_dims)), lo=5,
                      integer=True)
    per_generation = f"runs per generation ({population:,} candidates x {n_scenarios} scenario(s))"
    check_plan_size(TuneError, src, "search.population", population * n_scenarios, max_runs, per_generation)
    strategy = _choice(src, "search.strategy", search.get("strategy", "best1bin"), STRATEGIES)
    mut = search.get("mutation", [0.5, 1.0])
    if isinstance(mut, list):
        if len(mut) != 2:
            raise _err(src, "search.mutation", f"expected a number or [lo, hi] in [0, 2), got {mut!r}")
        mutation = tuple(float(_num(src, "search.mutation", m, lo=0.0, hi=1.999)) for m in mut)
        if mutation[0] > mutation[1]:
            raise _err(src, "search.mutation", f"dither range {mut!r} is reversed")
    else:
        m = float(_num(src, "search.mutation", mut, lo=0.0, hi=1.999))
        mutation = (m, m)
    recombination = float(_num(src, "search.recombination", search.get("recombination", 0.7), lo=0.0, hi=1.0))
    return population, strategy, mutation, recombination


def _budget(src: str, raw: dict, budget, population, n_scenarios: int, max_runs: int):
    """The candidates to evaluate (``--budget``, else the file's): at least one generation, and a search of at
    most ``max_runs`` runs."""
    if budget is None:
        if "budget" not in raw:
            raise _err(src, "budget", "required: the number of candidates to evaluate (an integer)")
        budget = _num(src, "budget", raw["budget"], lo=1, integer=True)
    if budget < population:
        where = f"{src}: budget" if "budget" in raw and budget == raw["budget"] else "--budget"
        raise TuneError(f"{where}: {budget} is less than one generation of {population} candidates "
                        f"(search.population in {src}); allowed: >= {population}")
    where = f"{src}: budget" if "budget" in raw and budget == raw["budget"] else "--budget"
    if budget * n_scenarios > max_runs:
        raise TuneError(f"{where}: the search has {budget * n_scenarios:,} runs ({budget:,} candidates x "
                        f"{n_scenarios} scenario(s)); allowed: at most {max_runs:,} (max_runs; {MAX_RUNS:,} "
                        "unless raised)")
    return budget


def _set_overrides(src: str, table, space: Space) -> dict[str, Any]:
    """``[set]``: scenario keys every run gets, none of them one the tune sets itself."""
    set_overrides = flatten(_any_table(src, "set", table), src, "set")
    for k in set_overrides:
        if k in ("method", "plant", "duration") or k.startswith("params.") and k[7:] in {d.param for d in space.dims}:
            raise _err(src, f"set.{k}", "set by the tune itself (method, plant, duration, the tuned gains): use "
                                        "the tune file's own key or remove it")
    return set_overrides


def _validation(src: str, table, scenarios: list[RunSpec], base_dir: Path) -> tuple:
    """``[validation]``: the held-out scenarios (default: the paper's paths not tuned on), the noise check's
    overrides and the twin check's duration."""
    val = _table(src, "validation", table, _VALID_KEYS)
    tuned_names = {s.name for s in scenarios}
    if "held_out" in val:
        held = _scenario_list(src, "validation.held_out", val["held_out"], base_dir, allow_empty=True)
    else:
        held = _scenario_list(src, "validation.held_out", [n for n in PATHS if n not in tuned_names],
                              base_dir, allow_empty=True)
    overlap = [h.name for h in held if h.name in tuned_names]
    if overlap:
        raise _err(src, "validation.held_out", f"{overlap[0]!r} is a tuning scenario, not a held-out one")
    noise = flatten(_any_table(src, "validation.noise", val.get("noise", NOISE_DEFAULT)), src, "validation.noise")
    twin = float(_num(src, "validation.twin_duration", val.get("twin_duration", TWIN_CHECK_S), lo=0.0,
                      lo_open=True))
    return held, noise, twin


def _check_scenarios(spec: TuneSpec) -> None:
    """Every scenario loads with the tune's overrides, at both corners of the bounds (a bound the scenario
    rejects, e.g. eps >= 1, fails here rather than as a penalized candidate)."""
    lo = spec.space.overrides([d.lo for d in spec.space.dims])
    hi = spec.space.overrides([d.hi for d in spec.space.dims])
    checks = [(rs, rs.key, {}) for rs in spec.scenarios + spec.held_out]
    checks += [(rs, "parameters (lower bounds)", lo) for rs in spec.scenarios]
    checks += [(rs, "parameters (upper bounds)", hi) for rs in spec.scenarios]
    checks += [(spec.scenarios[0], "validation.noise", spec.noise)]
    for rs, key, extra in checks:
        try:
            load_scenario(rs.path, run_overrides(spec, rs, spec.plant) | extra)
        except ScenarioError as exc:
            raise _err(spec.source, key, str(exc)) from None


def run_overrides(spec: TuneSpec, rs: RunSpec, plant: str, duration: float | None = None) -> dict[str, Any]:
    """What every run of scenario ``rs`` in the tune gets: the method, the plant, the file's [set], and the
    duration (``duration``, else the file's ``duration``) with the scenario's events moved to the same
    fraction of the run (:func:`mecanum_twin.sim.scenario.duration_overrides`)."""
    speed = {"drive.kind": "speed"} if PRESETS[spec.method].drive == "speed" else {}   # a speed-driven method's
    ov = {"method": spec.method, "plant": plant, **speed, **spec.set_overrides}
    d = duration if duration is not None else spec.duration
    if d is not None:
        p = Path(rs.path)
        for item in duration_overrides(str(p), d):
            k, v = item.split("=", 1)
            ov[k] = parse_value(v)
    return ov
