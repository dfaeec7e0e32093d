"""``scenario export``: a scenario's closed loop as an SSP 1.0 archive any SSP importer can run.

The archive holds three FMUs in ``resources/``: the plant (ours, or the user's FMU the scenario
names), one controller of the scenario as a controller FMU (``law export``) and the reference
trajectory as a reference FMU, both built from what our master uses. ``SystemStructure.ssd``
connects plant outputs and reference to the controller's inputs and its τ to the plant's torque
inputs, by the names the scenario's port map resolves; SSV files give the parameter values (the
plant's parameters and start angles, the controller's gains, nominal model and period); the
DefaultExperiment carries the stop time and, as an Open Simulation Platform annotation that
libcosim reads, the base step h, with the controller's period as its step-size hint.

What only our master does (sensor models, disturbance pulses, plant events) has no place in an
SSP: a scenario using them is refused with a one-line error rather than exported without them.
"""
from __future__ import annotations

import os
import shutil
import tempfile
import zipfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

from ..errors import one_line
from .block import ExportError, build_block_fmu, writable_folder
from .controller import CONTROLLER_INPUTS, controller_spec, joint_names, scenario_controller
from .reference import REFERENCE_OUTPUTS, reference_spec

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}
#: Element names in the SSD (libcosim and our tests look them up by these).
PLANT, CONTROLLER, REFERENCE = "plant", "controller", "reference"
_SSV_TYPES = {"Real": "Real", "Integer": "Integer", "Boolean": "Boolean"}


def refuse_manipulators(scenario) -> None:
    """A one-line error for scenario features an SSP cannot carry (they are our master's manipulators)."""
    checks = [("sensors", scenario.sensors.active, "sensor models"),
              ("disturbances", bool(scenario.disturbances), "disturbance pulses"),
              ("plant_events", bool(scenario.plant_events), "plant events")]
    for field, present, what in checks:
        if present:
            raise ExportError(f"{scenario.where(field)}: {field}: {what} exist only in delta-cosim's master and "
                              "cannot be written into an SSP; remove them from the scenario to export it")


def _connector(name: str, kind: str) -> str:
    return f'          <ssd:Connector name={quoteattr(name)} kind="{kind}"><ssc:Real/></ssd:Connector>'


def _component(name: str, source: str, connectors: list[tuple[str, str]], ssv: str | None, step: float | None) -> str:
    lines = [f'      <ssd:Component name="{name}" type="application/x-fmu-sharedlibrary" source="{source}">',
             "        <ssd:Connectors>", *(_connector(n, k) for n, k in connectors), "        </ssd:Connectors>"]
    if ssv is not None:
        lines += ["        <ssd:ParameterBindings>", f'          <ssd:ParameterBinding source="{ssv}"/>',
                  "        </ssd:ParameterBindings>"]
    if step is not None:
        lines += ["        <ssd:Annotations>", '          <ssc:Annotation type="com.opensimulationplatform">',
                  f'            <osp:StepSizeHint value="{step!r}"/>', "          </ssc:Annotation>",
                  "        </ssd:Annotations>"]
    return "\n".join([*lines, "      </ssd:Component>"])


def parameter_set(name: str, values: dict[str, tuple[str, object]]) -> str:
    """An SSV 1.0 parameter set: ``values`` maps a variable name to (FMI type, value)."""
    rows = []
    for var, (kind, value) in values.items():
        text = str(bool(value)).lower() if kind == "Boolean" else (repr(float(value)) if kind == "Real" else str(int(value)))
        rows.append(f"    <ssv:Parameter name={quoteattr(var)}><ssv:{kind} value=\"{text}\"/></ssv:Parameter>")
    return (f'<?xml version="1.0" encoding="UTF-8"?>\n<ssv:ParameterSet xmlns:ssv="{NS["ssv"]}" version="1.0" '
            f"name={quoteattr(name)}>\n  <ssv:Parameters>\n" + "\n".join(rows) + "\n  </ssv:Parameters>\n</ssv:ParameterSet>\n")


def plant_values(prep, md) -> dict[str, tuple[str, object]]:
    """The plant's parameter set: what our master sets before initialising it, with FMI types."""
    types = {v.name: v.type for v in md.modelVariables}
    values = {name: (_SSV_TYPES.get(types.get(name, "Real"), "Real"), value) for name, value in prep.parameters.items()}
    values.update({name: ("Real", float(v)) for name, v in zip(prep.layout.start.names, prep.theta0)})
    return values


def system_description(name: str, prep, plant_source: str, h: float, dt: float, duration: float) -> str:
    """SystemStructure.ssd of the closed loop (plant, controller, reference)."""
    layout = prep.layout
    ctl_inputs = [n for port, _, _, _ in CONTROLLER_INPUTS for n in joint_names(port)]
    plant_out = [*layout.theta.names, *layout.omega.names]
    ref_out = [n for port, _, _, _ in REFERENCE_OUTPUTS for n in joint_names(port)]
    links = [(PLANT, p, CONTROLLER, c) for p, c in zip(plant_out, ctl_inputs[:6])]
    links += [(REFERENCE, r, CONTROLLER, c) for r, c in zip(ref_out[:9], ctl_inputs[6:])]
    links += [(CONTROLLER, c, PLANT, p) for c, p in zip(joint_names("tau"), layout.torque.names)]
    components = [
        _component(PLANT, plant_source, [*((n, "input") for n in layout.torque.names), *((n, "output") for n in plant_out)],
                   "resources/plant.ssv", None),
        _component(CONTROLLER, "resources/Controller.fmu",
                   [*((n, "input") for n in ctl_inputs), *((n, "output") for n in joint_names("tau") + joint_names("S"))],
                   "resources/controller.ssv", dt),
        _component(REFERENCE, "resources/Reference.fmu", [(n, "output") for n in ref_out],
                   None, None),
    ]
    connections = [f'      <ssd:Connection startElement="{a}" startConnector={quoteattr(b)} endElement="{c}" '
                   f"endConnector={quoteattr(d)}/>" for a, b, c, d in links]
    xmlns = " ".join(f'xmlns:{k}="{v}"' for k, v in NS.items())
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription {xmlns} version="1.0" name={quoteattr(name)}
  generationTool="delta-cosim scenario export">
  <ssd:System name={quoteattr(name)} description="delta robot closed loop: plant, controller, reference">
    <ssd:Elements>
{chr(10).join(components)}
    </ssd:Elements>
    <ssd:Connections>
{chr(10).join(connections)}
    </ssd:Connections>
  </ssd:System>
  <ssd:DefaultExperiment startTime="0" stopTime="{duration!r}">
    <ssd:Annotations>
      <ssc:Annotation type="com.opensimulationplatform">
        <osp:Algorithm><osp:FixedStepAlgorithm baseStepSize="{h!r}"/></osp:Algorithm>
      </ssc:Annotation>
    </ssd:Annotations>
  </ssd:DefaultExperiment>
</ssd:SystemStructureDescription>
"""


def export_ssp(scenario, controller: str, out: Path | str, plant=None) -> Path:
    """Write the SSP archive of ``scenario`` with its controller ``controller`` to ``out``.

    Parameters
    ----------
    scenario : Scenario
    controller : str
        The name of one of the scenario's controllers.
    out : path
        The ``.ssp`` file to write (its folder is created).
    plant : path, optional
        A plant FMU replacing the scenario's (as ``run --plant``).

    Raises
    ------
    ExportError
        The scenario uses sensors, disturbances or plant events, or ``out`` cannot be written.
    DeltaCosimError
        Any error the scenario would raise in a run (ports, ranges, gains), located.
    """
    import fmpy

    from ..cosim.preparation import prepare

    out = Path(out)
    if out.suffix != ".ssp":
        raise ExportError(f"--ssp {out}: an SSP archive's name ends in .ssp; name the file OUT.ssp")
    refuse_manipulators(scenario)
    law, gains, nominal, dt, _ = scenario_controller(scenario, controller)
    writable_folder(out.parent, f"SSP archive {out.name}", "--ssp")
    prep = prepare(scenario, plant)
    try:
        grid = prep.grid
        duration = grid.n_steps * grid.h
        plant_path = Path(prep.plant.path)
        with tempfile.TemporaryDirectory(prefix="ssp-") as tmp:
            root = Path(tmp)
            resources = root / "resources"
            control = controller_spec(law, gains, nominal, dt, name="Controller", stop_time=duration)
            build_block_fmu(control, resources)
            build_block_fmu(reference_spec(prep.reference, grid.h, name="Reference"), resources)
            shutil.copy(plant_path, resources / plant_path.name)
            md = fmpy.read_model_description(str(plant_path))
            spec_values = {r.name: ("Real", r.start) for r in control.parameters}
            (resources / "plant.ssv").write_text(parameter_set("plant", plant_values(prep, md)), encoding="utf-8")
            (resources / "controller.ssv").write_text(parameter_set("controller", spec_values), encoding="utf-8")
            (root / "SystemStructure.ssd").write_text(
                system_description(scenario.name, prep, f"resources/{plant_path.name}", grid.h, dt, duration),
                encoding="utf-8")
            partial = out.with_name(f".{out.name}.tmp")
            try:
                with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as z:
                    for item in sorted(root.rglob("*")):
                        if item.is_file():
                            z.write(item, item.relative_to(root).as_posix())
                os.replace(partial, out)
            except OSError as exc:
                partial.unlink(missing_ok=True)
                raise ExportError(f"cannot write {out}: {one_line(exc)}; choose a writable path") from None
    finally:
        prep.close()
    return out
