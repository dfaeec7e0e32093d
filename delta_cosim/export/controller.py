"""``law export``: a control law as an FMI 2.0 Co-Simulation FMU, from the same generated C the
co-simulation master compiles.

The FMU samples every ``dt`` seconds (its only communication step): its outputs τ and S are the
law's at the inputs last set, and ``fmi2DoStep`` commits the law's state (the PID's integral of e).
Gains and the nominal model are parameters; the gains and the nominal masses are tunable (they
enter the law as plain numbers each sample), the nominal geometry and ``dt`` are fixed.
"""
from __future__ import annotations

import re
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from ..control.codegen import generate_c
from ..robot.dynamics import NOMINAL_PARAMETERS
from .block import BlockSpec, ExportError, Real, build_block_fmu, fmi_unit

#: The controller FMU's inputs: (name, law input, unit, meaning), 3 entries each (joints 1..3).
CONTROLLER_INPUTS = (
    ("theta", "theta", "rad", "measured joint angle"),
    ("theta_dot", "dtheta", "rad/s", "measured joint velocity"),
    ("theta_d", "theta_d", "rad", "reference joint angle"),
    ("theta_dot_d", "dtheta_d", "rad/s", "reference joint velocity"),
    ("theta_ddot_d", "ddtheta_d", "rad/s2", "reference joint acceleration"),
)
#: Its outputs: (name, meaning).
CONTROLLER_OUTPUTS = (("tau", "joint torque command"), ("S", "sliding surface (zeros for a law without one)"))
#: Units and lower bounds of the nominal-model parameters; the geometry (first four) is fixed.
_NOMINAL_UNITS = {"sB": "m", "sP": "m", "L": "m", "l": "m", "mn": "kg", "mab": "kg", "mb": "kg", "mc": "kg",
                  "g": "m/s2", "r": "1", "payload": "kg", "Im": "kg.m2", "kr": "1"}
_NOMINAL_FIXED = ("sB", "sP", "L", "l")


def joint_names(name: str) -> list[str]:
    """``name[1]``, ``name[2]``, ``name[3]``: FMI structured names of a per-joint quantity."""
    return [f"{name}[{i}]" for i in (1, 2, 3)]


def model_identifier(name: str) -> str:
    """A C identifier for the FMU made from a law or controller name (``PD-ASMC`` → ``PD_ASMC``)."""
    ident = re.sub(r"\W", "_", name)
    return ident if re.match(r"[A-Za-z_]", ident) else "_" + ident


def parse_gains(law, items: list[str] | None) -> dict[str, object] | None:
    """``--gains`` items ``NAME=V`` or ``NAME=V1,V2,V3`` → a gain mapping; None for no items.

    Every gain of the law must be given, so that an exported controller never carries a default
    its user did not choose.

    Raises
    ------
    ExportError
        A malformed item, an unknown or a missing gain.
    """
    if not items:
        return None
    gains: dict[str, object] = {}
    for item in items:
        name, sep, text = item.partition("=")
        try:
            values = [float(v) for v in text.split(",")] if sep and text else []
        except ValueError:
            values = []
        if len(values) not in (1, 3):
            raise ExportError(f"--gains {item!r}: write NAME=VALUE or NAME=V1,V2,V3 (joints 1..3), e.g. Kp=375")
        gains[name.strip()] = values[0] if len(values) == 1 else values
    unknown = sorted(set(gains) - set(law.gain_names))
    if unknown:
        raise ExportError(f"law {law.name!r} has no gain {unknown[0]!r}; its gains are {', '.join(law.gain_names)}")
    missing = [g for g in law.gain_names if g not in gains]
    if missing:
        raise ExportError(f"law {law.name!r}: gain {missing[0]!r} is missing from --gains; give every gain "
                          f"({', '.join(law.gain_names)}), or none for the defaults")
    return gains


def controller_spec(law, gains: Mapping[str, object] | None = None, nominal=None, dt: float = 1e-3,
                    name: str | None = None, stop_time: float = 10.0) -> BlockSpec:
    """The block of ``law`` with ``gains`` (checked as the master checks them), ``nominal`` and period ``dt``."""
    gain_vector = law.gain_vector(gains)
    nominal_vector = law.nominal_vector(nominal)
    parameters = []
    for k, gain in enumerate(law.gains):
        for j, pname in enumerate(joint_names(gain.name)):
            parameters.append(Real(pname, fmi_unit(gain.unit), f"{gain.meaning}, joint {j + 1}",
                                   float(gain_vector[3 * k + j]), tunable=True, minimum=gain.minimum,
                                   strict=gain.strict))
    for k, pname in enumerate(NOMINAL_PARAMETERS):
        fixed = pname in _NOMINAL_FIXED
        parameters.append(Real(f"nominal.{pname}", _NOMINAL_UNITS[pname], f"controllers' nominal model: {pname}",
                               float(nominal_vector[k]), tunable=not fixed, minimum=0.0, strict=fixed,
                               maximum=1.0 if pname == "r" else None))
    parameters.append(Real("dt", "s", "sample period: the law's state advances by dt each step", float(dt),
                           minimum=0.0, strict=True))
    inputs = tuple(Real(n, unit, f"{meaning}, joint {j + 1}")
                   for name_, _, unit, meaning in CONTROLLER_INPUTS for j, n in enumerate(joint_names(name_)))
    s_unit = fmi_unit(law.surface_unit) if law.has_surface else ""
    outputs = tuple(Real(n, unit, f"{meaning}, joint {j + 1}")
                    for (name_, meaning), unit in zip(CONTROLLER_OUTPUTS, ("N.m", s_unit))
                    for j, n in enumerate(joint_names(name_)))
    state = tuple(Real(f"state[{i + 1}]", "", f"the law's state ({law.state_unit}), entry {i + 1}")
                  for i in range(law.state_size))
    function = law.function
    return BlockSpec(
        name=model_identifier(name or law.name), description=f"delta-cosim control law {law.name}: {law.title}",
        parameters=tuple(parameters), inputs=inputs, outputs=outputs, state=state,
        implementation="law_block.c", period=float(dt), time_varying=False, step_size=float(dt),
        stop_time=float(stop_time),
        defines={"LAW_FUNCTION": law.c_name, "LAW_SZ_ARG": function.sz_arg(), "LAW_SZ_RES": function.sz_res(),
                 "LAW_SZ_IW": function.sz_iw(), "LAW_SZ_W": function.sz_w(),
                 "N_GAIN_ENTRIES": len(gain_vector), "N_NOMINAL": len(NOMINAL_PARAMETERS)},
        sources={f"{law.c_name}.c": generate_c(function)},
        output_dependencies=_output_dependencies(function))


def _output_dependencies(function) -> dict[str, list[int]]:
    """Per output variable, the FMU inputs (indices 0..14) it depends on, from CasADi's Jacobian sparsity."""
    deps = {}
    for out_index, (out_name, _) in enumerate(CONTROLLER_OUTPUTS):
        for j, var in enumerate(joint_names(out_name)):
            deps[var] = [3 * k + i for k in range(len(CONTROLLER_INPUTS)) for i in range(3)
                         if function.sparsity_jac(k, out_index).has_nz(j, i)]
    return deps


def export_law(law, out_dir: Path | str, gains=None, nominal=None, dt: float = 1e-3, name: str | None = None,
               stop_time: float = 10.0) -> Path:
    """Build the controller FMU of ``law`` into ``out_dir``; returns the ``.fmu`` path.

    Raises
    ------
    LawError
        A gain is unknown or out of its range, or the nominal model is malformed.
    ExportError
        ``out_dir`` cannot be written.
    """
    if not (np.isfinite(dt) and dt > 0):
        raise ExportError(f"controller period {dt!r} s must be a finite number > 0")
    return build_block_fmu(controller_spec(law, gains, nominal, dt, name, stop_time), out_dir)


def scenario_controller(scenario, controller: str):
    """The law, gains, nominal model, period and name of ``controller`` in ``scenario``, checked
    (located errors) as a run checks them, without opening the plant.

    Returns
    -------
    tuple
        ``(law, gains, nominal, dt, name)``: the law object, the scenario's gain mapping, its
        NominalModel, the controller period in s and the controller's name.
    """
    from ..cosim.preparation import build_geometry, build_nominal, get_controller_law

    ctl = scenario.controller(controller)
    law = get_controller_law(scenario, scenario.controllers.index(ctl))
    nominal = build_nominal(scenario, build_geometry(scenario))
    return law, dict(ctl.gains), nominal, scenario.simulation.ratio * scenario.simulation.h, ctl.name
