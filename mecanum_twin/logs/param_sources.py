"""Where a replay's (and an identification's) plant parameters come from: one rule (docs/logs.md, "Replay",
and docs/calibration.md, "Where the parameters come from").

The base is ``Params()``'s defaults (Table 1). Over it, in the order given, each source of ``--params``:
``log``, the parameters the log's own metadata names (a twin's log carries its scenario's, which for a
validation are the truth: used only when asked), or a FILE's ``[plant_params]`` table (as ``identify``
writes it); then ``--set plant_params.NAME=VALUE``. A parameter no source names keeps the default, never the
log's. :func:`resolve_params` applies the rule and keeps, per parameter, the source its value came from.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields

from mecanum_twin.io.tomlfile import InputError
from mecanum_twin.logs.setup import LogSetup
from mecanum_twin.model.params import Params
from mecanum_twin.sim.scenario import parse_params, read_params_file

BASE = "Params() defaults"
LOG = "log"           # the --params value that names the log's own metadata params
SET = "--set"
LIST_AT_MOST = 6      # a source naming more parameters is summarized by their count in the line


@dataclass(frozen=True)
class ParamSources:
    """The parameters (``params``) and, per field, the source its value came from (``by_name``: ``BASE``,
    the log's name, a file's path or ``--set``); ``applied``: the sources in the order applied, base first."""

    params: Params
    by_name: dict
    applied: tuple[str, ...]

    def line(self) -> str:
        """One line: which parameters came from which source (the last source first)."""
        parts = []
        for src in reversed(self.applied):
            names = [n for n, s in self.by_name.items() if s == src]
            if not names:
                continue
            what = ", ".join(names) if len(names) <= LIST_AT_MOST else f"{len(names)} parameters"
            parts.append(f"{what} from {src}" if src != BASE else
                         (f"the other {len(names)} from {BASE} (Table 1)" if len(parts) else f"all from {BASE} (Table 1)"))
        return "parameters: " + "; ".join(parts)

    def to_json(self) -> dict:
        return {"base": BASE, "applied": list(self.applied), "by_parameter": dict(self.by_name)}


def resolve_params(setup: LogSetup, sources: Sequence[str], sets: dict, log_name: str = "the log") -> ParamSources:
    """The rule of the module's docstring: ``Params()``, then each of ``sources`` (``"log"``: the log's
    metadata params through ``setup``; else a FILE's ``[plant_params]``), then ``sets`` (name -> value, from
    ``--set plant_params.*``). ``log_name`` names the log's source. A ``log`` source where the log names no
    parameters, a bad file, key or value is one line."""
    params = Params()
    by_name = {f.name: BASE for f in fields(Params)}
    applied = [BASE]
    for src in sources:
        if src == LOG:
            if setup.params is None:
                raise InputError(f"--params log: {log_name} names no parameters in its metadata (no params key); "
                                 "allowed: a log the twin wrote, or a FILE with a [plant_params] table")
            name = f"{log_name}'s metadata"
            params = params.replace(**{n: getattr(setup.params, n) for n in setup.params_named})
            named = setup.params_named
        else:
            name = str(src)
            table, params = read_params_file(src, params)
            named = tuple(table)
        by_name.update({n: name for n in named})
        applied.append(name)
    if sets:
        params = parse_params(SET, "plant_params", dict(sets), params)
        by_name.update({n: SET for n in sets})
        applied.append(SET)
    return ParamSources(params, by_name, tuple(applied))


def replay_settings(setup: LogSetup, sources: Sequence[str], sets: Sequence[str], plants: Sequence[str],
                    log_name: str = "the log") -> tuple[ParamSources, dict]:
    """``replay``'s settings: the parameters by :func:`resolve_params` from ``--params`` ``sources`` and the
    ``--set plant_params.*`` items of ``sets``; each plant's options, the log's own ``plant_options`` then
    ``--set plant_options.PLANT.*``, checked by the scenario's declarations. A bad key or value is one line
    (exit 2)."""
    from mecanum_twin.io.tomlfile import check_declared
    from mecanum_twin.plants import PLANT_OPTIONS
    from mecanum_twin.sim.scenario import ScenarioError, parse_value

    over: dict = {}
    options: dict = {p: setup.options_for(p) for p in plants}    # a twin's log: its scenario's options, then --set
    for item in sets:
        if "=" not in item:
            raise ScenarioError(f"--set: {item!r}: expected KEY=VALUE, e.g. plant_params.R_a=2.0")
        key, value = (s.strip() for s in item.split("=", 1))
        parts = key.split(".")
        if len(parts) == 2 and parts[0] == "plant_params":
            over[parts[1]] = parse_value(value)
        elif len(parts) == 3 and parts[0] == "plant_options" and parts[1] in PLANT_OPTIONS:
            if parts[1] in options:
                options[parts[1]][parts[2]] = parse_value(value)
            check_declared(ScenarioError, "--set", f"plant_options.{parts[1]}", {parts[2]: parse_value(value)},
                           PLANT_OPTIONS[parts[1]], f"plant_options.{parts[1]}")
        else:
            raise ScenarioError(f"--set: {key}: unknown key; allowed: plant_params.NAME, plant_options.PLANT.NAME "
                                f"(PLANT: {', '.join(PLANT_OPTIONS)})")
    return resolve_params(setup, sources, over, log_name), options


__all__ = ["BASE", "LOG", "ParamSources", "replay_settings", "resolve_params"]
