"""NumPy's ziggurat tables for standard normal draws, read from the installed NumPy by its behaviour.

NumPy's ``random_standard_normal`` (Marsaglia & Tsang's ziggurat, 256 layers) uses three tables:
``k[i]`` (the largest 52-bit magnitude inside layer i's rectangle, plus one), ``w[i]`` (layer i's
width per unit of magnitude) and ``f[i]`` (the density at the layer's outer edge). They are fixed by
NumPy's stream-compatibility policy, but their last bits come from however NumPy once computed them
(Marsaglia & Tsang's recurrence, in double precision or exactly, misses a few hundred of the 768 by
an ulp or so), so to be NumPy's to the bit they are read from NumPy itself: :class:`ScriptedBitGenerator` hands NumPy's ``Generator``
chosen 64-bit words and uniforms, and what a draw returns and consumes gives away each entry.

- ``w[i]``: a word of layer i with magnitude 1 draws ``1 * w[i]``, exactly.
- ``k[i]``: a draw asks for a uniform only outside the rectangle, so a binary search over the
  magnitude finds the first one that does.
- ``f[i]``: the wedge keeps x when ``(f[i-1] - f[i]) * u + f[i] < exp(-x²/2)`` for the uniform u
  (a point between the layer's bottom, the density f[i] at its outer edge, and its top f[i-1]);
  a binary search over u (any double, which the script serves) finds where that flips for a known
  x, and of the doubles near the value this implies, exactly one flips there (checked, not assumed;
  more x are tried until one remains). ``f[0] = 1``: the density's peak at x = 0.

The tables are then checked by drawing a scripted stream (random words, and words on every layer's
edges) through NumPy and through ``normal.c``: every value and every word consumed must agree, or
:func:`read_tables` raises. The result is cached as text beside the compiled library, keyed by the
NumPy version and this module's source, so a sweep's workers read it (in about a millisecond)
instead of reading NumPy (a quarter of a second).
"""
from __future__ import annotations

import ctypes
import hashlib
import math
import struct
import threading
from pathlib import Path

import numpy as np

LAYERS = 256
MAGNITUDE_BITS = 52
#: Uniform served when a draw asks for more than the script holds: 0.5 ends the tail's loop at once
#: (0 would never end it: log1p(-0) = 0 fails ``yy + yy > xx * xx``).
UNIT_DEFAULT = 0.5

_p, _l = ctypes.c_void_p, ctypes.c_long


def word(layer: int, magnitude: int, negative: bool = False) -> int:
    """The 64-bit word that NumPy's ziggurat reads as ``layer``, sign and 52-bit ``magnitude``."""
    return layer | (int(negative) << 8) | (magnitude << 9)


class ScriptedBitGenerator:
    """A NumPy bit generator (``normal.c``'s script) serving chosen words and uniforms.

    NumPy's ``Generator`` takes any object with a ``capsule`` (a PyCapsule named "BitGenerator"
    holding a ``bitgen_t``) and a ``lock``; it copies the ``bitgen_t`` once, so one generator serves
    every :meth:`play`.

    Parameters
    ----------
    lib : ctypes.CDLL
        ``normal.c`` compiled, its prototypes declared (:func:`delta_cosim.cosim.normal.library`).
    """

    def __init__(self, lib):
        self._lib = lib
        self._buffer = ctypes.create_string_buffer(lib.script_size())
        self._held = ()
        self.lock = threading.Lock()
        # A prototype of our own: setting argtypes on ctypes.pythonapi's would change it for everyone.
        new_capsule = ctypes.PYFUNCTYPE(ctypes.py_object, _p, ctypes.c_char_p, _p)(("PyCapsule_New", ctypes.pythonapi))
        self.capsule = new_capsule(self.play([]), b"BitGenerator", None)
        try:
            self.generator = np.random.Generator(self)
        except (TypeError, ValueError) as error:
            raise RuntimeError(f"NumPy {np.__version__}'s Generator takes no bit generator of ours: {error}") from error

    def play(self, words, units=()) -> int:
        """Restart the script on ``words`` (then 0s) and ``units`` (then :data:`UNIT_DEFAULT`);
        returns the address of its ``bitgen_t`` (for ``normal.c``'s own draws from it)."""
        words, units = np.ascontiguousarray(words, dtype=np.uint64), np.ascontiguousarray(units, dtype=float)
        self._held = (words, units)  # the script reads them until the next play
        return self._lib.script_start(self._buffer, words.ctypes.data, len(words), units.ctypes.data, len(units),
                                      UNIT_DEFAULT)

    def used(self) -> tuple[int, int]:
        """Words and uniforms served since the last :meth:`play`."""
        counts = (_l * 2)()
        self._lib.script_used(self._buffer, counts)
        return counts[0], counts[1]

    def draw(self, words, units=()) -> tuple[float, int, int]:
        """NumPy's standard normal draw from ``words`` and ``units``: (value, words used, uniforms used)."""
        self.play(words, units)
        value = self.generator.standard_normal()
        return (value, *self.used())


def _first_slow(script: ScriptedBitGenerator, layer: int) -> int:
    """k[layer]: the smallest magnitude whose draw asks for a uniform (2^52 if none does)."""
    low, high = 0, 1 << MAGNITUDE_BITS  # draws below low stay in the rectangle; high leaves it
    if script.draw([word(layer, 0)])[2]:
        return 0
    while high - low > 1:
        middle = (low + high) // 2
        if script.draw([word(layer, middle)])[2]:
            high = middle
        else:
            low = middle
    return high


def _ordered(x: float) -> int:
    """A double as an integer in the doubles' order (adjacent doubles differ by 1)."""
    bits = struct.unpack("<q", struct.pack("<d", x))[0]
    return bits if bits >= 0 else -(bits & 0x7FFFFFFFFFFFFFFF)


def _double(n: int) -> float:
    """The inverse of :func:`_ordered`."""
    bits = n if n >= 0 else (-n) | (1 << 63)
    return struct.unpack("<d", struct.pack("<Q", bits))[0]


def _wedge_keeps(f_top: float, f_bottom: float, u: float, density: float) -> bool:
    """NumPy's wedge test, in its order of operations (Python floats round as C doubles do)."""
    return (f_top - f_bottom) * u + f_bottom < density


def _edge_density(script, layer: int, f_top: float, w: float, magnitude: int) -> float | None:
    """f[layer], the one double consistent with where NumPy's wedge test flips at ``magnitude``
    and at the magnitudes below it (see the module docstring); None if none or several are."""

    def keeps(m: int, u: float) -> bool:
        return script.draw([word(layer, m)], [u])[1] == 1  # a dropped x draws a second word

    candidates = None
    for m in range(magnitude, magnitude - 16, -1):
        x = m * w
        density = math.exp(-0.5 * x * x)
        low, high = _ordered(-1.0), _ordered(1.0)
        if not keeps(m, _double(low)) or keeps(m, _double(high)):
            return None
        while high - low > 1:  # keeps at low, not at high
            middle = (low + high) // 2
            low, high = (middle, high) if keeps(m, _double(middle)) else (low, middle)
        kept, dropped = _double(low), _double(high)
        if candidates is None:
            guess = _ordered((density - f_top * dropped) / (1.0 - dropped))
            candidates = [_double(n) for n in range(guess - 64, guess + 65)]
        candidates = [c for c in candidates if _wedge_keeps(f_top, c, kept, density)
                      and not _wedge_keeps(f_top, c, dropped, density)]
        if len(candidates) <= 1:
            return candidates[0] if candidates else None
    return None


def probe_tables(script: ScriptedBitGenerator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """k (uint64), w and f (float64), 256 each, read from NumPy through ``script``.

    Raises
    ------
    RuntimeError
        An entry that NumPy's behaviour does not pin down (an unknown change in NumPy's ziggurat).
    """
    k = np.array([_first_slow(script, layer) for layer in range(LAYERS)], dtype=np.uint64)
    w = np.empty(LAYERS)
    for layer in range(LAYERS):
        value, words, _ = script.draw([word(layer, 1)])
        if words != 1:
            raise RuntimeError(f"NumPy's ziggurat drew again for magnitude 1 of layer {layer}; its tables cannot be read")
        w[layer] = value
    f = np.empty(LAYERS)
    f[0] = 1.0
    top = (1 << MAGNITUDE_BITS) - 1
    for layer in range(1, LAYERS):
        found = _edge_density(script, layer, f[layer - 1], w[layer], top)
        if found is None:
            raise RuntimeError(f"NumPy's wedge test for layer {layer} fits no single density; its tables cannot be read")
        f[layer] = found
    return k, w, f


def check_stream(lib, script: ScriptedBitGenerator, tables, words, units) -> str | None:
    """Draw ``len(words)`` values from the scripted ``words`` and ``units`` through NumPy and
    through ``normal.c`` with ``tables``; None if both agree on every bit and on what they consumed,
    else what differs."""
    n = len(words)
    script.play(words, units)
    expected = script.generator.standard_normal(n)
    expected_used = script.used()
    got, slow = np.empty(n), (_l * 2)()
    address = script.play(words, units)
    lib.normal_fill_bitgen(address, n, got.ctypes.data, *(t.ctypes.data for t in tables), slow)
    if expected_used != script.used():
        return f"words and uniforms consumed: NumPy {expected_used}, normal.c {script.used()}"
    differ = np.flatnonzero(expected.view(np.uint64) != got.view(np.uint64))
    if differ.size:
        i = differ[0]
        return f"draw {i} of {n}: NumPy {expected[i]!r}, normal.c {got[i]!r}"
    return None


def edge_words(tables) -> list[int]:
    """Words on every layer's edges: each side of k, the largest magnitudes, both signs."""
    k = tables[0]
    top = (1 << MAGNITUDE_BITS) - 1
    out = []
    for layer in range(LAYERS):
        edge = int(k[layer])
        for magnitude in sorted({max(edge - 1, 0), min(edge, top), min(edge + 1, top), top, top - 1, 1, 0}):
            out += [word(layer, magnitude), word(layer, magnitude, negative=True)]
    return out


def verify(lib, script: ScriptedBitGenerator, tables, seed: int = 0, n: int = 20_000) -> None:
    """Check ``tables`` in ``normal.c`` against NumPy on the edge words and ``n`` random ones.

    Raises
    ------
    RuntimeError
        Naming the first draw that differs.
    """
    rng = np.random.default_rng(seed)
    for words in (edge_words(tables), rng.integers(0, 2**64, n, dtype=np.uint64, endpoint=False)):
        units = rng.random(4 * len(words))
        problem = check_stream(lib, script, tables, words, units)
        if problem:
            raise RuntimeError(f"normal.c with the tables read from NumPy {np.__version__} differs from NumPy: {problem}")


def cache_file(folder: Path) -> Path:
    """Where the tables of this NumPy, read by this module's code, are cached."""
    key = hashlib.sha256(Path(__file__).read_bytes() + np.__version__.encode()).hexdigest()[:16]
    return Path(folder) / f"ziggurat-numpy-{np.__version__}-{key}.txt"


def _cached(path: Path):
    """The tables in the cache file ``path``, or None when it is missing or not 768 hexadecimal words."""
    try:
        bits = np.array([int(line, 16) for line in path.read_text(encoding="ascii").split()], dtype=np.uint64)
    except (OSError, ValueError):
        return None
    if bits.size != 3 * LAYERS:
        return None
    return bits[:LAYERS].copy(), bits[LAYERS:2 * LAYERS].view(float), bits[2 * LAYERS:].view(float)


def read_tables(lib, folder: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """NumPy's tables (k, w, f): from the cache in ``folder``, else read from NumPy, verified
    (:func:`verify`) and cached (written atomically, as text: 768 words in hexadecimal).

    Raises
    ------
    RuntimeError
        When they cannot be read from NumPy, or disagree with it.
    """
    from ..native import atomic_write

    path = cache_file(folder)
    cached = _cached(path)
    if cached is not None:
        return cached
    script = ScriptedBitGenerator(lib)
    tables = probe_tables(script)
    verify(lib, script, tables)
    bits = np.concatenate([tables[0], tables[1].view(np.uint64), tables[2].view(np.uint64)])
    atomic_write(path, "\n".join(f"{int(b):016x}" for b in bits) + "\n")
    return tables
