"""The metrics of a record's windows in C (``metric_kernel.c``), bit-identical to the NumPy reference.

:func:`delta_cosim.metrics.compute_metrics` reduces a record's signals with some seventy NumPy calls
per window; each is fast, but their overhead and temporaries cost a sweep task about as much as a
quarter of its stepping. ``metric_kernel.c`` computes every sum, extreme and count of all windows in
one call, with NumPy's own summation order and elementwise operations (its header says how), so
the numbers are the same to the last bit; the spectral fraction's FFT is NumPy's (pocketfft, the
same transform as scipy.fft's, to the last bit, without scipy.fft's third of a second of imports in
every sweep worker), with its input and power sums formed in C. The NumPy implementation in :mod:`delta_cosim.metrics` remains
the reference, and it runs when no C compiler is available. The library is built once and cached by
the hash of its source, compiler and flags, like the compiled master loop.
"""
from __future__ import annotations

import ctypes
import threading
from functools import lru_cache
from pathlib import Path

import numpy as np

SOURCE = Path(__file__).with_name("metric_kernel.c")
#: -O3 vectorises the lanes (never reordering a sum: no -ffast-math); -ffp-contract=off: no fused
#: multiply-add, so every product is rounded as NumPy rounds it.
FLAGS = ("-O3", "-ffp-contract=off")
JOINTS = 3

_p, _l, _d = ctypes.c_void_p, ctypes.c_long, ctypes.c_double
_C_LONG = np.dtype(f"i{ctypes.sizeof(_l)}")


def slot_layout(lib) -> list[tuple[str, int, int]]:
    """``(group.key, first column, width)`` of each slot of the compiled row (``metric_slot``)."""
    start, width, out, i = _l(), _l(), [], 0
    while (name := lib.metric_slot(i, ctypes.byref(start), ctypes.byref(width))) is not None:
        out.append((name.decode(), start.value, width.value))
        i += 1
    return out


def check_layout(lib) -> None:
    """Refuse a compiled row that is not :data:`~delta_cosim.metric_table.METRICS` column for column.

    Raises
    ------
    RuntimeError
        Naming the first slot that differs: a bug in this package, not in the input.
    """
    from .metric_table import row_layout

    found = slot_layout(lib)
    expected = [(f"{m.group}.{m.key}", start, width) for m, start, width in row_layout()]
    if found != expected or lib.metric_row_size() != sum(width for _, _, width in expected):
        differ = next((pair for pair in zip(found, expected) if pair[0] != pair[1]), (found[-1:], expected[-1:]))
        raise RuntimeError(f"metric_kernel.c's SLOTS do not follow metric_table.METRICS: compiled {differ[0]},"
                           f" expected {differ[1]}; list the same metrics in one order in both")


def _load(lib) -> None:
    """Check the row layout and declare the functions' prototypes."""
    lib.metric_slot.argtypes = [_l, ctypes.POINTER(_l), ctypes.POINTER(_l)]
    lib.metric_slot.restype = ctypes.c_char_p
    lib.metric_row_size.restype = _l
    check_layout(lib)
    lib.metric_max_windows.restype = _l
    lib.metric_windows.argtypes = [_l, _p, _p, _p, _l, _p, _l, _p, _p, _l, _p, _p, _p, _p, _l]
    lib.metric_windows.restype = ctypes.c_int
    lib.metric_finite_flags.argtypes = [_l]
    lib.metric_finite_flags.restype = _l
    lib.finite_rows.argtypes = [_l, _l, _l, _p]
    lib.finite_rows.restype = _l
    lib.settling_last.argtypes = [_l, _p, _d]
    lib.settling_last.restype = _l
    lib.spectral_input.argtypes = [_p, _l, _l, _p, _p, _l, _p]
    lib.spectral_input.restype = None
    lib.spectral_fraction.argtypes = [_p, _l, _l, _p, _p]
    lib.spectral_fraction.restype = None


@lru_cache(maxsize=1)
def kernel() -> Kernel | None:
    """The compiled kernel (built on first use, cached on disk, its row checked against
    :data:`~delta_cosim.metric_table.METRICS`), or None without a working compiler."""
    from .cache import cache_root
    from .native import load_library

    folder = cache_root() / "metrics"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        lib = load_library(folder, "metric_kernel", SOURCE, FLAGS)
    except OSError:  # a cache that cannot be written: the same as no compiler
        lib = None
    if lib is None:
        return None  # no compiler, or it failed: the NumPy reference runs
    _load(lib)
    return Kernel(lib)


_scratch = threading.local()  # per thread: a Dask worker may run tasks in several threads at once


def _buffer(name: str, size: int) -> tuple[np.ndarray, int]:
    """A float64 work buffer of at least ``size`` values and its address, kept per thread and grown as needed."""
    kept = getattr(_scratch, name, None)
    if kept is None or kept[0].size < size:
        buffer = np.empty(max(size, 1))
        kept = (buffer, buffer.ctypes.data)
        setattr(_scratch, name, kept)
    return kept


def _complex_buffer(size: int) -> np.ndarray:
    """A complex128 work buffer of at least ``size`` values, kept per thread and grown as needed."""
    kept = getattr(_scratch, "spectrum", None)
    if kept is None or kept.size < size:
        kept = np.empty(max(size, 1), dtype=complex)
        _scratch.spectrum = kept
    return kept


def rows(array) -> np.ndarray:
    """``array`` (shape (N, 3)) as the kernel reads it: float64 with contiguous rows, which may lie
    apart (a view of some columns of a wider table, as the plant outputs are); copied only otherwise."""
    array = np.asarray(array)
    if (array.dtype == np.float64 and array.ndim == 2 and array.strides[1] == 8 and array.strides[0] % 8 == 0
            and array.strides[0] >= 8 * array.shape[1]):
        return array
    return np.ascontiguousarray(array, dtype=float)


def row_stride(array: np.ndarray) -> int:
    """Values from one row of :func:`rows`'s array to the next."""
    return array.strides[0] // 8


def address(array: np.ndarray | None) -> int | None:
    """The address of a C-contiguous array's first value (None for None). ``c_char.from_buffer`` is a
    third of the cost of ``array.ctypes.data``, which serves arrays it refuses (read-only, empty)."""
    if array is None:
        return None
    try:
        return ctypes.addressof(ctypes.c_char.from_buffer(array))
    except (TypeError, ValueError):
        return array.ctypes.data


def fast_fft_length(m: int) -> int:
    """The smallest 2^a·3^b·5^c ≥ ``m`` (``scipy.fft.next_fast_len(m, real=True)``): the length a
    window is zero-padded to, where pocketfft's real transform is fast."""
    best = 1 << max(0, (m - 1).bit_length())  # a power of two is always a candidate
    five = 1
    while five < best:
        three = five
        while three < best:
            length = three << max(0, (-(-m // three) - 1).bit_length())  # three·2^a, the first ≥ m
            best = min(best, length)
            three *= 3
        five *= 5
    return best


@lru_cache(maxsize=32)
def _spectrum_plan(m: int, dt: float, cutoff_hz: float) -> tuple[int, int, np.ndarray]:
    """For a window of ``m`` samples ``dt`` s apart: the FFT length (:func:`fast_fft_length`), the
    first bin of ``np.fft.rfftfreq`` above ``cutoff_hz`` (the frequencies increase) and the Hann window."""
    n_fft = fast_fft_length(m)
    high = np.fft.rfftfreq(n_fft, dt) > cutoff_hz
    return n_fft, int(np.argmax(high)) if high.any() else high.size, np.hanning(m)


class Kernel:
    """The loaded library, with the layout of its rows (:data:`~delta_cosim.metric_table.METRICS` columns)."""

    def __init__(self, lib):
        self.lib = lib
        self.size, self.max_windows = int(lib.metric_row_size()), int(lib.metric_max_windows())
        self.finite_signals, self.finite_positions = lib.metric_finite_flags(0), lib.metric_finite_flags(1)
        self.hf = next(start for name, start, _ in slot_layout(lib) if name == "chattering.hf_power_fraction")

    def finite_rows(self, array: np.ndarray, n: int) -> int:
        """How many of the first ``n`` rows of ``array`` (shape (N, 3), as :func:`rows` returns it) are
        finite before the first that is not."""
        return self.lib.finite_rows(n, JOINTS, row_stride(array), address(array))

    def settling_last(self, e: np.ndarray, n: int, band: float) -> int:
        """The last of the first ``n`` samples at which ‖e‖ (rad) is outside ``band``; -1 if none."""
        return self.lib.settling_last(n, address(e), band)

    def window_rows(self, t: np.ndarray, e: np.ndarray, tau: np.ndarray, S: np.ndarray | None,
                    positions: tuple[np.ndarray, np.ndarray] | None, n: int, ranges: list[tuple[int, int]],
                    cutoff_hz: float, require_finite: bool = False) -> tuple[np.ndarray, list[bool], bool]:
        """The metric columns of a flat row (:data:`~delta_cosim.metric_table.METRICS`) for each sample range.

        Parameters
        ----------
        t : ndarray, shape (N,)
            Sample times, s, uniformly spaced.
        e, tau : ndarray, shape (N, 3), C-contiguous float64
            Joint error (rad) and torque (N·m); their first ``n`` rows are measured.
        S : ndarray, shape (N, 3), or None
            Sliding surface, C-contiguous float64; None for a law without one.
        positions : (p, p_d) or None
            Measured and desired platform positions (m, {B}), as :func:`rows` returns them, at least
            ``n`` rows.
        ranges : list of (i0, i1)
            Inclusive sample ranges, 0 ≤ i0 < i1 < n.
        cutoff_hz : float
            Cutoff of the spectral fraction, Hz.
        require_finite : bool
            Stop before the spectra when a value read is not finite (the caller measures again).

        Returns
        -------
        rows : ndarray, shape (len(ranges), columns)
            NaN where a metric is not measured (no positions, no surface, no spectrum).
        spectral : list of bool
            Whether each range's spectral fraction is measurable (see
            :func:`~delta_cosim.metrics.spectral_fraction_above`).
        finite : bool
            Whether every value of the first ``n`` rows of e, τ and p_d − p (when given) is finite,
            checked on the way.
        """
        count, width = len(ranges), self.size + JOINTS  # each row, then the window's mean torque per joint
        out = np.empty((count, width))
        spans = np.asarray(ranges, dtype=_C_LONG).reshape(-1)
        p, p_d = positions if positions is not None else (None, None)
        strides = (row_stride(p), row_stride(p_d)) if positions is not None else (0, 0)
        tau_at, out_at, spans_at = address(tau), address(out), address(spans)
        _, scratch = _buffer("windows", 3 * JOINTS * n)
        for w in range(0, count, self.max_windows):  # the kernel takes a bounded number of windows per call
            part = min(self.max_windows, count - w)
            found = self.lib.metric_windows(n, address(t), address(e), address(p), strides[0], address(p_d),
                                            strides[1], tau_at, address(S), part, spans_at + 2 * w * spans.itemsize,
                                            scratch, out_at + 8 * w * width, out_at + 8 * (w * width + self.size),
                                            width)
        wanted = self.finite_signals | (self.finite_positions if positions is not None else 0)
        finite = found & wanted == wanted
        if require_finite and not finite:
            return out[:, :self.size], [False] * count, False  # the caller measures a finite part instead
        spectral = [self._spectral(t, tau_at, i0, i1, out_at + 8 * w * width, out_at + 8 * (w * width + self.size),
                                   cutoff_hz) for w, (i0, i1) in enumerate(ranges)]
        return out[:, :self.size], spectral, finite

    def _spectral(self, t, tau_at: int, i0: int, i1: int, row_at: int, mean_at: int, cutoff_hz: float) -> bool:
        """The spectral fraction of samples i0..i1 into the ``hf_power_fraction`` columns of the row at
        ``row_at``, as :func:`~delta_cosim.metrics.spectral_fraction_above` computes it; False when not
        measurable. ``mean_at``: the window's mean torque per joint."""
        m = i1 - i0 + 1
        if m < 4:
            return False
        dt = float(t[i1] - t[i0]) / (m - 1)  # the grid is uniform
        if 0.5 / dt <= cutoff_hz:
            return False
        n_fft, first_high, window = _spectrum_plan(m, dt, cutoff_hz)
        buffer, padded_at = _buffer("fft", JOINTS * n_fft)
        self.lib.spectral_input(tau_at, i0, m, mean_at, address(window), n_fft, padded_at)
        bins = n_fft // 2 + 1
        spectrum = _complex_buffer(JOINTS * bins)[:JOINTS * bins].reshape(JOINTS, bins)
        # as rfft(x, n=n_fft) transforms x once it has padded it with zeros; into a kept buffer (a new
        # 240 kB array is fresh pages, faulted in at every call)
        np.fft.rfft(buffer[:JOINTS * n_fft].reshape(JOINTS, n_fft), axis=1, out=spectrum)
        self.lib.spectral_fraction(address(spectrum), bins, first_high, _buffer("power", JOINTS * bins)[1],
                                   row_at + 8 * self.hf)
        return True
