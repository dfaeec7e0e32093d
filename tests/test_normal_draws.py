"""The compiled standard normal draws (``normal.c``) are NumPy's ``default_rng(seed).standard_normal``,
bit for bit: its seeding, its PCG64 words, its ziggurat tables read from NumPy, every path of the
ziggurat (the rectangles, the wedges, the tail), the NumPy fallback, and the sensor noise drawn
with them.

The reference is the installed NumPy itself, driven by its own seeds and by a scripted bit
generator that serves chosen words; the tables are also checked against the ziggurat's geometry
(equal-area layers under the normal density), a second description independent of NumPy.
"""
from __future__ import annotations

import ctypes
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from delta_cosim.cosim import normal
from delta_cosim.cosim.normal_tables import (
    LAYERS, MAGNITUDE_BITS, ScriptedBitGenerator, cache_file, check_stream, edge_words, read_tables, word,
)

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="normal.c is built with gcc")

ROOT = Path(__file__).resolve().parents[1]
TOP = (1 << MAGNITUDE_BITS) - 1
#: Seeds besides the sweep's: the smallest, 32/64/128-bit edges and a seed wider than the state.
EDGE_SEEDS = (0, 1, 2**32 - 1, 2**32, 2**63 - 1, 2**64, 2**127 + 12345, 2**128 - 1, 10**45)


@pytest.fixture(scope="module")
def drawer():
    compiled = normal.drawer()
    assert compiled is not None, "normal.c did not build, or its tables were not confirmed by NumPy"
    return compiled


@pytest.fixture(scope="module")
def script(drawer):
    return ScriptedBitGenerator(drawer.lib)


def bits(values) -> np.ndarray:
    return np.asarray(values, dtype=np.float64).view(np.uint64)


def sweep_noise_seeds() -> list[int]:
    """The noise seed of every sample of the Monte Carlo sweep."""
    from delta_cosim.sweep import load_sweep
    from delta_cosim.sweep.samples import expand

    samples = expand(load_sweep(ROOT / "scenarios" / "sweeps" / "monte_carlo_mismatch.yaml"))
    return [s.overrides["sensors.seed"] for s in samples]


def halves(value: int) -> tuple[int, int]:
    return value >> 64, value & (2**64 - 1)


def test_seeding_gives_numpys_pcg64_state(drawer):
    """SeedSequence and PCG64's seeding: the state of default_rng(seed) for seeds of every length
    (one to nine 32-bit words: the pool's four, fewer and more)."""
    rng = np.random.default_rng(11)
    seeds = [*EDGE_SEEDS, *(int(rng.integers(0, 2**62)) >> int(rng.integers(0, 62)) for _ in range(500)),
             *(int.from_bytes(rng.bytes(int(rng.integers(1, 37))), "little") for _ in range(500))]
    for seed in seeds:
        state = np.random.default_rng(seed).bit_generator.state["state"]
        assert drawer.state(seed) == (*halves(state["state"]), *halves(state["inc"])), seed


def test_pcg64_words_are_numpys_random_raw(drawer):
    for seed in EDGE_SEEDS:
        ours = np.empty(5000, dtype=np.uint64)
        drawer.lib.normal_raw(*normal.entropy(seed), ours.size, ours.ctypes.data)
        assert np.array_equal(ours, np.random.default_rng(seed).bit_generator.random_raw(ours.size)), seed


def test_bitgen_struct_reads_numpys_own_bit_generator(drawer):
    # normal.c's bitgen_t calls NumPy's PCG64 through it: its layout is NumPy's.
    ours, twin = np.random.PCG64(99), np.random.PCG64(99)
    words = [drawer.lib.bitgen_next_uint64(ours.ctypes.bit_generator.value) for _ in range(100)]
    assert words == [int(w) for w in twin.random_raw(100)]


def test_draws_equal_numpys_for_every_sweep_seed_and_edge_seeds(drawer):
    """12 million draws (the noise of each of the sweep's 200 samples) and the edge seeds: the same
    bits, the tail and the wedges among them."""
    slow = (ctypes.c_long * 2)()
    total = 0
    for seed in [*sweep_noise_seeds(), *EDGE_SEEDS]:
        ours = np.empty((10_001, 6))
        drawer.fill(seed, ours, slow)
        assert np.array_equal(bits(ours), bits(np.random.default_rng(seed).standard_normal((10_001, 6)))), seed
        total += ours.size
    assert total >= 2_000_000
    # ~1/256 of the words land in layer 0, ~7 % of those beyond its rectangle (the tail); ~1 % of
    # the others in a wedge.
    tail, wedge = slow
    assert 0.5 < tail / (total * 2.6e-4) < 2 and 0.5 < wedge / (total * 0.01) < 2, (tail, wedge)


def test_standard_normal_takes_numpys_seeds_and_shapes(drawer):
    for seed, shape in ((5, (3, 6)), (2**70, (7,)), (123, (0, 6)), (8, (2, 3, 4)), (np.int64(9), (4, 6)),
                        ([1, 2], (5,))):
        assert np.array_equal(bits(normal.standard_normal(seed, shape)),
                              bits(np.random.default_rng(seed).standard_normal(shape)))
    with pytest.raises(ValueError, match="negative"):
        normal.standard_normal(-1, (2,))  # NumPy's own error


def test_every_layer_edge_and_random_words_draw_what_numpy_draws(drawer, script):
    rng = np.random.default_rng(4)
    for words in (edge_words(drawer.tables), rng.integers(0, 2**64, 200_000, dtype=np.uint64)):
        assert check_stream(drawer.lib, script, drawer.tables, words, rng.random(4 * len(words))) is None
    tail_words = [w for w in edge_words(drawer.tables) if w & 0xff == 0 and (w >> 9) >= drawer.tables[0][0]]
    assert tail_words  # the edges include words beyond layer 0's rectangle, drawn from the tail


def test_wedge_test_flips_where_numpy_flips_on_every_layer(drawer, script):
    """Each layer's f decides the wedge test: at the largest magnitude, the uniform where the test
    stops keeping x (found with our f) and the one just below it are decided alike by NumPy."""
    k, w, f = drawer.tables
    for layer in range(1, LAYERS):
        x = TOP * w[layer]
        density = math.exp(-0.5 * x * x)
        low, high = 0.0, 1.0  # our f keeps x at low, not at high
        assert (f[layer - 1] - f[layer]) * high + f[layer] >= density
        for _ in range(64):
            middle = (low + high) / 2
            if (f[layer - 1] - f[layer]) * middle + f[layer] < density:
                low = middle
            else:
                high = middle
        units = [low, high, np.nextafter(high, 2.0), np.nextafter(low, -1.0)]
        problem = check_stream(drawer.lib, script, drawer.tables, [word(layer, TOP)] * 4 + [word(layer, 5)] * 4, units)
        assert problem is None, (layer, problem)


def test_tables_are_the_equal_area_normal_ziggurat(drawer):
    """256 layers of one area v under exp(-x²/2): the base holds the tail beyond R = x[255]; layer i
    spans x[i] = w[i]·2^52 between the densities f[i] = exp(-x[i]²/2) and f[i-1]; k[i]/2^52 =
    x[i-1]/x[i] is the part of its width under the density throughout (none for the top layer,
    R·f(R)/v for the base)."""
    k, w, f = drawer.tables
    x = w * 2.0**52
    r = x[255]
    v = r * math.exp(-0.5 * r * r) + math.sqrt(math.pi / 2) * math.erfc(r / math.sqrt(2))
    assert r == 3.6541528853610088 and 1 / r == 0.27366123732975828  # R and 1/R of the published ziggurat
    assert w[0] * 2.0**52 * f[255] == pytest.approx(v, rel=1e-14)
    assert np.all(np.diff(x[1:]) > 0) and f[0] == 1.0
    assert np.allclose(f[1:], np.exp(-0.5 * x[1:] ** 2), rtol=1e-14, atol=0)
    areas = x[1:] * (f[:-1] - f[1:])
    assert np.allclose(areas, v, rtol=1e-12, atol=0)
    inside = k / 2.0**52
    assert k[1] == 0 and inside[0] == pytest.approx(r * f[255] / v, rel=1e-14)
    assert np.allclose(inside[2:], x[1:-1] / x[2:], rtol=1e-14, atol=0)


def same_tables(a, b) -> bool:
    return all(np.array_equal(x.view(np.uint64), y.view(np.uint64)) for x, y in zip(a, b))


def test_tables_are_cached_and_read_back_the_same(drawer, tmp_path, monkeypatch):
    import delta_cosim.cosim.normal_tables as tables_module

    cache_file(tmp_path).write_text("not a table\n")  # a damaged cache is read from NumPy again
    assert same_tables(read_tables(drawer.lib, tmp_path), drawer.tables)
    monkeypatch.setattr(tables_module, "probe_tables", lambda script: pytest.fail("probed despite the cache"))
    assert same_tables(read_tables(drawer.lib, tmp_path), drawer.tables)


def test_without_a_compiler_numpy_draws_the_same_numbers(tmp_path, monkeypatch):
    monkeypatch.setenv("CC", str(tmp_path / "no-such-compiler"))
    monkeypatch.setenv("DELTA_COSIM_CACHE", str(tmp_path))
    normal.library.cache_clear()
    normal.drawer.cache_clear()
    try:
        assert normal.drawer() is None
        for seed in (0, 31, 2**90):
            assert np.array_equal(bits(normal.standard_normal(seed, (1000, 6))),
                                  bits(np.random.default_rng(seed).standard_normal((1000, 6))))
    finally:
        normal.library.cache_clear()
        normal.drawer.cache_clear()


def test_sensor_noise_is_numpys_standard_normal(drawer):
    from delta_cosim.cosim.manipulators import SensorModel
    from delta_cosim.scenario import Sensors

    for seed in (0, 7, 904182):
        model = SensorModel(Sensors(noise_std=1e-3, velocity_noise_std=2e-2, seed=seed), 10_001)
        assert np.array_equal(bits(model.draws), bits(np.random.default_rng(seed).standard_normal((10_001, 6))))
        assert np.array_equal(bits(model.theta_noise), bits(model.draws[:, :3] * 1e-3))
