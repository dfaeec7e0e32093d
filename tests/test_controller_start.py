"""Controller starts: the paper's zero start and the bumpless one (τ(0) = the nominal gravity torque)."""
from pathlib import Path

import numpy as np
import pytest

from delta_cosim import DeltaGeometry, NominalModel
from delta_cosim.cosim import simulate
from delta_cosim.robot import inverse_kinematics
from delta_cosim.scenario import ScenarioError, load_scenario, scenario_from_text, with_overrides
from delta_cosim.trajectories import QuinticFlower

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"


def short(name: str, **overrides):
    return with_overrides(load_scenario(SCENARIOS / name), {"simulation.duration": 0.05, **overrides})


def gravity_at_reference_start(scenario):
    """Ĝ(θd(0)) from robot/dynamics and the trajectory's own start point (flower: r = R at φ = 0)."""
    geometry = DeltaGeometry.paper()
    flower = QuinticFlower(geometry, **scenario.trajectory.parameters())
    theta_d0 = inverse_kinematics(geometry, flower.sample(np.array([0.0])).p[0])
    return NominalModel(geometry).G(theta_d0)


def test_bumpless_pid_starts_with_the_nominal_gravity_torque():
    scenario = short("paper_comparison_fair_start.yaml")
    record = simulate(scenario, "PID")
    G = gravity_at_reference_start(scenario)
    assert np.all(np.abs(G) > 0.05)  # the arms do need holding
    np.testing.assert_allclose(record.signals["tau"][0], G, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(record.extra["start"]["initial_state"], G / 6250.0, rtol=1e-12)
    zero = simulate(short("paper_comparison.yaml"), "PID")
    np.testing.assert_array_equal(zero.signals["tau"][0], 0.0)  # the paper's start: τ(0) = 0
    # The fair start removes the sag: the first 50 ms track an order of magnitude better.
    assert np.abs(record.signals["e"]).max() < 0.1 * np.abs(zero.signals["e"]).max()


def test_bumpless_is_the_zero_start_for_laws_without_a_state_reaching_the_torque():
    fair, paper = short("paper_comparison_fair_start.yaml"), short("paper_comparison.yaml")
    for name in ("PD-SMC", "PD-ASMC"):
        np.testing.assert_array_equal(simulate(fair, name).signals["tau"], simulate(paper, name).signals["tau"])
    ismc = with_overrides(fair, {"controllers.PID.law": "ismc", "controllers.PID.gains": {}})
    assert simulate(ismc, "PID").extra["start"]["initial_state"] == pytest.approx([0.0] * 3, abs=1e-12)


def test_bumpless_without_an_integral_is_a_located_error():
    scenario = with_overrides(short("paper_comparison_fair_start.yaml"), {"controllers.PID.gains.KI": 0.0})
    with pytest.raises(ScenarioError, match=r"paper_comparison_fair_start\.yaml:\d+: controllers\[0\]\.start: .*KI > 0"):
        simulate(scenario, "PID")


def test_start_is_validated_by_the_schema():
    text = (SCENARIOS / "paper_comparison_fair_start.yaml").read_text().replace("start: bumpless  ", "start: warm  ", 1)
    with pytest.raises(ScenarioError, match=r"x\.yaml:\d+: controllers\[0\]\.start"):
        scenario_from_text(text, source="x.yaml", base_dir=SCENARIOS)
