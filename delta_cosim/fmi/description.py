"""An FMU's model description: read once, with its variables and the parameters a run may set.

fmpy reads the XML (``fmpy.read_model_description``); here it is checked to be FMI 2.0 (with
Co-Simulation when the plant needs it) and indexed by name. The declared ranges of its variables
are :mod:`.ranges`' job.
"""
from __future__ import annotations

import re
from pathlib import Path, PurePosixPath

from ..errors import DeltaCosimError, one_line

#: FMI variable types a scenario's number can set (a String parameter cannot be).
NUMBER_TYPES = ("Real", "Integer", "Boolean")


class PlantError(DeltaCosimError):
    """The plant FMU is missing, of the wrong kind, does not match the port map, or failed at run time."""


#: FMI 3.0 variable types under the FMI 2.0 names the importer uses (its Instance3 calls the FMI 3.0
#: function of each); the other FMI 3.0 types have no FMI 2.0 twin and keep their names.
FMI3_TYPES = {"Float64": "Real", "Int32": "Integer"}


def read_description(path: Path, where: str = "", co_simulation: bool = True):
    """The fmpy model description of the FMU at ``path``, checked to be FMI 2.0 or 3.0.

    Parameters
    ----------
    path : Path
        The ``.fmu`` file.
    where : str
        ``file:line`` (or ``--plant``) of what named it, for messages.
    co_simulation : bool
        Require a Co-Simulation interface (the master steps the plant in Co-Simulation).

    Raises
    ------
    PlantError
        The file is missing, not an FMU, not FMI 2.0, or lacks a required Co-Simulation interface.
    """
    import fmpy

    prefix = f"{where}: " if where else ""
    if not path.is_file():
        raise PlantError(f"{prefix}plant FMU {path} not found; build it (`delta-cosim fmu build`) or fix the path")
    try:
        md = fmpy.read_model_description(str(path), validate=False)
    except Exception as exc:  # fmpy raises plain exceptions for a bad zip or XML
        raise PlantError(f"{prefix}{path} is not a readable FMU ({one_line(exc)})") from None
    if md.fmiVersion not in ("2.0", "3.0"):
        raise PlantError(f"{prefix}{path} is FMI {md.fmiVersion}; an FMI 2.0 or 3.0 Co-Simulation FMU is needed")
    if co_simulation and md.coSimulation is None:
        raise PlantError(f"{prefix}{path} has no Co-Simulation interface (Model Exchange only);"
                         f" export it as FMI {md.fmiVersion} Co-Simulation")
    for variable in md.modelVariables:  # one vocabulary for both: FMI 3.0's Float64 is FMI 2.0's Real
        variable.type = FMI3_TYPES.get(variable.type, variable.type)
    return md


#: The first bytes of a shared library on each platform (ELF, Mach-O 64-bit or universal, PE).
LIBRARY_MAGIC = {"linux": (b"\x7fELF",), "darwin": (b"\xcf\xfa\xed\xfe", b"\xca\xfe\xba\xbe"), "windows": (b"MZ",)}


def members_outside(names: list[str]) -> list[str]:
    """The zip members whose path leaves the archive: absolute, with a drive, or with a ``..`` component."""
    return [n for n in names if n.startswith(("/", "\\")) or re.match(r"[A-Za-z]:", n)
            or ".." in PurePosixPath(n.replace("\\", "/")).parts]


def check_runnable_archive(path: Path, model_identifier: str, prefix: str = "", version: str = "2.0") -> None:
    """Refuse an FMU archive a run cannot use: one that cannot be extracted safely (a member with an
    absolute path or one climbing out with ``..``), or that lacks, for the ``model_identifier`` of the
    interface the run uses, a shared library for this platform where the FMI ``version`` puts it
    (``binaries/<platform>/<id><ext>``: 2.0's ``linux64``, 3.0's ``x86_64-linux``), so `scenario check`
    finds what instantiating would fail on.

    Raises
    ------
    PlantError
        One line naming the member, or the binary expected and the platforms the FMU has.
    """
    import zipfile

    import fmpy

    with zipfile.ZipFile(path) as archive:
        names = archive.namelist()
        outside = members_outside(names)
        if outside:
            raise PlantError(f"{prefix}{path} has a member outside the archive ({outside[0]!r}), which cannot be"
                             " extracted safely; export the FMU again")
        platform = fmpy.platform_tuple if version.startswith("3") else fmpy.platform
        binary = f"binaries/{platform}/{model_identifier}{fmpy.sharedLibraryExtension}"
        if binary not in names:
            have = sorted({n.split("/")[1] for n in names if n.startswith("binaries/") and n.count("/") >= 2})
            has = f"it has binaries for {', '.join(have)}" if have else "it has no binaries at all"
            raise PlantError(f"{prefix}{path} has no binary for this platform ({binary}); {has}; export it for"
                             f" {platform} (or with its C sources and build them)")
        with archive.open(binary) as member:
            head = member.read(4)
    magic = LIBRARY_MAGIC.get(fmpy.system)
    if magic is not None and not head.startswith(magic):
        raise PlantError(f"{prefix}{path}: {binary} is not a shared library for this platform (it starts with"
                         f" {head!r}); export the FMU again for this platform")


def settable_parameters(variables: dict) -> set[str]:
    """Names of the parameters a scenario may set before initialisation: fixed or tunable ones of a
    type a number sets (so a scenario naming a String parameter fails at check time, located)."""
    return {n for n, v in variables.items() if v.causality == "parameter"
            and v.variability in ("fixed", "tunable") and v.type in NUMBER_TYPES}


def tunable_parameters(variables: dict) -> set[str]:
    """Names of the Real parameters the FMU declares ``tunable``: an importer may set them between
    communication steps (FMI 2.0 §2.2.7), so a scenario's plant events may change them mid-run."""
    return {n for n, v in variables.items()
            if v.causality == "parameter" and v.variability == "tunable" and v.type == "Real"}
