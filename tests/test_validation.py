"""The declarations (:class:`mecanum_twin.io.tomlfile.Option`) drive validation: every declared bound is enforced with
the declared range in the message, a changed declaration changes what is accepted, the declared defaults are
the constructors' own, the blocks built from Python check their options through the same declarations, the
declared GAINS are the gains each block reads, and docs/scenarios.md's tables say what the declarations say."""
from __future__ import annotations

import dataclasses
import inspect
import math
import re
from pathlib import Path

import numpy as np
import pytest

from mecanum_twin.sim import scenario as S
from mecanum_twin.blocks.base import check_options
from mecanum_twin.blocks.controllers import PID
from mecanum_twin.blocks import CONTROLLERS
from mecanum_twin.model.disturbances import DISTURBANCES, EVENTS, Sinusoidal
from mecanum_twin.blocks.observers import HOSMO
from mecanum_twin.blocks import OBSERVERS
from mecanum_twin.model.params import PARAM_OPTIONS, Params
from mecanum_twin.plants import PLANT_OPTIONS
from mecanum_twin.model.references import REFERENCES
from mecanum_twin.sim.scenario import ScenarioError, build_scenario
from mecanum_twin.blocks.sensing import SENSING_OPTIONS, SensorSpec
from mecanum_twin.io.tomlfile import InputError, Option

ROOT = Path(__file__).resolve().parents[1]


def _outside(o: Option):
    """Values just outside each declared bound (with the vector shape the key takes)."""
    vals = []
    if o.lo is not None:
        vals.append(o.lo if o.lo_open else o.lo - 0.5 * max(abs(o.lo), 1.0))
    if o.hi is not None:
        vals.append(o.hi if o.hi_open else o.hi + 0.5 * max(abs(o.hi), 1.0))
    if o.kind == "int":
        vals = [int(math.floor(v)) if v < (o.lo or 0) + 0.5 else int(math.ceil(v)) for v in vals]
    return [[v] * o.n if o.kind == "vector" else v for v in vals]


def _inside(o: Option):
    """A value each declared bound accepts."""
    if o.lo is not None and o.hi is not None:
        x = 0.5 * (o.lo + o.hi)
    elif o.lo is not None:
        x = o.lo + 1.0
    elif o.hi is not None:
        x = o.hi - 1.0
    else:
        x = 0.25
    return [x] * o.n if o.kind == "vector" else (int(x) if o.kind == "int" else x)


def _bounded(table: dict[str, Option]):
    return [k for k, o in table.items() if o.lo is not None or o.hi is not None]


# (where the table goes in a scenario, its declarations): every bounded key of each is tried
CASES = [("params", PARAM_OPTIONS), ("plant_params", PARAM_OPTIONS), ("sensing", SENSING_OPTIONS),
         ("supply", S.SUPPLY_OPTIONS), ("disturbance", Sinusoidal.OPTIONS)]
CASES += [(f"trajectory:{kind}", cls.OPTIONS) for kind, cls in REFERENCES.items()]
CASES += [(f"controller:{kind}", cls.OPTIONS) for kind, cls in CONTROLLERS.items()]
CASES += [(f"observer:{kind}", cls.OPTIONS) for kind, cls in OBSERVERS.items()]
CASES += [(f"plant_options.{p}", opts) for p, opts in PLANT_OPTIONS.items()]
BOUNDED = [(where, key) for where, table in CASES for key in _bounded(table)]


def _raw(where: str, key: str, value) -> tuple[dict, str]:
    """A scenario setting ``key`` of ``where`` to ``value``, and the key the error must name."""
    if ":" in where:
        table, kind = where.split(":")
        return {table: {"kind": kind, key: value}, **({"method": "stsm-hosmo"} if table == "observer" else {})}, \
            f"{table}.{key}"
    if where.startswith("plant_options."):
        return {"plant_options": {where.split(".")[1]: {key: value}}}, f"{where}.{key}"
    return {where: {key: value}}, f"{where}.{key}"


@pytest.mark.parametrize("where, key", BOUNDED, ids=[f"{w}.{k}" for w, k in BOUNDED])
def test_every_declared_bound_is_enforced(where, key):
    table = dict(CASES)[where]
    o = table[key]
    for bad in _outside(o):
        raw, name = _raw(where, key, bad)
        with pytest.raises(ScenarioError) as exc:
            build_scenario(raw, "f.toml")
        msg = str(exc.value)
        assert msg.startswith(f"f.toml: {name}"), msg
        assert o.allowed in msg or f"allowed: {o.allowed}" in msg or o.kind == "int", (o.allowed, msg)
    raw, _ = _raw(where, key, _inside(o))
    if where == "supply" or where.startswith(("params", "plant_params", "sensing")) and key != "sample_period":
        build_scenario(raw, "f.toml")         # the inside value is accepted (keys without cross-key rules)


def test_every_params_field_is_declared_and_its_range_in_the_message():
    assert list(PARAM_OPTIONS) == [f.name for f in dataclasses.fields(Params)]
    with pytest.raises(ScenarioError, match=re.escape("f.toml: params.eps: 1 is out of range; allowed: (0, 1)")):
        build_scenario({"params": {"eps": 1.0}}, "f.toml")
    with pytest.raises(ScenarioError, match=re.escape("params.k_d[2]: -1 is out of range; allowed: >= 0")):
        build_scenario({"params": {"k_d": [1.0, 1.0, -1.0]}}, "f.toml")


def test_a_changed_declaration_changes_what_is_accepted(monkeypatch):
    build_scenario({"params": {"m_1": 12.0}}, "f.toml")
    monkeypatch.setitem(PARAM_OPTIONS, "m_1", dataclasses.replace(PARAM_OPTIONS["m_1"], hi=10.0))
    with pytest.raises(ScenarioError, match=re.escape("params.m_1: 12 is out of range; allowed: (0, 10]")):
        build_scenario({"params": {"m_1": 12.0}}, "f.toml")
    monkeypatch.setitem(REFERENCES["circle"].OPTIONS, "radius",
                        dataclasses.replace(REFERENCES["circle"].OPTIONS["radius"], hi=0.4))
    with pytest.raises(ScenarioError, match=re.escape("trajectory.radius: 0.5 is out of range; allowed: (0, 0.4]")):
        build_scenario({"trajectory": {"kind": "circle", "radius": 0.5}}, "f.toml")


def test_defaults_come_from_the_declarations(monkeypatch):
    sc = build_scenario({}, "f.toml")
    assert (sc.duration, sc.control_period, sc.method, sc.plant, sc.seed) == tuple(
        S.TOP_OPTIONS[k].default for k in ("duration", "control_period", "method", "plant", "seed"))
    np.testing.assert_array_equal(sc.q_v0, S.INITIAL_OPTIONS["velocity"].default)
    monkeypatch.setitem(S.TOP_OPTIONS, "duration", dataclasses.replace(S.TOP_OPTIONS["duration"], default=3.0))
    assert build_scenario({}, "f.toml").duration == 3.0


def _signature_defaults(cls) -> dict:
    return {n: p.default for n, p in inspect.signature(cls.__init__).parameters.items()
            if p.default is not inspect.Parameter.empty}


@pytest.mark.parametrize("cls", [*REFERENCES.values(), *CONTROLLERS.values(), *OBSERVERS.values()],
                         ids=lambda c: c.__name__)
def test_declared_defaults_are_the_constructors(cls):
    sig = _signature_defaults(cls)
    for name, o in cls.OPTIONS.items():
        if o.required:
            assert name not in sig
        else:
            assert tuple(sig[name]) == o.default if isinstance(o.default, tuple) else sig[name] == o.default, name
    assert set(sig) <= set(cls.OPTIONS), "a constructor argument the scenario cannot set"


def test_declared_dataclass_defaults():
    for cls in (*DISTURBANCES.values(), *EVENTS.values()):
        fields = {f.name: f.default for f in dataclasses.fields(cls)}
        assert set(fields) == set(cls.OPTIONS), cls
        for name, o in cls.OPTIONS.items():
            if not o.required:
                assert fields[name] == o.default, name
    spec = SensorSpec()
    assert spec.noise_std == SENSING_OPTIONS["noise_std"].default
    assert spec.quantization == SENSING_OPTIONS["quantization"].default
    assert spec.delay_steps == SENSING_OPTIONS["delay_steps"].default


# ------------------------------------------------------------------ blocks built from Python
def test_blocks_check_their_options_through_the_declarations():
    p = Params()
    with pytest.raises(InputError, match=re.escape("PID: mode: unknown value 'literal'; allowed: computed_torque, "
                                                   "direct")):
        PID(p, mode="literal")
    with pytest.raises(InputError, match=re.escape("HOSMO: max_step: 0 is out of range; allowed: > 0")):
        HOSMO(p, max_step=0.0)
    with pytest.raises(InputError, match="not a key of PID's options; allowed: mode"):
        check_options(PID, {"switching": "sign"})
    assert check_options(CONTROLLERS["rstsm"], {}) == {"switching": "integral"}
    assert check_options(HOSMO(p), {"max_step": 5e-4}) == {"max_step": 5e-4}
    assert isinstance(InputError("x"), ValueError)     # what a Python caller catches


class _Recording(Params):
    """Params that records which fields are read (to check the blocks' GAINS declarations)."""

    read: set = set()

    def __getattribute__(self, name):
        if not name.startswith("_"):
            type(self).read.add(name)
        return super().__getattribute__(name)


def _program():
    from mecanum_twin.io.logfile import Log

    return Log(t=np.array([0.0, 1.0]), U=np.zeros((2, 4)))


_ARGS = {"program": (_program(),)}     # blocks that cannot be built without an argument


@pytest.mark.parametrize("registry, kind", [(CONTROLLERS, k) for k in CONTROLLERS] + [(OBSERVERS, k) for k in OBSERVERS])
def test_declared_gains_are_the_gains_each_block_reads(registry, kind):
    """GAINS: the fields a block reads beyond the robot's model (its nominal eqs. (3)-(7), ModelCoeffs)."""
    from mecanum_twin.model.params import ModelCoeffs

    p = _Recording()
    _Recording.read = set()          # what construction itself read (every field) does not count
    ModelCoeffs.of(p)
    model = _Recording.read & set(PARAM_OPTIONS)
    _Recording.read = set()
    registry[kind](p, *_ARGS.get(kind, ()))
    assert set(registry[kind].GAINS) == (_Recording.read & set(PARAM_OPTIONS)) - model
    assert not set(registry[kind].GAINS) & model


# ------------------------------------------------------------------ docs/scenarios.md agrees with the declarations
def _doc_rows():
    """(section, {column: cell}) for every row of every table of docs/scenarios.md that has a key column;
    blank cells of the first column carry the row above's."""
    section, header, last = "", None, {}
    for line in (ROOT / "docs" / "scenarios.md").read_text().splitlines():
        if line.startswith("## "):
            section, header = line[3:], None
            continue
        if not line.startswith("|"):
            header = None
            continue
        cells = [c.strip() for c in line.strip("|").split("|")]
        if header is None:
            header, last = cells, {}
            continue
        if all(c and set(c) <= {"-", ":"} for c in cells):   # the separator row
            continue
        row = dict(zip(header, cells))
        if "key" in row:
            if not row[header[0]] and header[0] != "key":
                row[header[0]] = last.get(header[0], "")
            last = row
            yield section, row


def _declared(section: str, row: dict):
    """The declarations a docs row describes ({key: Option}), None for rows with no declaration (kind)."""
    names = re.findall(r"`([A-Za-z_0-9]+)`", row["key"])
    if names == ["kind"]:
        return None
    if section.startswith("Top level"):
        table = S.TOP_OPTIONS
    elif section.startswith("`[trajectory]`"):
        table = REFERENCES[row["kind"].strip("`")].OPTIONS
    elif section.startswith("`[disturbance]`"):
        table = Sinusoidal.OPTIONS
    elif section.startswith("`[[events]]`"):
        table = EVENTS["payload"].OPTIONS
    elif section.startswith("`[initial]`"):
        table = S.INITIAL_OPTIONS
    elif section.startswith("`[params]`"):
        table = PARAM_OPTIONS
    elif section.startswith("`[controller]`"):
        reg = CONTROLLERS if row["table"] == "`[controller]`" else OBSERVERS
        table = {k: o for cls in reg.values() for k, o in cls.OPTIONS.items()}
    elif section.startswith("`[plant_options]`"):
        table = PLANT_OPTIONS[row["table"].strip("`[]").split(".")[1]]
    elif section.startswith("`[supply]`"):
        table = S.SUPPLY_OPTIONS if row["table"] == "`[supply]`" else SENSING_OPTIONS
    else:
        raise AssertionError(f"a docs table in an unknown section: {section}")
    return {n: table[n] for n in names}


# bounds that depend on other keys (control_period, duration) or are not ranges
_DYNAMIC = {"duration", "integration_step", "time", "sample_period", "name", "points"}


def test_docs_tables_say_what_the_declarations_say():
    seen = {}
    for section, row in _doc_rows():
        declared = _declared(section, row)
        if declared is None:
            continue
        for name, o in declared.items():
            seen.setdefault(section, set()).add(name)
            if name in _DYNAMIC:
                continue
            doc = re.sub(r"\bpi\b", f"{math.pi:g}", row["allowed"].replace("`", ""))
            assert doc == o.allowed, f"docs/scenarios.md, {section}: {name}: {row['allowed']!r}, declared {o.allowed!r}"
            if o.unit and "meaning" in row:
                units = re.findall(r"\[([^\]]+)\]", row["meaning"])
                assert any(u.replace(" ", "") == o.unit.replace(" ", "") for u in units), \
                    f"docs/scenarios.md, {section}: {name}: unit [{o.unit}] not in {row['meaning']!r}"
    # every declared key has its row
    params = next(v for k, v in seen.items() if k.startswith("`[params]`"))
    assert params == set(PARAM_OPTIONS)
    sensing = next(v for k, v in seen.items() if k.startswith("`[supply]`"))
    assert sensing == set(SENSING_OPTIONS) | set(S.SUPPLY_OPTIONS)
    traj = next(v for k, v in seen.items() if k.startswith("`[trajectory]`"))
    assert traj == {k for cls in REFERENCES.values() for k in cls.OPTIONS}
