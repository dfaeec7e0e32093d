"""Co-simulation: preparing a run, the master loop, its manipulators and observers, and runs.

>>> from delta_cosim.scenario import load_scenario
>>> from delta_cosim.cosim import simulate, run
>>> s = load_scenario("scenarios/paper_comparison.yaml")     # doctest: +SKIP
>>> record = simulate(s, "PD-ASMC")                          # one controller, no files  # doctest: +SKIP
>>> result = run(s, out_dir="runs/paper")                    # all controllers, files    # doctest: +SKIP
"""
from .master import simulate
from .observers import DivergenceError
from ..fmi import FMU, PlantError, PlantStepError
from .runner import RunResult, run
from .preparation import prepare

__all__ = ["simulate", "run", "RunResult", "prepare", "FMU", "PlantError", "PlantStepError",
           "DivergenceError"]
