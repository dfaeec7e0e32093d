"""The compiled metrics kernel (``metric_kernel.c``) against the NumPy reference (``metrics._Columns``):
the same numbers to the last bit (sign of zero included) on real records of the shipped laws and on
edge cases, its row checked against the metric table, and the reference when there is no compiler.

The reference is the second method: NumPy computes every metric its own way (temporaries, reductions,
boolean masks) and the kernel has to reproduce each rounding. The synthetic signals mix magnitudes
over ten decades, so that any other summation order changes the last bits (checked below).
"""
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from delta_cosim import metric_kernel
from delta_cosim.cosim import simulate
from delta_cosim.metric_windows import flatten_measured, measure, measured_row
from delta_cosim.metrics import compute_metrics
from delta_cosim.records import REQUIRED_SIGNALS, RunRecord
from delta_cosim.scenario import load_scenario, with_overrides

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")

PAPER = Path(__file__).resolve().parents[1] / "scenarios" / "paper_comparison.yaml"


def same(a, b, where="") -> None:
    """``a`` and ``b`` equal in structure, types and every bit of every float."""
    assert type(a) is type(b), (where, a, b)
    if isinstance(a, dict):
        assert list(a) == list(b), where
        for key in a:
            same(a[key], b[key], f"{where}.{key}")
    elif isinstance(a, list):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            same(x, y, f"{where}[{i}]")
    elif isinstance(a, float):
        assert (math.isnan(a) and math.isnan(b)) or (a == b and math.copysign(1, a) == math.copysign(1, b)), \
            (where, a, b)
    else:
        assert a == b, (where, a, b)


def both_ways(record, **kwargs):
    """:func:`measure` by the kernel and by the reference, which must agree bit for bit, and the flat row
    of the reference's, which :func:`measured_row` must give key for key and bit for bit."""
    assert metric_kernel.kernel() is not None
    compiled, reference = measure(record, **kwargs), measure(record, reference=True, **kwargs)
    same(compiled, reference)
    same(measured_row(record, **kwargs), flatten_measured(reference))
    return compiled


@pytest.fixture(scope="module")
def paper_records():
    """Short runs of the paper comparison (all three shipped laws), with windows of odd lengths."""
    scenario = with_overrides(load_scenario(PAPER), {
        "simulation.duration": 0.4, "output.figures": False,
        "metrics.windows": {"early": [0.0, 0.137], "mid": [0.1, 0.229], "two": [0.3, 0.301], "late": [0.25, None]}})
    return [simulate(scenario, c.name) for c in scenario.controllers]


def test_real_records_of_the_shipped_laws_measure_bit_identically(paper_records):
    for record in paper_records:
        measured = both_ways(record)
        assert list(measured["windows"]) == ["whole", "early", "mid", "two", "late"]
        assert measured["windows"]["two"]["n_samples"] == 2
        assert (measured["chattering"]["surface_sign_change_rate"] is None) == (not record.has_surface)
        row = flatten_measured(measured)
        same(row, flatten_measured(measure(record, reference=True)))


def record_of(t, e, tau, S=None, p=None, p_d=None, **extra) -> RunRecord:
    """A record of the given signals (the others zero)."""
    n = len(t)
    signals = dict.fromkeys(REQUIRED_SIGNALS)
    signals.update({k: np.zeros((n, 3)) for k in signals})
    signals.update(e=e, tau=tau)
    if S is not None:
        signals["S"] = S
    if p is not None:
        signals.update(p=p, p_d=p_d)
    return RunRecord("X", "pd-smc", t, signals, has_surface=S is not None, extra=dict(extra))


def wild(rng, n: int) -> np.ndarray:
    """(n, 3) values of both signs whose magnitudes span ten decades: every rounding shows."""
    return rng.standard_normal((n, 3)) * 10.0 ** rng.uniform(-6, 4, (n, 3))


@pytest.mark.parametrize("n", [2, 3, 4, 5, 7, 8, 9, 15, 16, 17, 24, 127, 128, 129, 130, 136, 255, 256, 257, 1001])
def test_every_length_around_numpys_summation_blocks_is_bit_identical(n):
    rng = np.random.default_rng(n)
    t = np.arange(n) * 1e-3
    p_d = wild(rng, n)
    table = np.zeros((n, 9))  # the plant's p is a view of some columns of the recorder's table
    table[:, 3:6] = p_d - 1e-3 * wild(rng, n)
    tau = np.asfortranarray(wild(rng, n))  # not C-contiguous: read from a copy
    record = record_of(t, wild(rng, n), tau, S=wild(rng, n), p=table[:, 3:6], p_d=p_d,
                       windows=[["whole", 0.0, t[-1], 0, n - 1], ["head", 0.0, t[n // 2], 0, n // 2],
                                ["tail", t[n // 3], t[-1], n // 3, n - 1], ["pair", t[n - 2], t[-1], n - 2, n - 1]])
    both_ways(record)


def test_short_windows_and_missing_surface_or_positions_are_bit_identical():
    """Windows of 2 to 9 samples (one block of NumPy's sums or less, the spectrum measured from 4 on)
    among long ones, on records with and without a surface and positions."""
    n = 301
    rng = np.random.default_rng(23)
    t = np.arange(n) * 1e-3
    windows = [["whole", 0.0, t[-1], 0, n - 1], *([f"w{m}", t[17], t[16 + m], 17, 16 + m] for m in range(2, 10)),
               ["odd", t[3], t[-1], 3, n - 1]]
    for surface in (True, False):
        for positions in (True, False):
            p_d = wild(rng, n)
            record = record_of(t, wild(rng, n), wild(rng, n), S=wild(rng, n) if surface else None,
                               p=p_d - 1e-3 * wild(rng, n) if positions else None, p_d=p_d if positions else None,
                               windows=windows)
            if not positions:
                del record.signals["p"], record.signals["p_d"]
            measured = both_ways(record)
            assert [measured["windows"][f"w{m}"]["n_samples"] for m in range(2, 10)] == list(range(2, 10))
            assert (measured["cartesian"] is None) == (not positions)


def test_the_flat_row_of_a_finite_record_comes_straight_from_the_kernel(monkeypatch):
    """measured_row builds a finite record's row without measure's nested dicts (the same row, as
    both_ways checks), and does not mix up records of other windows and grids measured in turn on
    one thread (more of them than the kernel keeps plans for)."""
    from delta_cosim import metric_windows

    rng = np.random.default_rng(29)
    records = []
    for k in range(metric_kernel.MAX_PLANS + 3):
        n = 200 + 37 * k
        t = np.arange(n) * (1e-3 if k % 2 else 2e-3)
        records.append(record_of(t, wild(rng, n), wild(rng, n), S=wild(rng, n),
                                 windows=[["whole", 0.0, t[-1], 0, n - 1], ["tail", t[k + 5], t[-1], k + 5, n - 1]]))
    expected = [flatten_measured(measure(record, reference=True)) for record in records]
    monkeypatch.setattr(metric_windows, "measure", None)  # the straight way never calls it
    for _ in range(2):
        for record, row in zip(records, expected):
            same(metric_windows.measured_row(record), row)


def test_the_synthetic_data_tell_summation_orders_apart():
    x = wild(np.random.default_rng(3), 1001)[:, 0] ** 2
    sequential = 0.0
    for v in x:
        sequential += v
    assert np.sum(x) != sequential  # so the bit-identity above does test NumPy's order


def test_surface_zeros_nans_and_constant_signals_are_bit_identical():
    n = 300
    t = np.arange(n) * 1e-3
    rng = np.random.default_rng(7)
    S = np.sign(rng.standard_normal((n, 3))) * rng.uniform(0.1, 1.0, (n, 3))
    S[[0, 5, 6, 7, 100, 101], 0] = 0.0        # zeros, some consecutive, one at the start
    S[50:60, 1] = 0.0
    S[[10, 11, 200], 2] = np.nan              # NaN is nonzero and differs from every sign
    S[150, 2] = -0.0
    tau = np.full((n, 3), 2.5)                # constant: no variation, no spectral power
    tau[:, 2] = -0.0
    e = np.zeros((n, 3))
    measured = both_ways(record_of(t, e, tau, S=S))
    assert measured["chattering"]["total_variation"] == [0.0, 0.0, 0.0]
    assert measured["chattering"]["hf_power_fraction"] == [0.0, 0.0, 0.0]
    assert measured["settling"]["time_s"] == 0.0


def test_incomplete_records_and_missing_positions_are_bit_identical():
    n = 500
    t = np.arange(n) * 1e-3
    rng = np.random.default_rng(11)
    tau = wild(rng, n)
    tau[321, 1] = np.inf                      # the run diverged: measured up to sample 320
    p = wild(rng, n)
    p[0, 0] = np.nan                          # no position output: no Cartesian metrics
    record = record_of(t, wild(rng, n), tau, S=wild(rng, n), p=p, p_d=wild(rng, n),
                       windows=[["whole", 0.0, t[-1], 0, n - 1], ["late", 0.3, t[-1], 300, n - 1],
                                ["after", 0.4, t[-1], 400, n - 1]])
    record.signals["e"].setflags(write=False)  # read-only arrays (a saved run read back) are read as well
    measured = both_ways(record)
    assert measured["n_samples"] == 321 and measured["cartesian"] is None
    assert measured["windows"]["after"]["joint"] is None
    for cut in (0, 1):  # nothing or a single sample left to measure
        tau[cut, 0] = np.nan
        both_ways(record_of(t, wild(rng, n), tau))


def test_positions_from_forward_kinematics_and_disturbances_are_bit_identical():
    from delta_cosim import DeltaGeometry, inverse_kinematics

    geometry, n = DeltaGeometry.paper(), 400
    t = np.arange(n) * 1e-3
    p_d = np.column_stack([0.05 * np.cos(7 * t), 0.05 * np.sin(5 * t), np.full(n, -0.25)])
    rng = np.random.default_rng(2)
    record = record_of(t, wild(rng, n), wild(rng, n), S=wild(rng, n), p=np.full((n, 3), np.nan), p_d=p_d)
    record.signals["theta"] = inverse_kinematics(geometry, p_d + 1e-4 * rng.standard_normal((n, 3)))
    record.signals["tau_dist"], record.signals["force"] = wild(rng, n), wild(rng, n)
    measured = both_ways(record, geometry=geometry)
    assert measured["cartesian"] is not None and "disturbance" in measured


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")  # the reference's p_d - p of ±1e308
def test_each_non_finite_or_missing_signal_takes_the_careful_way_bit_identically():
    n = 300
    t = np.arange(n) * 1e-3
    rng = np.random.default_rng(17)

    def record(*changes):
        p_d = wild(rng, n)
        made = record_of(t, wild(rng, n), wild(rng, n), S=wild(rng, n), p=p_d + 1e-3 * wild(rng, n), p_d=p_d)
        for name, row, value in changes:
            made.signals[name][row] = value
        return made

    cases = [record(("e", 150, np.nan)), record(("tau", 299, -np.inf)), record(("p_d", 10, np.nan)),
             record(("p", 200, np.inf)), record(("p", 5, 1e308), ("p_d", 5, -1e308))]  # the last: p_d - p overflows
    without_p = record()
    del without_p.signals["p"]
    for made in [*cases, without_p]:
        both_ways(made)
    assert math.isinf(measure(cases[-1])["cartesian"]["rmse_total"])


def test_settling_at_the_edge_of_the_band_is_bit_identical():
    band = 1e-4
    n = 64
    t = np.arange(n) * 1e-3
    e = np.zeros((n, 3))
    e[:, 0] = band * (1 + np.linspace(3, -3, n) * 2.0 ** -52)  # norms within ulps of the band
    e[:, 1] = 1e-30
    record = record_of(t, e, np.ones((n, 3)), settling_band=band)
    assert both_ways(record)["settling"]["time_s"] not in (None, 0.0)
    e[-1, 0] = 2 * band
    assert both_ways(record)["settling"]["time_s"] is None


def test_compute_metrics_with_ranges_is_bit_identical():
    n = 1000
    rng = np.random.default_rng(5)
    record = record_of(np.arange(n) * 1e-3, wild(rng, n), wild(rng, n), S=wild(rng, n))
    ranges = [(0, 999), (0, 999), (3, 4), (17, 1200), (900, 950)]
    for cutoff_hz in (0.0, 10.0, 50.0, 200.0, 499.0, 500.0):  # 500 Hz is Nyquist at 1 kHz: not measurable
        compiled = compute_metrics(record, cutoff_hz=cutoff_hz, ranges=ranges)
        same(compiled, compute_metrics(record, cutoff_hz=cutoff_hz, ranges=ranges, reference=True))
    assert compiled["chattering"]["hf_power_fraction"] is None


def test_many_overlapping_windows_are_bit_identical():
    n = 2000
    rng = np.random.default_rng(13)
    S = wild(rng, n)
    S[rng.integers(0, n, 40), rng.integers(0, 3, 40)] = 0.0  # zeros inside some windows only
    record = record_of(np.arange(n) * 1e-3, wild(rng, n), wild(rng, n), S=S)
    starts = rng.integers(0, n - 2, 150)
    ranges = [(int(i0), int(i0 + rng.integers(1, n - i0))) for i0 in starts]
    same(compute_metrics(record, ranges=ranges), compute_metrics(record, ranges=ranges, reference=True))


def test_the_compiled_row_follows_the_metric_table(monkeypatch):
    lib = metric_kernel.kernel().lib
    metric_kernel.check_layout(lib)
    layout = metric_kernel.slot_layout(lib)
    swapped = [layout[1], layout[0], *layout[2:]]
    monkeypatch.setattr(metric_kernel, "slot_layout", lambda _: swapped)
    with pytest.raises(RuntimeError, match="do not follow metric_table.METRICS"):
        metric_kernel.check_layout(lib)


def test_without_a_compiler_the_reference_measures(monkeypatch, tmp_path):
    monkeypatch.setenv("CC", "no-such-compiler")
    monkeypatch.setenv("DELTA_COSIM_CACHE", str(tmp_path))
    metric_kernel.kernel.cache_clear()
    try:
        assert metric_kernel.kernel() is None
        n = 100
        rng = np.random.default_rng(1)
        record = record_of(np.arange(n) * 1e-3, wild(rng, n), wild(rng, n))
        same(measure(record), measure(record, reference=True))
    finally:
        metric_kernel.kernel.cache_clear()


def test_fft_length_is_scipys_next_fast_len_for_real_transforms():
    """The kernel's own 5-smooth search gives scipy's FFT length for every window up to 40,000 samples."""
    import scipy.fft

    lengths = [metric_kernel.fast_fft_length(m) for m in range(1, 40001)]
    assert lengths == [scipy.fft.next_fast_len(m, real=True) for m in range(1, 40001)]


def test_numpy_fft_is_scipys_to_the_last_bit_on_window_lengths():
    """The kernel transforms with numpy.fft, the reference with scipy.fft: the same pocketfft numbers
    for the record lengths a run's windows have (odd, padded, one to three rows)."""
    import scipy.fft

    rng = np.random.default_rng(7)
    for n in (4, 5, 17, 128, 501, 512, 9501, 9600, 10001, 10125):
        for rows in (1, 3):
            x = rng.standard_normal((rows, n)) * 10.0 ** rng.uniform(-6, 3, (rows, 1))
            assert np.array_equal(np.fft.rfft(x, axis=1), scipy.fft.rfft(x, axis=1)), (n, rows)


def test_numpys_rfft_gufunc_called_directly_is_np_fft_rfft_to_the_last_bit():
    """rfft_rows calls the gufunc np.fft.rfft ends in, without its wrapper: the same numbers for even
    and odd FFT lengths, one to four rows, written into the output given."""
    from numpy.fft import _pocketfft_umath

    rng = np.random.default_rng(11)
    for n_fft in (4, 5, 18, 125, 512, 9600, 10125):
        transform = metric_kernel.rfft_rows(n_fft)
        assert transform is (_pocketfft_umath.rfft_n_odd if n_fft % 2 else _pocketfft_umath.rfft_n_even)
        for rows in (1, 2, 3, 4):
            x = rng.standard_normal((rows, n_fft)) * 10.0 ** rng.uniform(-6, 3, (rows, 1))
            out = np.empty((rows, n_fft // 2 + 1), complex)
            transform(x, 1.0, out=out)
            assert out.tobytes() == np.fft.rfft(x, axis=1).tobytes(), (n_fft, rows)


def test_without_numpys_rfft_gufuncs_the_public_rfft_measures_bit_identically(monkeypatch):
    """A NumPy without the private gufunc names (or with other things under them) gets np.fft.rfft
    itself, and the same rows."""
    import types

    monkeypatch.setattr(np.fft, "_pocketfft_umath", types.SimpleNamespace(rfft_n_even=print))
    assert metric_kernel.rfft_rows(10125) is metric_kernel._numpy_rfft  # no rfft_n_odd
    assert metric_kernel.rfft_rows(9600) is metric_kernel._numpy_rfft  # rfft_n_even is no ufunc
    monkeypatch.setattr(metric_kernel, "_kept", metric_kernel._Kept())  # plans made anew, with the fallback
    n = 700
    rng = np.random.default_rng(13)
    t = np.arange(n) * 1e-3
    record = record_of(t, wild(rng, n), wild(rng, n), S=wild(rng, n),
                       windows=[["whole", 0.0, t[-1], 0, n - 1], ["tail", t[101], t[-1], 101, n - 1]])
    both_ways(record)
    assert all(transform is metric_kernel._numpy_rfft for plan in metric_kernel._kept.plans.values()
               for _, _, transform, *_ in plan.ffts)


def test_a_window_of_one_sample_is_left_unmeasured_in_the_flat_row():
    """A (synthetic) window holding a single sample between two measured ones: its columns NaN, its
    n_samples 1, the others' columns their own, as the reference's flat row has them."""
    n = 300
    rng = np.random.default_rng(17)
    t = np.arange(n) * 1e-3
    record = record_of(t, wild(rng, n), wild(rng, n), S=wild(rng, n),
                       windows=[["whole", 0.0, t[-1], 0, n - 1], ["head", 0.0, t[40], 0, 40],
                                ["one", t[50], t[50], 50, 50], ["tail", t[40], t[-1], 40, n - 1]])
    both_ways(record)
    row = measured_row(record)
    assert row["one.n_samples"] == 1 and math.isnan(row["one.joint_rmse_total"])
    assert row["head.n_samples"] == 41 and row["tail.joint_rmse_total"] > 0
