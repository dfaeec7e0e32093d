"""Run folders: files exist and parse, and their numbers agree with the CSV read back on its own."""
import csv
import json
import math

import numpy as np
import pytest
from scipy.io import loadmat

from delta_cosim.report import summary_table, write_run
from delta_cosim.report.paper import ranking_holds
from delta_cosim.report.style import ROLE_COLOURS, controller_colours, controller_styles, role_of
from cosim_helpers import make_record

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
SCENARIO = {"name": "synthetic", "report": {"paper_claims": True}, "controllers": [
    {"name": "PID", "law": "pid", "gains": {"Kp": 375.0, "KI": 6250.0, "Kd": 7.5}},
    {"name": "PD-SMC", "law": "pd-smc", "gains": {"Kp": 10.0, "Kd": 1.0, "K": 2.0}},
    {"name": "PD-ASMC", "law": "pd-asmc", "gains": {"Kp": 10.0, "Kd": 1.0, "K": 2.0, "phi": 1.0}}]}


def records():
    """Three controllers with errors scaled so the paper's ranking holds (ASMC best)."""
    recs = []
    for (name, law), err_scale, tau_scale in zip([("PID", "pid"), ("PD-SMC", "pd-smc"), ("PD-ASMC", "pd-asmc")],
                                                 (10.0, 2.0, 1.0), (0.1, 3.0, 0.2)):
        rec = make_record(name, law, has_surface=law != "pid", tau_scale=tau_scale)
        rec.signals["e"] = rec.signals["e"] * err_scale
        recs.append(rec)
    return recs


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    paths = write_run(out, records(), {"plant_guid": "{synthetic}"}, SCENARIO, formats=("png", "svg"), mat=True)
    assert all(p.exists() for p in paths)
    return out


def read_csv(path):
    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    header, data = rows[0], [[float(v) for v in row] for row in rows[1:]]
    return {name: [row[i] for row in data] for i, name in enumerate(header)}


def test_csv_reproduces_rmse_and_chattering(run_dir):
    summary = json.loads((run_dir / "summary.json").read_text())
    for name in ("PID", "PD-SMC", "PD-ASMC"):
        cols = read_csv(run_dir / f"{name}.csv")
        m = summary["controllers"][name]
        rmse = [math.sqrt(sum(v * v for v in cols[f"e_{j} (rad)"]) / len(cols["t (s)"])) for j in (1, 2, 3)]
        assert m["joint"]["rmse"] == pytest.approx(rmse, rel=1e-12)
        assert m["joint"]["rmse_total"] == pytest.approx(math.sqrt(sum(r * r for r in rmse)), rel=1e-12)
        ex = [a - b for a, b in zip(cols["p_d_1 (m)"], cols["p_1 (m)"])]
        assert m["cartesian"]["rmse"][0] == pytest.approx(math.sqrt(sum(v * v for v in ex) / len(ex)), rel=1e-9)
        for j in (1, 2, 3):
            tau = cols[f"tau_{j} (N*m)"]
            tv = sum(abs(b - a) for a, b in zip(tau, tau[1:]))
            assert m["chattering"]["total_variation"][j - 1] == pytest.approx(tv, rel=1e-12)
            assert m["torque"]["max_abs"][j - 1] == pytest.approx(max(map(abs, tau)), rel=1e-15)
    assert summary["status"] == "complete"
    assert summary["metadata"]["plant_guid"] == "{synthetic}"
    assert summary["controllers"]["PID"]["chattering"]["surface_sign_change_rate"] is None


def test_mat_and_figures_parse(run_dir):
    mat = loadmat(run_dir / "PD-SMC.mat")
    cols = read_csv(run_dir / "PD-SMC.csv")
    assert mat["tau"].shape == (len(cols["t (s)"]), 3)
    np.testing.assert_array_equal(mat["tau"][:, 1], cols["tau_2 (N*m)"])
    assert str(mat["controller"][0]) == "PD-SMC"
    for stem in ("path_3d", "joint_errors", "cartesian_errors", "torques", "rmse"):
        assert (run_dir / f"{stem}.png").read_bytes()[:8] == PNG_MAGIC
        assert b"<svg" in (run_dir / f"{stem}.svg").read_bytes()[:1000]


def test_summary_md_states_paper_claims_with_our_numbers(run_dir):
    summary = json.loads((run_dir / "summary.json").read_text())
    text = (run_dir / "summary.md").read_text()
    rm = {n: summary["controllers"][n]["joint"]["rmse_total"] for n in ("PID", "PD-SMC", "PD-ASMC")}
    ours = 100 * (1 - rm["PD-ASMC"] / rm["PID"])  # 90 %: the errors were scaled 1 : 10
    assert ours == pytest.approx(90.0)
    assert "~95% vs PID" in text and f"{ours:.1f}%" in text
    assert "Ranking by total RMSE" in text and "PD-ASMC < PD-SMC < PID | yes" in text
    assert "K = 2.0" in text and "well under 10 N·m" in text


def test_identical_inputs_give_identical_summary(tmp_path, run_dir):
    write_run(tmp_path, records(), {"plant_guid": "{synthetic}"}, SCENARIO, figures=False)
    assert (tmp_path / "summary.json").read_text() == (run_dir / "summary.json").read_text()
    assert not list(tmp_path.glob("*.png"))


def test_incomplete_run_is_flagged(tmp_path):
    recs = records()
    recs[0].status, recs[0].message = "incomplete", "interrupted (Ctrl-C) at t = 0.5 s"
    write_run(tmp_path, recs, {}, None, figures=False)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "incomplete" and not summary["controllers"]["PID"]["complete"]
    assert "interrupted (Ctrl-C)" in (tmp_path / "summary.md").read_text()
    # Ctrl-C before the last controller ran: every record is complete, the run is not.
    write_run(tmp_path, records()[:2], {"status": "incomplete"}, None, figures=False)
    assert json.loads((tmp_path / "summary.json").read_text())["status"] == "incomplete"


def test_a_controller_stopped_at_its_first_sample_is_reported(tmp_path):
    # A plant that fails on the first step leaves one sample: no metric can be computed from it,
    # and the report must still be written, with PID's claims unjudged rather than a crash.
    recs = records()
    recs[0] = make_record("PID", "pid", n=1, has_surface=False)
    recs[0].status, recs[0].message = "incomplete", "plant failed at t = 0 s"
    write_run(tmp_path, recs, {}, SCENARIO)
    text = (tmp_path / "summary.md").read_text()
    assert "PID is incomplete (1 samples" in text
    assert "| PID joint error stays within 0.005 rad | not run | n/a |" in text
    assert "| PD-ASMC < PD-SMC < PID | not judged (PID did not complete) |" in text  # the unmeasured PID sorts last
    assert (tmp_path / "joint_errors.png").read_bytes()[:8] == PNG_MAGIC


def test_summary_table_lists_every_controller_and_value():
    from delta_cosim.metrics import compute_metrics

    metrics = {r.controller: compute_metrics(r) for r in records()}
    table = summary_table(metrics)
    assert table.splitlines()[0].split()[1:] == ["PID", "PD-SMC", "PD-ASMC"]
    assert f"{metrics['PD-SMC']['joint']['rmse_total']:.4g}" in table


def test_roles_colours_and_ranking():
    assert role_of("pd_asmc") == "pd-asmc" and role_of("custom", "PID") == "pid" and role_of("x") is None
    colours = controller_colours([("mine", "custom"), ("PD-SMC", "pd-smc"), ("PID2", "pid"), ("PID", "pid")])
    assert colours["PD-SMC"] == ROLE_COLOURS["pd-smc"] and colours["PID2"] == ROLE_COLOURS["pid"]
    assert len(set(colours.values())) == 4
    assert ranking_holds({"pd-asmc": 1, "pd-smc": 2, "pid": 3}) is True
    assert ranking_holds({"pd-asmc": 2, "pd-smc": 1, "pid": 3}) is False
    assert ranking_holds({"pd-asmc": 1, "pid": 3}) is None


def test_envelope_keeps_every_extreme_of_a_dense_signal():
    from delta_cosim.report.figures import envelope

    t = np.arange(10_001) * 1e-3
    y = np.sin(2 * np.pi * t) + 0.5 * (-1.0) ** np.arange(t.size)  # a sine plus step-by-step switching
    te, lo, hi = envelope(t, y, buckets=1000)
    assert te.size == lo.size == hi.size == 1000 and hi.max() == y.max() and lo.min() == y.min()
    assert np.all(np.diff(te) > 0)  # still a function of time
    # every bucket's band spans the ±0.5 switching, so the chattering stays visible
    assert np.all(hi - lo >= 1.0 - 0.02)
    # each bound is attained inside its bucket, checked one bucket at a time
    edges = np.linspace(0, t.size, 1001).astype(int)
    k = 417
    assert hi[k] == y[edges[k]:edges[k + 1]].max() and lo[k] == y[edges[k]:edges[k + 1]].min()
    short = y[:100]
    t_short, lo_short, hi_short = envelope(t[:100], short)
    assert lo_short is short and hi_short is short  # short signals are drawn as they are


def test_path_figure_draws_the_whole_desired_path_when_the_first_run_stopped_early():
    from delta_cosim.records import RunRecord
    from delta_cosim.report.drawing import draw_path_3d
    from delta_cosim.report.figures import path_lines

    full = records()
    short = full[0]
    full[0] = RunRecord(short.controller, short.law, short.t[:100], {k: v[:100] for k, v in short.signals.items()},
                        status="incomplete", message="stopped")
    data = path_lines(full, controller_styles([(r.controller, r.law) for r in full]))
    desired = data["desired"]
    # the whole desired path, from the complete run, first and last point included
    np.testing.assert_array_equal(desired[0], 1e3 * full[1].signals["p_d"][0])
    np.testing.assert_array_equal(desired[-1], 1e3 * full[1].signals["p_d"][-1])
    fig = draw_path_3d(**data)
    desired = fig.axes[0].lines[-1]  # drawn last and highest: on top of the actual paths
    np.testing.assert_array_equal(desired.get_data_3d()[0], data["desired"][:, 0])
    assert desired.get_zorder() == max(line.get_zorder() for line in fig.axes[0].lines if line.get_marker() == "None")


def test_decimated_path_keeps_its_ends_and_only_original_points():
    from delta_cosim.report.figures import PATH_POINTS, _decimated

    points = np.cumsum(np.ones((10_001, 3)), axis=0)  # row k is (k+1, k+1, k+1)
    kept = _decimated(points)
    assert len(kept) <= PATH_POINTS + 1
    np.testing.assert_array_equal(kept[[0, -1]], points[[0, -1]])
    assert np.all(np.diff(kept[:, 0]) > 0) and np.all(np.isin(kept[:, 0], points[:, 0]))


def test_csv_export_reads_back_exactly_including_special_values(tmp_path):
    from delta_cosim.report.timeseries import signal_matrix, write_csv

    rec = records()[1]
    specials = [np.nan, -np.nan, np.inf, -np.inf, -0.0, 5e-324, 1e308, 0.1, 1.0 / 3.0]
    rec.signals["theta"][: len(specials), 0] = specials
    write_csv(tmp_path / "c.csv", rec)
    back = np.loadtxt(tmp_path / "c.csv", delimiter=",", skiprows=1)
    np.testing.assert_array_equal(back, signal_matrix(rec))  # exact: every double reads back to itself
    assert np.signbit(back[4, 1]) and back[5, 1] == 5e-324


def test_only_chattering_signals_are_drawn_as_bands_smooth_ones_sample_by_sample():
    from delta_cosim.records import RunRecord
    from delta_cosim.report.figures import channel_lines, chatters, envelope

    t = np.arange(10_001) * 1e-3
    smooth = np.sin(2 * np.pi * t)
    chatter = smooth + 0.2 * (-1.0) ** np.arange(t.size)  # switches every step: a 0.4-wide band
    recs = [RunRecord(name, "x", t, {"tau": np.column_stack([y, y, y])})
            for name, y in (("smooth", smooth), ("chatter", chatter))]
    styles = controller_styles([("smooth", "x"), ("chatter", "x")])
    for smooth_line, chatter_line in channel_lines(recs, styles, lambda r: r.signals["tau"]):
        np.testing.assert_array_equal(smooth_line["y"], smooth)  # every sample, unchanged
        assert "y" not in chatter_line and len(chatter_line["t"]) == 1000
        assert chatter_line["zorder"] < smooth_line["zorder"]  # the chattering band is drawn lowest
    # the criterion itself: the smooth sine's bands add up to its travel (4 per period, 10 periods)
    # but for the 1 step in 10 between buckets; the chattering one's hold the ±0.2 switching
    _, lo, hi = envelope(t, smooth)
    assert np.sum(hi - lo) == pytest.approx(0.9 * 40.0, rel=0.01) and not chatters(lo, hi)
    _, lo, hi = envelope(t, chatter)
    assert np.sum(hi - lo) > 1000 * 0.4 and chatters(lo, hi)


def test_ctrl_c_while_the_files_are_written_leaves_an_incomplete_summary(tmp_path, monkeypatch):
    # Interrupted after the first CSV: the folder must not read as a complete run.
    from delta_cosim.report import timeseries, writer

    calls = []

    def interrupted_after_one(path, record, texts=None):
        if calls:
            raise KeyboardInterrupt
        calls.append(path)
        return timeseries.write_csv(path, record, texts)

    monkeypatch.setattr(writer, "write_csv", interrupted_after_one)
    with pytest.raises(KeyboardInterrupt):
        write_run(tmp_path, records(), {"status": "complete"}, SCENARIO, figures=False)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "incomplete"
    assert "written: PID.npz, PD-SMC.npz, PD-ASMC.npz, summary.json, summary.md, PID.csv" in summary["metadata"]["output_interrupted"]
    assert "interrupted (Ctrl-C) while the run's files were written" in (tmp_path / "summary.md").read_text()
    assert (tmp_path / "PID.csv").exists() and not (tmp_path / "PD-SMC.csv").exists()


def test_summary_records_effective_gains_and_judges_only_completed_controllers(tmp_path):
    """A diverged PID (2 ms period) is "not judged"; the gains that ran include the defaults."""
    from pathlib import Path

    from delta_cosim.cosim import run
    from delta_cosim.scenario import load_scenario, with_overrides

    paper = Path(__file__).resolve().parents[1] / "scenarios" / "paper_comparison.yaml"
    scenario = with_overrides(load_scenario(paper), {
        "simulation.duration": 0.1, "simulation.controller_period": 0.002, "output.figures": False,
        "controllers.PD-SMC.gains": {"Kp": 375.0}})
    result = run(scenario, out_dir=tmp_path)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["controllers"]["PD-SMC"]["gains"] == pytest.approx({"Kp": 375.0, "Kd": 7.5, "K": 1.0})  # defaults included
    assert summary["controllers"]["PID"]["start"] == {"mode": "zero", "initial_state": [0.0, 0.0, 0.0]}
    assert not result.metrics["PID"]["complete"]
    text = (tmp_path / "summary.md").read_text()
    assert "| PID torque exceeds 100 N·m |" in text
    for line in text.splitlines():
        if line.startswith("| PID torque exceeds") or line.startswith("| Ranking by total RMSE"):
            assert line.endswith("not judged (PID did not complete) |"), line
    assert "- PD-SMC (pd-smc): Kp = 375, Kd = 7.5, K = 1; start zero" in text
    # Without report.paper_claims there is no claims table.
    run(with_overrides(scenario, {"report.paper_claims": False}), out_dir=tmp_path / "plain")
    assert "paper's claims" not in (tmp_path / "plain" / "summary.md").read_text()
