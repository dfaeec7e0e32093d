"""The FMI 2.0 interface of the plant FMUs: exports, state handling, lifecycle checks, ME, derivatives.

References: ``nm`` for the exports, a second run of the same FMU for replays, fmpy's CVODE for
Model Exchange, central finite differences for directional derivatives.
"""
import ctypes
import shutil
import subprocess
import zipfile

import fmpy
import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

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


def test_serialized_state_round_trips_into_another_instance(rigid_fmu):
    a = Instance(rigid_fmu, {**THETA0, **DOPRI}, name="a")
    run(a, 30)
    blob, t = a.fmu.serializeFMUstate(a.fmu.getFMUstate()), a.time
    expected = run(a, 40)
    b = Instance(rigid_fmu, name="b")  # different parameters: all come from the blob
    b.fmu.setFMUstate(b.fmu.deSerializeFMUstate(blob))
    b.time = t  # the same communication points, to the last bit
    assert np.array_equal(run(b, 40), expected)
    with pytest.raises(FMICallException):
        b.fmu.deSerializeFMUstate(blob[:-1])
    a.close()
    b.close()


def test_a_state_of_another_build_is_refused(rigid_fmu, lumped_fmu):
    rigid, log = messages_of(rigid_fmu)
    lumped = Instance(lumped_fmu)
    own = rigid.fmu.serializeFMUstate(rigid.fmu.getFMUstate())
    guid = rigid.md.guid.encode()
    other = guid[:-2] + (b"1" if guid[-2:-1] != b"1" else b"2") + b"}"
    other_build = own.replace(guid, other)  # same layout, another GUID
    assert other_build != own
    for blob in (other_build, lumped.fmu.serializeFMUstate(lumped.fmu.getFMUstate())):
        with pytest.raises(FMICallException):
            rigid.fmu.deSerializeFMUstate(blob)
    assert sum("not a state of this FMU" in message or "this FMU writes" in message for _, _, message in log) == 2
    rigid.close()
    lumped.close()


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


def messages_of(path, **kwargs):
    log = []
    inst = Instance(path, logger=lambda status, category, message: log.append((status, category, message)),
                       **kwargs)
    return inst, log


@pytest.mark.parametrize("misuse, fragment", [
    (lambda i: i.fmu.doStep(0.0, 1e-3), "fmi2DoStep must not be called in state Instantiated"),
    (lambda i: (i.initialize(), i.fmu.getReal([100000])), "unknown value reference 100000"),
    (lambda i: (i.initialize(), i.fmu.doStep(0.0, -1e-3)), "communicationStepSize = -0.001"),
    (lambda i: (i.initialize(), i.set(L=0.2)), "L can only be set before fmi2ExitInitializationMode"),
    (lambda i: (i.initialize(), i.set(**{"theta0[1]": 0.3})), "theta0[1] can only be set before fmi2ExitInitializationMode"),
    (lambda i: (i.initialize(), i.set(**{"theta[1]": 1.0})), "theta[1] is computed by the model"),
    (lambda i: i.set(solver=7), "solver = 7"),
    (lambda i: (i.initialize(), i.fmu.doStep(0.5, 1e-3)), "currentCommunicationPoint = 0.5"),
    (lambda i: i.fmu.setDebugLogging(True, ["noSuchCategory"]), "unknown log category"),
    (lambda i: (i.set_vector("theta0", [0.0, 0.0, 3.0]), i.initialize()), "no consistent start for these parameters"),
])
def test_wrong_use_returns_error_with_a_message_and_the_process_survives(rigid_fmu, misuse, fragment):
    inst, log = messages_of(rigid_fmu, initialize=False)
    with pytest.raises(FMICallException) as info:
        misuse(inst)
    assert "error" in str(info.value)
    assert any(status == 3 and category == "logStatusError" and fragment in message for status, category, message in log)
    inst.fmu.freeInstance()
    healthy = Instance(rigid_fmu)  # the process and the library still work
    healthy.step(1e-3)
    assert np.all(np.isfinite(outputs(healthy)))
    healthy.close()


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


def test_log_categories_reach_the_logger(rigid_fmu):
    inst, log = messages_of(rigid_fmu, initialize=False)
    inst.fmu.setDebugLogging(True, ["logEvents"])
    inst.initialize()
    inst.close()
    events = [m for _, category, m in log if category == "logEvents"]
    assert any("InitializationMode -> StepComplete" in m for m in events)


@pytest.mark.parametrize("name", ["rigid_fmu", "lumped_fmu"])
def test_model_exchange_with_cvode_agrees_with_co_simulation(name, request):
    path = request.getfixturevalue(name)
    result = fmpy.simulate_fmu(str(path), fmi_type="ModelExchange", solver="CVode", relative_tolerance=1e-10,
                               stop_time=0.3, output_interval=1e-3, start_values=THETA0,
                               output=["theta[1]", "theta[2]", "theta[3]"])
    inst = Instance(path, {**THETA0, **DOPRI})
    cs = []
    for _ in range(300):  # free fall: later, the lumped robot reaches a pose its forearms cannot close
        inst.step(1e-3)
        cs.append(inst.vector("theta"))
    inst.close()
    cs = np.array(cs)
    me = np.column_stack([result[f"theta[{k}]"] for k in (1, 2, 3)])[1:]
    assert np.max(np.abs(me - cs)) < 1e-6
    assert np.max(np.abs(cs[-1] - cs[0])) > 0.1


@pytest.mark.parametrize("name", ["rigid_fmu", "lumped_fmu"])
def test_directional_derivatives_match_finite_differences(name, request):
    inst = Instance(request.getfixturevalue(name), THETA0, kind="ModelExchange")
    fmu = inst.fmu
    fmu.enterContinuousTimeMode()
    der_vr = [d.variable.valueReference for d in inst.md.derivatives]
    state_vr = [d.variable.derivative.valueReference for d in inst.md.derivatives]
    tau_vr = inst.vr(["tau[1]", "tau[2]", "tau[3]"])
    nx = len(der_vr)
    x0 = np.zeros(nx)
    fmu.getContinuousStates(x0.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), nx)
    x0 += 0.01 * np.arange(nx)  # away from rest, so the velocity terms count too

    def derivatives(x, tau=np.zeros(3)):
        x = np.ascontiguousarray(x, dtype=float)
        fmu.setContinuousStates(x.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), nx)
        fmu.setReal(tau_vr, list(tau))
        return np.array(fmu.getReal(der_vr))

    eps = 1e-6
    for j, known in enumerate(state_vr + tau_vr):
        dx = eps * np.eye(nx)[j] if j < nx else np.zeros(nx)
        dtau = eps * np.eye(3)[j - nx] if j >= nx else np.zeros(3)
        central = (derivatives(x0 + dx, dtau) - derivatives(x0 - dx, -dtau)) / (2 * eps)
        derivatives(x0)
        ad = np.array(fmu.getDirectionalDerivative(der_vr, [known], [1.0]))
        # Central differences are good to ~1e-8 of the column's scale (rounding, eps^2 truncation).
        np.testing.assert_allclose(ad, central, rtol=1e-6, atol=1e-7 * max(1.0, np.abs(ad).max()))
    fmu.terminate()
    fmu.freeInstance()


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


@pytest.mark.parametrize("name", ["rigid_fmu", "lumped_fmu"])
def test_declared_dependencies_match_the_directional_derivatives(name, request):
    inst = Instance(request.getfixturevalue(name), THETA0)
    for _ in range(20):  # moving, so velocity couplings are non-zero
        inst.step(1e-3)
    md = inst.md
    knowns = [v for v in md.modelVariables if v.causality == "input"] + [d.variable.derivative for d in md.derivatives]
    for unknown in md.derivatives + md.outputs:
        declared = {v.name for v in unknown.dependencies}
        for known in knowns:
            value = inst.fmu.getDirectionalDerivative([unknown.variable.valueReference], [known.valueReference], [1.0])[0]
            if known.name not in declared:
                assert value == 0.0, f"{unknown.variable.name} depends on {known.name} but does not declare it"
    inst.close()
