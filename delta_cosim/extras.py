"""Optional dependencies: which extra of ``pyproject.toml`` installs each, and the error when one is missing.

The lean install (``pip install -e .``) runs scenarios, builds FMUs and laws, and runs sweeps with
``--serial``. Each optional package is needed by one feature only, and its absence is said in one
line that names the extra to install.
"""
from __future__ import annotations

from importlib import import_module
from types import ModuleType

from .errors import DeltaCosimError

#: Import name → (the extra that installs it, what needs it).
EXTRAS = {
    "distributed": ("cluster", "a sweep on Dask (--workers, --scheduler)"),
    "pyarrow": ("parquet", "writing the sweep table as Parquet (--parquet)"),
    "pandas": ("dataframe", "RunRecord.to_dataframe"),
    "pythonfmu": ("test", "building the foreign test plant FMU (tests/fixtures/ForeignDelta.py)"),
    "libcosimpy": ("test", "running the FMUs in libcosim"),
}


class MissingExtraError(DeltaCosimError, ImportError):
    """An optional dependency a feature needs is not installed; the message names the extra."""


def missing(module: str, instead: str = "") -> str:
    """The one-line message for a missing ``module``: what needs it, the extra that installs it, ``instead``."""
    extra, what = EXTRAS[module]
    return (f"{what} needs the package {module!r}, which is not installed; install the {extra} extra"
            f" (pip install -e \".[{extra}]\" in a clone, pip install \"delta-cosim[{extra}]\" otherwise)"
            + (f", or {instead}" if instead else ""))


def require(module: str, instead: str = "") -> ModuleType:
    """Import optional ``module``, or raise :class:`MissingExtraError` with :func:`missing`'s message.

    Only the absence of ``module`` itself is translated; an import error inside an installed
    package is a real failure and propagates unchanged.
    """
    try:
        return import_module(module)
    except ModuleNotFoundError as exc:
        if (exc.name or module).split(".")[0] != module.split(".")[0]:
            raise
        raise MissingExtraError(missing(module, instead)) from None
