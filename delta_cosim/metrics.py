"""Tracking and chattering metrics of one recorded controller run (PHYSICS.md §7).

The metrics are defined here in plain NumPy on a :class:`~delta_cosim.records.RunRecord`
(:class:`_Columns`, the reference); when a C compiler is available :func:`compute_metrics` gets the
same numbers, bit for bit, from one call of :mod:`delta_cosim.metric_kernel` per record. The result is
a nested dict of floats, lists and ``None`` that serialises to JSON as it is;
:mod:`delta_cosim.metric_table` declares each metric (unit, per joint or not, where it is shown).
:func:`flatten_metrics` turns it into one flat row for sweep tables.

Conventions: joint errors e = θd − θ (rad), Cartesian errors p_d − p (m, base frame {B}), torque τ
(N·m). Per-joint quantities are lists of three numbers, joint 1 first.
"""
from __future__ import annotations

import math
from functools import lru_cache
from typing import Any

import numpy as np

from . import metric_kernel

#: Default cutoff of the chattering spectrum fraction, Hz (PHYSICS.md §7).
DEFAULT_CUTOFF_HZ = 50.0


def columns(x: np.ndarray) -> np.ndarray:
    """The columns of ``x`` (shape (N, k)) as the contiguous rows of a (k, N) array.

    Records are (N, 3), so a column is strided; NumPy reduces along contiguous memory several times
    faster, and a sweep computes these metrics for every one of its runs.
    """
    return np.ascontiguousarray(np.asarray(x, dtype=float).T)


def rmse(x: np.ndarray) -> np.ndarray:
    """Root mean square of each column of ``x`` (shape (N, k)) -> shape (k,)."""
    c = columns(x)
    return np.sqrt(np.mean(c * c, axis=1))


def total_rmse(per_axis: np.ndarray) -> float:
    """Paper eq. 23: total RMSE = sqrt(Σ RMSEi²) of the per-joint (or per-axis) RMSEs."""
    return float(np.sqrt(np.sum(np.square(per_axis))))


def total_variation(x: np.ndarray) -> np.ndarray:
    """Total variation Σ|Δx| of each column of ``x`` (shape (N, k)) -> shape (k,)."""
    return np.sum(np.abs(np.diff(columns(x), axis=1)), axis=1)


def mean_abs_rate(t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Mean of |dx/dt| over the run, by finite differences, per column (units of x per s)."""
    return np.mean(np.abs(np.diff(columns(x), axis=1)) / np.diff(t), axis=1)


def held_integral_of_square(t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """∫x² dt per column with x held between samples (left rectangles).

    The master holds the torque over each step (zero-order hold), so this rule is the exact integral
    of the signal the plant received; the last sample starts no interval and does not count.
    """
    c = columns(x)[:, :-1]
    return np.sum(c * c * np.diff(t), axis=1)


def spectral_fraction_above(t: np.ndarray, x: np.ndarray, cutoff_hz: float) -> list[float] | None:
    """Fraction of each column's power spectrum above ``cutoff_hz``.

    The mean is removed first (the gravity-holding torque is DC and says nothing about chattering),
    and a Hann window limits leakage from the large slow components into the high band. Returns
    ``None`` when the sampling rate cannot represent the cutoff (Nyquist ≤ cutoff) or there are
    fewer than 4 samples; a constant column has fraction 0.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Uniformly spaced sample times, s.
    x : ndarray, shape (N, k)
        Signals, any unit.
    cutoff_hz : float
        Cutoff frequency, Hz.
    """
    return _spectral_rows(np.asarray(t, float), columns(x), cutoff_hz)


@lru_cache(maxsize=16)
def _hann(n: int) -> np.ndarray:
    return np.hanning(n)


def _spectral_rows(t: np.ndarray, c: np.ndarray, cutoff_hz: float) -> list[float] | None:
    """:func:`spectral_fraction_above` of the rows of ``c`` (shape (k, N))."""
    n = len(t)
    if n < 4:
        return None
    dt = float(t[-1] - t[0]) / (n - 1)  # the grid is uniform
    if 0.5 / dt <= cutoff_hz:
        return None
    # Zero-padded to a length with small prime factors: an FFT of an awkward length (a window of
    # 9501 samples is 3·3167) costs several times more, and a sweep computes one per window and run.
    import scipy.fft  # here, not at module level: it costs every command-line start its import time

    n_fft = scipy.fft.next_fast_len(n, real=True)
    spectrum = scipy.fft.rfft((c - c.mean(axis=1, keepdims=True)) * _hann(n), n=n_fft, axis=1)
    power = spectrum.real ** 2 + spectrum.imag ** 2
    high = np.fft.rfftfreq(n_fft, dt) > cutoff_hz
    total = power.sum(axis=1)
    # A constant signal has no fluctuation power at all, hence no chattering.
    return [float(h / s) if s > 0 else 0.0 for h, s in zip(power[:, high].sum(axis=1), total)]


def sign_change_rate(t: np.ndarray, s: np.ndarray) -> list[float]:
    """Sign changes of each column of ``s`` per second of run time.

    Exact zeros carry no sign and are skipped, so S passing through 0 at a sample counts once.
    """
    duration = float(t[-1] - t[0])
    rates = []
    for signs in np.sign(columns(s)):
        signs = signs[signs != 0]
        changes = int(np.count_nonzero(signs[1:] != signs[:-1]))
        rates.append(changes / duration if duration > 0 else 0.0)
    return rates


def _kernel(reference: bool):
    """The compiled metrics kernel, or None for the NumPy reference (asked for, or no compiler)."""
    return None if reference else metric_kernel.kernel()


def _finite_prefix(record, kernel=None) -> int:
    """Number of leading samples in which the error and torque signals are all finite."""
    e, tau = record.signals["e"], record.signals["tau"]
    if kernel is not None:
        return min(kernel.finite_rows(_rows(e), len(e)), kernel.finite_rows(_rows(tau), len(tau)))
    if np.isfinite(e).all() and np.isfinite(tau).all():  # the usual case, without a per-row pass
        return len(e)
    ok = np.all(np.isfinite(e), axis=1) & np.all(np.isfinite(tau), axis=1)
    bad = np.flatnonzero(~ok)
    return int(bad[0]) if bad.size else len(ok)


def _rows(x) -> np.ndarray:
    """``x`` as C-contiguous float64, as the kernel reads it (no copy for a record's e, τ and S)."""
    return np.ascontiguousarray(x, dtype=float)


def _positions(record, geometry, n: int, kernel=None) -> tuple[np.ndarray, np.ndarray] | None:
    """Measured and desired platform positions (m) of the first ``n`` samples, or None.

    The record's ``p`` is used when finite; otherwise (a plant without position outputs recorded as
    NaN) forward kinematics of the measured joints supplies it when a geometry is given. For the
    kernel they are :func:`~delta_cosim.metric_kernel.rows`: the plant's p, a view of some columns of
    the recorder's table, is read where it lies.
    """
    p, p_d = record.signals.get("p"), record.signals.get("p_d")
    if kernel is not None:
        p, p_d = (None if x is None else metric_kernel.rows(x) for x in (p, p_d))
    if p_d is None or not _all_finite(p_d, n, kernel):
        return None
    if p is None or not _all_finite(p, n, kernel):
        if geometry is None:
            return None
        from .robot import forward_kinematics  # only needed for plants without position outputs

        p = np.asarray(forward_kinematics(geometry, record.signals["theta"][:n]))
    return p[:n], p_d[:n]


def _all_finite(x: np.ndarray, n: int, kernel) -> bool:
    """Whether the first ``n`` rows of ``x`` are all finite."""
    if kernel is None:
        return bool(np.all(np.isfinite(x[:n])))
    return len(x) >= n and kernel.finite_rows(x, n) == n


def _listed(a: np.ndarray) -> list[float]:
    return [float(v) for v in a]


class _Columns:
    """A record's first ``n`` samples with every signal the metrics reduce transposed once (one row per
    joint or axis, contiguous), so the metrics of any range of samples are reductions of row slices:
    the whole run and each metric window share this one pass over the record. ``positions`` is
    :func:`_positions` of the record. The reference implementation of every metric: the compiled
    kernel reproduces each of its roundings."""

    def __init__(self, record, n: int, positions):
        self.t = np.asarray(record.t, dtype=float)[:n]
        self.e = columns(record.signals["e"][:n])
        self.ep = columns(positions[1] - positions[0]) if positions else None
        self.tau = columns(record.signals["tau"][:n])
        self.squares = {"e": self.e * self.e, "tau": self.tau * self.tau,
                        "ep": None if self.ep is None else self.ep * self.ep}
        self.magnitude = {"e": np.abs(self.e), "tau": np.abs(self.tau), "ep": None if self.ep is None else np.abs(self.ep)}
        dt = np.diff(self.t)
        self.held = self.squares["tau"][:, :-1] * dt  # τ² dt of each held interval: held_integral_of_square
        self.steps = np.abs(np.diff(self.tau, axis=1))  # |Δτ|: total_variation
        self.rates = self.steps / dt  # |Δτ|/Δt: mean_abs_rate
        self.signs = _sign_flips(columns(record.signals["S"][:n])) if record.has_surface else None

    def error(self, name: str, i0: int, i1: int) -> dict[str, Any] | None:
        """RMSE per row, total RMSE (eq. 23) and max |error| of ``e`` or ``ep`` over samples i0..i1."""
        if getattr(self, name) is None:
            return None
        per = np.sqrt(np.mean(self.squares[name][:, i0:i1 + 1], axis=1))  # rmse
        largest = np.max(self.magnitude[name][:, i0:i1 + 1], axis=1)
        return {"rmse": _listed(per), "rmse_total": total_rmse(per), "max_abs_error": _listed(largest),
                "max_abs_error_total": float(np.max(largest))}

    def measure(self, i0: int, i1: int, cutoff_hz: float) -> dict[str, Any]:
        """Every metric of PHYSICS.md §7 over samples i0..i1 (inclusive, i1 > i0)."""
        effort = np.sum(self.held[:, i0:i1], axis=1)
        largest = np.max(self.magnitude["tau"][:, i0:i1 + 1], axis=1)
        tv = np.sum(self.steps[:, i0:i1], axis=1)
        t = self.t[i0:i1 + 1]
        return {
            "joint": self.error("e", i0, i1),
            "cartesian": self.error("ep", i0, i1),
            "torque": {"max_abs": _listed(largest), "max_abs_total": float(np.max(largest)),
                       "rms": _listed(np.sqrt(np.mean(self.squares["tau"][:, i0:i1 + 1], axis=1))),  # rmse
                       "effort": _listed(effort), "effort_total": float(np.sum(effort))},
            "chattering": {
                "total_variation": _listed(tv), "total_variation_total": float(np.sum(tv)),
                "mean_abs_rate": _listed(np.mean(self.rates[:, i0:i1], axis=1)),
                "hf_power_fraction": _spectral_rows(t, self.tau[:, i0:i1 + 1], cutoff_hz),
                "surface_sign_change_rate": None if self.signs is None else _flip_rates(self.signs, t, i0, i1),
            },
        }


def _sign_flips(rows: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per row of S: the sample indices of its nonzero values and, for each consecutive pair of them,
    whether the sign flips (exact zeros carry no sign, as in :func:`sign_change_rate`)."""
    out = []
    for signs in np.sign(rows):
        where = np.flatnonzero(signs)
        out.append((where, signs[where][1:] != signs[where][:-1]))
    return out


def _flip_rates(flips, t: np.ndarray, i0: int, i1: int) -> list[float]:
    """Sign changes per second of S within samples i0..i1 (:func:`sign_change_rate` of that range)."""
    duration = float(t[-1] - t[0])
    rates = []
    for where, flip in flips:
        a, b = np.searchsorted(where, i0), np.searchsorted(where, i1, side="right")  # nonzeros in range
        changes = int(np.count_nonzero(flip[a:max(a, b - 1)]))
        rates.append(changes / duration if duration > 0 else 0.0)
    return rates


def flat_header(record, n: int) -> tuple:
    """The values of :data:`FLAT_HEADER` for a record whose first ``n`` samples are measured: complete
    only when the run is and every sample is measured, else the message says where the samples stop."""
    t = record.t
    complete = record.complete and n == len(t)
    cut = f"non-finite values from t = {t[n]:g} s" if n < len(t) else ""  # the first left out
    return (record.controller, record.law, "complete" if complete else "incomplete", record.message or cut, n,
            float(t[n - 1] - t[0]) if n else 0.0)


def _header(record, n: int, cutoff_hz: float) -> dict[str, Any]:
    controller, law, status, message, n, duration = flat_header(record, n)
    return {
        "controller": controller,
        "law": law,
        "status": status,
        "complete": status == "complete",
        "message": message,
        "n_samples": n,
        "duration_s": duration,
        "cutoff_hz": float(cutoff_hz),
        "gains": record.extra.get("gains"),   # what ran, defaults included (None for a synthetic record)
        "start": record.extra.get("start"),
    }


def compute_metrics(record, geometry=None, cutoff_hz: float = DEFAULT_CUTOFF_HZ, ranges=(),
                    reference: bool = False) -> dict[str, Any]:
    """Every metric of PHYSICS.md §7 for one controller run.

    Parameters
    ----------
    record : RunRecord
        The recorded run. An incomplete record (stopped early) is measured over what was recorded,
        up to its first non-finite error or torque sample, and flagged ``"complete": False``.
    geometry : DeltaGeometry, optional
        Used only when the record has no finite platform position ``p``: p then comes from forward
        kinematics of the measured joint angles.
    cutoff_hz : float
        Cutoff of the torque spectrum fraction, Hz.
    ranges : sequence of (i0, i1)
        Sample ranges (inclusive) also to measure, from the same transposed signals; their metrics
        are returned in ``"ranges"``, one dict each (``n_samples``, ``complete`` and the four
        metric groups; groups None where fewer than two finite samples lie in the range).
    reference : bool
        Compute with the NumPy reference (:class:`_Columns`) instead of the compiled kernel
        (:mod:`delta_cosim.metric_kernel`, used when a C compiler is available); both give the same
        numbers to the last bit.

    Returns
    -------
    dict
        ``controller``, ``law``, ``status``, ``complete``, ``message``, ``n_samples``,
        ``duration_s``; ``joint`` and ``cartesian`` (``rmse`` per joint/axis in rad/m,
        ``rmse_total`` = sqrt(Σ RMSEi²), ``max_abs_error`` and its overall max; ``cartesian`` is
        None without positions); ``torque`` (``max_abs``, ``rms``, ``effort`` = ∫τ² dt in N²·m²·s,
        their overall max / totals); ``chattering`` (``total_variation`` Σ|Δτ| in N·m,
        ``mean_abs_rate`` mean |dτ/dt| in N·m/s, ``hf_power_fraction`` above ``cutoff_hz``,
        ``surface_sign_change_rate`` in 1/s or None for laws without a sliding surface).
    """
    kernel = _kernel(reference)
    # The usual case first: with the kernel, every sample is measured at once and checked finite on the
    # way; only a record with a non-finite value is measured the careful way, up to its first one.
    n, parts = _measure_if_finite(record, ranges, cutoff_hz, kernel) if kernel is not None else (None, None)
    if n is None:
        n = _finite_prefix(record, kernel)
    out = _header(record, n, cutoff_hz)
    empty = dict(joint=None, cartesian=None, torque=None, chattering=None)
    if n < 2:  # nothing to measure: keep the flags, leave the numbers out
        out.update(empty)
        if ranges:
            out["ranges"] = [{"n_samples": 0, "complete": False, **empty} for _ in ranges]
        return out
    if parts is None:
        spans = _spans(n, ranges)
        parts = dict(zip(spans, _measure_spans(record, n, geometry, spans, cutoff_hz, kernel)))
    whole = parts[0, n - 1]
    out.update(whole)
    if ranges:
        out["ranges"] = []
        for i0, i1 in ranges:
            last = min(i1, n - 1)
            part = parts[i0, last] if last > i0 else empty
            # A window counts as complete only in a complete run: a diverged run's earlier window is
            # no evidence about the controller.
            out["ranges"].append({"n_samples": max(0, last - i0 + 1), "complete": last == i1 and out["complete"],
                                  **part})
    if "tau_dist" in record.signals:  # what the disturbances applied, joint by joint (N·m) and as force (N)
        applied = record.signals["tau_dist"][:n]
        out["disturbance"] = {"max_abs_torque": _listed(np.max(np.abs(columns(applied)), axis=1)),
                              "rms_torque": _listed(rmse(applied)),
                              "max_abs_force": float(np.max(np.linalg.norm(record.signals["force"][:n], axis=1)))}
    return out


def _spans(n: int, ranges) -> tuple[tuple[int, int], ...]:
    """The whole run's samples (0, n - 1), then each range cut to the first ``n`` samples, once each;
    ranges with fewer than two samples left are not measured."""
    return _spans_of(n, tuple(map(tuple, ranges)))


@lru_cache(maxsize=64)
def _spans_of(n: int, ranges: tuple[tuple[int, int], ...]) -> tuple[tuple[int, int], ...]:
    """:func:`_spans`, made once per record length and ranges (a sweep's runs share them)."""
    return tuple(dict.fromkeys([(0, n - 1), *((i0, min(i1, n - 1)) for i0, i1 in ranges if min(i1, n - 1) > i0)]))


def _measure_spans(record, n: int, geometry, spans, cutoff_hz: float, kernel) -> list[dict[str, Any]]:
    """The four metric groups of each sample range (i0, i1) in ``spans``, by the kernel or the reference."""
    positions = _positions(record, geometry, n, kernel)
    if kernel is None:
        cols = _Columns(record, n, positions)
        return [cols.measure(i0, i1, cutoff_hz) for i0, i1 in spans]
    rows, spectral, _, surface, _ = _kernel_rows(record, n, positions, spans, cutoff_hz, kernel, require_finite=False)
    return [_groups(row, positions is not None, surface, measurable) for row, measurable in zip(rows, spectral)]


def _measure_if_finite(record, ranges, cutoff_hz: float, kernel) -> tuple[int | None, dict | None]:
    """All samples' (n, the groups of each span) by the kernel when e, τ and the record's positions are
    finite throughout, as the careful way would measure them then; (None, None) when they are not,
    or when the record lacks p (the careful way decides whether forward kinematics supplies it)."""
    found = kernel_rows_if_finite(record, ranges, cutoff_hz, kernel)
    if found is None:
        return None, None
    n, spans, rows, spectral, cartesian, surface, _ = found
    return n, {span: _groups(row, cartesian, surface, measurable) for span, row, measurable in zip(spans, rows, spectral)}


def kernel_rows_if_finite(record, ranges, cutoff_hz: float, kernel, band: float | None = None):
    """The kernel's flat metric columns of every span of a record that is finite throughout (see
    :func:`_measure_if_finite`), or None.

    Returns
    -------
    (n, spans, rows, spectral, cartesian, surface, settled) or None
        The samples measured (all), the spans (:func:`_spans`), each one's metric columns
        (:func:`~delta_cosim.metric_table.row_layout`, NaN where not measured) and whether its spectral
        fraction is measured, whether the record has positions and a surface, and with ``band`` (rad)
        the last sample at which ‖e‖ is outside it (-1 if none; else None).
    """
    signals = record.signals
    n = len(signals["e"])
    p, p_d = signals.get("p"), signals.get("p_d")
    if n < 2 or len(signals["tau"]) != n or (p_d is not None and (p is None or len(p) != n or len(p_d) != n)):
        return None
    spans = _spans(n, ranges)
    positions = None if p_d is None else (metric_kernel.rows(p), metric_kernel.rows(p_d))
    columns, spectral, finite, surface, settled = _kernel_rows(record, n, positions, spans, cutoff_hz, kernel,
                                                              require_finite=True, band=band)
    return (n, spans, columns, spectral, positions is not None, surface, settled) if finite else None


def _kernel_rows(record, n: int, positions, spans, cutoff_hz: float, kernel, require_finite: bool,
                 band: float | None = None):
    """:meth:`~delta_cosim.metric_kernel.Kernel.window_rows` of the record's spans (rows, spectral,
    finite, settled) with whether the record has a surface before ``settled``."""
    S = _rows(record.signals["S"]) if record.has_surface else None
    rows, spectral, finite, settled = kernel.window_rows(np.asarray(record.t, dtype=float), _rows(record.signals["e"]),
                                                         _rows(record.signals["tau"]), S, positions, n, spans,
                                                         cutoff_hz, require_finite, band)
    return rows, spectral, finite, S is not None, settled


def _groups(values: list[float], cartesian: bool, surface: bool, spectral: bool) -> dict[str, Any]:
    """The metric groups of one flat row's metric columns (:func:`~delta_cosim.metric_table.row_layout`);
    None for what was not measured: the Cartesian group without positions, the spectral fraction and
    the surface's sign changes where there are none."""
    out: dict[str, Any] = {}
    for group, members in _row_groups():
        out[group] = {key: values[start] if width == 1 else values[start:start + width] for key, start, width in members}
    if not cartesian:
        out["cartesian"] = None
    chattering = out["chattering"]
    if not spectral:
        chattering["hf_power_fraction"] = None
    if not surface:
        chattering["surface_sign_change_rate"] = None
    return out


@lru_cache(maxsize=1)
def _row_groups() -> tuple[tuple[str, tuple[tuple[str, int, int], ...]], ...]:
    """Per metric group: (key, first column, width) of its metrics in a flat row's metric columns."""
    from .metric_table import GROUPS, row_layout

    layout = row_layout()
    return tuple((g, tuple((m.key, start, width) for m, start, width in layout if m.group == g)) for g in GROUPS)


#: The run's identity and extent at the start of a flat row.
FLAT_HEADER = ("controller", "law", "status", "message", "n_samples", "duration_s")


def flatten_metrics(metrics: dict[str, Any]) -> dict[str, Any]:
    """One flat row of a metrics dict: ``joint_rmse_total``, ``joint_rmse_1``, ``torque_max_abs_2``…

    The columns are those of :data:`delta_cosim.metric_table.METRICS`: per-joint lists become
    ``_1``, ``_2``, ``_3`` columns; missing groups and None values become NaN so that every row of a
    sweep table has the same columns.
    """
    row: dict[str, Any] = {key: metrics.get(key) for key in FLAT_HEADER}
    flatten_into(row, metrics)
    return row


def flatten_into(row: dict[str, Any], metrics: dict[str, Any], prefix: str = "") -> None:
    """Add the metric columns of :func:`flatten_metrics` to ``row``, each name after ``prefix``."""
    nan = math.nan
    for group, key, names, column in _flat_columns(prefix):
        values = metrics.get(group)
        value = values.get(key) if values else None
        if column is not None:
            row[column] = nan if value is None else float(value)
        elif value is None:
            for name in names:
                row[name] = nan
        else:
            for name, v in zip(names, value):
                row[name] = float(v)


@lru_cache(maxsize=64)
def _flat_columns(prefix: str) -> tuple[tuple[str, str, tuple[str, ...], str | None], ...]:
    """(group, key, column names after ``prefix``, the one name of a metric that is not per joint)
    of each metric, in table order."""
    from .metric_table import METRICS

    return tuple((m.group, m.key, names, None if m.per_joint else names[0])
                 for m in METRICS for names in [tuple(prefix + c for c in m.columns())])
