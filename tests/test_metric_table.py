"""The metric table (``delta_cosim.metric_table``) and the units of sweep axes.

References: the metrics dict ``compute_metrics`` returns, the tables and summaries written from it,
and the units each law and the plant FMU declare themselves.
"""
from pathlib import Path

import pytest

from delta_cosim.control import get_law
from delta_cosim.metric_table import METRICS, SUMMARY_METRICS, SWEEP_METRICS, drawn_in
from delta_cosim.metrics import compute_metrics, flatten_metrics
from delta_cosim.report.summary import summary_cells
from delta_cosim.sweep import sweep_from_text
from delta_cosim.sweep.axes import axis_label, plant_variables
from delta_cosim.sweep.outputs import summary_text
from cosim_helpers import make_record

ROOT = Path(__file__).resolve().parents[1]


def test_the_table_lists_exactly_what_compute_metrics_computes():
    computed = compute_metrics(make_record())
    for group in ("joint", "cartesian", "torque", "chattering"):
        assert set(computed[group]) == {m.key for m in METRICS if m.group == group}, group
    for m in METRICS:
        value = computed[m.group][m.key]
        assert (isinstance(value, list) and len(value) == 3) == m.per_joint, m.column
    flat = flatten_metrics(computed)
    assert [c for c in flat if c not in ("controller", "law", "status", "message", "n_samples", "duration_s")] == [
        c for m in METRICS for c in m.columns()]


def test_the_run_summary_shows_the_table_rows_in_their_units():
    computed = {"PID": compute_metrics(make_record())}
    header, rows = summary_cells(computed)
    assert [row[0] for row in rows[1:]] == [m.summary.label() for m in SUMMARY_METRICS]
    rmse = next(row for row in rows if row[0] == "RMSE p total (mm)")
    assert float(rmse[1]) == pytest.approx(1e3 * computed["PID"]["cartesian"]["rmse_total"], rel=1e-3)


ISMC_SWEEP = f"""\
name: ismc_gains
base: {ROOT / 'scenarios' / 'paper_comparison.yaml'}
overrides: {{simulation.duration: 0.1}}
controllers: [PD-SMC, ISMC]
grid:
  phi: {{path: controllers.ISMC.gains.phi, values: [0.05, 0.1]}}
  Kp: {{path: controllers.ISMC.gains.Kp, values: [2500.0]}}
  K: {{paths: [controllers.PD-SMC.gains.K, controllers.ISMC.gains.K], values: [1.0]}}
  mixed: {{paths: [controllers.PD-SMC.gains.Kp, controllers.ISMC.gains.Kp], values: [1.0]}}
  payload: {{path: plant.parameters.payload, values: [0.0, 0.1]}}
  mn: {{path: robot.mn, values: [0.2]}}
"""


def ismc_sweep(tmp_path):
    base = (ROOT / "scenarios" / "paper_comparison.yaml").read_text()
    base = base.replace("controllers:\n", "controllers:\n  - {name: ISMC, law: ismc}\n", 1)
    (tmp_path / "base.yaml").write_text(base.replace("../modelica/", f"{ROOT / 'modelica'}/"))
    return sweep_from_text(ISMC_SWEEP.replace(str(ROOT / "scenarios" / "paper_comparison.yaml"),
                                              str(tmp_path / "base.yaml")), "s.yaml")


def test_sweep_axes_carry_the_units_their_law_or_plant_declares(tmp_path):
    sweep = ismc_sweep(tmp_path)
    units = {g.name: g.unit for g in get_law("ismc").gains}
    assert (units["phi"], units["Kp"]) == ("rad/s", "1/s²")  # ISMC's own, not PD-SMC's N·m and N·m/rad
    variables = plant_variables(sweep.scenario)
    label = {name: axis_label(sweep, name, variables) for name in ("phi", "Kp", "K", "mixed", "payload", "mn")}
    assert label["phi"] == "phi [rad/s] (controllers.ISMC.gains.phi)"
    assert label["Kp"] == "Kp [1/s²] (controllers.ISMC.gains.Kp)"
    assert label["K"].startswith("K [N·m] (")  # both laws declare N·m
    assert label["mixed"].startswith("mixed (")  # N·m/rad and 1/s²: no one unit
    assert label["payload"] == f"payload [{variables['payload'].unit}] (plant.parameters.payload)" and variables["payload"].unit == "kg"
    assert label["mn"].startswith("mn [kg] (")


def test_the_sweep_summary_columns_follow_the_table(tmp_path):
    sweep = ismc_sweep(tmp_path)
    text = summary_text(sweep, [])
    header = next(line for line in text.splitlines() if line.startswith("| controller"))
    labels = [m.sweep.label().replace("|", "\\|") for m in SWEEP_METRICS]  # Markdown escapes | in a cell
    assert header == "| " + " | ".join(["controller", "complete", "incomplete", "failed/lost", *labels]) + " |"
    assert [m.column for m in drawn_in("distributions")] == [
        "joint_rmse_total", "cartesian_rmse_total", "chattering_total_variation_total"]
