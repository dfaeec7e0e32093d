"""Generate C for a CasADi Function, compile it (:mod:`delta_cosim.native`) and load it back.

The compiled library is cached by the content hash of the generated C (plus the compiler command
and flags), so one library serves every run and every Dask worker that asks for the same law.
Without a working compiler the CasADi Function itself is used, after ONE warning per process.

Cache directory: ``$DELTA_COSIM_CACHE/laws`` if ``DELTA_COSIM_CACHE`` is set, else
``~/.cache/delta-cosim/laws``.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

from ..native import CompilerError, atomic_write, cache_stem, compile_shared

#: Flags for the shared library. -O2 keeps compile times of the large SX laws to about a second;
#: -fno-fast-math (the default) keeps the result bit-comparable with CasADi's own evaluation.
CFLAGS = ("-O2",)


class CompilerMissingWarning(UserWarning):
    """No working C compiler: control laws run as (slower) CasADi Functions instead."""


_warned_fallback = False


def cache_dir() -> Path:
    """Return (and create) the directory holding generated C and compiled law libraries."""
    from ..cache import cache_root

    path = cache_root() / "laws"
    path.mkdir(parents=True, exist_ok=True)
    return path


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


def law_stem(function: ca.Function, source: str) -> Path:
    """Cache path without suffix of the law ``function`` whose generated C is ``source``."""
    return cache_stem(cache_dir(), function.name(), source, CFLAGS)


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
    stem = law_stem(function, source)
    c_path, library = stem.with_suffix(".c"), stem.with_suffix(".so")
    if not c_path.exists():
        atomic_write(c_path, source)
    for _ in range(2):
        try:
            if not library.exists():
                compile_shared([c_path], library, CFLAGS, what=f"the law {function.name()}")
            return CompiledFunction(ca.external(function.name(), str(library)), c_path, library)
        except CompilerError as exc:
            problem = str(exc)
            break
        except RuntimeError as exc:  # a damaged or foreign cached library: rebuild it once
            problem = f"cannot load {library}: {str(exc).splitlines()[-1] if str(exc) else exc}"
            library.unlink(missing_ok=True)
    _warn_fallback(problem)
    return CompiledFunction(function, c_path, None)


def _warn_fallback(reason: str) -> None:
    """Warn once per process that laws fall back to CasADi Functions."""
    global _warned_fallback
    if _warned_fallback:
        return
    _warned_fallback = True
    # The reason says what to do (a CompilerError does: install gcc or set CC).
    warnings.warn(f"control laws run as CasADi Functions (slower, same results): {reason}",
                  CompilerMissingWarning, stacklevel=3)
