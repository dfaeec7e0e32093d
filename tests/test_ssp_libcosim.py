"""An independent master agrees with ours: libcosim (Open Simulation Platform) runs the SSP archive
``scenario export`` writes (plant, controller and reference FMUs), and its trajectories equal our
master's with ``simulation.coupling: jacobi`` to rounding, for all three of the paper's laws.

libcosim's fixed-step algorithm steps every FMU from t_n, then passes each one's outputs on: the
controller's τ computed from y(t_n) reaches the plant for [t_(n+1), t_(n+2)]. That is our Jacobi
coupling; our default (Gauss–Seidel) applies it at once, and differs measurably.
"""
import numpy as np
import pytest

from cosim_helpers import scenario_text
from delta_cosim.cosim import simulate
from delta_cosim.export.ssp import export_ssp

libcosim = pytest.importorskip("libcosimpy", reason="libcosimpy comes with the test extra")
from libcosimpy.CosimEnums import CosimVariableType  # noqa: E402
from libcosimpy.CosimExecution import CosimExecution  # noqa: E402
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level  # noqa: E402
from libcosimpy.CosimObserver import CosimObserver  # noqa: E402

STEPS = 300
#: Gains stable under both couplings: the paper's, but Kd = 3.75 N·m·s/rad for the PID, whose
#: Kd = 7.5 diverges within 40 ms under Jacobi coupling (see the README).
STABLE_CONTROLLERS = """\
controllers:
  - {name: PID, law: pid, gains: {Kp: 375.0, KI: 6250.0, Kd: 3.75}}
  - {name: PD-SMC, law: pd-smc, gains: {Kp: 375.0, Kd: 7.5, K: 1.0}}
  - {name: PD-ASMC, law: pd-asmc, gains: {Kp: 375.0, Kd: 7.5, beta: 4.0, delta: 2.0, K: 1.0, phi: 1.0}}
"""
SIGNALS = {"theta": ("plant", "theta"), "dtheta": ("plant", "omega"), "tau": ("plant", "tau")}




def run_libcosim(archive):
    """Our records' θ, θ̇ and the plant's torque input, as libcosim steps the SSP: {signal: (N+1, 3)}."""
    log_output_level(CosimLogLevel.ERROR)
    execution = CosimExecution.from_ssp_file(str(archive))
    index = {info.name.decode(): info.index for info in execution.slave_infos()}
    refs = {name: {v.name.decode(): v.reference for v in execution.slave_variables(i)} for name, i in index.items()}
    observer = CosimObserver.create_time_series(buffer_size=STEPS + 1)
    execution.add_observer(observer)
    wanted = [(element, f"{base}[{j}]") for element, base in SIGNALS.values() for j in (1, 2, 3)]
    for element, name in wanted:
        observer.start_time_series(index[element], refs[element][name], CosimVariableType.REAL)
    assert execution.step(STEPS)
    out = {}
    for signal, (element, base) in SIGNALS.items():
        columns = []
        for j in (1, 2, 3):
            steps, _, values = observer.time_series_real_samples(index[element], refs[element][f"{base}[{j}]"], 0, STEPS + 1)
            columns.append(np.asarray(values)[np.argsort(steps)])
        out[signal] = np.stack(columns, axis=1)
    return out


@pytest.fixture(scope="module")
def ssp_runs(rigid_fmu, tmp_path_factory):
    from delta_cosim.scenario import scenario_from_text

    folder = tmp_path_factory.mktemp("ssp")
    runs = {}
    for coupling in ("gauss-seidel", "jacobi"):
        text = scenario_text(rigid_fmu, duration=STEPS * 1e-3).split("controllers:")[0] + STABLE_CONTROLLERS
        text = text.replace("duration:", f"coupling: {coupling}, duration:")
        runs[coupling] = scenario_from_text(text, source=f"{coupling}.yaml")
    return runs, folder


@pytest.mark.parametrize("controller", ["PID", "PD-SMC", "PD-ASMC"])
def test_libcosim_runs_the_ssp_as_our_jacobi_master(ssp_runs, controller):
    scenarios, folder = ssp_runs
    theirs = run_libcosim(export_ssp(scenarios["jacobi"], controller, folder / f"{controller}.ssp"))
    ours = simulate(scenarios["jacobi"], controller)
    seidel = simulate(scenarios["gauss-seidel"], controller)
    assert ours.status == seidel.status == "complete"
    n = len(theirs["theta"])
    assert n >= STEPS
    for signal in ("theta", "dtheta"):
        assert np.max(np.abs(theirs[signal] - ours.signals[signal][:n])) <= 1e-10, signal
    # libcosim samples the plant's torque input after the step that used it: its row k is our row k − 1.
    assert np.max(np.abs(theirs["tau"][1:] - ours.signals["tau"][:n - 1])) <= 1e-10
    # Our default coupling is not what libcosim does: the comparison can tell them apart.
    assert np.max(np.abs(theirs["theta"] - seidel.signals["theta"][:n])) > 1e-9
    assert np.max(np.abs(ours.signals["theta"][-1] - ours.signals["theta"][0])) > 1e-3  # the robot moved


def test_libcosim_agrees_at_a_controller_period_of_two_steps(rigid_fmu, tmp_path):
    """The controller FMU steps every 2 ms (its step-size hint in the SSP, libcosim's decimation), the
    plant every 1 ms: the plant gets each τ one controller period late, as our Jacobi master does."""
    from delta_cosim.scenario import scenario_from_text

    text = scenario_text(rigid_fmu, duration=STEPS * 1e-3, period=0.002).split("controllers:")[0] + STABLE_CONTROLLERS
    scenario = scenario_from_text(text.replace("duration:", "coupling: jacobi, duration:"), source="period.yaml")
    theirs = run_libcosim(export_ssp(scenario, "PD-ASMC", tmp_path / "period.ssp"))
    ours = simulate(scenario, "PD-ASMC")
    n = len(theirs["theta"])
    assert ours.status == "complete" and n >= STEPS
    assert np.max(np.abs(theirs["theta"] - ours.signals["theta"][:n])) <= 1e-10
    assert np.array_equal(ours.signals["tau"][1], ours.signals["tau"][2])  # held over the 2 ms period
