"""The FMI importer (``delta_cosim.fmi``): the one port resolver and its named plant layout, the
instance's by-name API (types, time, messages), and that run and ``fmu check`` read a map alike.

References: the FMU's own variable names and units, central differences of the recorded position
for its velocity, exact integer step counting for time, and the foreign FMU's own brake.
"""
import numpy as np
import pytest

from cosim_helpers import FOREIGN_PORTS, scenario_for
from delta_cosim.cosim import prepare, simulate
from delta_cosim.fmi import FMU, Instance
from delta_cosim.fmi.check import check_ports
from delta_cosim.records import SIGNALS
from delta_cosim.report.timeseries import csv_header
from delta_cosim.scenario import PortMap, with_overrides

JOINTS = (1, 2, 3)


def test_the_layout_names_each_output_slice_with_its_variables_and_unit(rigid_fmu, foreign_fmu):
    ours = FMU(rigid_fmu).resolve(PortMap(), lambda field: "here")
    assert ours.output_signals == ("theta", "omega", "p")  # velocity is not read unless mapped
    assert [(o.slice.start, o.slice.stop, o.unit) for o in ours.outputs] == [(0, 3, "rad"), (3, 6, "rad/s"), (6, 9, "m")]
    assert ours.output_names == tuple(f"{n}[{k}]" for n in ("theta", "omega", "p") for k in JOINTS)
    md_units = {v.name: v.unit for v in FMU(rigid_fmu).model_description.modelVariables}
    assert all(md_units[name] == output.unit for output in ours.outputs for name in output.names)
    foreign = FMU(foreign_fmu).resolve(scenario_for(foreign_fmu, FOREIGN_PORTS).plant.ports, lambda field: "here")
    assert foreign.output_signals == ("theta", "omega") and foreign.position is None and foreign.n_out == 6
    assert foreign.output_names[3:] == tuple(f"joint_rate_{k}" for k in JOINTS)


def test_a_mapped_velocity_output_is_recorded_as_v_with_its_unit(rigid_fmu):
    scenario = scenario_for(rigid_fmu, "  ports: {velocity: auto}\n")
    fast, slow = (simulate(scenario, "PID", engine=engine) for engine in ("c", "python"))
    assert fast.extra["engine"] == "c" and np.array_equal(fast.v, slow.v)
    # v is the platform velocity: the central difference of the recorded position agrees with it,
    # once the first 50 ms (the start transient of the stiff closed-loop constraints) are past.
    h = float(fast.t[1] - fast.t[0])
    central = (fast.p[2:] - fast.p[:-2]) / (2 * h)
    assert np.abs(fast.v).max() > 0.05
    np.testing.assert_allclose(central[50:], fast.v[51:-1], rtol=0, atol=1e-4 * np.abs(fast.v).max())
    header = csv_header(fast)
    assert header[-3:] == ["v_1 (m/s)", "v_2 (m/s)", "v_3 (m/s)"] and SIGNALS["v"].unit == "m/s"
    assert "v" not in simulate(scenario_for(rigid_fmu), "PID").signals


@pytest.mark.parametrize("engine", ["c", "python"])
def test_divergence_names_the_mapped_fmu_variable(foreign_fmu, engine):
    scenario = with_overrides(scenario_for(foreign_fmu, FOREIGN_PORTS), {"simulation.limits.omega": 1e-6})
    record = simulate(scenario, "PID", engine=engine)
    assert record.status == "incomplete"
    assert "|joint_rate_" in record.message and "(simulation.limits.omega)" in record.message
    assert "omega[" not in record.message


def test_fmu_check_resolves_a_port_map_as_a_run_does(rigid_fmu, lumped_fmu):
    for path in (rigid_fmu, lumped_fmu):
        fmu = FMU(path)
        for ports in (PortMap(), PortMap(velocity="auto"), PortMap(position=None, start_velocity=None)):
            verdict, layout = check_ports(fmu, ports)
            assert verdict.ok and layout == fmu.resolve(ports, lambda field: "here")
            assert f"({', '.join(layout.roles)})" in verdict.message
    scenario = scenario_for(rigid_fmu)
    prep = prepare(scenario)
    try:
        assert check_ports(prep.plant, scenario.plant.ports)[1] == prep.layout
    finally:
        prep.close()


def test_a_boolean_parameter_is_set_as_a_boolean(foreign_fmu):
    start = {f"q_start_{k}": 0.3 for k in JOINTS}
    free, held = Instance(foreign_fmu, start), Instance(foreign_fmu, {**start, "brake": True})
    for _ in range(20):
        free.step(1e-3)
        held.step(1e-3)
    names = [f"joint_angle_{k}" for k in JOINTS]
    assert held.fmu.getBoolean(held.vr(["brake"])) == [True]
    np.testing.assert_array_equal(held.get(*names), [0.3, 0.3, 0.3])  # braked: gravity moves nothing
    assert np.abs(free.get(*names) - 0.3).max() > 1e-6
    free.close()
    held.close()
    # The plant path sets it the same way: a braked plant stays at its start angles.
    record = simulate(scenario_for(foreign_fmu, FOREIGN_PORTS, parameters="brake: true"), "PID", engine="python")
    assert np.array_equal(record.theta, np.repeat(record.theta[:1], len(record.t), axis=0))


def test_time_is_counted_in_steps_not_accumulated(rigid_fmu):
    inst = Instance(rigid_fmu)
    accumulated = 0.0
    for _ in range(1000):
        inst.step(1e-3)
        accumulated += 1e-3
    assert inst.time == 1.0 and accumulated != 1.0  # 1000 additions of 1e-3 drift; n·h does not
    inst.step(5e-4)  # a new step size counts on from where the last one ended
    assert inst.time == 1.0005
    inst.close()


def test_each_instance_receives_its_own_fmu_messages(rigid_fmu):
    logs = {"a": [], "b": []}
    a, b = (Instance(rigid_fmu, name=n, logger=lambda s, c, m, n=n: logs[n].append(m)) for n in ("a", "b"))
    with pytest.raises(Exception):
        a.set(**{"theta[1]": 1.0})  # an output: refused, with a message to a's logger only
    assert any("theta[1] is computed by the model" in m for m in logs["a"]) and not logs["b"]
    assert "theta[1] is computed by the model" in a.last_message()
    a.close()
    b.close()
