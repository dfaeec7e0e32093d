"""Metrics per time window, the settling time, and the ranking of the controllers in each window.

A window [t0, t1] (s) holds the samples with t0 ≤ t_n ≤ t1; every metric of PHYSICS.md §7 is computed
on it by :func:`delta_cosim.metrics.compute_metrics` of the record cut to those samples, so the
metrics are defined in one place whatever the window. ``whole`` ([0, end]) is always measured; the
default adds ``transient`` [0, ts] and ``settled`` [ts, end] with ts = :data:`SETTLE_TIME` (half the
run when it is shorter than twice that), because a start transient can decide a whole-run RMSE:
the paper's PID starts with τ(0) = 0 and sags under gravity for its first 0.2 s.

:func:`measure` gives a run's metrics as nested dicts (reports, saved runs); a sweep table's row is
:func:`flatten_measured` of them, which :func:`measured_row` builds straight from the compiled
kernel's columns for a record that is finite throughout, as every sweep task does.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from .metric_kernel import kernel
from .metrics import (DEFAULT_CUTOFF_HZ, FLAT_HEADER, _spans, compute_metrics, flat_header, flatten_into,
                      flatten_metrics, kernel_rows_if_finite)
from .records import RunRecord
from .scenario.schema import WHOLE

#: Start of the default ``settled`` window, s.
SETTLE_TIME = 0.5
#: Default band of the settling time, rad (the schema's default of ``metrics.settling_band``).
SETTLING_BAND = 1e-4
#: The metric that ranks the controllers: (group, key) of a metrics dict.
RANKING_METRIC = ("joint", "rmse_total")


@dataclass(frozen=True)
class TimeWindow:
    """A named window: [t0, t1] in s, samples i0..i1 (inclusive) of the run's grid."""

    name: str
    t0: float
    t1: float
    i0: int
    i1: int

    def as_list(self) -> list:
        """``[name, t0, t1, i0, i1]``, as a run record's ``extra["windows"]`` holds it (JSON-friendly)."""
        return [self.name, self.t0, self.t1, self.i0, self.i1]


def default_windows(duration: float) -> dict[str, tuple[float, float | None]]:
    """``whole``, ``transient`` [0, ts] and ``settled`` [ts, end] for a run of ``duration`` s."""
    ts = SETTLE_TIME if duration >= 2 * SETTLE_TIME else duration / 2
    return {WHOLE: (0.0, None), "transient": (0.0, ts), "settled": (ts, None)}


def resolve_windows(given: dict | None, h: float, n_steps: int, where) -> dict[str, TimeWindow]:
    """The windows of a run on the grid t_n = n·h, n = 0..n_steps, ``whole`` first.

    ``where(name)`` gives ``file:line: metrics.windows.<name>`` for messages.

    Raises
    ------
    ValueError
        (from the caller's point of view a located error) for a window that starts or ends outside
        [0, T] or holds fewer than two samples.
    """
    from .scenario import ScenarioError

    duration = n_steps * h
    windows = {WHOLE: (0.0, None), **given} if given is not None else default_windows(duration)
    out = {}
    for name, (t0, t1) in windows.items():
        end = duration if t1 is None else float(t1)
        if end > duration * (1 + 1e-12) or t0 >= duration:
            raise ScenarioError(f"{where(name)}: window [{t0:g}, {end:g}] s is not inside the run [0, {duration:g}] s;"
                                " move it, or give null as its end (the end of the run)")
        i0, i1 = math.ceil(t0 / h - 1e-9), min(n_steps, math.floor(end / h + 1e-9))
        if i1 - i0 < 1:
            raise ScenarioError(f"{where(name)}: window [{t0:g}, {end:g}] s holds {max(0, i1 - i0 + 1)} sample(s) of"
                                f" h = {h:g} s; a window needs at least two, make it longer")
        out[name] = TimeWindow(name, float(t0), float(end), i0, i1)
    return out


def settling_time(t: np.ndarray, e: np.ndarray, band: float) -> float | None:
    """The last time the total joint error ‖e(t)‖ (rad) is outside ``band``, s; 0 if never, None if at the end."""
    norm = np.sqrt(np.sum(np.square(e), axis=1))
    outside = np.flatnonzero(~(norm <= band))  # a NaN is outside
    if outside.size == 0:
        return 0.0
    last = int(outside[-1])
    return None if last == len(t) - 1 else float(t[last + 1])


def measure(record: RunRecord, geometry=None, cutoff_hz: float = DEFAULT_CUTOFF_HZ,
            reference: bool = False) -> dict[str, Any]:
    """:func:`compute_metrics` of the whole run, plus ``windows`` (the same metrics per window) and ``settling``.

    The windows and band come from the run (``record.extra["windows"]`` and ``["settling_band"]``, set
    by the master from the scenario's ``metrics`` section); a record without them (a synthetic one)
    gets the default windows of its duration. A window is complete when the run is and reached its end.
    ``reference`` computes with the NumPy reference instead of the compiled kernel (the same numbers).
    """
    t = np.asarray(record.t, float)
    windows = _windows(record, t)
    out = compute_metrics(record, geometry, cutoff_hz, ranges=[(i0, i1) for _, _, _, i0, i1 in windows],
                          reference=reference)
    out["windows"] = {name: {"t0_s": t0, "t1_s": t1, **part}
                      for (name, t0, t1, _, _), part in zip(windows, out.pop("ranges", []))}
    band = _band(record)
    n = out["n_samples"]
    out["settling"] = {"band_rad": band, "time_s": _settling_time(t, record.signals["e"], n, band, reference)}
    return out


def measured_row(record: RunRecord, geometry=None, cutoff_hz: float = DEFAULT_CUTOFF_HZ) -> dict[str, Any]:
    """``flatten_measured(measure(record, geometry, cutoff_hz))``: the same row, key for key and bit for bit.

    A record that is finite throughout (a sweep task's usual case) has its row built straight from the
    compiled kernel's metric columns, without the nested dicts of :func:`measure` on the way; any
    other record, or no compiler, goes through :func:`measure`.
    """
    compiled = kernel()
    t = np.asarray(record.t, float)
    windows = tuple([(name, i0, i1) for name, _, _, i0, i1 in _windows(record, t)])
    found = None if compiled is None else kernel_rows_if_finite(record, [w[1:] for w in windows], cutoff_hz, compiled,
                                                                _band(record))
    if found is None:
        return flatten_measured(measure(record, geometry, cutoff_hz))
    n, rows, last = found[0], found[2], found[-1]
    columns, others = _row_layout(windows, n)
    settled = _settled(t, last, n)
    values = [*flat_header(record, n), *rows[0], math.nan if settled is None else settled]
    for count, span in others:  # as flatten_measured: the window's n_samples, no duration, its metric columns
        values += (count, None, *(_unmeasured() if span is None else rows[span]))
    return dict(zip(columns, values))


@lru_cache(maxsize=16)
def _row_layout(windows: tuple[tuple[str, int, int], ...], n: int) -> tuple[tuple[str, ...], tuple]:
    """How :func:`measured_row` lays out the row of a record of ``n`` samples, all measured, with windows
    ``(name, i0, i1)``: its columns (:func:`_row_columns`), and per window but ``whole`` its n_samples
    and the index of its span among the kernel's rows (:func:`~delta_cosim.metrics._spans`; None for a
    window of fewer than two samples, which is not measured). Made once per sweep's windows and grid."""
    spans, others = _spans(n, [(i0, i1) for _, i0, i1 in windows]), []
    for name, i0, i1 in windows:
        if name != WHOLE:
            last = min(i1, n - 1)
            others.append((max(0, last - i0 + 1), spans.index((i0, last)) if last > i0 else None))
    return _row_columns(tuple(name for name, _, _ in windows)), tuple(others)


def _windows(record: RunRecord, t: np.ndarray) -> list[list]:
    """The record's windows as ``[name, t0, t1, i0, i1]``; a record without them gets the default ones."""
    windows = record.extra.get("windows")
    if windows is None:
        h, n = (float(t[1] - t[0]), len(t) - 1) if len(t) > 2 else (1.0, 0)
        windows = [w.as_list() for w in resolve_windows(None, h, n, lambda name: name).values()] if n > 1 else []
    return windows


def _band(record: RunRecord) -> float:
    """The record's settling band, rad."""
    return float(record.extra.get("settling_band", SETTLING_BAND))


@lru_cache(maxsize=1)
def _unmeasured() -> tuple[float, ...]:
    """The metric columns of a window that holds fewer than two samples: all NaN."""
    row: dict[str, Any] = {}
    flatten_into(row, {})
    return tuple(row.values())


@lru_cache(maxsize=16)
def _row_columns(names: tuple[str, ...]) -> tuple[str, ...]:
    """The columns of :func:`flatten_measured`'s row of a record with windows ``names``, in order: the
    run's identity (controller, law, status, message), then the sweep table's :func:`metric_columns`."""
    return (*FLAT_HEADER[:4], *metric_columns(list(names)))


def _settling_time(t: np.ndarray, e: np.ndarray, n: int, band: float, reference: bool) -> float | None:
    """:func:`settling_time` of the first ``n`` samples, by the compiled kernel when there is one."""
    if not n:
        return None
    compiled = None if reference else kernel()
    if compiled is None:
        return settling_time(t[:n], e[:n], band)
    return _settled(t, compiled.settling_last(np.ascontiguousarray(e, dtype=float), n, band), n)


def _settled(t: np.ndarray, last: int, n: int) -> float | None:
    """The settling time of :func:`settling_time` from the last of ``n`` samples outside the band (-1: none)."""
    return 0.0 if last < 0 else None if last == n - 1 else float(t[last + 1])


def ranking_value(window_metrics: dict) -> float | None:
    """The ranking metric of one window's metrics; None when the window was not measured in full."""
    if not window_metrics.get("complete"):
        return None
    group, key = RANKING_METRIC
    return (window_metrics.get(group) or {}).get(key)


def rankings(metrics_by_controller: dict[str, dict]) -> dict[str, list[str]]:
    """Per window: the controllers measured in full, best (lowest total joint RMSE) first; ties keep
    the scenario order, and :func:`ranking_text` writes them as ties."""
    names = list(metrics_by_controller)
    windows = next((list(m.get("windows") or {}) for m in metrics_by_controller.values()), [])
    out = {}
    for w in windows:
        values = {n: ranking_value((metrics_by_controller[n].get("windows") or {}).get(w) or {}) for n in names}
        out[w] = sorted((n for n in names if values[n] is not None), key=lambda n: values[n])
    return out


def ranking_text(order: list[str], metrics_by_controller: dict[str, dict], window: str) -> str:
    """``PD-ASMC (3.15e-05) < PID (6.79e-05) = PID-copy (6.79e-05)``: the ranking with its values, rad."""
    def value(n):
        return ranking_value(metrics_by_controller[n]["windows"][window])

    parts = []
    for i, n in enumerate(order):
        sep = "" if i == 0 else (" = " if value(n) == value(order[i - 1]) else " < ")
        parts.append(f"{sep}{n} ({value(n):.3g})")
    return "".join(parts)


def strict_order(order: list[str], metrics_by_controller: dict[str, dict], window: str) -> list[tuple[str, ...]]:
    """The ranking as groups of tied controllers, for comparing rankings across windows."""
    groups: list[list[str]] = []
    last = None
    for n in order:
        v = ranking_value(metrics_by_controller[n]["windows"][window])
        if groups and v == last:
            groups[-1].append(n)
        else:
            groups.append([n])
        last = v
    return [tuple(sorted(g)) for g in groups]


def window_names(scenario) -> list[str]:
    """The names of a scenario's metric windows, ``whole`` first."""
    given = scenario.metrics.windows
    return list(default_windows(1.0)) if given is None else [WHOLE, *[n for n in given if n != WHOLE]]


def metric_columns(names: list[str]) -> list[str]:
    """Sweep-table metric columns: the whole run's unprefixed, the settling time, then ``<window>.<column>``."""
    base = [k for k in flatten_metrics({}) if k not in ("controller", "law", "status", "message")]
    return [*base, "settling_time_s", *[f"{w}.{c}" for w in names if w != WHOLE for c in base]]


def flatten_measured(measured: dict[str, Any]) -> dict[str, Any]:
    """One flat row of :func:`measure`'s output: the whole run's columns, ``settling_time_s`` and
    ``<window>.<column>`` for every other window (NaN where not measured)."""
    row = flatten_metrics(measured)
    settled = (measured.get("settling") or {}).get("time_s")
    row["settling_time_s"] = math.nan if settled is None else float(settled)
    for name, w in (measured.get("windows") or {}).items():
        if name != WHOLE:
            prefix = f"{name}."
            row[prefix + "n_samples"], row[prefix + "duration_s"] = w.get("n_samples"), w.get("duration_s")
            flatten_into(row, w, prefix)
    return row
