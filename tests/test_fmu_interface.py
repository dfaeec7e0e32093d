"""The FMI 2.0 interface of the plant FMUs beyond the standard's tables: exports, replays, refused
values, tunable parameters, logging, output derivatives (the tables, directional derivatives,
serialized states and Model Exchange are in test_fmu_conformance.py).

References: ``nm`` for the exports, a second run of the same FMU for replays and parameter changes,
the state rates for the output derivatives.
"""
import shutil
import subprocess
import zipfile

import fmpy
import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from cosim_helpers import messages_of
from delta_cosim.fmi import Instance
from delta_cosim.fmi.check import FMI2_COMMON, FMI2_CS, FMI2_ME

THETA0 = {"theta0[1]": 0.2, "theta0[2]": 0.7, "theta0[3]": 0.4}
DOPRI = {"solver": 1, "rtol": 1e-10, "atol": 1e-12}
STATES = [f"{n}[{k}]" for n in ("theta", "omega", "p", "v") for k in (1, 2, 3)]
#: The plant effects an importer may change mid-run (FMI 2.0 §2.2.7, `tunable`), with a changed
#: value each; every other parameter (geometry, r, theta0, solver settings) stays fixed.
TUNABLE = {"payload": 0.3, "bv": 0.01, "tau_c": 0.005, "omega_s": 0.02, "tau_max": 2.0, "Jm": 1e-5, "N": 2.0}
TUNABLE_RIGID = {**TUNABLE, "alpha": 40.0}


def outputs(inst):
    return inst.get(*STATES, "residual")


def run(inst, steps, h=1e-3):
    """Outputs after each of ``steps`` communication steps, one row per step."""
    rows = []
    for _ in range(steps):
        inst.step(h)
        rows.append(outputs(inst))
    return np.array(rows)


@pytest.mark.skipif(shutil.which("nm") is None, reason="needs binutils' nm")
@pytest.mark.parametrize("name", ["rigid_fmu", "lumped_fmu"])
def test_binary_exports_exactly_the_fmi2_cs_and_me_functions(name, request, tmp_path):
    fmu = request.getfixturevalue(name)
    with zipfile.ZipFile(fmu) as z:
        library = next(n for n in z.namelist() if n.startswith("binaries/") and not n.endswith("/"))
        z.extract(library, tmp_path)
    listing = subprocess.run(["nm", "-D", "--defined-only", str(tmp_path / library)],
                             capture_output=True, text=True, check=True).stdout
    exported = {line.split()[-1] for line in listing.splitlines() if line.strip()}
    # All 44 functions, and nothing else: the generated model code stays private.
    assert exported == set(FMI2_COMMON + FMI2_CS + FMI2_ME)


@pytest.mark.parametrize("solver", [{}, DOPRI], ids=["rk4", "dopri"])
def test_get_set_state_replays_bit_identically(rigid_fmu, solver):
    inst = Instance(rigid_fmu, {**THETA0, **solver})
    run(inst, 20)
    state, t = inst.fmu.getFMUstate(), inst.time
    first = run(inst, 50)
    inst.fmu.setFMUstate(state)
    inst.time = t
    second = run(inst, 50)
    inst.fmu.freeFMUstate(state)
    inst.close()
    assert np.array_equal(first, second)
    assert np.max(np.abs(first[-1, :3] - first[0, :3])) > 1e-3


def test_two_instances_stay_independent(rigid_fmu):
    solo = Instance(rigid_fmu, THETA0, name="solo")
    expected = run(solo, 60)
    solo.close()
    a = Instance(rigid_fmu, THETA0, name="a")
    b = Instance(rigid_fmu, {**THETA0, "payload": 0.5, "bv": 0.1}, name="b")
    rows = []
    for _ in range(60):  # interleaved steps, different parameters and inputs
        b.set_vector("tau", [0.3, -0.2, 0.1])
        b.step(1e-3)
        a.step(1e-3)
        rows.append(outputs(a))
    assert np.array_equal(np.array(rows), expected)
    assert not np.allclose(outputs(b), expected[-1])
    a.close()
    b.close()


def test_reset_restores_start_values(rigid_fmu):
    md = fmpy.read_model_description(str(rigid_fmu))
    starts = {v.name: float(v.start) for v in md.modelVariables if v.causality in ("parameter", "input")}
    inst = Instance(rigid_fmu, {**THETA0, "payload": 0.4, "solver": 1})
    inst.set_vector("tau", [1.0, 2.0, 3.0])
    run(inst, 10)
    inst.fmu.reset()
    inst.time = 0.0
    inst.fmu.setupExperiment(startTime=0.0)
    inst.initialize()
    reals = [n for n, v in inst.variables.items() if n in starts and v.type == "Real"]
    np.testing.assert_array_equal(inst.get(*reals), [starts[n] for n in reals])
    assert inst.fmu.getInteger(inst.vr(["solver"])) == [int(starts["solver"])]
    np.testing.assert_array_equal(inst.vector("theta"), [starts[f"theta0[{k}]"] for k in (1, 2, 3)])
    inst.close()


ERROR, DISCARD = 3, 2  # fmi2Status


@pytest.mark.parametrize("misuse, status, fragment", [
    (lambda i: (i.initialize(), i.fmu.getReal([100000])), ERROR, "unknown value reference 100000"),
    (lambda i: (i.initialize(), i.fmu.doStep(0.0, -1e-3)), ERROR, "communicationStepSize = -0.001"),
    (lambda i: (i.initialize(), i.set(L=0.2)), ERROR, "L can only be set before fmi2ExitInitializationMode"),
    (lambda i: (i.initialize(), i.set(**{"theta0[1]": 0.3})), ERROR,
     "theta0[1] can only be set before fmi2ExitInitializationMode"),
    (lambda i: (i.initialize(), i.set(**{"theta[1]": 1.0})), ERROR, "theta[1] is computed by the model"),
    (lambda i: (i.initialize(), i.fmu.doStep(0.5, 1e-3)), ERROR, "currentCommunicationPoint = 0.5"),
    (lambda i: i.fmu.setDebugLogging(True, ["noSuchCategory"]), ERROR, "unknown log category"),
    (lambda i: (i.set_vector("theta0", [0.0, 0.0, 3.0]), i.initialize()), ERROR,
     "no consistent start for these parameters"),
    # Values a variable cannot take: fmi2Discard, as FMI 2.0 §2.2.7 prescribes for parameters.
    (lambda i: i.set(solver=7), DISCARD, "solver = 7 is outside its declared range [0, 1]"),
    (lambda i: i.set(n_substeps=0), DISCARD, "n_substeps = 0 is outside its declared range >= 1"),
    (lambda i: i.set(payload=-0.1), DISCARD, "payload = -0.1 is outside its declared range >= 0"),
    (lambda i: (i.initialize(), i.set(bv=-1.0)), DISCARD, "bv = -1 is outside its declared range >= 0"),
    (lambda i: i.set(rtol=0.0), DISCARD, "rtol = 0, must be > 0"),
    (lambda i: i.set(**{"tau[1]": float("nan")}), DISCARD, "tau[1] = nan, must be a finite number"),
])
def test_a_refused_call_returns_its_status_with_a_message_and_the_process_survives(rigid_fmu, misuse, status,
                                                                                   fragment):
    inst, log = messages_of(rigid_fmu, initialize=False)
    with pytest.raises(FMICallException) as info:
        misuse(inst)
    assert info.value.status == status
    category = {ERROR: "logStatusError", DISCARD: "logStatusDiscard"}[status]
    assert any(s == status and c == category and fragment in message for s, c, message in log), log
    inst.fmu.freeInstance()
    healthy = Instance(rigid_fmu)  # the process and the library still work
    healthy.step(1e-3)
    assert np.all(np.isfinite(outputs(healthy)))
    healthy.close()


def test_a_refused_value_is_not_taken(rigid_fmu):
    inst = Instance(rigid_fmu, THETA0)
    with pytest.raises(FMICallException):
        inst.set(payload=-1.0)
    np.testing.assert_array_equal(inst.get("payload"), [0.0])
    inst.close()


@pytest.mark.parametrize("name, tunable", [("rigid_fmu", TUNABLE_RIGID), ("lumped_fmu", TUNABLE)])
def test_plant_effects_are_tunable_and_the_rest_fixed(name, tunable, request):
    md = fmpy.read_model_description(str(request.getfixturevalue(name)))
    parameters = {v.name: v for v in md.modelVariables if v.causality == "parameter"}
    assert set(tunable) < set(parameters)
    for v in parameters.values():
        assert (v.variability, v.initial) == ("tunable" if v.name in tunable else "fixed", "exact"), v.name
    assert {"L", "l", "sB", "mn", "theta0[1]", "solver", "rtol"} <= {n for n, v in parameters.items()
                                                                     if v.variability == "fixed"}


@pytest.mark.parametrize("name, tunable", [("rigid_fmu", TUNABLE_RIGID), ("lumped_fmu", TUNABLE)])
def test_every_tunable_parameter_is_taken_between_communication_steps(name, tunable, request):
    inst = Instance(request.getfixturevalue(name), THETA0)
    inst.step(1e-3)
    inst.set(**tunable)
    np.testing.assert_array_equal(inst.get(*tunable), list(tunable.values()))
    inst.step(1e-3)
    assert np.all(np.isfinite(inst.get(*STATES)))
    inst.close()


def test_model_exchange_takes_a_tunable_parameter_in_event_mode_only(rigid_fmu):
    rates = [f"der({n})" for n in STATES]
    # The reference, made first (fmpy's logger proxy is one per process): payload from the start.
    # The start does not depend on the payload (theta0, omega = 0, p by kinematics, v = 0).
    reference = Instance(rigid_fmu, {**THETA0, "payload": 0.4}, kind="ModelExchange")
    inst, log = messages_of(rigid_fmu, parameters=THETA0, kind="ModelExchange")  # now in event mode
    before = inst.get(*rates)
    inst.set(payload=0.4)
    assert np.array_equal(inst.get(*STATES), reference.get(*STATES))
    assert np.array_equal(inst.get(*rates), reference.get(*rates))
    assert not np.array_equal(inst.get(*rates), before)
    inst.fmu.enterContinuousTimeMode()
    with pytest.raises(FMICallException):  # not while an integrator is between events
        inst.set(payload=0.1)
    assert any("tunable parameter payload can be changed" in m and "ContinuousTimeMode" in m for _, _, m in log)
    np.testing.assert_array_equal(inst.get("payload"), [0.4])
    inst.fmu.enterEventMode()
    inst.set(payload=0.0)
    np.testing.assert_array_equal(inst.get(*rates), before)
    for i in (inst, reference):
        i.close()


@pytest.mark.parametrize("solver", [{}, DOPRI], ids=["rk4", "dopri"])
def test_replay_across_a_mid_run_parameter_change_is_bit_identical(rigid_fmu, solver):
    # The parameters are part of the FMU state: restoring a state from before the change brings back
    # the old payload, and replaying the same change gives the same trajectory to the last bit.
    inst = Instance(rigid_fmu, {**THETA0, **solver})
    run(inst, 20)
    state, t = inst.fmu.getFMUstate(), inst.time

    def replay(change):
        inst.fmu.setFMUstate(state)
        inst.time = t
        np.testing.assert_array_equal(inst.get("payload", "bv"), [0.0, 0.0])
        rows = [run(inst, 10)]
        inst.set(**change)
        return np.vstack(rows + [run(inst, 40)])

    change = {"payload": 0.5, "bv": 0.02}
    first, second, unchanged = replay(change), replay(change), replay({})
    inst.fmu.freeFMUstate(state)
    inst.close()
    assert np.array_equal(first, second)
    assert np.array_equal(first[:10], unchanged[:10])
    assert np.max(np.abs(first[-1, :3] - unchanged[-1, :3])) > 1e-5


def test_values_set_before_a_refused_one_are_not_read_stale(rigid_fmu):
    # A second instance given only the accepted value is the reference. It is made first: fmpy's
    # logger proxy is one per process, so the last instance's logger receives the messages.
    rates = ["der(omega[1])", "der(omega[2])", "der(omega[3])"]
    b = Instance(rigid_fmu, THETA0)
    a, log = messages_of(rigid_fmu, parameters=THETA0)
    for inst in (a, b):
        inst.step(1e-3)
        before = inst.get(*rates)  # evaluated and cached by the FMU
    with pytest.raises(FMICallException):
        a.fmu.setReal(a.vr(["tau[1]", "theta[1]"]), [0.5, 0.0])  # tau[1] is taken, theta[1] refused
    b.set(**{"tau[1]": 0.5})
    assert np.array_equal(a.get(*rates), b.get(*rates))
    assert not np.array_equal(a.get(*rates), before)
    assert any("theta[1] is computed by the model" in message for _, _, message in log)
    a.close()
    b.close()


def test_wrong_guid_is_refused_at_instantiation(rigid_fmu):
    from fmpy.fmi2 import FMU2Slave

    md = fmpy.read_model_description(str(rigid_fmu))
    unzipdir = fmpy.extract(str(rigid_fmu))
    log = []
    slave = FMU2Slave(guid="{00000000-0000-0000-0000-000000000000}", unzipDirectory=unzipdir,
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="x")
    from delta_cosim.fmi.instance import fmi_callbacks

    with pytest.raises(Exception, match="Failed to instantiate"):
        slave.instantiate(callbacks=fmi_callbacks(lambda *m: log.append(m)))
    assert any("GUID" in message and md.guid in message for _, _, message in log)
    shutil.rmtree(unzipdir, ignore_errors=True)


@pytest.mark.parametrize("logging_on, categories, expected", [
    (False, None, set()),  # errors only, and there are none
    (True, None, {"logEvents"}),  # loggingOn at instantiation switches every category on
    (False, ["logEvents"], {"logEvents"}),  # fmi2SetDebugLogging(True, [logEvents]) after it
])
def test_log_categories_reach_the_logger(rigid_fmu, logging_on, categories, expected):
    from fmpy.fmi2 import FMU2Slave

    from delta_cosim.fmi import opened
    from delta_cosim.fmi.instance import fmi_callbacks, release_callbacks

    fmu = opened(rigid_fmu)
    log = []
    slave = FMU2Slave(guid=fmu.guid, unzipDirectory=fmu.unzipdir, modelIdentifier=fmu.model_description.coSimulation.modelIdentifier,
                      instanceName="x")
    callbacks = fmi_callbacks(lambda *m: log.append(m))
    slave.instantiate(callbacks=callbacks, loggingOn=logging_on)
    if categories:
        slave.setDebugLogging(True, categories)
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    slave.terminate()
    slave.fmi2FreeInstance(slave.component)  # (fmpy's freeInstance would unload the shared library)
    release_callbacks(callbacks)
    assert {category for _, category, _ in log} == expected
    assert not expected or any("InitializationMode -> StepComplete" in m for _, _, m in log)


@pytest.mark.parametrize("name", ["rigid_fmu", "lumped_fmu"])
def test_output_derivatives_are_the_rates(name, request):
    # theta is a state in both FMUs; p is a state of the rigid one but forward kinematics in the
    # lumped one, where its rate comes from the directional derivative along the state rates.
    inst = Instance(request.getfixturevalue(name), THETA0)
    for _ in range(5):
        inst.step(1e-3)
    vr = inst.vr(["theta[1]", "theta[2]", "theta[3]", "p[1]", "p[2]", "p[3]"])
    rates = inst.fmu.getRealOutputDerivatives(vr, [1] * 6)
    np.testing.assert_allclose(rates, inst.get("omega[1]", "omega[2]", "omega[3]", "v[1]", "v[2]", "v[3]"),
                               rtol=1e-12, atol=1e-14)
    inst.close()


def test_variable_communication_steps_reach_the_same_state(rigid_fmu):
    even = Instance(rigid_fmu, {**THETA0, **DOPRI})
    uneven = Instance(rigid_fmu, {**THETA0, **DOPRI})
    run(even, 100, 1e-3)
    for h in [1e-3, 3e-3, 0.5e-3, 2.5e-3, 3e-3] * 10:  # 100 ms in uneven pieces
        uneven.step(h)
    np.testing.assert_allclose(outputs(uneven)[:12], outputs(even)[:12], rtol=0, atol=1e-8)
    even.close()
    uneven.close()
