"""Time series of one controller run as exports: CSV (and a MATLAB ``.mat`` file on request).

The run's primary record is the exact binary file of :mod:`delta_cosim.report.saved`; these files are
for other tools, with every value still exact.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..records import UNITS, column_unit


def csv_header(record) -> list[str]:
    """Column names with units: ``t (s)``, ``theta_1 (rad)``, …, ``p_d_3 (m)``.

    Positions are per axis (``p_1`` = x, ``p_2`` = y, ``p_3`` = z, base frame {B}); the rest per joint.
    """
    return [f"{name} ({column_unit(name)})" for name in record.columns()]


def signal_matrix(record) -> np.ndarray:
    """The record as one (N, 1 + 3k) array in :func:`csv_header` column order."""
    return np.column_stack(list(record.columns().values())).astype(float, copy=False)


def write_csv(path: Path, record, texts: dict | None = None) -> Path:
    """Write the record's time series as CSV with the shortest text that reads back to each double
    (Python's ``repr``: 0.06 is written ``0.06``, yet every value round-trips exactly).

    The rows are formatted in C where a compiler exists (:mod:`.csv_native`, the same text), else
    here by :func:`python_csv_rows`, with ``texts`` caching the text of columns by their bytes across
    the records of a run.
    """
    from .csv_native import csv_rows

    matrix = signal_matrix(record)
    rows = csv_rows(matrix)
    with open(path, "wb") as handle:
        handle.write((",".join(csv_header(record)) + "\n").encode("utf-8"))
        handle.write(python_csv_rows(matrix, texts).encode("ascii") if rows is None else rows)
    return path


def python_csv_rows(matrix: np.ndarray, texts: dict | None = None) -> str:
    """The rows of the (N, k) ``matrix`` as CSV text, each value its ``repr``.

    ``texts`` caches the text of columns by their bytes, across the records of a run, whose time
    and reference columns (t, θd, θ̇d, p_d: a third of each file) are the same for every controller.
    """
    texts = {} if texts is None else texts
    columns = []
    for column in matrix.T:
        key = column.tobytes()
        if key not in texts:
            texts[key] = list(map(float.__repr__, column.tolist()))
        columns.append(texts[key])
    return "".join(",".join(row) + "\n" for row in zip(*columns))


def _mat_safe(value):
    """``value`` with None left out (MATLAB files have no null), dicts and lists kept as structs/cells."""
    if isinstance(value, dict):
        return {k: _mat_safe(v) for k, v in value.items() if v is not None}
    if isinstance(value, (list, tuple)) and value and all(isinstance(v, dict) for v in value):
        cells = np.empty(len(value), dtype=object)
        cells[:] = [_mat_safe(v) for v in value]
        return cells
    return value


def write_mat(path: Path, record, metadata: dict | None = None, scenario: dict | None = None) -> Path:
    """Write the record as a MATLAB file.

    It holds ``t`` (N×1) and one N×3 matrix per signal (with disturbances ``tau_dist``, the applied
    disturbance torque, and ``force``, the platform force), the names (``controller``, ``law``,
    ``status``, ``message``), and what a reader needs to interpret them: ``units`` (a struct, signal name → unit), ``gains`` (the
    controller's gains as run), ``plant_events`` (cell array of structs: ``parameter``, ``time_s``,
    ``value``, ``before``) and ``disturbances`` (cell array of the scenario's disturbance entries).
    """
    from scipy.io import savemat  # scipy.io only when .mat output is asked for

    data = {name: np.asarray(value, dtype=float) for name, value in record.signals.items()}
    controllers = {c.get("name"): c for c in (scenario or {}).get("controllers", [])}
    data.update(t=np.asarray(record.t, dtype=float)[:, None], controller=record.controller,
                law=record.law, status=record.status, message=record.message,
                units={name: UNITS[name] for name in ("t", *data) if name in UNITS},
                gains=_mat_safe(controllers.get(record.controller, {}).get("gains") or {}),
                plant_events=_mat_safe((metadata or {}).get("plant_events") or []) or np.empty(0, dtype=object),
                disturbances=_mat_safe((scenario or {}).get("disturbances") or []) or np.empty(0, dtype=object))
    savemat(path, data, do_compression=True)
    return path
