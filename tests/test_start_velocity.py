"""A run that starts the plant moving: θ̇(0) = θ̇d(0) + ``plant.initial_velocity_offset``.

References: the package's nominal dynamics (``delta_cosim.robot``, PHYSICS.md §3) integrated with
scipy's ``solve_ivp`` from the recorded start state, the YAML text itself for line numbers, and
the FMU's modelDescription.xml edited with ElementTree for a declared range.
"""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from delta_cosim import DeltaGeometry, NominalModel
from delta_cosim.cli import main
from delta_cosim.cosim import simulate
from delta_cosim.fmi.check import check_fmu, load_port_map
from delta_cosim.scenario import ScenarioError, scenario_from_text

from cosim_helpers import edited_fmu, FOREIGN_PORTS, line_of, one_line_error, scenario_for, scenario_text, set_attributes, write

#: rad/s; large enough that one step of h = 1 ms moves the joints by ~1e-3 rad, far above tolerances.
OFFSET = [1.0, -0.5, 0.3]
#: Tight Dormand–Prince in the FMU, so its step error is far below the comparison tolerance.
TIGHT = "solver: 1, rtol: 1.0e-12, atol: 1.0e-12"


def moving(offset=OFFSET) -> str:
    """The ``plant:`` lines that set the start-velocity offset (indented as scenario_text wants)."""
    return f"  initial_velocity_offset: [{', '.join(map(str, offset))}]\n"


@pytest.mark.parametrize("plant", ["lumped_fmu", "rigid_fmu"])
def test_record_starts_at_the_reference_velocity_plus_offset(plant, request):
    rec = simulate(scenario_for(request.getfixturevalue(plant), moving(), duration=0.002), "PID")
    # Set as a parameter and returned by the FMU's state output unchanged: exact, not approximate.
    np.testing.assert_array_equal(rec.dtheta[0], rec.dtheta_d[0] + OFFSET)
    np.testing.assert_array_equal(rec.theta[0], rec.theta_d[0])  # the angles keep their own start


def test_first_step_from_a_moving_start_matches_the_nominal_dynamics(lumped_fmu):
    # The lumped FMU is the nominal model (same geometry, r = 2/3, no payload, no friction), so
    # one step from the recorded start under the recorded (held) torque must match an independent
    # integration of M θ̈ + C θ̇ + G = τ. Both integrators are held to 1e-12 relative on states of
    # order 1 over h = 1 ms and the FMU's DAE form equals M, C, G up to rounding (PHYSICS.md §3),
    # so their end states may differ by a few 1e-12: 1e-11 rad (rad/s) is that with margin.
    scenario = scenario_for(lumped_fmu, moving(), duration=0.002, parameters=TIGHT)
    rec = simulate(scenario, "PID")
    model, h = NominalModel(DeltaGeometry.paper()), rec.t[1] - rec.t[0]
    rhs = lambda t, x: np.concatenate([x[3:], model.forward_dynamics(x[:3], x[3:], rec.tau[0])])  # noqa: E731
    sol = solve_ivp(rhs, (0.0, h), np.concatenate([rec.theta[0], rec.dtheta[0]]), method="DOP853",
                    rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(rec.theta[1], sol.y[:3, -1], rtol=0, atol=1e-11)
    np.testing.assert_allclose(rec.dtheta[1], sol.y[3:, -1], rtol=0, atol=1e-11)
    # The PID's derivative term brakes the moving start at once, yet every joint moves by more than
    # 1e6 times the tolerance: the comparison resolves the start velocity.
    assert np.abs(rec.theta[1] - rec.theta[0]).min() > 1e-5


def test_nonzero_offset_on_an_fmu_without_start_velocities_is_a_located_error(tmp_path, capsys, foreign_fmu):
    text = scenario_text(foreign_fmu, FOREIGN_PORTS + moving([0.0, 0.2, 0.0]), duration=0.01)
    for command in (["run", str(write(tmp_path, text)), "--out", str(tmp_path / "out")],
                    ["scenario", "check", str(write(tmp_path, text))]):
        err = one_line_error(capsys, command)  # exit code 2, one line
        assert f"s.yaml:{line_of(text, 'initial_velocity_offset')}: plant.initial_velocity_offset" in err
        assert "plant.ports.start_velocity" in err and "leave the offset zero" in err
    assert not (tmp_path / "out").exists()  # refused before anything ran


def test_zero_offset_on_an_fmu_without_start_velocities_runs_as_before(foreign_fmu):
    before = simulate(scenario_for(foreign_fmu, FOREIGN_PORTS, duration=0.01), "PID")
    zero = simulate(scenario_for(foreign_fmu, FOREIGN_PORTS + moving([0.0, 0.0, 0.0]), duration=0.01), "PID")
    assert zero.complete
    np.testing.assert_array_equal(zero.theta, before.theta)
    np.testing.assert_array_equal(zero.dtheta[0], [0.0, 0.0, 0.0])  # the foreign FMU's own start


@pytest.mark.parametrize("value", ["[0.1, 0.2]", "[0.1, 0.2, 0.3, 0.4]", "0.1"])
def test_schema_rejects_an_offset_that_is_not_three_numbers(value):
    text = scenario_text("plant.fmu", f"  initial_velocity_offset: {value}\n")
    with pytest.raises(ScenarioError) as info:
        scenario_from_text(text, source="s.yaml")
    assert f"s.yaml:{line_of(text, 'initial_velocity_offset')}: plant.initial_velocity_offset" in str(info.value)


def test_start_velocities_are_checked_against_the_declared_range(tmp_path, capsys, lumped_fmu):
    bounded = edited_fmu(lumped_fmu, tmp_path / "bounded.fmu",
                         lambda root: set_attributes(root, "omega0[1]", min="-0.5", max="0.5"))
    text = scenario_text(bounded, moving())
    err = one_line_error(capsys, ["scenario", "check", str(write(tmp_path, text))])
    assert f"s.yaml:{line_of(text, 'initial_velocity_offset')}: start velocity 1" in err
    assert "for 'omega0[1]' (-0.5 ≤ omega0[1] ≤ 0.5" in err


def test_fmu_check_covers_start_velocity_when_mapped(tmp_path, rigid_fmu, foreign_fmu):
    ours = {v.check: v for v in check_fmu(rigid_fmu)}["ports"]
    assert ours.ok and "start_velocity" in ours.message  # found by default, as the master does
    wrong = write(tmp_path, "start_velocity: ['theta[1]', 'theta[2]', 'theta[3]']\n", "ports.yaml")
    verdict = {v.check: v for v in check_fmu(rigid_fmu, load_port_map(wrong))}["ports"]
    assert not verdict.ok and "start_velocity: 'theta[1]' is a Real output, need a Real parameter" in verdict.message
    off = write(tmp_path, "start_velocity: null\n", "off.yaml")
    assert "start_velocity" not in {v.check: v for v in check_fmu(rigid_fmu, load_port_map(off))}["ports"].message
    foreign = write(tmp_path, "plant:\n" + FOREIGN_PORTS, "foreign.yaml")
    verdict = {v.check: v for v in check_fmu(foreign_fmu, load_port_map(foreign))}["ports"]
    assert verdict.ok and "start_velocity" not in verdict.message  # it has none: nothing to check
