"""Scenario files (TOML, read with ``tomllib``): load, override, validate, build the blocks.

Every key is documented in docs/scenarios.md. Errors are :class:`ScenarioError` with one line naming the
file, the key and what is allowed; the CLI prints it and exits with status 2.
"""
from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mecanum_twin.model import disturbances as dist
from mecanum_twin.io import files
from mecanum_twin.blocks import CONTROLLERS
from mecanum_twin.blocks import OBSERVERS
from mecanum_twin.model.params import PARAM_NAMES, PARAM_OPTIONS, Params, params_dict
from mecanum_twin.plants import PLANT_OPTIONS, PLANTS
from mecanum_twin.plants.mujoco.options import MUJOCO_MAX_STEP
from mecanum_twin.model.references import REFERENCES
from mecanum_twin.blocks.methods import METHODS as PRESET_METHODS
from mecanum_twin.blocks.methods import PAPER_METHODS
from mecanum_twin.blocks.sensing import SENSING_OPTIONS, SensorSpec
from mecanum_twin.io.tomlfile import (InputError, Option, check_choice, check_declared, check_option, check_table, fail,
    read_toml)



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
    drive: str = "voltage"    # [drive] kind: "voltage" (the paper's) or "speed" (the motor drivers' speed loops)


def physics_step(sc: Scenario) -> float:
    """The plant's internal step: the scenario's ``integration_step``, else the control period (ideal) or
    at most :data:`MUJOCO_MAX_STEP` (twin). The one place the default and the twin's bound are applied."""
    return _physics_step(sc.plant, sc.control_period, sc.integration_step)


def _physics_step(plant: str, T: float, h: float | None) -> float:
    if h is not None:
        return h
    return T if plant == "ideal" else min(MUJOCO_MAX_STEP, T)


# the paper's presets (voltage drives), by name: the old home of the methods' table, which the studies' "all
# methods" and the tests read; a scenario's ``method`` is any preset (PRESET_METHODS: also kinematic)
METHODS: dict[str, tuple[str, str]] = {name: PRESET_METHODS[name] for name in PAPER_METHODS}

# ------------------------------------------------------------------ declarations
# The most control steps (duration / control_period) a run may have. The loop allocates per control step the
# time grid (one float) and, for each run whose series are kept (every run of `mecanum-twin run`), about 43
# floats (q, y, q_ref, q_v_ref, q_hat, q_v_hat, q_v, tau: 3 each; U, wheel speeds: 4 each; the controller's s
# and c_hat; slip; the twin's diagnostics), about 344 bytes; timeseries.csv then takes about 20 bytes per number.
# 4e6 steps (67 min at the default 1 ms) is 1.4 GB of series per kept run: a longer run cannot be kept in
# memory on an ordinary machine. The longest shipped run is 40 s at 0.25 ms, 160 000 steps (25 times fewer).
MAX_CONTROL_STEPS = 4_000_000
BYTES_PER_KEPT_STEP = 344

# The top-level keys (the tables below have their own declarations)
TOP_OPTIONS: dict[str, Option] = {
    "name": Option("name", None, "names the run and its output directory (default: the file name)"),
    "description": Option("string", None, "free text, copied into metrics.json"),
    "plant": Option("choice", "ideal", "the ideal model of eq. (2), or the MuJoCo twin", choices=PLANTS),
    "method": Option("choice", "rstsm-hgo", "controller + observer preset", choices=tuple(PRESET_METHODS)),
    "duration": Option("number", 40.0, "simulated time; a whole number (>= 1) of control periods", lo=0.0,
                       lo_open=True, unit="s"),
    "control_period": Option("number", 0.001, "period T of the loop", lo=0.0, hi=1.0, lo_open=True, unit="s"),
    "integration_step": Option("number", None, "the plant's internal step, at most control_period", lo=0.0,
                               lo_open=True, unit="s"),
    "seed": Option("int", 0, "seed of the measurement noise", lo=0),
}
INITIAL_OPTIONS: dict[str, Option] = {
    "pose": Option("vector", None, "absolute initial pose (x, y, theta)", unit="m, m, rad"),
    "offset": Option("vector", (0.05, -0.05, 0.05), "initial pose as q_d(0) + offset (when pose is absent)",
                     unit="m, m, rad"),
    "velocity": Option("vector", (0.0, 0.0, 0.0), "initial velocity, world frame", unit="m/s, m/s, rad/s"),
}
SUPPLY_OPTIONS: dict[str, Option] = {
    "U_max": Option("number", None, "each motor voltage is clipped to [-U_max, U_max] (default: unlimited)",
                    lo=0.0, lo_open=True, unit="V"),
}
DRIVES = ("voltage", "speed")
DRIVE_OPTIONS: dict[str, Option] = {
    "kind": Option("choice", "voltage", "what the controller commands: the motor voltages (the paper's loop), or "
                   "wheel speeds that the robot's motor drivers track (a twist-level method: kinematic)",
                   choices=DRIVES),
}
_TABLES = {"trajectory", "disturbance", "events", "initial", "params", "plant_params", "plant_options",
           "controller", "observer", "supply", "sensing", "drive"}
_TOP = set(TOP_OPTIONS) | _TABLES


# ------------------------------------------------------------------ schema
def _err(src, key, msg):
    return fail(ScenarioError, src, key, msg)


def _option(src, key, v, o: Option):
    return check_option(ScenarioError, src, key, v, o)


def _table(src, key, v, allowed_keys):
    return check_table(ScenarioError, src, key, v, allowed_keys)


def _get(src, key, table: dict, declared: dict[str, Option], name: str, default=None):
    """``table[name]`` checked against its declaration, else the declared default (``default`` if given)."""
    o = declared[name]
    if name in table:
        return _option(src, f"{key}.{name}" if key else name, table[name], o)
    return o.default if default is None else default


def parse_params(src, key, table, base: Params) -> Params:
    _table(src, key, table, set(PARAM_NAMES))
    return base.replace(**check_declared(ScenarioError, src, key, table, PARAM_OPTIONS))


def read_params_file(path, base: Params | None = None) -> tuple[dict, Params]:
    """A ``--params FILE`` (``identified.toml`` as ``identify`` writes it): its ``[plant_params]`` table, checked
    against the ``Params`` declarations (a bad key or value named with the file), and ``base`` (default
    Table 1) with it applied. The one reader for ``run``, ``compare``, ``sweep``, ``tune``, ``replay`` and
    ``identify``."""
    raw, _ = read_toml(Path(path), ScenarioError, "params file")
    table = raw.get("plant_params")
    if not isinstance(table, dict):
        raise ScenarioError(f"{path}: no [plant_params] table; allowed: a file with a [plant_params] table of "
                            "Params fields (as identify writes it; docs/scenarios.md)")
    return table, parse_params(str(path), "plant_params", table, Params() if base is None else base)


def _kind(src, key, table, registry: dict, default_kind: str):
    """A table with a ``kind`` (the class in ``registry``) and that kind's declared keys: the kind and the
    checked keyword arguments. A key of another kind names the ones this kind takes."""
    every = {"kind"} | set().union(*(set(cls.OPTIONS) for cls in registry.values()))
    table = _table(src, key, table, every)
    kind = check_choice(ScenarioError, src, f"{key}.kind", table.get("kind", default_kind), list(registry))
    rest = {k: v for k, v in table.items() if k != "kind"}
    kw = check_declared(ScenarioError, src, key, rest, registry[kind].OPTIONS, f"{key} kind {kind!r}")
    for name, o in registry[kind].OPTIONS.items():
        if o.required and name not in kw:
            raise _err(src, f"{key}.{name}", f"required for {key} kind {kind!r}: {o.doc}")
    return kind, kw


def _reference(src, table):
    kind, kw = _kind(src, "trajectory", table, REFERENCES, "circle")
    pts = kw.get("points")
    if pts is not None and any(b[0] <= a[0] for a, b in zip(pts, pts[1:])):
        raise _err(src, "trajectory.points", "waypoint times must increase strictly")
    return REFERENCES[kind](**kw)


def parse_disturbance(src, table):
    kind, kw = _kind(src, "disturbance", table, dist.DISTURBANCES, "sinusoidal")
    return dist.DISTURBANCES[kind](**kw)


def parse_events(src, rows, duration):
    if not isinstance(rows, list):
        raise _err(src, "events", "expected an array of tables ([[events]])")
    out = []
    for i, row in enumerate(rows):
        key = f"events[{i}]"
        _table(src, key, row, {"kind"} | set().union(*(set(c.OPTIONS) for c in dist.EVENTS.values())))
        kind = check_choice(ScenarioError, src, f"{key}.kind", row.get("kind"), list(dist.EVENTS))
        declared = {k: (dataclasses.replace(o, hi=duration) if k == "time" else o)
                    for k, o in dist.EVENTS[kind].OPTIONS.items()}
        for name, o in declared.items():
            if o.required and name not in row:
                raise _err(src, f"{key}.{name}", f"required for a {kind} event")
        rest = {k: v for k, v in row.items() if k != "kind"}
        out.append(dist.EVENTS[kind](**check_declared(ScenarioError, src, key, rest, declared, f"a {kind} event")))
    return sorted(out, key=lambda e: e.time)


def _sensing(src, raw, T: float) -> SensorSpec:
    """``[sensing]``: the pose measurement of each run."""
    sens = check_declared(ScenarioError, src, "sensing", raw.get("sensing", {}), SENSING_OPTIONS, "[sensing]")
    every = 1
    if "sample_period" in sens:
        sp = sens["sample_period"]
        every = round(sp / T)
        if every < 1 or abs(every * T - sp) > 1e-9 * sp:
            raise _err(src, "sensing.sample_period", f"{sp:g} s; allowed: a whole multiple of control_period {T:g} s")
    defaults = {k: o.default for k, o in SENSING_OPTIONS.items()}
    return SensorSpec(sample_every=every, **{k: sens.get(k, d) for k, d in defaults.items() if k != "sample_period"})


def _timing(src, raw):
    """duration, control_period and integration_step, checked against each other and the step limit."""
    duration = _get(src, "", raw, TOP_OPTIONS, "duration")
    T = _get(src, "", raw, TOP_OPTIONS, "control_period")
    steps = duration / T
    if steps > MAX_CONTROL_STEPS:
        raise _err(src, "duration", f"{duration:g} s at a control period of {T:g} s is {steps:.3g} control steps; "
                                    f"allowed: at most {MAX_CONTROL_STEPS:.3g} (a run keeps about "
                                    f"{BYTES_PER_KEPT_STEP} bytes of series per step: "
                                    f"{MAX_CONTROL_STEPS * BYTES_PER_KEPT_STEP / 1e9:.1f} GB at the limit)")
    if steps < 1 or abs(steps - round(steps)) > 1e-6 * steps:
        raise _err(src, "duration", f"{duration:g} s is not a whole number (>= 1) of control periods of {T:g} s")
    h = raw.get("integration_step")
    if h is not None:
        h = _option(src, "integration_step", h, dataclasses.replace(TOP_OPTIONS["integration_step"], hi=T))
    return duration, T, h


def _plant(src, raw, plant, T, h) -> dict:
    """The selected plant's options (every plant's table is checked), and the twin's step rules."""
    popts = _table(src, "plant_options", raw.get("plant_options", {}), set(PLANT_OPTIONS))
    checked = {name: check_declared(ScenarioError, src, f"plant_options.{name}", popts.get(name, {}), rules,
                                   f"plant_options.{name}")
               for name, rules in PLANT_OPTIONS.items()}
    if plant == "mujoco" and h is not None and h > MUJOCO_MAX_STEP:
        raise _err(src, "integration_step", f"{h:g} is too large for the MuJoCo plant; allowed: (0, {MUJOCO_MAX_STEP:g}]")
    if plant == "mujoco":
        hm = _physics_step(plant, T, h)
        ratio = T / hm
        if abs(ratio - round(ratio)) > 1e-9 * ratio:
            key = "integration_step" if h is not None else "control_period"
            raise _err(src, key, f"the MuJoCo plant steps {hm:g} s at a time, which must divide control_period "
                                 f"{T:g} s; allowed: control_period a whole multiple of the physics step")
    return checked[plant]


def _whole(big: float, small: float) -> bool:
    """Whether ``big / small`` is a whole number >= 1 (to 1e-9)."""
    ratio = big / small
    return ratio > 1 - 1e-9 and abs(ratio - round(ratio)) <= 1e-9 * ratio


def _drive(src, raw, controller: str, plant: str, plant_params: Params, T: float, h: float) -> str:
    """``[drive] kind``, checked against the controller (a twist needs a speed drive, a force a voltage drive)
    and, for a speed drive, the driver period against the loop's and the plant's steps."""
    drive = check_declared(ScenarioError, src, "drive", raw.get("drive", {}), DRIVE_OPTIONS, "[drive]")
    kind = drive.get("kind", DRIVE_OPTIONS["kind"].default)
    needs = CONTROLLERS[controller].DRIVE
    if needs != kind:
        allowed = ", ".join(n for n, c in CONTROLLERS.items() if c.DRIVE == kind)
        raise _err(src, "drive.kind", f"{kind!r} cannot run controller {controller!r} (it commands a "
                                      f"{'body twist' if needs == 'speed' else 'force, eq. (23)'}); allowed on a "
                                      f"{kind} drive: {allowed}" + (" (method kinematic)" if kind == "speed" else
                                      "; for kinematic set drive.kind = \"speed\""))
    if kind == "speed":
        hd = plant_params.drive_period
        if not _whole(T, hd):
            raise _err(src, "params.drive_period", f"{hd:g} s does not divide control_period {T:g} s; allowed: "
                                                   f"control_period / drive_period a whole number >= 1")
        if plant == "mujoco" and not _whole(hd, h):
            raise _err(src, "params.drive_period", f"{hd:g} s is not a whole multiple of the MuJoCo plant's physics "
                                                   f"step {h:g} s; allowed: drive_period / physics step a whole "
                                                   f"number >= 1")
    return kind


def _initial(src, raw, reference):
    init = check_declared(ScenarioError, src, "initial", raw.get("initial", {}), INITIAL_OPTIONS, "[initial]")
    if "pose" in init and "offset" in init:
        raise _err(src, "initial.pose", "give either initial.pose or initial.offset, not both")
    if "pose" in init:
        q0 = np.array(init["pose"])
    else:
        q0 = reference(0.0).q + np.array(init.get("offset", INITIAL_OPTIONS["offset"].default))
    return q0, np.array(init.get("velocity", INITIAL_OPTIONS["velocity"].default))


def build_scenario(raw: dict, source: str = "<scenario>") -> Scenario:
    """Validate a parsed scenario table and build the blocks it names."""
    src = source
    _table(src, "", raw, _TOP)
    name = _get(src, "", raw, TOP_OPTIONS, "name", files.safe_name(Path(source).stem, "scenario"))
    plant = _get(src, "", raw, TOP_OPTIONS, "plant")
    method = _get(src, "", raw, TOP_OPTIONS, "method")
    duration, T, h = _timing(src, raw)
    seed = _get(src, "", raw, TOP_OPTIONS, "seed")

    params = parse_params(src, "params", raw.get("params", {}), Params())
    plant_params = parse_params(src, "plant_params", raw.get("plant_params", {}), params)

    c_kind, o_kind = PRESET_METHODS[method]
    controller, c_opts = _kind(src, "controller", raw.get("controller", {}), CONTROLLERS, c_kind)
    observer, o_opts = _kind(src, "observer", raw.get("observer", {}), OBSERVERS, o_kind)
    plant_options = _plant(src, raw, plant, T, h)
    drive = _drive(src, raw, controller, plant, plant_params, T, _physics_step(plant, T, h))

    reference = _reference(src, raw.get("trajectory", {"kind": "circle"}))
    disturbance = parse_disturbance(src, raw.get("disturbance", {"kind": "sinusoidal"}))
    events = parse_events(src, raw.get("events", []), duration)
    q0, q_v0 = _initial(src, raw, reference)

    supply = check_declared(ScenarioError, src, "supply", raw.get("supply", {}), SUPPLY_OPTIONS, "[supply]")
    U_max = supply.get("U_max")
    sensing = _sensing(src, raw, T)
    if "description" in raw:
        _get(src, "", raw, TOP_OPTIONS, "description")

    return Scenario(name=name, source=source, plant=plant, method=method, controller=controller,
                    controller_options=c_opts, observer=observer, observer_options=o_opts, params=params,
                    plant_params=plant_params, plant_options=plant_options, reference=reference,
                    disturbance=disturbance, events=events, q0=q0, q_v0=q_v0, duration=duration,
                    control_period=T, integration_step=h, seed=seed, U_max=U_max, sensing=sensing, raw=raw,
                    drive=drive)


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
    from mecanum_twin.data import SCENARIO_DIR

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
        from mecanum_twin.data import scenario_names

        raise ScenarioError(f"{path}: file not found; shipped scenarios, by name: {', '.join(scenario_names())}")
    raw, _ = read_toml(path, ScenarioError)
    return build_scenario(apply_overrides(raw, overrides), str(path))


def duration_overrides(path: str, duration: float) -> tuple[str, ...]:
    """``--duration``: the run shortened to ``duration``, its events moved to the same fraction of the run
    (the 50 kg at 20 s of 40 s lands at ``duration / 2``), so a short run still has a load step. ``path``: a
    shipped scenario's name or a scenario file. As ``--set`` items (reproduce's and tune's runs)."""
    sc = load_scenario(path)
    over = [f"duration={duration!r}"]
    if sc.events:
        scale = duration / sc.duration
        over.append("events=[" + ", ".join(f'{{kind="payload", time={ev.time * scale!r}, mass={ev.mass!r}}}'
                                           for ev in sc.events) + "]")
    return tuple(over)


def scenario_dict(sc: Scenario) -> dict:
    """A JSON-friendly summary (for metrics.json and recordings)."""
    return {
        "name": sc.name, "source": sc.source, "plant": sc.plant, "method": sc.method,
        "controller": sc.controller, "controller_options": sc.controller_options,
        "observer": sc.observer, "observer_options": sc.observer_options,
        "duration": sc.duration, "control_period": sc.control_period, "integration_step": sc.integration_step,
        "seed": sc.seed, "U_max": sc.U_max, "q0": sc.q0.tolist(), "q_v0": sc.q_v0.tolist(),
        "params": params_dict(sc.params), "plant_params": params_dict(sc.plant_params),
        "raw": sc.raw, **({"drive": sc.drive} if sc.drive != "voltage" else {}),
    }
