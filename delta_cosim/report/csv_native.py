"""CSV rows of doubles formatted in C: the same text as Python's ``repr`` of each value, 10× faster.

A run's CSV export holds a few hundred thousand doubles per controller; Python's ``repr`` of each
(the shortest text that reads back exactly) costs about 0.5 µs, the C formatter of ``c/csv_format.c``
(the shortest digits found exactly with 128-bit integers, laid out as Python lays them out) well
under 0.1 µs. Values outside the range it covers exactly (|x| < 1e-13, |x| ≥ 1e16, a handful per
run) are handed to it as Python's own ``repr``. It is built once per compiler into the cache
(:func:`delta_cosim.native.load_library`); without a working compiler :func:`csv_rows` returns None
and the caller formats in Python (:mod:`.timeseries`).
"""
from __future__ import annotations

import ctypes
from functools import lru_cache
from pathlib import Path

import numpy as np

C_DIR = Path(__file__).resolve().parent / "c"
SOURCE = C_DIR / "csv_format.c"


@lru_cache(maxsize=1)
def library() -> ctypes.CDLL | None:
    """The compiled formatter (built on first use), or None without a working compiler."""
    from ..cache import cache_root
    from ..native import load_library

    folder = cache_root() / "report"
    folder.mkdir(parents=True, exist_ok=True)
    lib = load_library(folder, "csv_format", SOURCE, ("-O2",))
    if lib is None:
        return None
    lib.csv_max_chars.restype = ctypes.c_long
    lib.csv_rows.restype = ctypes.c_long
    lib.csv_exact_low.restype = lib.csv_exact_high.restype = ctypes.c_double
    lib.csv_rows.argtypes = [ctypes.c_void_p, ctypes.c_long, ctypes.c_long, ctypes.c_char_p, ctypes.c_void_p]
    return lib


def csv_rows(matrix: np.ndarray) -> memoryview | None:
    """The rows of the (N, k) ``matrix`` as CSV text (``,`` between values, ``\\n`` after each row),
    every value as Python's ``repr`` writes it (``0.06``, ``1e-05``, ``100.0``, ``-0.0``, ``inf``,
    ``nan``); UTF-8 (ASCII) bytes. None when the formatter cannot be built here.
    """
    lib = library()
    if lib is None:
        return None
    values = np.ascontiguousarray(matrix, dtype=np.float64)
    rows, cols = values.shape
    magnitude = np.abs(values.ravel())
    exact = (magnitude >= lib.csv_exact_low()) & (magnitude < lib.csv_exact_high())
    outside = (magnitude > 0) & (magnitude <= np.finfo(float).max) & ~exact  # NaN, ±inf and ±0 are the C's
    spare = b"".join(repr(v).encode("ascii") + b"\0" for v in values.ravel()[outside].tolist())
    out = np.empty(max(1, values.size * (lib.csv_max_chars() + 1)), dtype=np.uint8)
    size = lib.csv_rows(values.ctypes.data, rows, cols, spare, out.ctypes.data)
    return memoryview(out)[:size]
