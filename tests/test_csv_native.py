"""The C formatter of the CSV export writes each double as Python's ``repr`` does, and it reads back exactly."""
import struct

import numpy as np
import pytest

from delta_cosim.report import csv_native
from delta_cosim.report.timeseries import python_csv_rows, write_csv

from cosim_helpers import synthetic_records


@pytest.fixture
def compiled():
    if csv_native.library() is None:
        pytest.skip("no working C compiler here: the CSV is formatted in Python")


def every_kind_of_double() -> np.ndarray:
    """Random bit patterns (every exponent, subnormals, NaN payloads), powers of two and their
    neighbours, whole numbers, short decimals, dense draws over the range the C finds digits for
    exactly (1e-13 ≤ |x| < 1e16) with its two bounds, and the edges of each notation Python
    switches between."""
    rng = np.random.default_rng(12)
    edges = [0.0, -0.0, np.inf, -np.inf, np.nan, -np.nan, 5e-324, -5e-324, 2.2250738585072014e-308,
             2.225073858507201e-308, 1.7976931348623157e308, 0.06, 0.1, 0.3, 2 / 3, 1.0, 100.0, 1e15, 1e16, 1e17,
             9999999999999998.0, 1234567890123456.0, 12345678901234567.0, 1e-4, 1e-5, 0.00012345, 9007199254740993.0,
             1e22, 1e23, 123456789012345678.0]
    return np.concatenate([
        rng.integers(0, 2**64, 200_000, dtype=np.uint64).view(np.float64),
        rng.standard_normal(50_000) * 10.0 ** rng.integers(-20, 20, 50_000),
        [2.0**k for k in range(-1074, 1024)], [-3 * 2.0**k for k in range(-1000, 1000)],
        np.nextafter([2.0**k for k in range(-60, 60)], 0), np.nextafter([2.0**k for k in range(-60, 60)], np.inf),
        rng.choice([-1.0, 1.0], 300_000) * 10.0 ** rng.uniform(-13, 16, 300_000),
        [1e-13, np.nextafter(1e-13, 0), np.nextafter(1e-13, 1), np.nextafter(1e16, 0), 1e16],
        rng.integers(-2**60, 2**60, 20_000).astype(float), np.round(rng.standard_normal(20_000), 3), edges])


def test_the_c_formatter_writes_python_repr_for_every_kind_of_double(compiled):
    values = every_kind_of_double()
    text = bytes(csv_native.csv_rows(values[:, None])).decode("ascii").split("\n")
    assert text.pop() == ""  # every row ends with a newline
    assert text == [repr(v) for v in values.tolist()]
    assert text[np.flatnonzero(values == 0.06)[0]] == "0.06"


def test_every_formatted_value_reads_back_to_the_identical_double(compiled):
    values = every_kind_of_double()
    text = bytes(csv_native.csv_rows(values[:, None])).decode("ascii").split()
    finite = np.isfinite(values)
    back = np.array([float(s) for s in text])
    assert np.array_equal(back[finite].view(np.uint64), values[finite].view(np.uint64))  # ±0 and subnormals too
    assert {text[i] for i in np.flatnonzero(np.isnan(values))} == {"nan"}  # as Python writes any NaN
    assert [text[i] for i in np.flatnonzero(np.isinf(values))] == [repr(v) for v in values[np.isinf(values)].tolist()]
    assert len(max(text, key=len)) <= csv_native.library().csv_max_chars()


def test_rows_of_several_columns_are_comma_separated_lines(compiled):
    matrix = np.array([[0.5, -0.0, 1e-7], [np.inf, 3.0, 2.5e300]])
    assert bytes(csv_native.csv_rows(matrix)) == b"0.5,-0.0,1e-07\ninf,3.0,2.5e+300\n"
    assert bytes(csv_native.csv_rows(np.empty((0, 3)))) == b""
    assert bytes(csv_native.csv_rows(matrix)).decode() == python_csv_rows(matrix)


def test_a_csv_file_is_the_same_with_the_c_formatter_and_without(compiled, tmp_path, monkeypatch):
    records = synthetic_records()
    for rec in records:
        write_csv(tmp_path / f"c_{rec.controller}.csv", rec)
    monkeypatch.setattr(csv_native, "library", lambda: None)  # as without a compiler
    texts: dict = {}
    for rec in records:
        write_csv(tmp_path / f"py_{rec.controller}.csv", rec, texts)
        assert (tmp_path / f"c_{rec.controller}.csv").read_bytes() == (tmp_path / f"py_{rec.controller}.csv").read_bytes()


def test_without_a_compiler_the_formatter_is_none_and_the_csv_still_written(tmp_path, monkeypatch):
    monkeypatch.setenv("DELTA_COSIM_CACHE", str(tmp_path / "cache"))  # nothing built there yet
    monkeypatch.setenv("CC", str(tmp_path / "no-such-compiler"))
    csv_native.library.cache_clear()
    try:
        assert csv_native.library() is None and csv_native.csv_rows(np.zeros((2, 2))) is None
        rec = synthetic_records()[0]
        write_csv(tmp_path / "x.csv", rec)
        first = (tmp_path / "x.csv").read_text().splitlines()[1].split(",")
        assert [struct.pack("<d", float(s)) for s in first] == [struct.pack("<d", float(v)) for v in
                                                              np.column_stack(list(rec.columns().values()))[0]]
    finally:
        csv_native.library.cache_clear()  # the next test builds (or finds) the real one
