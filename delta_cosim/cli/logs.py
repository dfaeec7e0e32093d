"""What the command line prints besides its results: log levels (``-v``/``-q``) and warnings.

Messages go to stderr as ``delta-cosim: LEVEL: message``. The level is WARNING, one step lower per
``-v`` and one step higher per ``-q``. Records of this package's loggers (``delta_cosim.*``) and its
own warnings show from that level; records and warnings of the dependencies (pydantic, casadi, fmpy,
dask, ...) show one step later, so at the default level only their errors reach the user and
``-v`` shows their warnings too.
"""
from __future__ import annotations

import logging
import sys
import warnings
from contextlib import contextmanager
from pathlib import Path

PACKAGE = "delta_cosim"
_PACKAGE_DIR = str(Path(__file__).resolve().parents[1])
#: Logger that a dependency's Python warning is logged to (the name :func:`logging.captureWarnings` uses).
DEPENDENCY_WARNINGS = "py.warnings"


def level_for(verbosity: int) -> int:
    """The logging level of this package's messages for ``verbosity`` = number of ``-v`` minus ``-q``."""
    return min(max(logging.WARNING - 10 * verbosity, logging.DEBUG), logging.CRITICAL)


class _Stderr(logging.StreamHandler):
    """A handler writing to whatever ``sys.stderr`` is at the time (a test may have replaced it)."""

    @property
    def stream(self):
        return sys.stderr

    @stream.setter
    def stream(self, value):  # StreamHandler.__init__ assigns it; the property wins
        pass


class _Threshold(logging.Filter):
    """Pass this package's records from ``level``, everyone else's from one level above it."""

    def __init__(self, level: int):
        super().__init__()
        self.level = level

    def filter(self, record: logging.LogRecord) -> bool:
        ours = record.name == PACKAGE or record.name.startswith(PACKAGE + ".")
        return record.levelno >= (self.level if ours else self.level + 10)


class _Format(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        return f"delta-cosim: {record.levelname.lower()}: {record.getMessage()}"


def _is_ours(category: type, filename: str) -> bool:
    return category.__module__.startswith(PACKAGE) or str(Path(filename).resolve()).startswith(_PACKAGE_DIR)


def _log_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """``warnings.showwarning`` replacement: a warning becomes one log record."""
    if _is_ours(category, filename):
        logging.getLogger(PACKAGE).warning("%s", message)
    else:
        logging.getLogger(DEPENDENCY_WARNINGS).warning("%s: %s (%s:%s)", category.__name__, message,
                                                       Path(filename).name, lineno)


@contextmanager
def cli_logging(verbosity: int = 0):
    """Route log records and warnings to stderr at the level of ``verbosity`` while the block runs."""
    level = level_for(verbosity)
    handler = _Stderr()
    handler.setFormatter(_Format())
    handler.addFilter(_Threshold(level))
    root = logging.getLogger()
    saved_level, saved_show = root.level, warnings.showwarning
    root.addHandler(handler)
    root.setLevel(min(level, logging.WARNING))
    warnings.showwarning = _log_warning
    try:
        yield level
    finally:
        warnings.showwarning = saved_show
        root.removeHandler(handler)
        root.setLevel(saved_level)
