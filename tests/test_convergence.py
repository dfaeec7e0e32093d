"""``run --convergence``: the refined run (h/2, same period, substeps doubled) against an independent rerun."""
import json
from pathlib import Path

import pytest

from delta_cosim.cli import main
from delta_cosim.cosim import simulate
from delta_cosim.metric_windows import measure
from delta_cosim.scenario import load_scenario, with_overrides

PAPER = Path(__file__).resolve().parents[1] / "scenarios" / "paper_comparison.yaml"


def test_convergence_reports_relative_changes_of_an_independent_refined_run(tmp_path, capsys):
    scenario = tmp_path / "s.yaml"
    scenario.write_text(PAPER.read_text().replace("duration: 10.0", "duration: 0.3")
                        .replace("modelica: ../modelica", f"modelica: {PAPER.parents[1] / 'modelica'}"))
    assert main(["run", str(scenario), "--out", str(tmp_path / "out"), "--no-figures", "--convergence"]) == 0
    assert "step convergence (h → h/2)" in capsys.readouterr().out
    conv = json.loads((tmp_path / "out" / "summary.json").read_text())["metadata"]["convergence"]
    assert conv["refinement"] == {"simulation.h": 0.0005, "simulation.controller_period": 0.001,
                                  "plant.parameters.n_substeps": 2}
    fine = with_overrides(load_scenario(scenario), {"simulation.h": 0.0005, "plant.parameters.n_substeps": 2})
    coarse = load_scenario(scenario)
    for name in ("PID", "PD-ASMC"):
        a = measure(simulate(coarse, name))["windows"]["settled"]["joint"]["rmse_total"]
        b = measure(simulate(fine, name))["windows"]["settled"]["joint"]["rmse_total"]
        entry = conv["changes"][name]["settled"]["joint.rmse_total"]
        assert entry["h"] == pytest.approx(a, rel=1e-12) and entry["h/2"] == pytest.approx(b, rel=1e-12)
        assert entry["relative_change"] == pytest.approx(abs(b - a) / max(a, b), rel=1e-9)
    assert set(conv["rankings"]["unchanged"]) == {"whole", "transient", "settled"}
    text = (tmp_path / "out" / "summary.md").read_text()
    assert "## Step convergence (h → h/2)" in text and "Ranking by total joint RMSE: whole" in text
    flagged = {(f["controller"], f["window"], f["metric"]) for f in conv["not_converged"]}
    for controller, window, metric in flagged:
        assert f"**not converged**: {controller}, window {window}, {metric}:" in text
