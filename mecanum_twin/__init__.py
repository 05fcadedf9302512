"""mecanum-twin: the paper's closed loop on the ideal model and on a MuJoCo contact-physics twin.

Notebook API: ``load_scenario(path, overrides=...)``, ``simulate(scenario) -> Result`` and
``simulate_batch(scenarios) -> BatchResult`` (many runs at once, ``batch[i]`` a :class:`Result`); a robot's
log: ``read_log(path)``, ``predict(log, plant)`` (its voltages replayed open loop) and ``identify_logs(logs,
load_fit(path))`` (the plant's parameters fitted to logs).

Each name is imported from its module on first use (``mecanum_twin.simulate``), so ``import mecanum_twin``
alone imports neither numpy's users nor numba.
"""
from __future__ import annotations

import importlib

# public name -> the module that defines it
_HOMES = {
    "Params": "mecanum_twin.model.params",
    "Scenario": "mecanum_twin.sim.scenario",
    "ScenarioError": "mecanum_twin.sim.scenario",
    "load_scenario": "mecanum_twin.sim.scenario",
    "Result": "mecanum_twin.sim.results",
    "BatchResult": "mecanum_twin.sim.results",
    "simulate": "mecanum_twin.sim.simulate",
    "simulate_batch": "mecanum_twin.sim.simulate",
    "read_log": "mecanum_twin.io.logfile",
    "predict": "mecanum_twin.logs.replay",
    "load_fit": "mecanum_twin.studies.identify.spec",
    "identify_logs": "mecanum_twin.studies.identify.run",
}

__all__ = list(_HOMES)


def __getattr__(name: str):
    home = _HOMES.get(name)
    if home is None:
        raise AttributeError(f"module 'mecanum_twin' has no attribute {name!r}")
    value = getattr(importlib.import_module(home), name)
    globals()[name] = value          # imported once
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})


def __dir__():
    return sorted(set(globals()) | set(__all__))     # the lazy names too (a notebook's completion lists them)
