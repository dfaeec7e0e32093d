"""Standard normal draws, the same to the bit as ``numpy.random.default_rng(seed).standard_normal``.

The sensor noise of a run is 6 draws per controller update, 60,006 for a 10 s sweep task, and NumPy
spends about 10 ns on each (every 64-bit word comes through a function pointer). ``normal.c``
inlines the same PCG64 generator beside the same ziggurat, with NumPy's own tables
(:mod:`.normal_tables`), at a third of that. It also seeds as ``default_rng(seed)`` does (NumPy's
SeedSequence, then PCG64's seeding), which NumPy does in many small steps through Python objects
and arrays: ~8 µs warm, but ~0.1 ms in a sweep task, where stepping has left the caches cold. Without a C compiler, or if the tables cannot be read from NumPy,
NumPy draws (the same numbers).
"""
from __future__ import annotations

import ctypes
from functools import lru_cache
from pathlib import Path

import numpy as np

SOURCE = Path(__file__).with_name("normal.c")
#: No fused multiply-add: the wedge test rounds its product before the sum, as NumPy does.
FLAGS = ("-O2", "-ffp-contract=off")

_p, _l, _d, _u64 = ctypes.c_void_p, ctypes.c_long, ctypes.c_double, ctypes.c_uint64


def _declare(lib) -> None:
    """The C functions' prototypes."""
    lib.normal_fill.argtypes = [ctypes.c_char_p, _l, _l, _p, _p, _p, _p, _p]
    lib.normal_fill.restype = None
    lib.normal_raw.argtypes = [ctypes.c_char_p, _l, _l, _p]
    lib.normal_raw.restype = None
    lib.normal_fill_bitgen.argtypes = [_p, _l, _p, _p, _p, _p, _p]
    lib.normal_fill_bitgen.restype = None
    lib.pcg64_seed.argtypes = [ctypes.c_char_p, _l, _p]
    lib.pcg64_seed.restype = None
    lib.bitgen_next_uint64.argtypes = [_p]
    lib.bitgen_next_uint64.restype = _u64
    lib.script_size.restype = _l
    lib.script_start.argtypes = [_p, _p, _l, _p, _l, _d]
    lib.script_start.restype = _p
    lib.script_used.argtypes = [_p, _p]
    lib.script_used.restype = None


def cache_folder() -> Path:
    """Where ``normal.c``'s library and NumPy's tables are cached (created)."""
    from ..cache import cache_root

    folder = cache_root() / "normal"
    folder.mkdir(parents=True, exist_ok=True)
    return folder


@lru_cache(maxsize=1)
def library() -> ctypes.CDLL | None:
    """``normal.c`` compiled (on first use, cached on disk), or None without a working compiler."""
    from ..native import load_library

    try:
        lib = load_library(cache_folder(), "normal", SOURCE, FLAGS)
    except OSError:  # a cache that cannot be written: the same as no compiler
        return None
    if lib is not None:
        _declare(lib)
    return lib


class Drawer:
    """``normal.c`` with NumPy's ziggurat tables: :meth:`fill` draws the numbers of ``default_rng(seed)``.

    Parameters
    ----------
    lib : ctypes.CDLL
        :func:`library`.
    tables : tuple of ndarray
        k (uint64), w and f (float64), 256 each (:func:`.normal_tables.read_tables`).
    """

    def __init__(self, lib, tables):
        self.lib, self.tables = lib, tuple(np.ascontiguousarray(t) for t in tables)
        self._addresses = [t.ctypes.data for t in self.tables]

    def state(self, seed: int) -> tuple[int, int, int, int]:
        """The PCG64 state and increment of ``numpy.random.default_rng(seed)`` as 64-bit halves
        (state high, low, increment high, low); ``seed`` a non-negative int."""
        out = (_u64 * 4)()
        self.lib.pcg64_seed(*entropy(seed), out)
        return tuple(out)

    def fill(self, seed: int, out: np.ndarray, slow=None) -> None:
        """Fill the C-contiguous float64 ``out`` with the draws of ``default_rng(seed)``; ``slow``
        (2 C longs, optional) counts the words that reached the tail and a wedge."""
        self.lib.normal_fill(*entropy(seed), out.size, out.ctypes.data, *self._addresses,
                             slow if slow is not None else (_l * 2)())


def entropy(seed: int) -> tuple[bytes, int]:
    """A non-negative int seed as ``normal.c`` reads it: its 32-bit words' little-endian bytes
    (one word for 0, as NumPy's SeedSequence takes it), and their number."""
    data = seed.to_bytes(4 * max(1, -(-seed.bit_length() // 32)), "little")
    return data, len(data)


@lru_cache(maxsize=1)
def drawer() -> Drawer | None:
    """The compiled draws with NumPy's tables, or None (no compiler, or tables NumPy does not confirm)."""
    from .normal_tables import read_tables

    lib = library()
    if lib is None:
        return None
    try:
        return Drawer(lib, read_tables(lib, cache_folder()))
    except (RuntimeError, OSError):  # an unreadable NumPy or cache: NumPy draws, the same numbers
        return None


def standard_normal(seed: int, shape) -> np.ndarray:
    """``numpy.random.default_rng(seed).standard_normal(shape)``, bit for bit.

    Parameters
    ----------
    seed : int
        NumPy's seed (any non-negative int).
    shape : tuple of int
        The array's shape; the draws fill it in C order.

    Returns
    -------
    ndarray of float64
    """
    compiled = drawer()
    if compiled is None or type(seed) is not int or seed < 0:  # NumPy's own, and its errors
        return np.random.default_rng(seed).standard_normal(shape)
    out = np.empty(shape)
    compiled.fill(seed, out)
    return out
