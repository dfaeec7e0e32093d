"""FMI 3.0 plants (``fmu build --fmi 3``): the same Modelica source and the same glue as the FMI 2.0
plants, behind an FMI 3.0 layer. fmpy (its own FMI 3.0 binding) validates and simulates them, and
they give the FMI 2.0 plants' trajectories in Co-Simulation and Model Exchange."""
import re
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.fmi3 import FMU3Slave
from fmpy.validation import validate_fmu

from delta_cosim import DeltaGeometry, NominalModel

THETA0 = np.array([0.55, 0.45, 0.60])
OUTPUTS = ["theta[1]", "theta[2]", "theta[3]", "omega[1]", "omega[2]", "omega[3]", "p[1]", "p[2]", "p[3]"]


def start_values():
    """Start angles and a constant torque near the holding torque, so the robot moves but stays in reach."""
    tau = NominalModel(DeltaGeometry.paper()).G(THETA0) * 0.9
    return {**{f"theta0[{i + 1}]": THETA0[i] for i in range(3)}, **{f"tau[{i + 1}]": tau[i] for i in range(3)}}


@pytest.mark.parametrize("which", ["rigid", "lumped"])
@pytest.mark.parametrize("interface", ["CoSimulation", "ModelExchange"])
def test_fmi3_plant_gives_the_fmi2_trajectory(which, interface, request):
    fmu2, fmu3 = request.getfixturevalue(f"{which}_fmu"), request.getfixturevalue(f"{which}_fmu3")
    runs = [fmpy.simulate_fmu(str(f), stop_time=0.3, step_size=1e-3, output_interval=1e-3, fmi_type=interface,
                              start_values=start_values(), output=OUTPUTS) for f in (fmu2, fmu3)]
    assert fmpy.read_model_description(str(fmu3)).fmiVersion == "3.0"
    assert len(runs[0]) == len(runs[1]) == 301
    for name in OUTPUTS:
        assert np.max(np.abs(runs[0][name] - runs[1][name])) <= 1e-12
    assert abs(runs[1]["theta[1]"][-1] - THETA0[0]) > 1e-3  # it moved: the comparison is not trivial


@pytest.mark.parametrize("which", ["rigid_fmu3", "lumped_fmu3"])
def test_fmi3_plant_validates_and_exports_every_fmi3_function(which, request):
    fmu = request.getfixturevalue(which)
    assert validate_fmu(str(fmu)) == []
    # The functions fmpy's own FMI 3.0 header declares: a list independent of ours.
    header = (Path(fmpy.__file__).parent / "c-code" / "fmi3Functions.h").read_text()
    names = re.findall(r"FMI3_Export\s+\w+TYPE\s+(fmi3\w+);", header)
    assert len(names) > 70
    import ctypes
    library = Path(fmpy.extract(str(fmu))) / "binaries" / fmpy.platform_tuple / f"{Path(fmu).stem}.so"
    lib = ctypes.CDLL(str(library))
    assert [n for n in names if not hasattr(lib, n)] == []


def test_fmi3_plant_state_round_trip(rigid_fmu3):
    md = fmpy.read_model_description(str(rigid_fmu3))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slave = FMU3Slave(guid=md.guid, unzipDirectory=fmpy.extract(str(rigid_fmu3)), modelIdentifier="DeltaRobotRigid",
                      instanceName="p")
    slave.instantiate()
    for name, value in start_values().items():
        slave.setFloat64([vr[name]], [value])
    slave.enterInitializationMode(startTime=0.0)
    slave.exitInitializationMode()
    out = [vr[n] for n in OUTPUTS[:3]]
    for n in range(10):
        slave.doStep(n * 1e-3, 1e-3)
    saved = slave.serializeFMUState(slave.getFMUState())
    for n in range(10, 20):
        slave.doStep(n * 1e-3, 1e-3)
    later = slave.getFloat64(out)
    slave.setFMUState(slave.deserializeFMUState(saved))
    for n in range(10, 20):
        slave.doStep(n * 1e-3, 1e-3)
    assert slave.getFloat64(out) == later
    assert slave.getFloat64([vr["time"]]) == [pytest.approx(0.02)]
    slave.terminate()
    slave.freeInstance()


@pytest.mark.parametrize("engine", ["c", "python"])
def test_master_drives_an_fmi3_plant_as_the_fmi2_one(rigid_fmu, rigid_fmu3, engine):
    """The same scenario and port map on the FMI 2.0 and the FMI 3.0 build of the rigid plant: both
    master loops give the same records (the two builds share their equations and solvers)."""
    from cosim_helpers import scenario_for
    from delta_cosim.cosim import simulate

    scenario = scenario_for(rigid_fmu)
    for controller in ("PID", "PD-ASMC"):
        two = simulate(scenario, controller, engine=engine)
        three = simulate(scenario, controller, plant=rigid_fmu3, engine=engine)
        assert two.status == three.status == "complete"
        for name, values in two.signals.items():
            assert np.max(np.abs(values - three.signals[name])) <= 1e-12, name
        assert np.max(np.abs(three.signals["theta"][-1] - three.signals["theta"][0])) > 1e-3


@pytest.mark.parametrize("which", ["rigid_fmu3", "lumped_fmu3"])
def test_fmu_check_accepts_fmi3_plants(which, request):
    from delta_cosim.fmi.check import check_fmu

    verdicts = check_fmu(request.getfixturevalue(which))
    assert all(v.ok for v in verdicts), [str(v) for v in verdicts if not v.ok]
    assert "required FMI 3.0 functions" in {v.check: v for v in verdicts}["exports"].message
