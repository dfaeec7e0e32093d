"""Scenario files: the pydantic schema, YAML loading with ``file:line`` errors, and overrides.

>>> from delta_cosim.scenario import load_scenario, with_overrides
>>> s = load_scenario("scenarios/paper_comparison.yaml")            # doctest: +SKIP
>>> s2 = with_overrides(s, {"controllers.PD-SMC.gains.K": 5.0})     # doctest: +SKIP
"""
from .load import load_scenario, scenario_from_text, scenario_hash, with_overrides
from .schema import Controller, Disturbance, Plant, PlantEvent, PortMap, Scenario, Sensors, Simulation
from .yamlsource import ScenarioError

__all__ = ["load_scenario", "scenario_from_text", "scenario_hash", "with_overrides", "Scenario",
           "ScenarioError", "Controller", "Disturbance", "Plant", "PlantEvent", "PortMap", "Sensors", "Simulation"]
