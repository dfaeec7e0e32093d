"""Metric windows: each window's metrics equal the metrics of the record cut to it, located errors for
bad windows, the settling time, and rankings per window in summary.md."""
import json
from pathlib import Path

import numpy as np
import pytest

from delta_cosim.cosim import run, simulate
from delta_cosim.metric_windows import measure, settling_time
from delta_cosim.metrics import compute_metrics
from delta_cosim.records import RunRecord
from delta_cosim.scenario import ScenarioError, load_scenario, scenario_from_text, with_overrides

PAPER = Path(__file__).resolve().parents[1] / "scenarios" / "paper_comparison.yaml"


def paper(**overrides):
    return with_overrides(load_scenario(PAPER), {"simulation.duration": 0.4, "output.figures": False, **overrides})


def cut(record, i0, i1):
    """The record's samples i0..i1, built by hand: the independent reference for a window."""
    return RunRecord(record.controller, record.law, record.t[i0:i1 + 1],
                     {k: v[i0:i1 + 1] for k, v in record.signals.items()}, has_surface=record.has_surface)


@pytest.mark.parametrize("controller", ["PID", "PD-SMC"])
def test_window_metrics_equal_the_metrics_of_the_cut_record(controller):
    scenario = paper(**{"metrics.windows": {"early": [0.0, 0.1], "late": [0.25, None]}})
    record = simulate(scenario, controller)
    measured = measure(record)
    assert list(measured["windows"]) == ["whole", "early", "late"]
    for name, (i0, i1) in {"early": (0, 100), "late": (250, 400)}.items():
        window, direct = measured["windows"][name], compute_metrics(cut(record, i0, i1))
        assert window["n_samples"] == i1 - i0 + 1 and window["complete"]
        for group in ("joint", "cartesian", "torque", "chattering"):
            for key, value in direct[group].items():
                if value is None:
                    assert window[group][key] is None
                else:
                    np.testing.assert_allclose(window[group][key], value, rtol=1e-12, atol=1e-300, err_msg=f"{name} {key}")
    assert measured["windows"]["whole"]["joint"] == measured["joint"]


def test_default_windows_and_settling_time():
    measured = measure(simulate(paper(**{"simulation.duration": 2.0}), "PID"))
    w = measured["windows"]
    assert [(n, w[n]["t0_s"], w[n]["t1_s"]) for n in w] == [("whole", 0.0, 2.0), ("transient", 0.0, 0.5),
                                                            ("settled", 0.5, 2.0)]
    # Settling time by hand: after it, ‖e‖ stays within the band; just before it, it is outside.
    record = simulate(paper(**{"simulation.duration": 2.0}), "PID")
    norm = np.linalg.norm(record.signals["e"], axis=1)
    ts = measured["settling"]["time_s"]
    i = int(round(ts / 0.001))
    assert np.all(norm[i:] <= 1e-4) and norm[i - 1] > 1e-4 and 0.05 < ts < 0.5
    assert settling_time(record.t[:5], np.full((5, 3), 1.0), 0.1) is None  # never settles
    assert settling_time(record.t[:5], np.zeros((5, 3)), 0.1) == 0.0


@pytest.mark.parametrize("windows, message", [
    ("{late: [0.2, 0.9]}", r"x\.yaml:\d+: metrics\.windows\.late: window \[0\.2, 0\.9\] s is not inside the run \[0, 0\.4\] s"),
    ("{late: [0.5, null]}", r"x\.yaml:\d+: metrics\.windows\.late: window \[0\.5, 0\.4\] s is not inside the run"),
    ("{tiny: [0.1001, 0.1004]}", r"x\.yaml:\d+: metrics\.windows\.tiny: .* holds 0 sample\(s\) of h = 0\.001 s"),
])
def test_bad_windows_are_located(windows, message):
    text = PAPER.read_text().replace("duration: 10.0", "duration: 0.4") + f"metrics:\n  windows: {windows}\n"
    scenario = scenario_from_text(text, source="x.yaml", base_dir=PAPER.parent)
    with pytest.raises(ScenarioError, match=message):
        simulate(scenario, "PID")


@pytest.mark.parametrize("windows, message", [
    ("{back: [0.3, 0.1]}", r"x\.yaml:\d+: metrics\.windows\.back: the window \[0\.3, 0\.1\] s ends before it starts"),
    ("{empty: [0.3, 0.3]}", r"metrics\.windows\.empty: the window \[0\.3, 0\.3\] s ends before it starts \(or is empty\)"),
    ("{early: [-0.1, 0.3]}", r"metrics\.windows\.early\[0\]: Input should be greater than or equal to 0"),
    ("{whole: [0.1, null]}", r"metrics\.windows: window 'whole' is always \[0, null\]"),
])
def test_malformed_windows_are_schema_errors(windows, message):
    text = PAPER.read_text() + f"metrics:\n  windows: {windows}\n"
    with pytest.raises(ScenarioError, match=message):
        scenario_from_text(text, source="x.yaml", base_dir=PAPER.parent)


def test_summary_ranks_per_window_and_says_when_windows_disagree(tmp_path):
    """PID's zero start costs it the transient; after 0.5 s it tracks better than PD-ASMC."""
    run(paper(**{"simulation.duration": 1.5}), out_dir=tmp_path)
    summary = json.loads((tmp_path / "summary.json").read_text())
    rmse = {n: {w: summary["controllers"][n]["windows"][w]["joint"]["rmse_total"] for w in ("transient", "settled")}
            for n in ("PID", "PD-ASMC")}
    assert rmse["PD-ASMC"]["transient"] < rmse["PID"]["transient"]
    assert rmse["PID"]["settled"] < rmse["PD-ASMC"]["settled"]
    text = (tmp_path / "summary.md").read_text()
    assert "## Window `settled`: t = 0.5 to 1.5 s" in text
    assert "- settled (0.5–1.5 s): PID (" in text and "**The windows rank the controllers differently**" in text
    assert "[window settled, 0.5–1.5 s]" in text  # the paper's RMSE claims judged per window too


def test_a_sweep_metric_naming_an_unknown_window_is_located(tmp_path):
    from delta_cosim.sweep.spec import SweepError, sweep_from_text

    text = f"name: s\nbase: {PAPER}\ngrid:\n  K: {{path: controllers.PD-SMC.gains.K, values: [1.0]}}\nmetric: settld.joint_rmse_total\n"
    with pytest.raises(SweepError, match=r"s\.yaml:5: metric: 'settld\.joint_rmse_total' names window 'settld', which"
                                         r" the base scenario does not measure; its windows are whole, transient, settled"):
        sweep_from_text(text, source="s.yaml")
    assert sweep_from_text(text.replace("settld", "settled"), source="s.yaml").spec.metric == "settled.joint_rmse_total"
