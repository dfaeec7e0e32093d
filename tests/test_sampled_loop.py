"""The sampled-data joint loop (``law margins``): limits against the Jury criterion, the plant FMU's
linearisation against the rigid-body inertia, and stable/unstable verdicts against the co-simulation."""
from pathlib import Path

import numpy as np
import pytest

from delta_cosim import DeltaGeometry, NominalModel, inverse_kinematics
from delta_cosim.cli import main
from delta_cosim.control import get_law
from delta_cosim.control.sampled import fmu_plant, inertia_plant, largest_stable_period, linear_law, without_state
from delta_cosim.control.sampled_margins import SampledLoop, hardest_pose

PAPER = Path(__file__).resolve().parents[1] / "scenarios" / "paper_comparison.yaml"


def test_sampled_pd_limit_is_the_jury_bound_of_the_lightest_mode():
    """PD on θ̈ = M⁻¹τ with the torque held: per mode of inertia m the characteristic polynomial
    z² − (2 − a − b/2)z + (1 − a + b/2), a = Kd·T/m, b = Kp·T²/m, has P(−1) = 4 − 2a, so the loop is
    stable up to T = 2m/Kd of the lightest mode: the smallest eigenvalue of M, not its diagonal."""
    geometry = DeltaGeometry.paper()
    nominal = NominalModel(geometry)
    theta = inverse_kinematics(geometry, np.array([0.0, 0.0, -0.30]))
    M = nominal.M(theta)
    law = get_law("pid")
    pd = without_state(lambda T: linear_law(law, theta, T, nominal=nominal))  # the PID's PD part
    limit = largest_stable_period(inertia_plant(M, "coupled"), pd)
    assert limit == pytest.approx(2 * np.linalg.eigvalsh(M).min() / 7.5, abs=2e-6)
    assert largest_stable_period(inertia_plant(np.diag(np.diag(M)), "diag"), pd) == pytest.approx(
        2 * M[0, 0] / 7.5, abs=2e-6)
    assert limit < 0.65 * 2 * M[0, 0] / 7.5  # the coupled limit is far below the decoupled one


def _rigid_inertia(geometry, theta):
    """M of the rigid plant from its kinetic energy (PHYSICS.md §4), ṗ = Jθ̇ and Ėi = di θ̇i:
    (Ia + mab L²/3)·I + (mp + mab)·JᵀJ + (mab/6)·(DᵀJ + JᵀD), D = [d1 d2 d3]."""
    from delta_cosim.robot.kinematics import jacobian, upper_arm_derivative

    J = np.asarray(jacobian(geometry, theta))
    D = np.column_stack([np.asarray(upper_arm_derivative(geometry, i, theta[i]), float).ravel() for i in range(3)])
    g = geometry
    return ((g.mb / 3 + g.mc + g.mab / 3) * g.L**2 * np.eye(3) + (g.mn + g.mab) * J.T @ J
            + g.mab / 6 * (D.T @ J + J.T @ D))


def _paper_prepared(h, duration=0.3, period=None):
    from delta_cosim.cosim.preparation import prepare
    from delta_cosim.scenario import load_scenario, with_overrides

    scenario = with_overrides(load_scenario(PAPER), {
        "simulation.h": h, "simulation.controller_period": period or h, "simulation.duration": duration,
        "output.figures": False})
    return scenario, prepare(scenario)


def test_fmu_linearisation_has_the_rigid_plant_inertia():
    _, prep = _paper_prepared(0.001)
    try:
        theta = inverse_kinematics(prep.geometry, np.array([0.02, -0.01, -0.31]))
        plant = fmu_plant(prep, theta, prep.nominal.G(theta))
    finally:
        prep.close()
    np.testing.assert_allclose(np.linalg.inv(plant.inverse_inertia), _rigid_inertia(prep.geometry, theta), rtol=2e-3)
    # The FMU step map is the exact discretisation at multiples of h.
    Phi, Gamma = plant.discretise(0.003)
    np.testing.assert_allclose(Phi, np.linalg.matrix_power(plant.Phi_h, 3), atol=1e-12)


def test_period_verdict_agrees_with_the_paper_run():
    """Stable/unstable from the linearised plant FMU at the trajectory's hardest pose against whether the
    paper scenario's PID run stays bounded, for controller periods around the limit (h = 0.25 ms)."""
    from delta_cosim.cosim import simulate
    from delta_cosim.scenario import with_overrides

    scenario, prep = _paper_prepared(0.00025)
    try:
        law, nominal = get_law("pid"), prep.nominal
        _, theta, _ = hardest_pose(nominal, prep.reference.theta[::40], prep.grid.t[::40])
        plant = fmu_plant(prep, theta, nominal.G(theta))
    finally:
        prep.close()
    gains = scenario.controller("PID").gains
    verdicts = {}
    for T in (0.0005, 0.001, 0.00125, 0.0015, 0.002, 0.003):
        predicted = SampledLoop(plant, lambda t: linear_law(law, theta, t, gains, nominal), T).stable
        record = simulate(with_overrides(scenario, {"simulation.controller_period": T}), "PID")
        bounded = record.complete and np.abs(record.signals["e"]).max() < 0.01
        verdicts[T] = (predicted, bounded)
    assert all(p == b for p, b in verdicts.values()), verdicts
    assert verdicts[0.001] == (True, True) and verdicts[0.00125] == (False, False)  # the limit lies between


def test_cli_margins_from_scenario_names_figures_by_pose_and_period(tmp_path, capsys):
    out = tmp_path / "figs"
    assert main(["law", "margins", "pid", "--scenario", str(PAPER), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "verdict (plant FMU at the hardest pose" in text and "stable at T = 1 ms" in text
    assert "+ coupling: the full M(θ*)" in text
    assert main(["law", "margins", "pid", "--period", "0.002", "--pose", "0.02", "0", "-0.3", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "UNSTABLE at T = 2 ms" in text
    names = sorted(p.name for p in out.iterdir())
    assert names == ["pid_p0.000_0.000_-0.300_T1ms_bode.png", "pid_p0.000_0.000_-0.300_T1ms_nyquist.png",
                     "pid_p0.020_0.000_-0.300_T2ms_bode.png", "pid_p0.020_0.000_-0.300_T2ms_nyquist.png"]
    assert main(["law", "margins", "pid", "--scenario", str(PAPER), "--period", "0.0015"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not an integer multiple of the scenario's h = 0.001 s" in err
    assert "paper_comparison.yaml:" in err
