"""``fmu check``: can this FMU (ours or anyone's) serve as the plant, or as a controller?

Six checks, each giving a one-line verdict: every member of the zip lies inside it, the XML is valid
(fmpy), each start value lies within its variable's declared min/max (which fmpy's validation does
not check), the binary exports every function FMI 2.0 requires for the interfaces it declares, the
ports a scenario maps exist with the right causality, each once (resolved exactly as a run resolves
them), and a short smoke run (Co-Simulation, or the master integrating a Model Exchange-only FMU)
succeeds with finite outputs.
"""
from __future__ import annotations

import ctypes
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import DeltaCosimError, one_line
from .description import PlantError, members_outside
from .fmu import FMU
from .instance import Instance
from .instance3 import instance_type
from .ports import PORT_CAUSALITY, PlantLayout, PortsDoNotFit, resolve_layout
from .ranges import declared_range

#: Functions every FMI 2.0 binary exports, and those per interface (FMI 2.0 spec, 2.1, 3.2, 4.2).
FMI2_COMMON = (
    "fmi2GetTypesPlatform", "fmi2GetVersion", "fmi2SetDebugLogging", "fmi2Instantiate", "fmi2FreeInstance",
    "fmi2SetupExperiment", "fmi2EnterInitializationMode", "fmi2ExitInitializationMode", "fmi2Terminate",
    "fmi2Reset", "fmi2GetReal", "fmi2GetInteger", "fmi2GetBoolean", "fmi2GetString", "fmi2SetReal",
    "fmi2SetInteger", "fmi2SetBoolean", "fmi2SetString", "fmi2GetFMUstate", "fmi2SetFMUstate",
    "fmi2FreeFMUstate", "fmi2SerializedFMUstateSize", "fmi2SerializeFMUstate", "fmi2DeSerializeFMUstate",
    "fmi2GetDirectionalDerivative")
FMI2_CS = (
    "fmi2SetRealInputDerivatives", "fmi2GetRealOutputDerivatives", "fmi2DoStep", "fmi2CancelStep",
    "fmi2GetStatus", "fmi2GetRealStatus", "fmi2GetIntegerStatus", "fmi2GetBooleanStatus", "fmi2GetStringStatus")
FMI2_ME = (
    "fmi2EnterEventMode", "fmi2NewDiscreteStates", "fmi2EnterContinuousTimeMode", "fmi2CompletedIntegratorStep",
    "fmi2SetTime", "fmi2SetContinuousStates", "fmi2GetDerivatives", "fmi2GetEventIndicators",
    "fmi2GetContinuousStates", "fmi2GetNominalsOfContinuousStates")

#: The FMI 3.0 functions (FMI 3.0 spec, 2.2 and 3–4): common to all interfaces, and per interface.
FMI3_COMMON = tuple("fmi3" + name for name in (
    "GetVersion SetDebugLogging FreeInstance EnterInitializationMode ExitInitializationMode EnterEventMode "
    "Terminate Reset GetFloat32 GetFloat64 GetInt8 GetUInt8 GetInt16 GetUInt16 GetInt32 GetUInt32 GetInt64 "
    "GetUInt64 GetBoolean GetString GetBinary GetClock SetFloat32 SetFloat64 SetInt8 SetUInt8 SetInt16 "
    "SetUInt16 SetInt32 SetUInt32 SetInt64 SetUInt64 SetBoolean SetString SetBinary SetClock "
    "GetNumberOfVariableDependencies GetVariableDependencies GetFMUState SetFMUState FreeFMUState "
    "SerializedFMUStateSize SerializeFMUState DeserializeFMUState GetDirectionalDerivative "
    "GetAdjointDerivative EnterConfigurationMode ExitConfigurationMode GetIntervalDecimal "
    "GetIntervalFraction GetShiftDecimal GetShiftFraction SetIntervalDecimal SetIntervalFraction "
    "SetShiftDecimal SetShiftFraction EvaluateDiscreteStates UpdateDiscreteStates").split())
FMI3_CS = ("fmi3InstantiateCoSimulation", "fmi3EnterStepMode", "fmi3GetOutputDerivatives", "fmi3DoStep")
FMI3_ME = tuple("fmi3" + name for name in (
    "InstantiateModelExchange EnterContinuousTimeMode CompletedIntegratorStep SetTime SetContinuousStates "
    "GetContinuousStateDerivatives GetEventIndicators GetContinuousStates GetNominalsOfContinuousStates "
    "GetNumberOfEventIndicators GetNumberOfContinuousStates").split())


class FmuCheckError(DeltaCosimError):
    """The FMU file or the port map cannot be read at all."""


@dataclass(frozen=True)
class Verdict:
    """Outcome of one check: its name, whether it passed, and one line saying why."""

    check: str
    ok: bool
    message: str

    def __str__(self) -> str:
        return f"{'PASS' if self.ok else 'FAIL'} {self.check}: {self.message}"


def function_lists(md) -> tuple[tuple, tuple, tuple]:
    """The common, Co-Simulation and Model Exchange functions of the FMU's FMI version."""
    return (FMI3_COMMON, FMI3_CS, FMI3_ME) if md.fmiVersion.startswith("3") else (FMI2_COMMON, FMI2_CS, FMI2_ME)


def required_functions(md) -> list[str]:
    """The FMI functions a binary must export for the interfaces its model description declares."""
    common, cs, me = function_lists(md)
    names = list(common)
    if md.coSimulation is not None:
        names += cs
    if md.modelExchange is not None:
        names += me
    return names


def missing_exports(library: Path, names) -> list[str]:
    """Names among ``names`` that the shared library does not export."""
    lib = ctypes.CDLL(str(library))
    return [n for n in names if not hasattr(lib, n)]


def load_port_map(path: Path | str | None):
    """The port map a scenario would use: its ``plant.ports``, read and validated as the scenario
    schema does (so ``position: auto`` and ``start_velocity: auto`` mean what they mean in a run).

    The file is either a scenario (its ``plant.ports`` section is used) or a mapping of roles
    (``torque``, ``theta``, ``omega``, ``position``, ``velocity``, ``start``, ``start_velocity``) to
    lists of three variable names. None gives this project's names.

    Raises
    ------
    FmuCheckError
        The file cannot be read, or the map is malformed (naming the file:line of the field).
    """
    from ..scenario.schema import PortMap

    if path is None:
        return PortMap()
    from pydantic import ValidationError

    from ..scenario.yamlsource import ScenarioError, line_of, parse_yaml, read_source

    try:
        data, lines = parse_yaml(read_source(path, "port map"), str(path))
    except ScenarioError as exc:
        raise FmuCheckError(f"{path}: cannot read the port map: {one_line(exc)}; "
                            "pass a readable YAML file (a scenario or a mapping of port roles)") from None
    prefix: tuple = ()
    if isinstance(data, dict) and isinstance(data.get("plant"), dict):
        data, prefix = data["plant"].get("ports") or {}, ("plant", "ports")
    if not isinstance(data, dict):
        raise FmuCheckError(f"{path}: the port map must be a mapping of roles to variable names")
    try:
        return PortMap.model_validate(data)
    except ValidationError as exc:
        error = exc.errors()[0]
        field = prefix + tuple(error["loc"][:1])
        raise FmuCheckError(f"{path}:{line_of(lines, field) or 1}: port {'.'.join(map(str, error['loc']))}:"
                            f" {error['msg']}; roles: {', '.join(PORT_CAUSALITY)}, each three variable names"
                            " (position, velocity, start_velocity also auto or null)") from None


def check_archive(fmu: Path) -> Verdict:
    """Every member of the FMU's zip lies inside it: no absolute path, no drive, no ``..`` component.

    Unpacking drops such parts (the member lands inside the folder), but an FMU holding them is
    malformed (FMI 2.0 §2.3 fixes its layout), and an importer that unpacks naively writes outside
    its folder.
    """
    with zipfile.ZipFile(fmu) as z:
        names = z.namelist()
    outside = members_outside(names)
    if outside:
        return Verdict("archive", False, f"{len(outside)} member(s) with a path outside the archive, first "
                                         f"{outside[0]!r}: a malformed FMU, which a naive importer unpacks outside "
                                         "its folder; rebuild it with paths relative to the FMU's root")
    return Verdict("archive", True, f"{len(names)} members, every path inside the archive")


def check_xml(fmu: Path) -> Verdict:
    """fmpy's validation of modelDescription.xml: passes when it reports no problem."""
    from fmpy.validation import validate_fmu

    problems = validate_fmu(str(fmu))
    if problems:
        return Verdict("xml", False, f"{len(problems)} problem(s), first: {one_line(problems[0])}")
    return Verdict("xml", True, "fmpy validation found no problems")


def check_ranges(md, shown: int = 3) -> Verdict:
    """Each variable's range is not empty and its start lies within it: min ≤ start ≤ max (FMI 2.0 §2.2.7).

    A bound may come from the variable or its ``declaredType``; variables without a start (calculated
    ones) are checked for their bounds only. The verdict names up to ``shown`` offenders.
    """
    problems, bounded = [], 0
    for var in md.modelVariables:
        declared = declared_range(var)
        if declared is None:
            continue
        bounded += 1
        if declared.low is not None and declared.high is not None and declared.low > declared.high:
            problems.append(f"{var.name!r} declares an empty range ({declared.text(var.name)})")
            continue
        try:
            start = None if var.start is None else float(var.start)
        except (TypeError, ValueError):
            continue  # an unreadable start is the XML check's to report
        if start is not None and not declared.contains(start):
            problems.append(f"start of {var.name!r} is {declared.quantity(start)}, outside {declared.text(var.name)}")
    if problems:
        more = f"; and {len(problems) - shown} more" if len(problems) > shown else ""
        return Verdict("ranges", False, "; ".join(problems[:shown]) + more)
    if not bounded:
        return Verdict("ranges", True, "no variable declares min/max, nothing to check")
    return Verdict("ranges", True, f"{bounded} variable(s) declare min/max, every start lies within")


def check_exports(md, unzipdir: Path) -> Verdict:
    """Every FMI function (2.0 or 3.0) the declared interfaces require is exported by this platform's binary.

    Each binary (one per ``modelIdentifier``) must export the common functions and those of the
    interfaces it serves; usually both interfaces share one binary, which then needs all of them.
    """
    from fmpy import platform, platform_tuple, sharedLibraryExtension

    common, cs, me = function_lists(md)
    version = "3.0" if common is FMI3_COMMON else "2.0"
    folder = platform_tuple if version == "3.0" else platform  # FMI 3.0 names x86_64-linux, ...
    needs: dict[str, list[str]] = {}
    for iface, own in ((md.coSimulation, cs), (md.modelExchange, me)):
        if iface is not None:
            needs.setdefault(iface.modelIdentifier, list(common)).extend(own)
    for identifier, names in needs.items():
        library = Path(unzipdir) / "binaries" / folder / (identifier + sharedLibraryExtension)
        if not library.is_file():
            return Verdict("exports", False, f"no binary for this platform: {library.relative_to(unzipdir)}")
        try:
            missing = missing_exports(library, names)
        except OSError as exc:
            return Verdict("exports", False, f"cannot load {library.name}: {one_line(exc)}")
        if missing:
            return Verdict("exports", False, f"{library.name} lacks {len(missing)} required function(s): "
                                             f"{', '.join(missing)}")
    libraries = ", ".join(f"{identifier}{sharedLibraryExtension}" for identifier in sorted(needs))
    verb = "exports" if len(needs) == 1 else "export"
    return Verdict("exports", True, f"{libraries} {verb} all {len(required_functions(md))} required FMI {version} functions")


def check_ports(fmu, ports, mapped: bool = False) -> tuple[Verdict, PlantLayout | None]:
    """The port map resolved as a run resolves it (:func:`.ports.resolve_layout`): each mapped
    variable exists, is a Real of the causality its role needs and is mapped once. ``mapped`` says
    the map came from a file (``--map``), for what the verdict suggests. Returns the verdict and the
    layout (None when the map does not fit)."""
    try:
        layout = resolve_layout(ports, fmu.variables, fmu.path.name)
    except PortsDoNotFit as exc:
        fix = ("correct the names in the --map file" if mapped else
               "if this FMU names its ports otherwise, map them with --map SCENARIO.yaml (its plant.ports)")
        return Verdict("ports", False, f"{exc}; {fix}"), None
    mapped = len(layout.torque.names) + len(layout.start.names) + layout.n_out + (
        len(layout.start_velocity.names) if layout.start_velocity else 0)
    return Verdict("ports", True, f"{mapped} mapped variables exist with the right causality"
                                  f" ({', '.join(layout.roles)})"), layout


def check_smoke(fmu, layout: PlantLayout | None, steps: int = 10, h: float = 1e-3) -> Verdict:
    """Instantiate, initialize with default parameters and take ``steps`` steps of ``h`` seconds with
    the inputs at their start values: Co-Simulation steps, or for a Model Exchange-only FMU the
    master's RK4 steps (as a run with ``plant.interface: model-exchange`` takes them); the mapped
    outputs (all of ``layout``'s; none without one) must stay finite. Any failure becomes the verdict."""
    from .model_exchange import MEInstance

    exchange = fmu.model_description.coSimulation is None
    messages: list[str] = []
    log = lambda status, category, message: messages.append(message)  # noqa: E731
    try:
        with (MEInstance(fmu, name="smoke", logger=log) if exchange
              else instance_type(fmu)(fmu, name="smoke", logger=log)) as inst:
            for k in range(steps):
                inst.do_step(k * h, h) if exchange else inst.step(h)
            values = inst.get(*layout.output_names) if layout else np.zeros(0)
    except Exception as exc:  # any failure of a foreign binary is a verdict, not a crash
        detail = messages[-1] if messages else one_line(exc)
        return Verdict("smoke", False, f"{type(exc).__name__}: {detail}")
    if not np.all(np.isfinite(values)):
        return Verdict("smoke", False, f"non-finite outputs after {steps} steps of {h} s")
    how = "Model Exchange steps (the master's RK4)" if exchange else "steps"
    run = f"{steps} {how} of {h} s with the inputs at their start values"
    if layout is None:
        return Verdict("smoke", True, f"{run}; no mapped outputs to check (the ports do not fit)")
    return Verdict("smoke", True, f"{run}, the {len(values)} mapped outputs finite")


def controller_ports() -> dict[str, str]:
    """The variables of a controller FMU (``law export``), each with the causality it needs."""
    from ..export.controller import CONTROLLER_INPUTS, CONTROLLER_OUTPUTS, joint_names

    ports = {n: "input" for port, _, _, _ in CONTROLLER_INPUTS for n in joint_names(port)}
    ports.update({n: "output" for port, _ in CONTROLLER_OUTPUTS for n in joint_names(port)})
    return ports


def is_controller(fmu) -> bool:
    """Whether ``fmu`` is a controller FMU rather than a plant: it has τ as outputs and θd as inputs."""
    variables = fmu.variables
    return all(variables.get(n) is not None and variables[n].causality == c
               for n, c in controller_ports().items() if n.startswith(("tau", "theta_d")))


def check_controller_ports(fmu) -> Verdict:
    """Each controller port (θ, θ̇, θd, θ̇d, θ̈d in; τ, S out; joints 1..3) is a Real of its causality."""
    problems = [f"{name!r} {'not found' if fmu.variables.get(name) is None else 'is not a Real ' + causality}"
                for name, causality in controller_ports().items()
                if fmu.variables.get(name) is None or fmu.variables[name].causality != causality
                or fmu.variables[name].type != "Real"]
    if problems:
        return Verdict("ports", False, "controller FMU: " + "; ".join(problems[:3]))
    return Verdict("ports", True, f"controller FMU: {len(controller_ports())} ports (theta, theta_dot, theta_d, "
                                  "theta_dot_d, theta_ddot_d in; tau, S out) exist with the right causality")


def check_controller_smoke(fmu, steps: int = 10) -> Verdict:
    """Instantiate, initialise and take ``steps`` steps of the FMU's own period (its DefaultExperiment
    stepSize) with zero inputs; τ and S must stay finite."""
    experiment = fmu.model_description.defaultExperiment
    h = float(experiment.stepSize) if experiment is not None and experiment.stepSize else 1e-3
    outputs = [n for n, c in controller_ports().items() if c == "output"]
    messages: list[str] = []
    try:
        with Instance(fmu, name="smoke", logger=lambda status, category, message: messages.append(message)) as inst:
            for _ in range(steps):
                inst.step(h)
            values = inst.get(*outputs)
    except Exception as exc:  # any failure of a foreign binary is a verdict, not a crash
        return Verdict("smoke", False, f"{type(exc).__name__}: {messages[-1] if messages else one_line(exc)}")
    if not np.all(np.isfinite(values)):
        return Verdict("smoke", False, f"non-finite tau or S after {steps} steps of {h:g} s")
    return Verdict("smoke", True, f"{steps} steps of its period {h:g} s with zero inputs, tau and S finite")


def check_fmu(path: Path | str, ports=None, mapped: bool | None = None) -> list[Verdict]:
    """Run every check on the FMU at ``path`` with port map ``ports`` (a ``PortMap``,
    :func:`load_port_map`; None: this project's names). ``mapped`` says the map came from a file
    (default: ``ports`` is given), for what a ports failure suggests. A controller FMU (``law
    export``) is recognised by its ports and checked as a controller: its ports instead of a
    plant's, and a smoke run at its own period.

    Raises
    ------
    FmuCheckError
        The file is missing or is not an FMI 2.0 FMU at all (then no check can run).
    """
    path = Path(path)
    if not path.is_file():
        raise FmuCheckError(f"{path}: no such FMU file; check the path")
    try:
        fmu = FMU(path, co_simulation=False)
    except PlantError as exc:
        raise FmuCheckError(f"{path}: {str(exc).removeprefix(f'{path} ')}; "
                            "pass an FMI 2.0 or 3.0 .fmu (a zip holding modelDescription.xml)") from None
    try:
        md = fmu.model_description
        common = [check_archive(path), check_xml(path), check_ranges(md), check_exports(md, Path(fmu.unzipdir))]
        if is_controller(fmu):
            return [*common, check_controller_ports(fmu), check_controller_smoke(fmu)]
        ports_verdict, layout = check_ports(fmu, ports, ports is not None if mapped is None else mapped)
        return [*common, ports_verdict, check_smoke(fmu, layout)]
    finally:
        fmu.close()
