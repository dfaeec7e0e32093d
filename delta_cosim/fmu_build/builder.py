"""Modelica file → zipped FMI 2.0 FMU: generate C, compile it with the shared glue, zip, cache.

The GUID is a hash of everything the FMU is made from (the Modelica sources, the glue in ``fmu/``,
this package's code and the versions of pymoca and CasADi), so an FMU on disk whose GUID matches
is up to date and is not rebuilt.
"""
from __future__ import annotations

import contextlib
import fcntl
import hashlib
import logging
import os
import re
import shutil
import tempfile
import zipfile
from pathlib import Path

from ..errors import DeltaCosimError
from .frontend import model_text, source_files

ROOT = Path(__file__).resolve().parents[2]
#: In a source checkout (the usual, editable install) the models, glue and built FMUs are the
#: repository's ``modelica/``, ``fmu/`` and ``fmu/build/``. An installed wheel carries the models and
#: the glue as package data (``modelica/`` and ``glue/`` beside this file) and builds into the cache.
IN_CHECKOUT = (ROOT / "modelica").is_dir() and (ROOT / "fmu").is_dir() and (ROOT / "pyproject.toml").is_file()
if IN_CHECKOUT:
    MODELICA_DIR, GLUE_DIR, BUILD_DIR = ROOT / "modelica", ROOT / "fmu", ROOT / "fmu" / "build"
else:  # pragma: no cover - exercised by installing a wheel, not by the test suite
    from ..cache import cache_root

    MODELICA_DIR, GLUE_DIR = Path(__file__).parent / "modelica", Path(__file__).parent / "glue"
    BUILD_DIR = cache_root() / "fmu"
#: The shared hand-written glue copied into every FMU's sources/.
GLUE_FILES = ["fmi2Functions.c", "solver.c", "solver.h", "model.h"]
#: The one file of an FMI 2.0 FMU to compile: it includes solver.c and the generated model.c (see
#: fmu/README.md). An FMI 3.0 FMU compiles the FMI 3.0 layer beside it.
TRANSLATION_UNIT = "fmi2Functions.c"
#: The modules whose code shapes the FMU (part of the content hash): every module of this package but
#: the re-exports. Found by listing, so a new build stage cannot be left out of the hash.
BUILD_MODULES = sorted(p.name for p in Path(__file__).parent.glob("*.py") if p.name != "__init__.py")


#: The compiler's optimisation level for the FMU binary (benchmarks/bench_fmu_rhs.py builds with it too).
#: -O1: the generated code is straight-line arithmetic; -O2 made it no faster here but compiled ~40 % slower.
OPTIMIZATION = "-O1"

logger = logging.getLogger(__name__)


def glue_files(fmi: int) -> list[str]:
    """The glue files an FMI ``fmi`` (2 or 3) plant carries."""
    return FMI3_GLUE_FILES if fmi == 3 else GLUE_FILES


class FmuBuildError(DeltaCosimError):
    """Building an FMU failed (compiler error, missing tool)."""


#: FMI 3.0 plants carry the FMI 2.0 glue and, on top of it, the FMI 3.0 layer that forwards to it.
FMI3_GLUE_FILES = [*GLUE_FILES, "fmi3Functions.c"]


def content_guid(model_files: list[Path], fmi: int = 2) -> str:
    """A GUID (in UUID text form) that changes whenever anything the FMU is built from changes."""
    import casadi
    import pymoca

    digest = hashlib.sha256(f"casadi {casadi.__version__} pymoca {pymoca.__version__}".encode())
    if fmi == 3:
        digest.update(b"FMI 3.0")
    builder_files = [Path(__file__).parent / name for name in BUILD_MODULES]
    for path in [*model_files, *(GLUE_DIR / f for f in glue_files(fmi)), *builder_files]:
        data = model_text(path).encode() if path in model_files else path.read_bytes()  # a model: a located error
        digest.update(path.name.encode() + b"\0" + data + b"\0")
    h = digest.hexdigest()
    return "{" + f"{h[:8]}-{h[8:12]}-{h[12:16]}-{h[16:20]}-{h[20:32]}" + "}"


def fmu_guid(fmu: Path) -> str | None:
    """The GUID in an FMU's modelDescription.xml, or None if the file is missing or unreadable."""
    try:
        with zipfile.ZipFile(fmu) as z:
            xml = z.read("modelDescription.xml").decode("utf-8", "replace")
    except (OSError, KeyError, zipfile.BadZipFile):
        return None
    match = re.search(r'\b(?:guid|instantiationToken)="([^"]+)"', xml)  # FMI 2.0 or 3.0
    return match.group(1) if match else None


@contextlib.contextmanager
def _build_lock(out_dir: Path):
    """Serialise builds across processes (parallel test sessions share fmu/build/).

    The lock is taken on the folder itself, so no lock file is left among the FMUs.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    handle = os.open(out_dir, os.O_RDONLY | os.O_DIRECTORY)
    try:
        fcntl.flock(handle, fcntl.LOCK_EX)
        yield
    finally:
        os.close(handle)  # closing releases the lock


#: Flags that keep generated code out of the export table of a binary compiled from several translation
#: units (the exported blocks, :mod:`delta_cosim.export.block`). A plant needs none: everything but its
#: fmi2 functions is static, so fmu/README.md's recipe is the whole command.
HIDE_GENERATED = ["-fvisibility=hidden", "-DCASADI_SYMBOL_EXPORT="]


def compile_fmu_binary(sources: Path, library: Path, units: list[str] | None = None) -> None:
    """Compile the translation units ``units`` of ``sources`` (default: every ``.c`` file there, with
    :data:`HIDE_GENERATED`) into the FMU's binary ``library``."""
    import fmpy

    from ..native import CompilerError, compile_shared

    headers = Path(fmpy.__file__).parent / "c-code"
    files = [sources / unit for unit in units] if units is not None else sorted(sources.glob("*.c"))
    flags = [OPTIMIZATION, *(HIDE_GENERATED if units is None else []), f"-I{sources}", f"-I{headers}"]
    try:
        compile_shared(files, library, flags, what="the FMU sources")
    except CompilerError as exc:
        raise FmuBuildError(str(exc)) from None


def build_fmu(path_to_mo: Path | str, out_dir: Path | str | None = None, fmi: int = 2) -> Path:
    """Build ``<out_dir>/<Model>.fmu`` from a Modelica file, unless an up-to-date one exists.

    :func:`update_fmu` does the same and also says whether it built.

    Parameters
    ----------
    path_to_mo : path
        The model's ``.mo`` file; the class inside is named as the file, and the classes it uses
        live in files beside it.
    out_dir : path, optional
        Where the FMU goes; default ``fmu/build/`` of the project (``fmu/build/fmi3/`` for FMI 3.0).
    fmi : {2, 3}
        The FMI version of the FMU.

    Returns
    -------
    Path
        The ``.fmu`` file.

    Raises
    ------
    ModelicaError
        The Modelica source is outside the supported subset (the message names file and line).
    FmuBuildError
        The C compiler failed or is missing.
    """
    return update_fmu(path_to_mo, out_dir, fmi)[0]


def update_fmu(path_to_mo: Path | str, out_dir: Path | str | None = None, fmi: int = 2) -> tuple[Path, bool]:
    """As :func:`build_fmu`; returns the ``.fmu`` path and whether it was built now (False: up to date)."""
    if fmi not in (2, 3):
        raise FmuBuildError(f"FMI version {fmi!r}: fmu build makes FMI 2.0 and 3.0 FMUs; use --fmi 2 or --fmi 3")
    path = Path(path_to_mo).resolve()
    out_dir = Path(out_dir) if out_dir is not None else (BUILD_DIR / "fmi3" if fmi == 3 else BUILD_DIR)
    files = source_files(path)
    guid = content_guid(files, fmi)
    target = out_dir / f"{path.stem}.fmu"
    if fmu_guid(target) == guid:
        return target, False
    with _build_lock(out_dir):
        if fmu_guid(target) == guid:  # built by another process while we waited
            return target, False
        logger.info("building %s from %s", target, path)
        # Imported only for a real build: a cache hit stays fast (no XML, codegen or pymoca imports).
        import fmpy

        from .codegen import write_sources
        from .description import model_description
        from .description3 import model_description3
        from .explicit import explicit_model
        from .frontend import load_modelica

        model = explicit_model(load_modelica(path))
        with tempfile.TemporaryDirectory(prefix="fmu-", dir=out_dir) as tmp:
            root = Path(tmp) / "fmu"
            sources = root / "sources"
            sources.mkdir(parents=True)
            write_sources(model, guid, sources)
            for name in glue_files(fmi):
                shutil.copy(GLUE_DIR / name, sources / name)
            platform = fmpy.platform_tuple if fmi == 3 else fmpy.platform  # FMI 3.0 names x86_64-linux etc.
            library = root / "binaries" / platform / f"{path.stem}{fmpy.sharedLibraryExtension}"
            compile_fmu_binary(sources, library, [TRANSLATION_UNIT, *(["fmi3Functions.c"] if fmi == 3 else [])])
            xml = model_description3(model, guid) if fmi == 3 else model_description(model, guid, [TRANSLATION_UNIT])
            (root / "modelDescription.xml").write_text(xml, encoding="utf-8")
            archive = Path(tmp) / target.name
            with zipfile.ZipFile(archive, "w", zipfile.ZIP_DEFLATED) as z:
                for item in sorted(root.rglob("*")):
                    if item.is_file():
                        z.write(item, item.relative_to(root).as_posix())
            os.replace(archive, target)  # atomic: readers never see a half-written FMU
    return target, True


def buildable_models(folder: Path = MODELICA_DIR) -> list[Path]:
    """The ``.mo`` files in ``folder`` that hold a (non-partial) ``model``."""
    pattern = re.compile(r"^\s*model\s+(\w+)", re.MULTILINE)
    return [f for f in sorted(folder.glob("*.mo"))
            if (m := pattern.search(model_text(f))) and m.group(1) == f.stem]


def ensure_fmu(name: str, out_dir: Path | str | None = None) -> Path:
    """Path of the built FMU of model ``name`` in ``modelica/``, building it if missing or stale."""
    path = MODELICA_DIR / f"{name}.mo"
    if not path.is_file():
        known = ", ".join(p.stem for p in buildable_models())
        raise FmuBuildError(f"no Modelica model {name!r} in {MODELICA_DIR}; known models: {known}")
    return build_fmu(path, out_dir)
