"""The metrics of a record's windows in C (``metric_kernel.c``), bit-identical to the NumPy reference.

:func:`delta_cosim.metrics.compute_metrics` reduces a record's signals with some seventy NumPy calls
per window; each is fast, but their overhead and temporaries cost a sweep task about as much as a
quarter of its stepping. ``metric_kernel.c`` computes every sum, extreme and count of all windows,
the settling time's last sample and the spectra's inputs in one call, reading the record (cold after
stepping) from memory once, with NumPy's own summation order and elementwise operations (its header
says how), so the numbers are the same to the last bit. The spectral fraction's FFT is
NumPy's (pocketfft, the same transform as scipy.fft's, to the last bit, without scipy.fft's third of
a second of imports in every sweep worker; called as the gufunc ``np.fft.rfft`` ends in,
:func:`rfft_rows`), between that call and one that sums its power. What a
list of windows on a grid needs (the row and range arrays, Hann windows, where the spectra's inputs
and output lie in the kernel's workspace) is made once per thread as a :class:`_Plan`, so a sweep's
records each cost a handful of calls, and work in one region of memory. The
NumPy implementation in :mod:`delta_cosim.metrics` remains the reference, and it runs when no C
compiler is available. The library is built once and cached by the hash of its source, compiler
and flags, like the compiled master loop.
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
    lib.metric_windows.argtypes = [_l, _p, _p, _p, _l, _p, _l, _p, _p, _l, _p, _p, _p, _p, _p, _p, _p, _p, _p, _l, _d, _p]
    lib.metric_segment_size.restype = _l
    lib.metric_windows.restype = ctypes.c_int
    lib.metric_finite_flags.argtypes = [_l]
    lib.metric_finite_flags.restype = _l
    lib.finite_rows.argtypes = [_l, _l, _l, _p]
    lib.finite_rows.restype = _l
    lib.settling_last.argtypes = [_l, _p, _d]
    lib.settling_last.restype = _l
    lib.spectral_fraction.argtypes = [_p, _l, _l, _p]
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


def rfft_rows(n_fft: int):
    """``transform(x, 1.0, out=spectrum)``: ``np.fft.rfft(x, axis=1)`` of a C-contiguous (k, n_fft) float64
    array into ``spectrum`` ((k, n_fft // 2 + 1) complex), bit for bit, as it is NumPy's own code.

    It is the gufunc that ``np.fft.rfft`` ends in, ``rfft_n_even`` or ``rfft_n_odd`` of
    ``numpy.fft._pocketfft_umath`` (NumPy 2.0 to 2.4 at least), called with the same arguments (the
    backward norm's factor 1; the last axis, where the gufunc works by default) without the wrapper's
    dispatch, checks and normalisation, which cost a sweep task several µs per window. Where a NumPy
    lacks those names, ``np.fft.rfft`` itself.
    """
    try:
        from numpy.fft import _pocketfft_umath

        transform = _pocketfft_umath.rfft_n_odd if n_fft % 2 else _pocketfft_umath.rfft_n_even
    except (ImportError, AttributeError):
        return _numpy_rfft
    return transform if isinstance(transform, np.ufunc) else _numpy_rfft


def _numpy_rfft(x: np.ndarray, factor: float, out: np.ndarray) -> None:
    """:func:`rfft_rows`'s transform by the public ``np.fft.rfft`` (``factor``: the backward norm's 1)."""
    np.fft.rfft(x, axis=1, out=out)


@lru_cache(maxsize=32)
def _spectrum_plan(m: int, dt: float, cutoff_hz: float) -> tuple[int, int, np.ndarray]:
    """For a window of ``m`` samples ``dt`` s apart: the FFT length (:func:`fast_fft_length`), the
    first bin of ``np.fft.rfftfreq`` above ``cutoff_hz`` (the frequencies increase) and the Hann window."""
    n_fft = fast_fft_length(m)
    high = np.fft.rfftfreq(n_fft, dt) > cutoff_hz
    return n_fft, int(np.argmax(high)) if high.any() else high.size, np.hanning(m)


#: Plans kept per thread (a sweep's runs share one: the same windows on the same grid).
MAX_PLANS = 8


class _Kept(threading.local):
    """Per thread (a Dask worker may run tasks in several threads at once): the plans made, and the
    kernel's workspace, which they share. It is kept, not made anew per record: a new 240 kB array is
    fresh pages, faulted in at every call."""

    def __init__(self):
        self.plans: dict[tuple, _Plan] = {}
        self.scratch = np.empty(0)


_kept = _Kept()


class _Plan:
    """What measuring the sample ranges ``spans`` of a grid needs, made once: the rows out, the ranges,
    the kernel's segments, and per measurable spectrum its Hann window and its input (3 × the FFT
    length) and output buffers in the thread's workspace, after the kernel's own use of it (the
    kernel forms the inputs once it is done with it), as addresses."""

    def __init__(self, kernel: Kernel, spans: tuple[tuple[int, int], ...], steps: tuple[float, ...],
                 cutoff_hz: float):
        count = len(spans)
        self.count, self.out = count, np.empty((count, kernel.size))
        self.settled = np.zeros(1, dtype=_C_LONG)  # the settling time's last sample outside the band
        # the kernel's segment bounds and findings, and each window's mean torque (for its spectrum)
        self.bounds = np.empty(3 * count, dtype=_C_LONG)
        self.segments, self.means = np.empty(3 * count * kernel.segment_size), np.empty(JOINTS * count)
        self.spans = np.asarray(spans, dtype=_C_LONG).reshape(-1)
        plans = [_spectrum_plan(i1 - i0 + 1, dt, cutoff_hz) if _measurable(i1 - i0 + 1, dt, cutoff_hz) else None
                 for (i0, i1), dt in zip(spans, steps)]
        self.spectral = [plan is not None for plan in plans]
        inputs = sum(JOINTS * plan[0] for plan in plans if plan)
        inputs += inputs % 2  # the output after them, aligned as complex values are
        largest = max((JOINTS * (plan[0] // 2 + 1) for plan in plans if plan), default=0)
        scratch = _workspace(max(9 * max(i1 + 1 for _, i1 in spans), inputs + 2 * largest))
        hann, into, lengths = np.zeros(count, np.uintp), np.zeros(count, np.uintp), np.zeros(count, _C_LONG)
        self.ffts, used = [], 0
        spectrum = scratch[inputs:inputs + 2 * largest].view(complex)  # one rfft's output at a time
        for w, plan in enumerate(plans):
            if plan is not None:
                (n_fft, first_high, window), bins = plan, plan[0] // 2 + 1
                x = scratch[used:used + JOINTS * n_fft].reshape(JOINTS, n_fft)
                used += JOINTS * n_fft
                out = spectrum[:JOINTS * bins].reshape(JOINTS, bins)
                hann[w], into[w], lengths[w] = address(window), address(x), n_fft
                self.ffts.append((x, out, rfft_rows(n_fft), address(out), bins, first_high,
                                  address(self.out) + 8 * (w * kernel.size + kernel.hf)))
        # kept: the kernel reads them by address (a Hann window may leave _spectrum_plan's cache)
        self.hann, self.into, self.lengths, self.windows = hann, into, lengths, [plan[2] for plan in plans if plan]
        self.args = tuple(address(a) for a in (self.spans, hann, into, lengths, scratch, self.bounds, self.segments,
                                               self.means, self.out))
        self.settled_at = address(self.settled)


def _measurable(m: int, dt: float, cutoff_hz: float) -> bool:
    """Whether a window of ``m`` samples ``dt`` s apart has a spectral fraction above ``cutoff_hz``
    (:func:`~delta_cosim.metrics.spectral_fraction_above`: 4 samples or more, the cutoff below Nyquist)."""
    return m >= 4 and 0.5 / dt > cutoff_hz


def _workspace(size: int) -> np.ndarray:
    """The thread's workspace, at least ``size`` values; grown (and the plans, which point into it,
    dropped) when too small, and the plans dropped when enough are kept."""
    kept = _kept
    if size > kept.scratch.size or len(kept.plans) >= MAX_PLANS:
        kept.plans.clear()
        if size > kept.scratch.size:
            kept.scratch = np.empty(size)
    return kept.scratch


class Kernel:
    """The loaded library, with the layout of its rows (:data:`~delta_cosim.metric_table.METRICS` columns)."""

    def __init__(self, lib):
        self.lib = lib
        self.size, self.segment_size = int(lib.metric_row_size()), int(lib.metric_segment_size())
        self.finite_signals, self.finite_positions = lib.metric_finite_flags(0), lib.metric_finite_flags(1)
        self.hf = next(start for name, start, _ in slot_layout(lib) if name == "chattering.hf_power_fraction")

    def finite_rows(self, array: np.ndarray, n: int) -> int:
        """How many of the first ``n`` rows of ``array`` (shape (N, 3), as :func:`rows` returns it) are
        finite before the first that is not."""
        return self.lib.finite_rows(n, JOINTS, row_stride(array), address(array))

    def settling_last(self, e: np.ndarray, n: int, band: float) -> int:
        """The last of the first ``n`` samples at which ‖e‖ (rad) is outside ``band``; -1 if none."""
        return self.lib.settling_last(n, address(e), band)

    def _plan(self, t: np.ndarray, ranges, cutoff_hz: float) -> _Plan:
        """The plan of ``ranges`` on the grid ``t``, made on first use."""
        spans, value = tuple(ranges), t.item  # Python floats: the same differences as NumPy's, cheaper
        steps = tuple([(value(i1) - value(i0)) / (i1 - i0) for i0, i1 in spans])  # the grid is uniform
        key = (spans, steps, cutoff_hz)
        plan = _kept.plans.get(key)
        if plan is None:
            plan = _Plan(self, spans, steps, cutoff_hz)
            _kept.plans[key] = plan
        return plan

    def window_rows(self, t: np.ndarray, e: np.ndarray, tau: np.ndarray, S: np.ndarray | None,
                    positions: tuple[np.ndarray, np.ndarray] | None, n: int, ranges: list[tuple[int, int]],
                    cutoff_hz: float, require_finite: bool = False,
                    band: float | None = None) -> tuple[list[list[float]], list[bool], bool, int | None]:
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
        band : float or None
            The settling band, rad: also find :meth:`settling_last` of e's first ``n`` rows.

        Returns
        -------
        rows : list of lists of float
            Each range's columns; NaN where a metric is not measured (no positions, no surface, no
            spectrum). Empty when ``require_finite`` and a value is not finite.
        spectral : list of bool
            Whether each range's spectral fraction is measurable (see
            :func:`~delta_cosim.metrics.spectral_fraction_above`).
        finite : bool
            Whether every value of the first ``n`` rows of e, τ and p_d − p (when given) is finite.
        settled : int or None
            With ``band``: the last of the first ``n`` samples at which ‖e‖ is outside it, -1 if none.
        """
        plan, lib = self._plan(t, ranges, cutoff_hz), self.lib
        p, p_d = positions if positions is not None else (None, None)
        strides = (row_stride(p), row_stride(p_d)) if positions is not None else (0, 0)
        found = lib.metric_windows(n, address(t), address(e), address(p), strides[0], address(p_d), strides[1],
                                   address(tau), address(S), plan.count, *plan.args, self.size,
                                   0.0 if band is None else band,
                                   None if band is None else plan.settled_at)
        wanted = self.finite_signals | (self.finite_positions if positions is not None else 0)
        finite = found & wanted == wanted
        if require_finite and not finite:
            return [], [False] * plan.count, False, None  # the caller measures a finite part instead
        for x, spectrum, transform, spectrum_at, bins, first_high, fraction_at in plan.ffts:
            transform(x, 1.0, out=spectrum)
            lib.spectral_fraction(spectrum_at, bins, first_high, fraction_at)
        return plan.out.tolist(), list(plan.spectral), finite, None if band is None else int(plan.settled[0])
