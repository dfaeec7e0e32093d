"""Native builds: the one place the project runs the C compiler.

Control laws (:mod:`.control.codegen`), the compiled master loop (:mod:`.cosim.fastloop`), plant
FMU binaries (:mod:`.fmu_build.builder`) and block FMUs (:mod:`.export.block`) all compile here.
The compiler is ``$CC`` split as a shell splits it (so ``CC="gcc -std=c11"`` or ``CC="ccache gcc"``
work), else ``gcc``. A library built from one C text is cached in a folder under the name
``<name>-<hash>.so``, the hash covering the text, the compiler command and the flags, so every run
and every Dask worker asking for the same build shares one file. Files are written atomically
(a temporary file, then ``os.replace``): parallel builders of one key never see half a file.
"""
from __future__ import annotations

import hashlib
import os
import shlex
import shutil
import subprocess
import tempfile
from pathlib import Path

from .errors import DeltaCosimError


class CompilerError(DeltaCosimError):
    """The C compiler is missing or failed; the message is one line saying which and why."""


def compiler_command() -> list[str]:
    """The C compiler command as a list: ``$CC`` split like a shell would, default ``gcc``."""
    return shlex.split(os.environ.get("CC", "gcc")) or ["gcc"]


def compile_shared(sources, library: Path, flags=(), what: str = "") -> None:
    """Compile C ``sources`` into the shared library ``library`` (written atomically).

    Parameters
    ----------
    sources : iterable of Path
        The C files.
    library : Path
        The ``.so`` to write; its folder is created.
    flags : iterable of str
        Compiler flags beyond ``-shared -fPIC`` (optimisation, ``-I`` folders, defines).
    what : str
        What is being built, for the message (default: the file names).

    Raises
    ------
    CompilerError
        No compiler, or it failed: one line with its first error.
    """
    command, sources = compiler_command(), [str(s) for s in sources]
    what = what or ", ".join(Path(s).name for s in sources)
    if shutil.which(command[0]) is None:
        raise CompilerError(f"no C compiler found ({' '.join(command)}) to build {what};"
                            " install gcc or set CC to a C compiler")
    library.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=library.parent, suffix=".so.tmp")
    os.close(fd)
    try:
        done = subprocess.run([*command, "-shared", "-fPIC", *flags, *sources, "-o", tmp, "-lm"],
                              capture_output=True, text=True)
        if done.returncode != 0:
            lines = [line.strip() for line in done.stderr.splitlines() if line.strip()] or ["(no message)"]
            first = next((line for line in lines if "error" in line), lines[0])  # one line, even without "error"
            raise CompilerError(f"{' '.join(command)} failed to compile {what}: {first}; check that the compiler"
                                " works, or set CC to another C compiler")
        os.replace(tmp, library)  # atomic: a parallel builder of the same key wins harmlessly
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def cache_stem(folder: Path, name: str, source: str, flags=()) -> Path:
    """Cache path without suffix of C ``source`` built with ``flags`` by this compiler:
    ``<folder>/<name>-<hash16>``."""
    key = hashlib.sha256("\0".join([source, *compiler_command(), *flags]).encode()).hexdigest()[:16]
    return Path(folder) / f"{name}-{key}"


def atomic_write(path: Path, text: str) -> None:
    """Write ``text`` so that concurrent readers (other processes, Dask workers) never see half."""
    with tempfile.NamedTemporaryFile("w", dir=path.parent, suffix=".tmp", delete=False, encoding="utf-8") as handle:
        handle.write(text)
    os.replace(handle.name, path)


def cached_library(folder: Path, name: str, source: str, flags=()) -> Path:
    """The shared library of C text ``source``, built once into ``folder`` (its ``.c`` beside it).

    Raises
    ------
    CompilerError
        When it is not cached and cannot be built.
    """
    stem = cache_stem(folder, name, source, flags)
    library = stem.with_suffix(".so")
    if not library.exists():
        c_path = stem.with_suffix(".c")
        if not c_path.exists():
            atomic_write(c_path, source)
        compile_shared([c_path], library, flags, what=name)
    return library


def load_library(folder: Path, name: str, source: Path, flags=()):
    """The package's C file ``source`` built once (:func:`cached_library`) and loaded with ctypes;
    None when it is not cached and there is no working compiler (callers fall back to Python)."""
    import ctypes

    try:
        return ctypes.CDLL(str(cached_library(folder, name, source.read_text(encoding="utf-8"), flags)))
    except CompilerError:
        return None


def struct_layout(field_fn, size_fn) -> tuple[int, dict[str, int]]:
    """A compiled struct's size and field offsets, from its library's ``field(i, &offset)`` (the name
    of field i, NULL past the last) and ``size()`` functions (prototypes set by the caller)."""
    import ctypes

    fields, offset, i = {}, ctypes.c_long(), 0
    while (name := field_fn(i, ctypes.byref(offset))) is not None:
        fields[name.decode()] = offset.value
        i += 1
    return size_fn(), fields


def check_struct_mirror(structure, field_fn, size_fn, what: str) -> None:
    """Refuse a ctypes ``structure`` that disagrees with the compiled struct it mirrors
    (:func:`struct_layout`); a mismatch would corrupt memory.

    Raises
    ------
    RuntimeError
        Naming the size or the fields that differ: a bug in this package, not in the input.
    """
    import ctypes

    size, c_fields = struct_layout(field_fn, size_fn)
    py_fields = {name: getattr(structure, name).offset for name, _ in structure._fields_}
    if size != ctypes.sizeof(structure) or c_fields != py_fields:
        differ = sorted(set(c_fields.items()) ^ set(py_fields.items()))
        raise RuntimeError(f"{what} does not mirror the C struct: sizeof {ctypes.sizeof(structure)} vs {size},"
                           f" differing (field, offset): {differ[:6]}; make both list the same fields in one order")
