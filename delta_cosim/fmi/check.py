"""``fmu check``: can this FMU (ours or anyone's) serve as the plant?

Five checks, each giving a one-line verdict: the XML is valid (fmpy), each start value lies within
its variable's declared min/max (which fmpy's validation does not check), the binary exports every
function FMI 2.0 requires for the interfaces it declares, the ports a scenario maps exist with the
right causality (resolved exactly as a run resolves them), and a short Co-Simulation smoke run
succeeds with finite outputs.
"""
from __future__ import annotations

import ctypes
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import DeltaCosimError, one_line
from .description import PlantError
from .fmu import FMU
from .instance import Instance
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


def required_functions(md) -> list[str]:
    """The FMI 2.0 functions a binary must export for the interfaces its model description declares."""
    names = list(FMI2_COMMON)
    if md.coSimulation is not None:
        names += FMI2_CS
    if md.modelExchange is not None:
        names += FMI2_ME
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
    """Every FMI 2.0 function the declared interfaces require is exported by this platform's binary.

    Each binary (one per ``modelIdentifier``) must export the common functions and those of the
    interfaces it serves; usually both interfaces share one binary, which then needs all of them.
    """
    from fmpy import platform, sharedLibraryExtension

    needs: dict[str, list[str]] = {}
    for iface, own in ((md.coSimulation, FMI2_CS), (md.modelExchange, FMI2_ME)):
        if iface is not None:
            needs.setdefault(iface.modelIdentifier, list(FMI2_COMMON)).extend(own)
    for identifier, names in needs.items():
        library = Path(unzipdir) / "binaries" / platform / (identifier + sharedLibraryExtension)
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
    return Verdict("exports", True, f"{libraries} {verb} all {len(required_functions(md))} required FMI 2.0 functions")


def check_ports(fmu, ports) -> tuple[Verdict, PlantLayout | None]:
    """The port map resolved as a run resolves it (:func:`.ports.resolve_layout`): each mapped
    variable exists and is a Real of the causality its role needs. Returns the verdict and the
    layout (None when the map does not fit)."""
    try:
        layout = resolve_layout(ports, fmu.variables, fmu.path.name)
    except PortsDoNotFit as exc:
        return Verdict("ports", False, str(exc)), None
    mapped = len(layout.torque.names) + len(layout.start.names) + layout.n_out + (
        len(layout.start_velocity.names) if layout.start_velocity else 0)
    return Verdict("ports", True, f"{mapped} mapped variables exist with the right causality"
                                  f" ({', '.join(layout.roles)})"), layout


def check_smoke(fmu, layout: PlantLayout | None, steps: int = 10, h: float = 1e-3) -> Verdict:
    """Instantiate, initialize with default parameters and take ``steps`` Co-Simulation steps of ``h``
    seconds with zero inputs; the mapped outputs (all of ``layout``'s; none without one) must stay
    finite. Any failure becomes the verdict."""
    if fmu.model_description.coSimulation is None:
        return Verdict("smoke", False, "the FMU has no Co-Simulation interface, which the master needs")
    messages: list[str] = []
    try:
        with Instance(fmu, name="smoke", logger=lambda status, category, message: messages.append(message)) as inst:
            for _ in range(steps):
                inst.step(h)
            values = inst.get(*layout.output_names) if layout else np.zeros(0)
    except Exception as exc:  # any failure of a foreign binary is a verdict, not a crash
        detail = messages[-1] if messages else one_line(exc)
        return Verdict("smoke", False, f"{type(exc).__name__}: {detail}")
    if not np.all(np.isfinite(values)):
        return Verdict("smoke", False, f"non-finite outputs after {steps} steps of {h} s")
    return Verdict("smoke", True, f"{steps} steps of {h} s with zero torque, outputs finite")


def check_fmu(path: Path | str, ports=None) -> list[Verdict]:
    """Run every check on the FMU at ``path`` with port map ``ports`` (a ``PortMap``,
    :func:`load_port_map`; None: this project's names).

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
                            "pass an FMI 2.0 .fmu (a zip holding modelDescription.xml)") from None
    try:
        ports_verdict, layout = check_ports(fmu, ports)
        return [check_xml(path), check_ranges(fmu.model_description), check_exports(fmu.model_description,
                Path(fmu.unzipdir)), ports_verdict, check_smoke(fmu, layout)]
    finally:
        fmu.close()
