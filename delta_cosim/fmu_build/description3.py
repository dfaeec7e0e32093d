"""modelDescription.xml (FMI 3.0) of a plant, from the same variables as the FMI 2.0 one.

The value references are those of FMI 2.0 (:func:`codegen.real_slots`, then the glue's Integers,
then FMI 3.0's independent variable ``time``, as ``fmu/fmi3Functions.c`` numbers them). Reals are
Float64, the glue's Integers Int32; dependencies and derivatives name value references.
"""
from __future__ import annotations

from xml.sax.saxutils import quoteattr

from .codegen import GLUE_INTEGERS, RealSlot, real_slots
from .description import LOG_CATEGORIES, _bounds, _dependencies, unit_definitions, variable_attributes
from .explicit import ExplicitModel


def _float64(slot: RealSlot) -> str:
    attrs = variable_attributes(slot)
    if slot.unit:
        attrs += f" unit={quoteattr(slot.unit)}"
    attrs += _bounds(slot.min, slot.max)
    if slot.start is not None and slot.kind in ("parameter", "glue", "input"):
        attrs += f' start="{slot.start!r}"'
    if slot.state_vr is not None:
        attrs += f' derivative="{slot.state_vr}"'
    return f"    <Float64 {attrs}/>"


def model_description3(model: ExplicitModel, guid: str) -> str:
    """Return the FMI 3.0 modelDescription.xml text of the plant (Co-Simulation and Model Exchange)."""
    dae = model.dae
    slots = real_slots(model)
    name = dae.name
    time_vr = len(slots) + len(GLUE_INTEGERS)
    variables = [f'    <Float64 name="time" valueReference="{time_vr}" causality="independent" '
                 'variability="continuous" description="Simulation time" unit="s"/>']
    variables += [_float64(s) for s in slots]
    for k, (iname, start, low, high, description) in enumerate(GLUE_INTEGERS):
        bounds = _bounds(low, high)
        variables.append(f'    <Int32 name="{iname}" valueReference="{len(slots) + k}" description={quoteattr(description)}'
                         f' causality="parameter" variability="fixed" initial="exact"{bounds} start="{start}"/>')
    # _dependencies speaks FMI 2.0 indices (value reference + 1 here); FMI 3.0 names value references.
    deps = {index - 1: [d - 1 for d in dep] for index, dep in _dependencies(model, slots).items()}

    def unknown(tag: str, vr: int, with_deps: bool = True) -> str:
        dep = f' dependencies="{" ".join(map(str, deps[vr]))}"' if with_deps and deps[vr] else ""
        return f'    <{tag} valueReference="{vr}"{dep}/>'

    outputs = [s.vr for s in slots if s.output]
    derivatives = [s.vr for s in slots if s.kind == "derivative"]
    initial = sorted(set(outputs + derivatives + [s.vr for s in slots if s.kind == "state"]))
    structure = "\n".join([*(unknown("Output", vr) for vr in outputs),
                           *(unknown("ContinuousStateDerivative", vr) for vr in derivatives),
                           *(unknown("InitialUnknown", vr, False) for vr in initial)])
    flags = ('needsExecutionTool="false" canGetAndSetFMUState="true" canSerializeFMUState="true" '
             'providesDirectionalDerivatives="true"')
    units = {s.unit for s in slots if s.unit} | {"s"}
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="{name}" instantiationToken="{guid}"
  description={quoteattr(dae.description)}
  generationTool="delta-cosim fmu build --fmi 3 (pymoca, CasADi)" variableNamingConvention="structured">
  <ModelExchange modelIdentifier="{name}" {flags} needsCompletedIntegratorStep="false"/>
  <CoSimulation modelIdentifier="{name}" {flags} canHandleVariableCommunicationStepSize="true"
    hasEventMode="false" maxOutputDerivativeOrder="1" canReturnEarlyAfterIntermediateUpdate="false"/>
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
