"""Our FMUs in an importer we did not write: libcosim (Open Simulation Platform), whose FMI support
is Modelon's FMI Library. The same FMU driven by libcosim and by fmpy must give the same trajectory:
the XML is parsed, the functions are resolved and the calls are sequenced independently."""
import numpy as np
import pytest

from delta_cosim import DeltaGeometry, NominalModel
from delta_cosim.fmi import Instance

from cosim_helpers import require_extra

libcosim = require_extra("libcosimpy")
from libcosimpy.CosimExecution import CosimExecution  # noqa: E402
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level  # noqa: E402
from libcosimpy.CosimObserver import CosimObserver  # noqa: E402
from libcosimpy.CosimSlave import CosimLocalSlave  # noqa: E402

H, STEPS = 1e-3, 300
THETA0 = np.array([0.55, 0.45, 0.60])
OUTPUTS = ["theta[1]", "theta[2]", "theta[3]", "omega[1]", "omega[2]", "omega[3]", "p[1]", "p[2]", "p[3]"]


def start_values():
    """Start angles and a constant torque near the holding torque, so the robot stays in reach."""
    tau = NominalModel(DeltaGeometry.paper()).G(THETA0) * 0.9
    values = {f"theta0[{i + 1}]": THETA0[i] for i in range(3)}
    values.update({f"tau[{i + 1}]": tau[i] for i in range(3)})
    return values


def run_libcosim(fmu):
    log_output_level(CosimLogLevel.ERROR)
    execution = CosimExecution.from_step_size(step_size=int(round(H * 1e9)))  # ns
    index = execution.add_local_slave(local_slave=CosimLocalSlave(fmu_path=str(fmu), instance_name="plant"))
    refs = {v.name.decode(): v.reference for v in execution.slave_variables(index)}
    for name, value in start_values().items():
        execution.real_initial_value(index, refs[name], float(value))
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer=observer)
    assert execution.step(step_count=STEPS)
    return np.array(observer.last_real_values(slave_index=index, variable_references=[refs[n] for n in OUTPUTS]))


def run_fmpy(fmu):
    inst = Instance(fmu, start_values(), name="plant")
    for _ in range(STEPS):
        inst.step(H)
    out = inst.get(*OUTPUTS)
    inst.close()
    return out


@pytest.mark.parametrize("which", ["rigid_fmu", "lumped_fmu"])
def test_libcosim_runs_our_fmu_like_fmpy(which, request):
    fmu = request.getfixturevalue(which)
    ours, theirs = run_fmpy(fmu), run_libcosim(fmu)
    assert np.all(np.isfinite(theirs))
    assert np.max(np.abs(ours - theirs)) < 1e-12
    assert np.max(np.abs(theirs[:3] - THETA0)) > 1e-3  # the robot moved: the comparison is not trivial
