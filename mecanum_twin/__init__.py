"""mecanum-twin: the paper's closed loop on the ideal model and on a MuJoCo contact-physics twin.

Notebook API: ``load_scenario(path, overrides=...)``, ``simulate(scenario) -> Result`` and
``simulate_batch(scenarios) -> BatchResult`` (many runs at once, ``batch[i]`` a :class:`Result`).
"""
from mecanum_twin.model.params import Params
from mecanum_twin.sim.scenario import Scenario, ScenarioError, load_scenario
from mecanum_twin.sim.simulate import BatchResult, Result, simulate, simulate_batch

__all__ = ["Params", "Scenario", "ScenarioError", "Result", "BatchResult", "load_scenario", "simulate",
           "simulate_batch"]
