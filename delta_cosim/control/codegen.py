"""Generate C for a CasADi Function, compile it with the system C compiler and load it back.

The compiled library is cached by the content hash of the generated C (plus the compiler command),
so one library serves every run and every Dask worker that asks for the same law. Without a working
compiler the CasADi Function itself is used, after ONE warning per process.

Cache directory: ``$DELTA_COSIM_CACHE/laws`` if ``DELTA_COSIM_CACHE`` is set, else
``~/.cache/delta-cosim/laws``. Compiler: ``$CC`` if set, else ``gcc``.
"""
from __future__ import annotations

import hashlib
import os
import shlex
import shutil
import subprocess
import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

#: Flags for the shared library. -O2 keeps compile times of the large SX laws to about a second;
#: -fno-fast-math (the default) keeps the result bit-comparable with CasADi's own evaluation.
CFLAGS = ("-O2", "-fPIC", "-shared")


class CompilerMissingWarning(UserWarning):
    """No working C compiler: control laws run as (slower) CasADi Functions instead."""


_warned_fallback = False


def cache_dir() -> Path:
    """Return (and create) the directory holding generated C and compiled law libraries."""
    from ..cache import cache_root

    path = cache_root() / "laws"
    path.mkdir(parents=True, exist_ok=True)
    return path


def compiler_command() -> list[str]:
    """Return the C compiler command as a list (``$CC`` split like a shell would, default gcc)."""
    return shlex.split(os.environ.get("CC", "gcc")) or ["gcc"]


def generate_c(function: ca.Function) -> str:
    """Return self-contained C source (no header) that defines ``function`` for ctypes/external use."""
    generator = ca.CodeGenerator(f"{function.name()}.c", {"with_header": False})
    generator.add(function)
    return generator.dump()


@dataclass(frozen=True)
class CompiledFunction:
    """A CasADi Function ready for the hot loop, and where its C lives.

    Attributes
    ----------
    function : casadi.Function
        ``casadi.external`` over the compiled library, or the symbolic Function on fallback.
    c_path : pathlib.Path
        The generated C file (in the cache directory).
    library_path : pathlib.Path or None
        The compiled shared library, None when no compiler was usable.
    """

    function: ca.Function
    c_path: Path
    library_path: Path | None


def compile_function(function: ca.Function) -> CompiledFunction:
    """Generate, compile (or reuse from the cache) and load ``function``.

    Parameters
    ----------
    function : casadi.Function
        Any CasADi Function whose name is a valid C identifier.

    Returns
    -------
    CompiledFunction
        The loaded compiled function; on a missing or failing compiler the symbolic Function, after
        one :class:`CompilerMissingWarning` per process.
    """
    source = generate_c(function)
    command = compiler_command()
    stem = cache_stem(function.name(), source, command)
    c_path = stem.with_suffix(".c")
    if not c_path.exists():
        _atomic_write(c_path, source)
    library = stem.with_suffix(".so")
    for _ in range(2):
        problem = build_shared_library(command, c_path, library) if not library.exists() else None
        if problem:
            break
        try:
            return CompiledFunction(ca.external(function.name(), str(library)), c_path, library)
        except RuntimeError as exc:  # a damaged or foreign cached library: rebuild it once
            problem = f"cannot load {library}: {str(exc).splitlines()[-1] if str(exc) else exc}"
            library.unlink(missing_ok=True)
    _warn_fallback(problem)
    return CompiledFunction(function, c_path, None)


def cache_stem(name: str, source: str, command: list[str]) -> Path:
    """Cache path without suffix for C ``source`` built by ``command``: ``<dir>/<name>-<hash16>``."""
    key = hashlib.sha256("\0".join([source, *command, *CFLAGS]).encode()).hexdigest()[:16]
    return cache_dir() / f"{name}-{key}"


def _atomic_write(path: Path, text: str) -> None:
    """Write ``text`` so that concurrent readers (other processes, Dask workers) never see half."""
    with tempfile.NamedTemporaryFile("w", dir=path.parent, suffix=".tmp", delete=False) as handle:
        handle.write(text)
    os.replace(handle.name, path)


def build_shared_library(command: list[str], c_path: Path, library: Path) -> str | None:
    """Compile ``c_path`` into ``library``; return None on success, else a one-line reason."""
    if shutil.which(command[0]) is None:
        return f"C compiler {command[0]!r} not found"
    fd, tmp = tempfile.mkstemp(dir=library.parent, suffix=".so.tmp")
    os.close(fd)
    try:
        done = subprocess.run([*command, *CFLAGS, str(c_path), "-o", tmp, "-lm"],
                              capture_output=True, text=True)
        if done.returncode != 0:
            first = (done.stderr.strip().splitlines() or ["no message"])[0]
            return f"{' '.join(command)} failed on {c_path.name}: {first}"
        os.replace(tmp, library)  # atomic: a parallel builder of the same key wins harmlessly
        return None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def load_c_source(name: str, source: Path):
    """Build the package's C file ``source`` once (cached by its hash, as the laws are) and load it.

    Returns the ``ctypes.CDLL``, or None when there is no working compiler (callers fall back to
    their Python way).
    """
    import ctypes

    command = compiler_command()
    path = cache_stem(name, source.read_text(encoding="utf-8"), command).with_suffix(".so")
    if not path.exists() and build_shared_library(command, source, path) is not None:
        return None
    return ctypes.CDLL(str(path))


def _warn_fallback(reason: str) -> None:
    """Warn once per process that laws fall back to CasADi Functions."""
    global _warned_fallback
    if _warned_fallback:
        return
    _warned_fallback = True
    warnings.warn(f"{reason}; control laws run as CasADi Functions (slower, same results). "
                  "Install gcc or set CC to a working C compiler for compiled laws.",
                  CompilerMissingWarning, stacklevel=3)
