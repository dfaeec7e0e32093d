"""Disturbances: joint torques and platform forces, as pulses, steps and sines. A force on the platform
reaches the joints as Jᵀ(θ)·F, checked against virtual work with a Jacobian from finite differences
of the forward kinematics; both master loops apply it bit for bit alike; runs record it."""
import json
import math

import numpy as np
import pytest

from delta_cosim import DeltaGeometry, forward_kinematics, inverse_kinematics
from delta_cosim.cosim import run, simulate
from delta_cosim.cosim.manipulators import DisturbanceSchedule
from delta_cosim.cosim.platform_force import PlatformForce
from delta_cosim.robot import jacobian
from delta_cosim.scenario import Disturbance, ScenarioError, with_overrides

from cosim_helpers import scenario_for

GEO = DeltaGeometry.paper()


def fd_jacobian(theta, eps=1e-6):
    """∂p/∂θ by central differences of the forward kinematics (independent of J = A⁻¹B)."""
    return np.column_stack([(forward_kinematics(GEO, theta + eps * e) - forward_kinematics(GEO, theta - eps * e)) / (2 * eps)
                            for e in np.eye(3)])


def test_platform_force_is_jacobian_transpose_by_virtual_work():
    rng = np.random.default_rng(3)
    points = np.column_stack([rng.uniform(-0.08, 0.08, 20), rng.uniform(-0.08, 0.08, 20), rng.uniform(-0.36, -0.24, 20)])
    kernel = PlatformForce(GEO, np.zeros((1, 3)))
    for p in points:
        theta = inverse_kinematics(GEO, p)
        F = rng.normal(size=3) * 10.0
        kernel.table[0] = F
        u = np.zeros(3)
        kernel.add(0, theta, u)
        J = fd_jacobian(theta)
        dtheta = rng.normal(size=3)
        # virtual work: the force's power on the platform equals the torques' power on the joints
        assert F @ (J @ dtheta) == pytest.approx(u @ dtheta, rel=1e-7, abs=1e-9)
        np.testing.assert_allclose(u, J.T @ F, rtol=1e-7, atol=1e-9)
        np.testing.assert_allclose(u, jacobian(GEO, theta).T @ F, rtol=1e-12, atol=1e-13)


def test_schedule_tabulates_steps_sines_and_forces():
    h, n = 0.001, 100
    events = [Disturbance(shape="step", time=0.02, joint=1, value=0.3),
              Disturbance(shape="sine", time=0.05, joint=2, value=0.2, frequency=25.0, phase=0.5, duration=0.02),
              Disturbance(time=0.01, force=(1.0, -2.0, 3.0), duration=0.01)]
    sched = DisturbanceSchedule(events, n, h)
    assert np.all(sched.torque[:20, 0] == 0) and np.all(sched.torque[20:, 0] == 0.3)
    k = np.arange(50, 70)
    np.testing.assert_array_equal(sched.torque[50:70, 1], 0.2 * np.sin(2 * math.pi * 25.0 * (k - 50) * h + 0.5))
    assert not sched.torque[70:, 1].any() and not sched.torque[:50, 1].any()
    assert np.all(sched.force[10:20] == [1.0, -2.0, 3.0]) and not sched.force[20:].any() and not sched.force[:10].any()
    edges = set(np.flatnonzero(sched.edges))
    assert {20} <= edges and set(range(50, 71)) <= edges and set(range(10, 21)) <= edges
    assert not edges & (set(range(21, 50)) | set(range(71, 101)))


@pytest.mark.parametrize("entry, message", [
    ({"time": 0.1, "joint": 1, "value": 1.0}, "a pulse needs its duration"),
    ({"time": 0.1, "joint": 1, "force": [0, 0, 1], "duration": 0.1}, "give either joint and value"),
    ({"shape": "sine", "time": 0.1, "joint": 1, "value": 1.0}, "a sine needs frequency"),
    ({"shape": "step", "time": 0.1, "joint": 1, "value": 1.0, "duration": 0.2}, "a step lasts to the end"),
])
def test_bad_disturbances_are_located_errors(lumped_fmu, entry, message):
    with pytest.raises(ScenarioError, match=r"disturbances\[0\]: " + message):
        with_overrides(scenario_for(lumped_fmu), {"disturbances": [entry]})


FORCES = {"disturbances": [
    {"shape": "step", "time": 0.05, "force": [0.0, 0.0, -4.0]},
    {"shape": "sine", "time": 0.1, "force": [3.0, 0.0, 0.0], "frequency": 20.0, "duration": 0.1},
    {"shape": "sine", "time": 0.02, "joint": 3, "value": 0.1, "frequency": 40.0},
    {"time": 0.15, "joint": 1, "value": 0.2, "duration": 0.02}]}


def test_both_loops_apply_platform_forces_bit_for_bit(lumped_fmu):
    from delta_cosim.cosim.master import run_controller
    from delta_cosim.cosim.preparation import prepare

    prep = prepare(with_overrides(scenario_for(lumped_fmu), {**FORCES, "simulation.controller_period": 0.002}))
    try:
        for index in range(3):
            slow, fast = run_controller(prep, index, engine="python"), run_controller(prep, index, engine="c")
            assert (slow.extra["engine"], fast.extra["engine"]) == ("python", "c")
            for name, values in slow.signals.items():
                assert np.array_equal(values, fast.signals[name]), name
    finally:
        prep.close()


def test_a_run_records_the_applied_force_and_its_joint_torques(lumped_fmu, tmp_path):
    scenario = with_overrides(scenario_for(lumped_fmu), FORCES)
    record = simulate(scenario, "PD-ASMC")
    calm = simulate(scenario_for(lumped_fmu), "PD-ASMC")
    F = record.force
    assert np.all(F[:50] == 0) and np.all(F[50:100] == [0.0, 0.0, -4.0])
    # the applied torque at each step is Jᵀ at the plant's angles of that step, plus the joint terms
    joint = DisturbanceSchedule(scenario.disturbances, len(record.t) - 1, 0.001).torque
    expected = joint + np.einsum("nji,nj->ni", jacobian(GEO, record.theta), F)
    np.testing.assert_allclose(record.tau_dist, expected, rtol=1e-12, atol=1e-14)
    # pushing the platform down: a step force pulls the arms' error (the law rejects it only partly)
    assert np.abs(record.e[60:100]).max() > 3 * np.abs(calm.e[60:100]).max()
    result = run(scenario, tmp_path, controllers=["PD-ASMC"])
    summary = json.loads((tmp_path / "summary.json").read_text())
    listed = summary["metadata"]["disturbances"]
    assert listed[0] == {"shape": "step", "start_s": 0.05, "end_s": None, "force_N": [0.0, 0.0, -4.0]}
    assert summary["controllers"]["PD-ASMC"]["disturbance"]["max_abs_force"] == pytest.approx(5.0, rel=1e-3)
    assert "force (0, 0, -4) N on the platform, step from t = 0.05 s" in (tmp_path / "summary.md").read_text()
    header = (tmp_path / "PD-ASMC.csv").read_text().splitlines()[0]
    assert "tau_dist_1 (N*m)" in header and "force_3 (N)" in header
    assert result.status == "complete"
