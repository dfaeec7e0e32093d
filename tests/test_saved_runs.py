"""Saved run folders: exact binary records read back by ``load_run``, CSV and ``.mat`` exports, and
one-line errors for folders that are missing, partial or of an older format."""
import csv
import json
import sys

import numpy as np
import pytest
from scipy.io import loadmat

import delta_cosim
from delta_cosim.cosim import run
from delta_cosim.errors import DeltaCosimError
from delta_cosim.records import SIGNALS

from cosim_helpers import scenario_for

EXTRA = """\
disturbances: [{time: 0.05, joint: 2, value: 0.5, duration: 0.02}]
plant_events: [{time: 0.1, parameter: payload, value: 0.2}]
"""


@pytest.fixture(scope="module")
def saved(tmp_path_factory, rigid_fmu):
    """A short real run (three controllers, a disturbance and a plant event) and its folder."""
    out = tmp_path_factory.mktemp("saved")
    scenario = scenario_for(rigid_fmu, duration=0.15, extra=EXTRA)
    from delta_cosim.scenario import with_overrides
    result = run(with_overrides(scenario, {"output.mat": True}), out_dir=out)
    return result, out


def test_load_run_gives_back_bit_identical_records_metrics_and_metadata(saved):
    result, out = saved
    loaded = delta_cosim.load_run(out)
    assert loaded.controllers == result.controllers == ["PID", "PD-SMC", "PD-ASMC"]
    for rec, back in zip(result.records, loaded.records):
        assert back.t.tobytes() == rec.t.tobytes()
        assert set(back.signals) == set(SIGNALS)
        for name in SIGNALS:
            assert back.signals[name].dtype == rec.signals[name].dtype
            assert back.signals[name].tobytes() == rec.signals[name].tobytes(), name
        assert back.extra["disturbance"].tobytes() == rec.extra["disturbance"].tobytes()
        assert (back.law, back.status, back.has_surface) == (rec.law, rec.status, rec.has_surface)
        assert back.extra["engine"] == rec.extra["engine"]
    assert loaded.status == "complete" and loaded.scenario["name"] == "test"
    assert loaded.metadata["plant_events"] == json.loads(json.dumps(result.metadata["plant_events"]))
    # The metrics read back are the ones computed from the records (summary.json holds them).
    assert loaded.metrics["PD-SMC"]["joint"]["rmse"] == result.metrics["PD-SMC"]["joint"]["rmse"]
    assert loaded.table() == result.table()


def test_to_dataframe_has_every_column_with_units(saved):
    pytest.importorskip("pandas")
    result, out = saved
    frame = delta_cosim.load_run(out).to_dataframe("PD-ASMC")
    rec = result.record("PD-ASMC")
    assert len(frame) == len(rec.t) and frame.columns[0] == "t"
    np.testing.assert_array_equal(frame["tau_2"].to_numpy(), rec.signals["tau"][:, 1])
    np.testing.assert_array_equal(frame["p_d_3"].to_numpy(), rec.signals["p_d"][:, 2])
    assert frame.attrs["units"]["tau_2"] == "N*m" and frame.attrs["units"]["dtheta_1"] == "rad/s"
    assert frame.attrs["controller"] == "PD-ASMC"


def test_to_dataframe_without_pandas_names_the_extra(saved, monkeypatch):
    monkeypatch.setitem(sys.modules, "pandas", None)  # import pandas raises ImportError
    with pytest.raises(DeltaCosimError, match=r'pip install "delta-cosim\[dataframe\]"'):
        saved[0].records[0].to_dataframe()


def test_csv_export_is_shortest_round_trip_text_with_units(saved):
    result, out = saved
    rec = result.record("PD-SMC")
    with open(out / "PD-SMC.csv", newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    assert header[:2] == ["t (s)", "theta_1 (rad)"] and "tau_3 (N*m)" in header and "p_d_1 (m)" in header
    cols = {h.split(" ")[0]: i for i, h in enumerate(header)}
    assert body[60][cols["t"]] == "0.06"  # shortest text, not 0.059999999999999998
    for name in ("tau", "e", "p"):
        for j in range(3):
            text = [row[cols[f"{name}_{j + 1}"]] for row in body]
            assert all(float(v) == x for v, x in zip(text, rec.signals[name][:, j]))  # exact
            assert all(v == repr(float(v)) for v in text)  # and no longer than needed


def test_mat_carries_units_gains_events_and_disturbances(saved):
    result, out = saved
    mat = loadmat(out / "PD-ASMC.mat", simplify_cells=True)
    assert mat["units"]["tau"] == "N*m" and mat["units"]["theta"] == "rad" and mat["units"]["t"] == "s"
    assert mat["gains"]["beta"] == 4.0 and mat["gains"]["phi"] == 1.0
    assert mat["plant_events"]["parameter"] == "payload" and mat["plant_events"]["value"] == 0.2
    assert mat["disturbances"]["joint"] == 2 and mat["disturbances"]["value"] == 0.5
    np.testing.assert_array_equal(mat["disturbance"], result.record("PD-ASMC").extra["disturbance"])
    np.testing.assert_array_equal(mat["tau"], result.record("PD-ASMC").signals["tau"])


def test_a_missing_partial_or_older_run_folder_is_a_one_line_error(saved, tmp_path):
    _, out = saved
    with pytest.raises(DeltaCosimError, match="no such run folder"):
        delta_cosim.load_run(tmp_path / "nowhere")
    with pytest.raises(DeltaCosimError, match=r"no summary\.json"):
        delta_cosim.load_run(tmp_path)
    partial = tmp_path / "partial"
    partial.mkdir()
    (partial / "summary.json").write_text((out / "summary.json").read_text())
    (partial / "PID.npz").write_bytes((out / "PID.npz").read_bytes())
    with pytest.raises(DeltaCosimError, match=r"PD-SMC\.npz: record file missing; the run folder is partial"):
        delta_cosim.load_run(partial)
    older = tmp_path / "older"
    older.mkdir()
    summary = json.loads((out / "summary.json").read_text())
    del summary["metadata"]["records"]
    (older / "summary.json").write_text(json.dumps(summary))
    with pytest.raises(DeltaCosimError, match="older delta-cosim .*metadata.records") as info:
        delta_cosim.load_run(older)
    assert "\n" not in str(info.value)
