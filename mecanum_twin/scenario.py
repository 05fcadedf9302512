"""Scenario files (TOML, read with ``tomllib``): load, override, validate, build the blocks.

Every key is documented in docs/scenarios.md. Errors are :class:`ScenarioError` with one line naming the
file, the key and what is allowed; the CLI prints it and exits with status 2.
"""
from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import disturbances as dist
from . import files
from .blocks import Option
from .controllers import CONTROLLERS
from .observers import OBSERVERS
from .params import PARAM_NAMES, VECTOR_PARAMS, Params
from .plants import PLANT_OPTIONS, PLANTS
from .plants.mujoco.options import MUJOCO_MAX_STEP
from .references import REFERENCES, AntiC, Circle, Eight, Waypoints
from .sensing import SensorSpec
from .tomlfile import InputError, check_choice, check_table, read_toml

# The paper's four methods (Section 5). PID gets the HGO: the paper's own observer (documented choice).
METHODS: dict[str, tuple[str, str]] = {
    "pid": ("pid", "hgo"),
    "stsm-hosmo": ("stsm", "hosmo"),
    "rstsm-hosmo": ("rstsm", "hosmo"),
    "rstsm-hgo": ("rstsm", "hgo"),
}


class ScenarioError(InputError):
    """Bad scenario input; ``str()`` is the one-line message for the user."""


@dataclass
class Scenario:
    name: str
    source: str
    plant: str
    method: str
    controller: str
    controller_options: dict
    observer: str
    observer_options: dict
    params: Params            # nominal: what observer and controller believe
    plant_params: Params      # the plant's truth (params + plant_params overrides)
    plant_options: dict
    reference: Any
    disturbance: Any
    events: list
    q0: np.ndarray
    q_v0: np.ndarray
    duration: float
    control_period: float
    integration_step: float | None
    seed: int
    U_max: float | None
    sensing: SensorSpec
    raw: dict = field(repr=False, default_factory=dict)

    @property
    def noise_std(self) -> np.ndarray:
        """The pose noise per axis (``sensing.noise_std``; the old ``[measurement] noise_std``)."""
        return np.array(self.sensing.noise_std)




def physics_step(sc: Scenario) -> float:
    """The plant's internal step: the scenario's ``integration_step``, else the control period (ideal) or
    at most :data:`MUJOCO_MAX_STEP` (twin). The one place the default and the twin's bound are applied."""
    return _physics_step(sc.plant, sc.control_period, sc.integration_step)


def _physics_step(plant: str, T: float, h: float | None) -> float:
    if h is not None:
        return h
    return T if plant == "ideal" else min(MUJOCO_MAX_STEP, T)


# ------------------------------------------------------------------ schema
_NUM = (int, float)


def _err(src, key, msg):
    return ScenarioError(f"{src}: {key}: {msg}")


def _num(src, key, v, *, lo=None, hi=None, lo_open=False, hi_open=False):
    if isinstance(v, bool) or not isinstance(v, _NUM):
        raise _err(src, key, f"expected a number, got {type(v).__name__} {v!r}")
    v = float(v)
    if not math.isfinite(v):
        raise _err(src, key, f"expected a finite number, got {v}")
    bad = (lo is not None and (v <= lo if lo_open else v < lo)) or (hi is not None and (v >= hi if hi_open else v > hi))
    if bad:
        lb = "" if lo is None else ("(" if lo_open else "[") + f"{lo:g}"
        ub = "" if hi is None else f"{hi:g}" + (")" if hi_open else "]")
        rng = f"{lb}, {ub}" if lo is not None and hi is not None else (f">{'' if lo_open else '='} {lo:g}" if lo is not None else f"<{'' if hi_open else '='} {hi:g}")
        raise _err(src, key, f"{v:g} is out of range; allowed: {rng}")
    return v


def _vec(src, key, v, n=3, **kw):
    if not isinstance(v, list) or len(v) != n:
        raise _err(src, key, f"expected a list of {n} numbers, got {v!r}")
    return tuple(_num(src, f"{key}[{i}]", x, **kw) for i, x in enumerate(v))


def _choice(src, key, v, allowed):
    return check_choice(ScenarioError, src, key, v, allowed)


def _str(src, key, v):
    if not isinstance(v, str):
        raise _err(src, key, f"expected a string, got {type(v).__name__} {v!r}")
    return v


def _bool(src, key, v):
    if not isinstance(v, bool):
        raise _err(src, key, f"expected true or false, got {v!r}")
    return v


def _table(src, key, v, allowed_keys):
    return check_table(ScenarioError, src, key, v, allowed_keys)


# Ranges for physical parameters: positive, except those that may be zero.
_PARAM_RANGES: dict[str, dict] = {n: dict(lo=0.0, lo_open=True) for n in PARAM_NAMES}
_PARAM_RANGES.update(
    eps=dict(lo=0.0, hi=1.0, lo_open=True, hi_open=True),
    beta_1=dict(lo=0.0, hi=1.0, lo_open=True, hi_open=True),
    beta_2=dict(lo=0.0, hi=1.0, lo_open=True, hi_open=True),
    k_v=dict(lo=0.0), J_3=dict(lo=0.0), J_m=dict(lo=0.0), payload_mass=dict(lo=0.0),
    gamma=dict(lo=0.0), k_I=dict(lo=0.0), k_d=dict(lo=0.0), m_2=dict(lo=0.0),
)


def _params(src, key, table, base: Params) -> Params:
    _table(src, key, table, set(PARAM_NAMES))
    changes = {}
    for k, v in table.items():
        if k in VECTOR_PARAMS:
            changes[k] = _vec(src, f"{key}.{k}", v, **_PARAM_RANGES[k])
        else:
            changes[k] = _num(src, f"{key}.{k}", v, **_PARAM_RANGES[k])
    return base.replace(**changes)


_OMEGA = dict(lo=-10.0, hi=10.0)   # rad/s: beyond this the path asks for wheel speeds no motor gives

_TRAJ_KEYS = {
    "circle": {"radius": dict(lo=0.0, lo_open=True), "omega": _OMEGA, "center": "vec2"},
    "eight": {"a": dict(lo=0.0, lo_open=True), "b": dict(lo=0.0, lo_open=True), "omega": _OMEGA, "y0": {},
              "theta0": {}, "heading_amplitude": {}},
    "anti_c": {"radius": dict(lo=0.0, lo_open=True), "sweep": dict(lo=0.0, hi=math.pi, lo_open=True),
               "omega": _OMEGA, "center": "vec2"},
    "waypoints": {"points": "points", "bc": ("clamped", "natural", "not-a-knot")},
}


def _reference(src, table):
    table = _table(src, "trajectory", table, {"kind"} | set().union(*(v.keys() for v in _TRAJ_KEYS.values())))
    kind = _choice(src, "trajectory.kind", table.get("kind", "circle"), list(REFERENCES))
    spec = _TRAJ_KEYS[kind]
    kw = {}
    for k, v in table.items():
        if k == "kind":
            continue
        key = f"trajectory.{k}"
        if k not in spec:
            raise _err(src, key, f"not a key of trajectory kind {kind!r}; allowed: {', '.join(sorted(spec))}")
        rule = spec[k]
        if rule == "vec2":
            kw[k] = _vec(src, key, v, n=2)
        elif rule == "points":
            if not isinstance(v, list) or len(v) < 2:
                raise _err(src, key, "expected a list of at least two [t, x, y, theta] rows")
            kw[k] = [_vec(src, f"{key}[{i}]", row, n=4) for i, row in enumerate(v)]
            if any(b[0] <= a[0] for a, b in zip(kw[k], kw[k][1:])):
                raise _err(src, key, "waypoint times must increase strictly")
        elif isinstance(rule, tuple):
            kw[k] = _choice(src, key, v, rule)
        else:
            kw[k] = _num(src, key, v, **rule)
    if kind == "waypoints" and "points" not in kw:
        raise _err(src, "trajectory.points", "required for kind 'waypoints': a list of [t, x, y, theta] rows")
    cls = {"circle": Circle, "eight": Eight, "anti_c": AntiC, "waypoints": Waypoints}[kind]
    return cls(**kw)


def _disturbance(src, table):
    table = _table(src, "disturbance", table, {"kind", "amplitude", "omega", "phase", "bias"})
    kind = _choice(src, "disturbance.kind", table.get("kind", "sinusoidal"), ["sinusoidal", "none"])
    if kind == "none":
        if len(table) > 1:
            extra = sorted(set(table) - {"kind"})[0]
            raise _err(src, f"disturbance.{extra}", "not used with kind 'none'")
        return dist.NoDisturbance()
    kw = {}
    for k in ("amplitude", "phase", "bias"):
        if k in table:
            kw[k] = _vec(src, f"disturbance.{k}", table[k])
    if "omega" in table:
        kw["omega"] = _num(src, "disturbance.omega", table["omega"], lo=-1e3, hi=1e3)
    return dist.Sinusoidal(**kw)


def _events(src, rows, duration):
    if not isinstance(rows, list):
        raise _err(src, "events", "expected an array of tables ([[events]])")
    out = []
    for i, row in enumerate(rows):
        key = f"events[{i}]"
        _table(src, key, row, {"kind", "time", "mass"})
        _choice(src, f"{key}.kind", row.get("kind"), ["payload"])
        for req in ("time", "mass"):
            if req not in row:
                raise _err(src, f"{key}.{req}", "required for a payload event")
        out.append(dist.PayloadStep(time=_num(src, f"{key}.time", row["time"], lo=0.0, hi=duration),
                                    mass=_num(src, f"{key}.mass", row["mass"], lo=0.0)))
    return sorted(out, key=lambda e: e.time)


_CTRL_OPTS = {name: cls.OPTIONS for name, cls in CONTROLLERS.items()}
_OBS_OPTS = {name: cls.OPTIONS for name, cls in OBSERVERS.items()}
_TOP = {"name", "description", "plant", "method", "duration", "control_period", "integration_step", "seed",
        "trajectory", "disturbance", "events", "initial", "params", "plant_params", "plant_options",
        "controller", "observer", "supply", "measurement", "sensing"}
# Plant options, one sub-table per plant ([plant_options.ideal], [plant_options.mujoco]) so one scenario
# file serves both plants; only the selected plant's table is passed on.
_PLANT_OPTS = PLANT_OPTIONS


def _block(src, key, table, registry, opts, default_kind):
    table = _table(src, key, table, {"kind"} | set().union(*(set(v) for v in opts.values())))
    kind = _choice(src, f"{key}.kind", table.get("kind", default_kind), list(registry))
    for k in table:
        if k != "kind" and k not in opts[kind]:
            allowed = ", ".join(sorted(opts[kind])) or "none"
            raise _err(src, f"{key}.{k}", f"not an option of {key} {kind!r}; allowed: {allowed}")
    kw = _options(src, key, {k: v for k, v in table.items() if k != "kind"}, opts[kind])
    return kind, kw


def _options(src, key, table, rules: dict[str, Option]) -> dict:
    """Validate a table of options against a block's declarations (:class:`~mecanum_twin.blocks.Option`)."""
    _table(src, key, table, set(rules))
    out = {}
    for k, v in table.items():
        o, kk = rules[k], f"{key}.{k}"
        if o.kind == "bool":
            out[k] = _bool(src, kk, v)
        elif o.kind == "number":
            out[k] = _num(src, kk, v, lo=o.lo, hi=o.hi, lo_open=o.lo_open)
        elif o.kind == "int":
            lo = 0 if o.lo is None else int(o.lo)
            if isinstance(v, bool) or not isinstance(v, int) or v < lo:
                raise _err(src, kk, f"expected an integer >= {lo}, got {v!r}")
            out[k] = v
        else:
            out[k] = _choice(src, kk, v, o.choices)
    return out


def _sensing(src, raw) -> SensorSpec:
    """``[sensing]`` (and the old spelling ``[measurement] noise_std``): the pose measurement of each run."""
    sens = _table(src, "sensing", raw.get("sensing", {}), {"noise_std", "quantization", "sample_period", "delay_steps"})
    meas = _table(src, "measurement", raw.get("measurement", {}), {"noise_std"})
    if "noise_std" in meas and "noise_std" in sens:
        raise _err(src, "measurement.noise_std", "given twice; use sensing.noise_std (measurement.noise_std is its old name)")
    noise = sens.get("noise_std", meas.get("noise_std", [0.0, 0.0, 0.0]))
    key = "sensing.noise_std" if "noise_std" in sens else "measurement.noise_std"
    T = raw["control_period"]
    every = 1
    if "sample_period" in sens:
        sp = _num(src, "sensing.sample_period", sens["sample_period"], lo=0.0, lo_open=True)
        every = round(sp / T)
        if every < 1 or abs(every * T - sp) > 1e-9 * sp:
            raise _err(src, "sensing.sample_period", f"{sp:g} s; allowed: a whole multiple of control_period {T:g} s")
    delay = sens.get("delay_steps", 0)
    if isinstance(delay, bool) or not isinstance(delay, int) or not 0 <= delay <= 1000:
        raise _err(src, "sensing.delay_steps", f"expected an integer number of control periods in [0, 1000], got {delay!r}")
    return SensorSpec(noise_std=_vec(src, key, noise, lo=0.0),
                      quantization=_vec(src, "sensing.quantization", sens.get("quantization", [0.0, 0.0, 0.0]), lo=0.0),
                      sample_every=every, delay_steps=delay)


def build_scenario(raw: dict, source: str = "<scenario>") -> Scenario:
    """Validate a parsed scenario table and build the blocks it names."""
    src = source
    _table(src, "", raw, _TOP)
    name = _str(src, "name", raw.get("name", files.safe_name(Path(source).stem, "scenario")))
    if not files.NAME_RE.fullmatch(name) or name.strip(".") == "":
        raise _err(src, "name", f"{name!r} is not a plain name; allowed: letters, digits and _ . + -")
    plant = _choice(src, "plant", raw.get("plant", "ideal"), list(PLANTS))
    method = _choice(src, "method", raw.get("method", "rstsm-hgo"), list(METHODS))
    duration = _num(src, "duration", raw.get("duration", 40.0), lo=0.0, lo_open=True)
    T = _num(src, "control_period", raw.get("control_period", 0.001), lo=0.0, lo_open=True, hi=1.0)
    steps = duration / T
    if steps < 1 or abs(steps - round(steps)) > 1e-6 * steps:
        raise _err(src, "duration", f"{duration:g} s is not a whole number (>= 1) of control periods of {T:g} s")
    h = raw.get("integration_step")
    if h is not None:
        h = _num(src, "integration_step", h, lo=0.0, lo_open=True, hi=T)
    seed = raw.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise _err(src, "seed", f"expected a non-negative integer, got {seed!r}")

    params = _params(src, "params", raw.get("params", {}), Params())
    plant_params = _params(src, "plant_params", raw.get("plant_params", {}), params)

    c_kind, o_kind = METHODS[method]
    controller, c_opts = _block(src, "controller", raw.get("controller", {}), CONTROLLERS, _CTRL_OPTS, c_kind)
    observer, o_opts = _block(src, "observer", raw.get("observer", {}), OBSERVERS, _OBS_OPTS, o_kind)

    popts = _table(src, "plant_options", raw.get("plant_options", {}), set(_PLANT_OPTS))
    checked = {name: _options(src, f"plant_options.{name}", popts.get(name, {}), rules)
               for name, rules in _PLANT_OPTS.items()}
    plant_options = checked[plant]
    if plant == "mujoco" and h is not None and h > MUJOCO_MAX_STEP:
        raise _err(src, "integration_step", f"{h:g} is too large for the MuJoCo plant; allowed: (0, {MUJOCO_MAX_STEP:g}]")
    if plant == "mujoco":
        hm = _physics_step(plant, T, h)
        ratio = T / hm
        if abs(ratio - round(ratio)) > 1e-9 * ratio:
            key = "integration_step" if h is not None else "control_period"
            raise _err(src, key, f"the MuJoCo plant steps {hm:g} s at a time, which must divide control_period "
                                 f"{T:g} s; allowed: control_period a whole multiple of the physics step")

    reference = _reference(src, raw.get("trajectory", {"kind": "circle"}))
    disturbance = _disturbance(src, raw.get("disturbance", {"kind": "sinusoidal"}))
    events = _events(src, raw.get("events", []), duration)

    init = _table(src, "initial", raw.get("initial", {}), {"pose", "offset", "velocity"})
    if "pose" in init and "offset" in init:
        raise _err(src, "initial.pose", "give either initial.pose or initial.offset, not both")
    ref0 = reference(0.0)
    if "pose" in init:
        q0 = np.array(_vec(src, "initial.pose", init["pose"]))
    else:
        q0 = ref0.q + np.array(_vec(src, "initial.offset", init.get("offset", [0.05, -0.05, 0.05])))
    q_v0 = np.array(_vec(src, "initial.velocity", init.get("velocity", [0.0, 0.0, 0.0])))

    supply = _table(src, "supply", raw.get("supply", {}), {"U_max"})
    U_max = supply.get("U_max")
    if U_max is not None:
        U_max = _num(src, "supply.U_max", U_max, lo=0.0, lo_open=True)
    sensing = _sensing(src, {**raw, "control_period": T})
    if "description" in raw:
        _str(src, "description", raw["description"])

    return Scenario(name=name, source=source, plant=plant, method=method, controller=controller,
                    controller_options=c_opts, observer=observer, observer_options=o_opts, params=params,
                    plant_params=plant_params, plant_options=plant_options, reference=reference,
                    disturbance=disturbance, events=events, q0=q0, q_v0=q_v0, duration=duration,
                    control_period=T, integration_step=h, seed=seed, U_max=U_max, sensing=sensing, raw=raw)


def parse_value(text: str):
    """A ``--set`` value: a TOML value (number, bool, array, quoted string), else the bare string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_overrides(raw: dict, overrides: dict[str, Any] | list[str] | None, source: str = "--set") -> dict:
    """Set dotted keys (``trajectory.omega``) in a copy of ``raw``. ``overrides`` is a mapping or a list of
    ``KEY=VALUE`` strings as given to ``--set``."""
    import copy

    out = copy.deepcopy(raw)
    if not overrides:
        return out
    if not isinstance(overrides, dict):
        items = {}
        for item in overrides:
            if "=" not in item:
                raise ScenarioError(f"{source}: {item!r}: expected KEY=VALUE, e.g. trajectory.omega=0.5")
            k, v = item.split("=", 1)
            items[k.strip()] = parse_value(v.strip())
        overrides = items
    for key, value in overrides.items():
        parts = key.split(".")
        node = out
        for i, part in enumerate(parts[:-1]):
            nxt = node.get(part)
            if nxt is None:
                nxt = node[part] = {}
            if not isinstance(nxt, dict):
                raise ScenarioError(f"{source}: {'.'.join(parts[: i + 1])}: is not a table, cannot set {key}")
            node = nxt
        node[parts[-1]] = value
    return out


def scenario_path(spec: str | Path) -> Path:
    """The file ``spec`` names: itself when it exists or looks like a path, else the shipped scenario of
    that bare name (``circle`` -> ``mecanum_twin/data/scenarios/circle.toml``; ``mecanum-twin scenarios``
    lists them). A file in the working directory wins over a shipped one of the same name."""
    from .data import SCENARIO_DIR

    path = Path(spec)
    if path.exists() or len(path.parts) != 1 or path.suffix == ".toml":
        return path
    shipped = SCENARIO_DIR / f"{path.name}.toml"
    return shipped if shipped.is_file() else path


def load_scenario(path: str | Path, overrides: dict[str, Any] | list[str] | None = None) -> Scenario:
    """Read a TOML scenario (a file, or a shipped scenario's name: :func:`scenario_path`), apply dotted-key
    overrides, validate it. Raises :class:`ScenarioError`."""
    given = Path(path)
    path = scenario_path(given)
    if not path.exists() and len(given.parts) == 1:
        from .data import scenario_names

        raise ScenarioError(f"{path}: file not found; shipped scenarios, by name: {', '.join(scenario_names())}")
    raw, _ = read_toml(path, ScenarioError)
    return build_scenario(apply_overrides(raw, overrides), str(path))


def scenario_dict(sc: Scenario) -> dict:
    """A JSON-friendly summary (for metrics.json and recordings)."""
    return {
        "name": sc.name, "source": sc.source, "plant": sc.plant, "method": sc.method,
        "controller": sc.controller, "controller_options": sc.controller_options,
        "observer": sc.observer, "observer_options": sc.observer_options,
        "duration": sc.duration, "control_period": sc.control_period, "integration_step": sc.integration_step,
        "seed": sc.seed, "U_max": sc.U_max, "q0": sc.q0.tolist(), "q_v0": sc.q_v0.tolist(),
        "params": dataclasses.asdict(sc.params), "plant_params": dataclasses.asdict(sc.plant_params),
        "raw": sc.raw,
    }
