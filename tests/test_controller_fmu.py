"""Controller FMUs (``law export``) and the reference FMU: FMUs that fmpy validates and runs alone,
whose outputs equal what our master computes from the same generated C and the same samples."""
import subprocess
import sys

import fmpy
import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

from cosim_helpers import Slave
from delta_cosim.control import get_law
from delta_cosim.export.controller import CONTROLLER_INPUTS, export_law
from delta_cosim.export.reference import export_reference
from delta_cosim.fmu_build.builder import MODELICA_DIR
from delta_cosim.fmi.check import check_fmu
from delta_cosim.scenario import load_scenario

LAWS = ["pid", "pd-smc", "pd-asmc", "ismc"]
DT = 1e-3


@pytest.fixture(scope="module")
def controller_fmus(tmp_path_factory):
    out = tmp_path_factory.mktemp("controllers")
    return {name: export_law(get_law(name), out, dt=DT) for name in LAWS}


@pytest.mark.parametrize("name", LAWS)
def test_controller_fmu_tau_equals_the_masters_compiled_law(controller_fmus, name):
    """50 samples of random inputs: τ, S and the law state of the FMU are bit-identical to the kernel's."""
    kernel = get_law(name).compile(dt=DT)
    slave = Slave(controller_fmus[name])
    rng = np.random.default_rng(7)
    buffers = [kernel.theta, kernel.dtheta, kernel.theta_d, kernel.dtheta_d, kernel.ddtheta_d]
    try:
        for n in range(50):
            for (port, _, _, _), buffer in zip(CONTROLLER_INPUTS, buffers):
                buffer[:] = 0.5 + 0.1 * rng.standard_normal(3)
                slave.set(**{port: buffer})
            kernel()
            assert np.array_equal(slave.get("tau"), kernel.tau)
            assert np.array_equal(slave.get("S"), kernel.S)
            slave.fmu.doStep(n * DT, DT)
            kernel.state[:] = kernel.state_next
            assert np.array_equal(slave.get("state"), kernel.state)
        assert np.any(slave.get("tau") != 0)
    finally:
        slave.close()


def test_controller_fmu_state_round_trip(controller_fmus):
    """Get, serialize, step on, deserialize and set: the PID then repeats the same τ sequence."""
    slave = Slave(controller_fmus["pid"], start={"theta_d": 0.1})
    try:
        for n in range(5):
            slave.fmu.doStep(n * DT, DT)
        blob = slave.fmu.serializeFMUstate(slave.fmu.getFMUstate())
        first = []
        for n in range(5, 10):
            slave.set(theta_d=0.1)
            first.append(slave.get("tau"))
            slave.fmu.doStep(n * DT, DT)
        slave.fmu.setFMUstate(slave.fmu.deSerializeFMUstate(blob))
        again = []
        for n in range(5, 10):
            slave.set(theta_d=0.1)
            again.append(slave.get("tau"))
            slave.fmu.doStep(n * DT, DT)
        assert np.array_equal(first, again)
        assert not np.array_equal(first[0], first[-1])  # the integral moved: the state is really restored
    finally:
        slave.close()


@pytest.mark.parametrize("name", LAWS)
def test_controller_fmu_passes_fmu_check_and_validation(controller_fmus, name):
    """fmpy's validation, and ``fmu check``, which recognises a controller: XML, ranges, every FMI 2.0
    Co-Simulation function exported, the controller's ports, a smoke run at its period."""
    fmu = controller_fmus[name]
    assert validate_fmu(str(fmu)) == []
    verdicts = check_fmu(fmu)
    assert [v.check for v in verdicts] == ["archive", "xml", "ranges", "exports", "ports", "smoke"]
    assert all(v.ok for v in verdicts), [str(v) for v in verdicts if not v.ok]
    by_check = {v.check: v for v in verdicts}
    assert "controller FMU" in by_check["ports"].message and "34 required" in by_check["exports"].message
    md = fmpy.read_model_description(str(fmu))
    assert md.coSimulation is not None and md.modelExchange is None
    assert md.defaultExperiment.stepSize == str(DT) or float(md.defaultExperiment.stepSize) == DT


def test_pid_fmu_simulated_by_fmpy_alone_matches_the_closed_form(controller_fmus):
    """fmpy's own simulate_fmu with a constant error e: τ_n = Kp·e + KI·(n·dt·e) (Kd·ė = 0)."""
    e = 0.01
    gains = get_law("pid").default_gains()
    result = fmpy.simulate_fmu(str(controller_fmus["pid"]), stop_time=0.02, step_size=DT, output_interval=DT,
                               start_values={"theta_d[1]": e}, output=["tau[1]", "state[1]"])
    n = np.rint(result["time"] / DT)
    # fmpy records after each step: the held τ of the sample at t_(n-1), the state after it
    expected_tau = gains["Kp"] * e + gains["KI"] * np.maximum(n - 1, 0) * DT * e
    assert np.allclose(result["tau[1]"], expected_tau, rtol=1e-12, atol=0)
    assert np.allclose(result["state[1]"], n * DT * e, rtol=1e-12, atol=0)


def test_controller_fmu_parameters_tunable_where_safe(controller_fmus):
    slave = Slave(controller_fmus["pd-smc"], start={"theta_d": 0.01})
    try:
        slave.fmu.doStep(0.0, DT)
        before = slave.get("tau")
        slave.fmu.setReal([slave.vr["K[1]"]], [2.0])  # a gain: tunable between steps
        slave.set(theta_d=0.01)
        assert slave.get("tau")[0] - before[0] == pytest.approx(1.0)  # K·sign(S) went from 1 to 2 N·m
        with pytest.raises(FMICallException):
            slave.fmu.setReal([slave.vr["dt"]], [2e-3])  # the period: fixed
        with pytest.raises(FMICallException):
            slave.fmu.setReal([slave.vr["Kd[1]"]], [0.0])  # Kd divides: must stay > 0
        with pytest.raises(FMICallException):
            slave.fmu.doStep(DT, 2 * DT)  # one sample per step of dt
    finally:
        slave.close()


def test_law_export_from_a_scenario_carries_its_gains_and_period(tmp_path):
    yaml = tmp_path / "s.yaml"
    yaml.write_text(f"name: s\nplant: {{modelica: {MODELICA_DIR / 'DeltaRobotRigid.mo'}}}\ntrajectory: {{T: 2.0}}\n"
                    "simulation: {h: 0.001, controller_period: 0.002, duration: 0.1}\n"
                    "controllers:\n  - {name: Mine, law: pd-smc, gains: {Kp: 100.0, Kd: 5.0, K: 0.5}}\n")
    out = tmp_path / "out"
    done = _cli("law", "export", "pd-smc", "--scenario", str(yaml), "--controller", "Mine", "--out", str(out))
    assert done.returncode == 0, done.stderr
    md = fmpy.read_model_description(str(out / "Mine.fmu"))
    start = {v.name: float(v.start) for v in md.modelVariables if v.start is not None}
    assert (start["Kp[2]"], start["Kd[3]"], start["K[1]"], start["dt"]) == (100.0, 5.0, 0.5, 0.002)


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "delta_cosim", *args], capture_output=True, text=True)


@pytest.mark.parametrize("args, says", [
    (["law", "export", "pid", "--gains", "Kp=375", "Kd=7.5"], "gain 'KI' is missing from --gains"),
    (["law", "export", "pid", "--gains", "Kp"], "write NAME=VALUE"),
    (["law", "export", "pid", "--out", "/proc/no/such"], "cannot write the FMU pid.fmu to /proc/no/such"),
])
def test_law_export_bad_input_is_one_line(args, says):
    if "--out" not in args:
        args = [*args, "--out", "/tmp"]
    done = _cli(*args)
    assert done.returncode == 2
    assert says in done.stderr and len(done.stderr.strip().splitlines()) == 1


def test_reference_fmu_gives_the_masters_samples(tmp_path):
    """At the grid times the FMU's outputs are the master's reference, bit for bit; between two grid
    times the linear interpolation of its neighbours."""
    from delta_cosim.cosim.preparation import build_geometry, build_grid, build_trajectory, sample_reference

    scenario = load_scenario("scenarios/paper_comparison.yaml")
    trajectory = build_trajectory(scenario, build_geometry(scenario))
    grid = build_grid(scenario, trajectory)
    sample = sample_reference(scenario, trajectory, grid)
    fmu = export_reference(sample, grid.h, tmp_path)
    assert validate_fmu(str(fmu)) == []
    slave = Slave(fmu)
    try:
        rows = [np.concatenate([slave.get(n) for n in ("theta_d", "theta_dot_d", "theta_ddot_d", "p_d")])]
        for n in range(300):
            slave.fmu.doStep(n * grid.h, grid.h)
            rows.append(np.concatenate([slave.get(n) for n in ("theta_d", "theta_dot_d", "theta_ddot_d", "p_d")]))
        master = np.hstack([sample.theta, sample.dtheta, sample.ddtheta, sample.p])[:301]
        assert np.array_equal(np.array(rows), master)
        slave.fmu.doStep(300 * grid.h, grid.h / 2)
        assert np.allclose(slave.get("theta_d"), (sample.theta[300] + sample.theta[301]) / 2, rtol=0, atol=1e-15)
    finally:
        slave.close()
