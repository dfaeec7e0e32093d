"""The unit of what a sweep varies, from whoever declares it: the law, the plant FMU or the scenario.

A gain's unit is the one its law declares (ISMC's ``Kp`` is 1/s², PD-SMC's N·m/rad), a plant
parameter's (and a robot or nominal geometry field's, which the run writes to the FMU parameter of
the same name) the one the FMU declares, a plant event's value that of its parameter, a disturbance
the torque port's. Only the scenario's own fields (time grid, trajectory, sensors) are listed here.
"""
from __future__ import annotations

from ..fmi.ports import ROLE

#: Units of the scenario's own numeric fields, by dotted path (the trajectory's by parameter name).
SCENARIO_UNITS = {
    "simulation.h": "s", "simulation.duration": "s", "simulation.controller_period": "s",
    "simulation.limits.theta": "rad", "simulation.limits.omega": "rad/s",
    "sensors.noise_std": "rad", "sensors.velocity_noise_std": "rad/s",
    "trajectory.T": "s", "trajectory.R": "m", "trajectory.centre": "m",
    "plant.initial_offset": "rad", "plant.initial_velocity_offset": "rad/s",
    "disturbances.time": "s", "disturbances.duration": "s", "plant_events.time": "s",
}


def target_unit(scenario, target: str, fmu_variables: dict | None) -> str | None:
    """The unit of the scenario field at dotted path ``target``, or None when nobody declares one.

    Parameters
    ----------
    scenario : Scenario
        The sweep's base scenario (its controllers' laws, its plant events).
    target : str
        A sweep path: ``controllers.PD-SMC.gains.K``, ``plant.parameters.payload``, ``robot.L``, ...
    fmu_variables : dict or None
        The plant FMU's variables by name (None: FMU units unknown).
    """
    from ..control import get_law

    parts = target.split(".")
    if parts[0] == "controllers" and len(parts) == 4 and parts[2] == "gains":
        controller = scenario.controllers[int(parts[1])] if parts[1].isdigit() else scenario.controller(parts[1])
        law = get_law(controller.law)
        return next((g.unit for g in law.gains if g.name == parts[3]), None)
    if parts[0] in ("plant_events", "disturbances") and len(parts) == 3:
        if parts[2] == "value":
            if parts[0] == "disturbances":
                return ROLE["torque"].unit
            return _fmu_unit(fmu_variables, scenario.plant_events[int(parts[1])].parameter)
        return SCENARIO_UNITS.get(f"{parts[0]}.{parts[2]}")
    if target in SCENARIO_UNITS:
        return SCENARIO_UNITS[target]
    if parts[0] in ("plant", "robot", "nominal"):  # plant.parameters.x, robot.x, nominal[.geometry].x
        return _fmu_unit(fmu_variables, parts[-1])
    return None


def _fmu_unit(variables: dict | None, name: str) -> str | None:
    var = (variables or {}).get(name)
    unit = getattr(var, "unit", None) or getattr(getattr(var, "declaredType", None), "unit", None)
    return unit if unit not in (None, "", "1") else None


def plant_variables(scenario) -> dict | None:
    """The plant FMU's variables by name (reading its model description only), or None when the
    FMU cannot be had (its units are then unknown, and the axes say none)."""
    from ..cosim.preparation import plant_path
    from ..errors import DeltaCosimError
    from ..fmi import FMU

    try:
        return FMU(plant_path(scenario), co_simulation=False).variables
    except DeltaCosimError:
        return None


def axis_label(sweep, name: str, fmu_variables: dict | None = None) -> str:
    """A sweep parameter's axis label: its name, its unit when every field it sets declares the same
    one, and those fields."""
    unit = parameter_unit(sweep, name, fmu_variables)
    return f"{name}{f' [{unit}]' if unit else ''} ({', '.join(_parameter(sweep, name).targets)})"


def parameter_unit(sweep, name: str, fmu_variables: dict | None = None) -> str | None:
    """The unit of sweep parameter ``name`` when every field it sets declares the same one, else None."""
    variables = fmu_variables if fmu_variables is not None else plant_variables(sweep.scenario)
    units = {target_unit(sweep.scenario, target, variables) for target in _parameter(sweep, name).targets}
    return units.pop() if len(units) == 1 and None not in units else None


def _parameter(sweep, name: str):
    mc = sweep.spec.monte_carlo.parameters if sweep.spec.monte_carlo else {}
    return sweep.spec.grid.get(name) or mc[name]
