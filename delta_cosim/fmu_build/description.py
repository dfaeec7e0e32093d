"""modelDescription.xml (FMI 2.0) generated from the model's variables.

Variables appear in value-reference order (see :func:`codegen.real_slots`), each with causality,
variability, initial, unit, description, start and, where the Modelica source declares them (or the
glue enforces them, for its Integers), min and max. ModelStructure lists outputs, derivatives and
initial unknowns; the dependencies of derivatives and outputs come from the sparsity of CasADi
Jacobians with respect to states and inputs, those of the initial unknowns (states, derivatives and
outputs at the start) from the Jacobian of the initialization with respect to inputs and parameters.
"""
from __future__ import annotations

import re
from xml.sax.saxutils import quoteattr

from .codegen import GLUE_INTEGERS, RealSlot, real_slots
from .explicit import ExplicitModel

#: SI base-unit exponents of the unit symbols our models use (FMI 2.0 BaseUnit attributes).
_BASE = {
    "m": {"m": 1}, "kg": {"kg": 1}, "s": {"s": 1}, "rad": {"rad": 1}, "1": {},
    "N": {"kg": 1, "m": 1, "s": -2}, "A": {"A": 1}, "K": {"K": 1}, "W": {"kg": 1, "m": 2, "s": -3},
    "J": {"kg": 1, "m": 2, "s": -2}, "V": {"kg": 1, "m": 2, "s": -3, "A": -1},
}
_TOKEN = re.compile(r"^([A-Za-z]+|1)(-?\d+)?$")


def base_exponents(unit: str) -> dict[str, int]:
    """SI base-unit exponents of a Modelica unit string like ``N.m.s/rad`` or ``m/s2``."""
    exps: dict[str, int] = {}
    num, _, den = unit.partition("/")
    for part, sign in ((num, 1), (den, -1)):
        for token in filter(None, part.strip("()").split(".")):
            match = _TOKEN.match(token)
            if not match or match.group(1) not in _BASE:
                raise ValueError(f"unit {unit!r}: unknown symbol {token!r}")
            power = int(match.group(2) or 1) * sign
            for base, e in _BASE[match.group(1)].items():
                exps[base] = exps.get(base, 0) + e * power
    return {k: v for k, v in exps.items() if v}


#: The log categories of every FMU we build, in the order the glue numbers them (fmu/*.c).
LOG_CATEGORIES = """  <LogCategories>
    <Category name="logEvents" description="Lifecycle transitions and resets"/>
    <Category name="logStatusWarning" description="Warnings"/>
    <Category name="logStatusDiscard" description="Values refused with fmi2Discard: out of range, not finite; status kinds not provided"/>
    <Category name="logStatusError" description="Errors: wrong calls, failed evaluations"/>
  </LogCategories>"""


def unit_definitions(units: set[str]) -> str:
    """The ``UnitDefinitions`` element (FMI 2.0 and 3.0 alike) of the units used."""
    return "  <UnitDefinitions>\n" + _unit_definitions(units) + "\n  </UnitDefinitions>"


def _unit_definitions(units: set[str]) -> str:
    rows = []
    for unit in sorted(units):
        attrs = "".join(f' {k}="{v}"' for k, v in sorted(base_exponents(unit).items()))
        rows.append(f'    <Unit name={quoteattr(unit)}><BaseUnit{attrs}/></Unit>')
    return "\n".join(rows)


_ROLE = {
    # kind: (causality, variability, initial)
    "parameter": ("parameter", "fixed", "exact"),
    "glue": ("parameter", "fixed", "exact"),
    "state": (None, "continuous", "calculated"),
    "derivative": ("local", "continuous", "calculated"),
    "input": ("input", "continuous", None),
    "output": ("output", "continuous", "calculated"),
}


def _bounds(low, high) -> str:
    """The ``min``/``max`` attributes of a Real or Integer element (FMI 2.0 §2.2.7), empty when unbounded."""
    return "".join(f' {key}="{value!r}"' for key, value in (("min", low), ("max", high)) if value is not None)


def variable_attributes(slot: RealSlot) -> str:
    """The attributes FMI 2.0 ScalarVariable and FMI 3.0 Float64 share: name, value reference,
    description, causality, variability and initial."""
    causality, variability, initial = _ROLE[slot.kind]
    if slot.tunable:
        variability = "tunable"
    if slot.kind == "state":
        causality = "output" if slot.output else "local"
    attrs = f'name={quoteattr(slot.name)} valueReference="{slot.vr}"'
    if slot.description:
        attrs += f" description={quoteattr(slot.description)}"
    attrs += f' causality="{causality}" variability="{variability}"'
    return attrs + (f' initial="{initial}"' if initial else "")


def _real_variable(slot: RealSlot) -> str:
    attrs = variable_attributes(slot)
    real = ""
    if slot.unit:
        real += f" unit={quoteattr(slot.unit)}"
    real += _bounds(slot.min, slot.max)
    if slot.state_vr is not None:
        real += f' derivative="{slot.state_vr + 1}"'
    if slot.start is not None and slot.kind in ("parameter", "glue", "input"):
        real += f' start="{slot.start!r}"'
    return f"    <ScalarVariable {attrs}>\n      <Real{real}/>\n    </ScalarVariable>"


def _dependencies(model: ExplicitModel, slots: list[RealSlot]) -> dict[int, list[int]]:
    """Index lists (1-based) of the states and inputs each derivative and output depends on."""
    import casadi as ca

    dae = model.dae
    nx = dae.x.numel()
    state_index = [s.vr + 1 for s in slots if s.kind == "state"]
    input_index = [s.vr + 1 for s in slots if s.kind == "input"]
    known = state_index + input_index
    deps: dict[int, list[int]] = {}
    args = [dae.t, dae.x, dae.u, dae.p]
    for fn, kind in ((model.ode, "derivative"), (model.outputs, "output")):
        expr = fn(*args)
        sparsity = ca.jacobian(expr, ca.vertcat(dae.x, dae.u)).sparsity()
        rows = [s for s in slots if s.kind == kind]
        for r, slot in enumerate(rows):
            deps[slot.vr + 1] = [known[c] for c in range(nx + dae.u.numel()) if sparsity.has_nz(r, c)]
    for slot in slots:
        if slot.kind == "state":
            deps[slot.vr + 1] = [slot.vr + 1]  # a state output is the state itself
    return deps


def _initial_dependencies(model: ExplicitModel, slots: list[RealSlot]) -> dict[int, list[int]]:
    """Index lists (1-based) of the inputs and parameters each initial unknown depends on: the
    knowns of initialization mode (FMI 2.0 §2.2.8: inputs and variables with initial="exact")."""
    import casadi as ca

    dae = model.dae
    start = ca.vertcat(*model.start())  # x0, der(x) and the algebraic outputs at the start
    sparsity = ca.jacobian(start, ca.vertcat(dae.u, dae.p)).sparsity()
    known = [s.vr + 1 for s in slots if s.kind == "input"] + [s.vr + 1 for s in slots if s.kind == "parameter"]
    rows = [s for kind in ("state", "derivative", "output") for s in slots if s.kind == kind]
    return {slot.vr + 1: sorted(known[c] for c in range(len(known)) if sparsity.has_nz(r, c))
            for r, slot in enumerate(rows)}


def model_description(model: ExplicitModel, guid: str, source_files: list[str]) -> str:
    """Return the modelDescription.xml text of the FMU (both Co-Simulation and Model Exchange)."""
    dae = model.dae
    slots = real_slots(model)
    name = dae.name
    units = {s.unit for s in slots if s.unit}
    variables = [_real_variable(s) for s in slots]
    # The glue's Integers carry the bounds fmi2SetInteger enforces, so an importer can refuse a bad
    # value before instantiating.
    for k, (iname, start, low, high, description) in enumerate(GLUE_INTEGERS):
        bounds = _bounds(low, high)
        variables.append(
            f'    <ScalarVariable name="{iname}" valueReference="{len(slots) + k}" description={quoteattr(description)}'
            f' causality="parameter" variability="fixed" initial="exact">\n      <Integer{bounds} start="{start}"/>\n'
            "    </ScalarVariable>")
    deps, initial_deps = _dependencies(model, slots), _initial_dependencies(model, slots)

    def unknown(index: int, dependencies: dict) -> str:
        return f'      <Unknown index="{index}" dependencies="{" ".join(map(str, dependencies[index]))}"/>'

    outputs = [s.vr + 1 for s in slots if s.output]
    derivatives = [s.vr + 1 for s in slots if s.kind == "derivative"]
    initial = sorted(set(outputs + derivatives + [s.vr + 1 for s in slots if s.kind == "state"]))
    files = "\n".join(f'      <File name="{f}"/>' for f in source_files)
    flags = ('needsExecutionTool="false" canGetAndSetFMUstate="true" canSerializeFMUstate="true" '
             'providesDirectionalDerivative="true" canNotUseMemoryManagementFunctions="true"')

    def section(tag: str, indices: list[int], dependencies: dict) -> list[str]:
        # The schema wants at least one Unknown in a list that is present: an empty one is left out.
        return [f"    <{tag}>", *[unknown(i, dependencies) for i in indices], f"    </{tag}>"] if indices else []

    structure = "\n".join([*section("Outputs", outputs, deps), *section("Derivatives", derivatives, deps),
                            *section("InitialUnknowns", initial, initial_deps)])
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="{name}" guid="{guid}"
  description={quoteattr(dae.description)}
  generationTool="delta-cosim fmu build (pymoca, CasADi)" variableNamingConvention="structured"
  numberOfEventIndicators="0">
  <ModelExchange modelIdentifier="{name}" {flags} completedIntegratorStepNotNeeded="true">
    <SourceFiles>
{files}
    </SourceFiles>
  </ModelExchange>
  <CoSimulation modelIdentifier="{name}" {flags} canHandleVariableCommunicationStepSize="true"
    canInterpolateInputs="false" maxOutputDerivativeOrder="1" canRunAsynchronuously="false">
    <SourceFiles>
{files}
    </SourceFiles>
  </CoSimulation>
{unit_definitions(units)}
{LOG_CATEGORIES}
  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.001"/>
  <ModelVariables>
{chr(10).join(variables)}
  </ModelVariables>
  <ModelStructure>
{structure}
  </ModelStructure>
</fmiModelDescription>
"""
