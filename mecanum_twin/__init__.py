"""mecanum-twin: the paper's closed loop on the ideal model and on a MuJoCo contact-physics twin.

Notebook API: ``load_scenario(path, overrides=...)`` and ``simulate(scenario) -> Result``.
"""
from .params import Params
from .scenario import Scenario, ScenarioError, load_scenario
from .simulate import Result, simulate

__all__ = ["Params", "Scenario", "ScenarioError", "Result", "load_scenario", "simulate"]
