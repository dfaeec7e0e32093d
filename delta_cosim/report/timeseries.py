"""Time series of one controller run as CSV (and as a MATLAB ``.mat`` file on request)."""
from __future__ import annotations

import ctypes
import os
from functools import lru_cache
from pathlib import Path

import numpy as np

from ..records import SIGNALS

#: Unit of each recorded signal, written into the CSV header as ``name_j (unit)``.
UNITS = {"theta": "rad", "dtheta": "rad/s", "theta_d": "rad", "dtheta_d": "rad/s", "e": "rad",
         "de": "rad/s", "tau": "N*m", "S": "surface", "p": "m", "p_d": "m", "tau_dist": "N*m", "force": "N"}


def _signal_names(record) -> list[str]:
    """The record's signals in the fixed :data:`~delta_cosim.records.SIGNALS` order (the CSV's)."""
    return [name for name in SIGNALS if name in record.signals]


def csv_header(record) -> list[str]:
    """Column names with units: ``t (s)``, ``theta_1 (rad)``, …, ``p_d_3 (m)``.

    Positions are per axis (``p_1`` = x, ``p_2`` = y, ``p_3`` = z, base frame {B}); the rest per joint.
    """
    return ["t (s)"] + [f"{name}_{j} ({UNITS[name]})" for name in _signal_names(record) for j in (1, 2, 3)]


def signal_matrix(record) -> np.ndarray:
    """The record as one (N, 1 + 3k) array in :func:`csv_header` column order."""
    return np.column_stack([np.asarray(record.t, dtype=float)] + [record.signals[n] for n in _signal_names(record)])


@lru_cache(maxsize=1)
def _csv_library():
    """``csvwrite.c`` compiled (cached like the laws), or None without a compiler."""
    from ..control.codegen import load_c_source

    lib = load_c_source("csvwrite", Path(__file__).with_name("csvwrite.c"))
    if lib is not None:
        lib.csv_append_rows.argtypes = [ctypes.c_char_p, ctypes.c_void_p, ctypes.c_long, ctypes.c_long]
        lib.csv_append_rows.restype = ctypes.c_int
    return lib


def write_csv(path: Path, record) -> Path:
    """Write the record's time series; ``%.17g`` floats, exact, so the file reproduces the metrics.

    The rows are formatted in C (``csvwrite.c``), byte for byte what ``numpy.savetxt`` with the same
    format writes in 2.5× the time; without a compiler numpy writes them.
    """
    data = np.ascontiguousarray(signal_matrix(record), dtype=float)
    Path(path).write_text(",".join(csv_header(record)) + "\n", encoding="utf-8")
    lib = _csv_library()
    if lib is None or lib.csv_append_rows(os.fsencode(path), data.ctypes.data, *data.shape) != 0:
        with open(path, "w", encoding="utf-8") as handle:  # numpy's way, from the start again
            np.savetxt(handle, data, delimiter=",", header=",".join(csv_header(record)), comments="", fmt="%.17g")
    return path


def write_mat(path: Path, record) -> Path:
    """Write the record as a MATLAB file: ``t`` (N×1) and one N×3 matrix per signal, plus names."""
    from scipy.io import savemat  # scipy.io only when .mat output is asked for

    data = {name: np.asarray(value, dtype=float) for name, value in record.signals.items()}
    data.update(t=np.asarray(record.t, dtype=float)[:, None], controller=record.controller,
                law=record.law, status=record.status, message=record.message)
    savemat(path, data, do_compression=True)
    return path
