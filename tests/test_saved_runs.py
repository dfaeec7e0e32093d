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
from delta_cosim.records import REQUIRED_SIGNALS
from delta_cosim.report import summary_table

from cosim_helpers import scenario_for, scenario_text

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
        assert set(back.signals) == set(REQUIRED_SIGNALS) | {"tau_dist", "force"}  # the run has a disturbance
        for name in back.signals:
            assert back.signals[name].dtype == rec.signals[name].dtype
            assert back.signals[name].tobytes() == rec.signals[name].tobytes(), name
        assert (back.law, back.status, back.has_surface) == (rec.law, rec.status, rec.has_surface)
        assert back.extra["engine"] == rec.extra["engine"]
    assert loaded.status == "complete" and loaded.scenario["name"] == "test"
    assert loaded.metadata["plant_events"] == json.loads(json.dumps(result.metadata["plant_events"]))
    # The metrics read back are the ones computed from the records (summary.json holds them).
    assert loaded.metrics["PD-SMC"]["joint"]["rmse"] == result.metrics["PD-SMC"]["joint"]["rmse"]
    assert summary_table(loaded.metrics) == summary_table(result.metrics)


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
    with pytest.raises(DeltaCosimError, match=r'the dataframe extra \(pip install -e "\.\[dataframe\]"'):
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
    np.testing.assert_array_equal(mat["tau_dist"], result.record("PD-ASMC").signals["tau_dist"])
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


@pytest.fixture(scope="module")
def drawn(tmp_path_factory, rigid_fmu):
    """A short real run with its figures, written by the command line."""
    from delta_cosim.cli import main

    folder = tmp_path_factory.mktemp("drawn")
    text = scenario_text(rigid_fmu, duration=0.2, extra=EXTRA).replace("output: {figures: false}", "output: {figures: true}")
    (folder / "s.yaml").write_text(text)
    assert main(["run", str(folder / "s.yaml"), "--out", str(folder / "run")]) == 0
    return folder / "run"


def test_plot_redraws_the_figures_of_a_saved_run_byte_for_byte(drawn, tmp_path, capsys):
    from delta_cosim.cli import main

    assert main(["plot", str(drawn), "--out", str(tmp_path)]) == 0
    assert "6 figures" in capsys.readouterr().out
    for stem in ("joint_errors", "cartesian_errors", "torques", "chattering_zoom", "path_3d", "rmse"):
        assert (tmp_path / f"{stem}.png").read_bytes() == (drawn / f"{stem}.png").read_bytes(), stem


def test_plot_over_a_window_draws_and_measures_only_that_window(drawn, tmp_path):
    from delta_cosim.report.replot import in_window

    result = delta_cosim.load_run(drawn)
    records, metrics = in_window(result, (0.05, 0.15))
    for rec, whole in zip(records, result.records):
        keep = (whole.t >= 0.05) & (whole.t <= 0.15)
        assert rec.t[0] == pytest.approx(0.05) and rec.t[-1] == pytest.approx(0.15) and len(rec.t) == 101
        rms = np.sqrt(np.mean(whole.signals["e"][keep] ** 2, axis=0))
        np.testing.assert_allclose(metrics[rec.controller]["joint"]["rmse"], rms, rtol=1e-12)
    from delta_cosim.cli import main
    assert main(["plot", str(drawn), "--window", "0.05", "0.15", "--out", str(tmp_path), "--formats", "svg"]) == 0
    svg = (tmp_path / "rmse.svg").read_text()
    assert "t = 0.05–0.15 s" in svg


def test_plot_of_a_missing_folder_or_an_empty_window_is_a_one_line_error(drawn, tmp_path, capsys):
    from delta_cosim.cli import main

    assert main(["plot", str(tmp_path / "gone")]) == 2
    assert capsys.readouterr().err.strip().endswith("no such run folder")
    assert main(["plot", str(drawn), "--window", "5", "6"]) == 2
    err = capsys.readouterr().err.strip()
    assert "has no samples there (it covers t = 0–0.2 s)" in err and "\n" not in err


def test_compare_puts_two_runs_in_one_table_and_one_set_of_figures(drawn, saved, tmp_path, capsys):
    from delta_cosim.cli import main

    out = tmp_path / "cmp"
    assert main(["compare", str(drawn), str(saved[1]), "--labels", "short,shorter", "--out", str(out),
                 "--formats", "svg"]) == 0
    printed = capsys.readouterr().out
    header = next(line for line in printed.splitlines() if line.startswith("| metric"))
    assert header.split(" | ")[1:4] == ["short: PID", "short: PD-SMC", "short: PD-ASMC"]
    assert "shorter: PD-ASMC" in header
    short, shorter = delta_cosim.load_run(drawn), delta_cosim.load_run(saved[1])
    row = next(line for line in printed.splitlines() if line.startswith("| RMSE θ total"))
    cells = row.strip("| \n").split(" | ")[1:]
    assert cells[0] == f"{short.metrics['PID']['joint']['rmse_total']:.4g}"
    assert cells[5] == f"{shorter.metrics['PD-ASMC']['joint']['rmse_total']:.4g}"
    for stem in ("joint_errors", "torques", "rmse", "path_3d"):
        svg = (out / f"{stem}.svg").read_text()
        assert "short: PID" in svg and "shorter: PD-SMC" in svg, stem
    assert (out / "compare.md").read_text().count("status complete") == 2
    assert (out / "report.html").read_text().count("<svg") == 6
