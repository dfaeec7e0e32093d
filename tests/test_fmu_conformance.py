"""FMI 2.0 conformance of the plant FMUs, read against the standard.

The core is the standard's own tables of which function may be called in which state (FMI 2.0
§3.2.3 for Model Exchange, §4.2.4 for Co-Simulation), transcribed below. Every function is called in
every state that the FMU can be in, on each FMU (rigid and lumped), each interface and each solver,
in a separate process (``tests/fixtures/fmi2_cells.py``, ctypes on the binary): a call the table
allows returns fmi2OK (fmi2Discard for a status the FMU cannot give), a call it forbids returns
fmi2Error with a message naming the function, and the instance still answers afterwards.

Then what the tables cannot say: non-finite and out-of-range times, the directional derivatives
(after initialization and the initialization Jacobian) against central finite differences and
against the dependencies the model description declares, serialized FMU states, and Model Exchange
(integrated by fmpy's CVODE) against Co-Simulation.
"""
import ctypes
import json
import subprocess
import sys
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from cosim_helpers import messages_of
from delta_cosim.fmi import Instance, opened

OK, DISCARD, ERROR = 0, 2, 3  # fmi2Status
THETA0 = {"theta0[1]": 0.2, "theta0[2]": 0.7, "theta0[3]": 0.4}
DOPRI = {"solver": 1, "rtol": 1e-10, "atol": 1e-12}
CELLS_DRIVER = Path(__file__).with_name("fixtures") / "fmi2_cells.py"

# The standard's tables. x: allowed; a digit: allowed under the standard's condition of that number
# (conditions on single variables, see SETTABLE below; 7 and 8: "values for debugging only");
# .: not allowed. Columns are the standard's, less those this FMU never enters: start/end (no
# instance; tested by GetVersion, GetTypesPlatform and Instantiate), fatal, and for Co-Simulation
# stepInProgress, stepFailed and stepCanceled (fmi2DoStep is synchronous and never discards).
MODEL_EXCHANGE = """
                                  Instantiated InitializationMode EventMode ContinuousTimeMode Terminated Error
fmi2SetDebugLogging               x x x x x x
fmi2FreeInstance                  x x x x x x
fmi2SetupExperiment               x . . . . .
fmi2EnterInitializationMode       x . . . . .
fmi2ExitInitializationMode        . x . . . .
fmi2Terminate                     . . x x . .
fmi2Reset                         x x x x x x
fmi2GetReal                       . 2 x x x 7
fmi2GetInteger                    . 2 x x x 7
fmi2GetBoolean                    . 2 x x x 7
fmi2GetString                     . 2 x x x 7
fmi2SetReal                       1 3 4 5 . .
fmi2SetInteger                    1 3 4 . . .
fmi2SetBoolean                    1 3 4 . . .
fmi2SetString                     1 3 4 . . .
fmi2GetFMUstate                   x x x x x 7
fmi2SetFMUstate                   x x x x x x
fmi2FreeFMUstate                  x x x x x x
fmi2SerializedFMUstateSize        x x x x x x
fmi2SerializeFMUstate             x x x x x x
fmi2DeSerializeFMUstate           x x x x x x
fmi2GetDirectionalDerivative      . x x x x 7
fmi2EnterEventMode                . . x x . .
fmi2NewDiscreteStates             . . x . . .
fmi2EnterContinuousTimeMode       . . x . . .
fmi2CompletedIntegratorStep       . . . x . .
fmi2SetTime                       . . 8 x . .
fmi2SetContinuousStates           . . . x . .
fmi2GetEventIndicators            . x x x x 7
fmi2GetContinuousStates           . x x x x 7
fmi2GetDerivatives                . x x x x 7
fmi2GetNominalsOfContinuousStates x . x x x 7
"""
CO_SIMULATION = """
                                  Instantiated InitializationMode StepComplete Terminated Error
fmi2SetDebugLogging               x x x x x
fmi2FreeInstance                  x x x x x
fmi2SetupExperiment               x . . . .
fmi2EnterInitializationMode       x . . . .
fmi2ExitInitializationMode        . x . . .
fmi2Terminate                     . . x . .
fmi2Reset                         x x x x x
fmi2GetReal                       . 2 x x 7
fmi2GetInteger                    . 2 x x 7
fmi2GetBoolean                    . 2 x x 7
fmi2GetString                     . 2 x x 7
fmi2SetReal                       1 3 6 . .
fmi2SetInteger                    1 3 6 . .
fmi2SetBoolean                    1 3 6 . .
fmi2SetString                     1 3 6 . .
fmi2GetFMUstate                   x x x x 7
fmi2SetFMUstate                   x x x x x
fmi2FreeFMUstate                  x x x x x
fmi2SerializedFMUstateSize        x x x x x
fmi2SerializeFMUstate             x x x x x
fmi2DeSerializeFMUstate           x x x x x
fmi2GetDirectionalDerivative      . x x x 7
fmi2SetRealInputDerivatives       x x x . .
fmi2GetRealOutputDerivatives      . . x x 7
fmi2DoStep                        . . x . .
fmi2CancelStep                    . . . . .
fmi2GetStatus                     . . x x .
fmi2GetRealStatus                 . . x x .
fmi2GetIntegerStatus              . . x x .
fmi2GetBooleanStatus              . . x x .
fmi2GetStringStatus               . . x x .
"""
#: The conditions of fmi2SetXXX, by the tables' numbers: the kinds of variable the standard allows
#: to be set there (§2.2.7). 1 and 3: initial="exact" (parameters) or, 3, inputs; the FMU takes
#: inputs under 1 too (their start values; importers set them before initialization). 4 and 6:
#: inputs and tunable parameters; 5: continuous inputs and continuous-time states.
SETTABLE = {"1": {"fixed", "tunable", "input", "integer"}, "3": {"fixed", "tunable", "input", "integer"},
            "4": {"tunable", "input"}, "5": {"input", "state"}, "6": {"tunable", "input"}}
#: Condition 8 of the Model Exchange table (fmi2SetTime in Event Mode) holds for pure discrete-time
#: FMUs only, which these are not.
PURE_DISCRETE_TIME = "8"
#: Which variable (by kind) each probe of fmi2GetReal/fmi2SetReal uses; condition 2 (outputs,
#: states and derivatives) is the standard's minimum, the FMU gives parameters and inputs too.
KINDS = {"fixed": "L", "tunable": "payload", "input": "tau[1]", "state": "theta[1]", "derivative": "der(theta[1])"}
#: The status queries: the kinds the FMU answers (fmi2OK) and one it cannot give (fmi2Discard).
STATUS_PROBES = {
    "fmi2GetStatus": {"fmi2DoStepStatus": DISCARD},
    "fmi2GetRealStatus": {"fmi2LastSuccessfulTime": OK, "fmi2DoStepStatus": DISCARD},
    "fmi2GetIntegerStatus": {"fmi2DoStepStatus": DISCARD},
    "fmi2GetBooleanStatus": {"fmi2Terminated": OK, "fmi2PendingStatus": DISCARD},
    "fmi2GetStringStatus": {"fmi2PendingStatus": DISCARD},
}


def parse_table(text: str) -> tuple[list[str], dict[str, list[str]]]:
    """(states, {function: cells}) of one of the tables above."""
    header, *rows = text.strip().splitlines()
    return header.split(), {name: cells for name, *cells in (row.split() for row in rows)}


def probes(function: str) -> dict[str, str | None]:
    """The calls made of ``function``: probe name -> variable kind or status kind (None: plain call)."""
    if function in ("fmi2GetReal", "fmi2SetReal"):
        return {f"{function}:{k}": k for k in (*KINDS, "output")}
    if function in ("fmi2GetInteger", "fmi2SetInteger"):
        return {f"{function}:integer": "integer"}
    if function in STATUS_PROBES:
        return {f"{function}:{k}": k for k in STATUS_PROBES[function]}
    return {function: None}


def expected(function: str, cell: str, argument: str | None) -> int:
    """The status the standard's cell asks of one probe (None: a void function, allowed there)."""
    if function == "fmi2FreeInstance" and cell != ".":
        return None
    if cell == "." or (function == "fmi2SetTime" and cell == PURE_DISCRETE_TIME):
        return ERROR
    if function.startswith("fmi2Set") and function[7:] in ("Real", "Integer") and cell in SETTABLE:
        return OK if argument in SETTABLE[cell] else ERROR
    if function in STATUS_PROBES:
        return STATUS_PROBES[function][argument]
    return OK


def expectations(interface: str) -> dict[tuple[str, str], int]:
    """{(state, probe): status} for every function of both tables in every state of ``interface``:
    the other interface's functions are refused everywhere."""
    states, own = parse_table(MODEL_EXCHANGE if interface == "ModelExchange" else CO_SIMULATION)
    _, other = parse_table(CO_SIMULATION if interface == "ModelExchange" else MODEL_EXCHANGE)
    table = {**{f: ["."] * len(states) for f in other}, **own}
    return {(state, probe): expected(function, cells[k], argument)
            for function, cells in table.items() for k, state in enumerate(states)
            for probe, argument in probes(function).items()}


def cells_config(path: Path, interface: str, solver: int, cells) -> dict:
    """The driver's input for one FMU, interface and solver (see tests/fixtures/fmi2_cells.py)."""
    fmu = opened(path)
    md, unzipdir = fmu.model_description, fmu.unzipdir
    variables = {v.name: v for v in md.modelVariables}
    output = next(v for v in md.modelVariables if v.causality == "output" and v.initial == "calculated"
                  and v.name not in {d.variable.derivative.name for d in md.derivatives})
    vr = {kind: variables[name].valueReference for kind, name in KINDS.items()}
    vr.update(output=output.valueReference, integer=variables["solver"].valueReference)
    start = Instance(path, THETA0, kind="ModelExchange")
    x = list(start.get(*(d.variable.derivative.name for d in md.derivatives)))
    theta1 = start.get("theta[1]")[0]
    start.close()
    values = {"fixed": float(variables["L"].start), "tunable": 0.0, "input": 0.0, "state": theta1,
              "derivative": 0.0, "output": 0.0, "integer": solver}
    setup = [(variables[n].valueReference, v) for n, v in THETA0.items()] + [(vr["integer"], solver)]
    iface = md.modelExchange if interface == "ModelExchange" else md.coSimulation
    library = Path(unzipdir) / "binaries" / fmpy.platform / (iface.modelIdentifier + fmpy.sharedLibraryExtension)
    return {"library": str(library), "guid": md.guid, "type": 0 if interface == "ModelExchange" else 1,
            "setup": setup, "vr": vr, "values": values, "x": x, "nx": len(x), "cells": cells}


@pytest.mark.parametrize("interface, solver", [("CoSimulation", 0), ("CoSimulation", 1), ("ModelExchange", 0),
                                               ("ModelExchange", 1)], ids=["cs-rk4", "cs-dopri", "me-rk4", "me-dopri"])
@pytest.mark.parametrize("name", ["rigid_fmu", "lumped_fmu"])
def test_every_function_in_every_state_answers_as_the_standard_tables_say(name, interface, solver, request):
    # (The Model Exchange interface does not use the solver; it is set all the same, as importers may.)
    want = expectations(interface)
    cells = [["StartAndEnd", p] for p in ("fmi2GetVersion", "fmi2GetTypesPlatform", "fmi2Instantiate")]
    cells += [list(cell) for cell in want]
    config = cells_config(request.getfixturevalue(name), interface, solver, cells)
    run = subprocess.run([sys.executable, str(CELLS_DRIVER), json.dumps(config)], capture_output=True, text=True,
                         timeout=120)
    results = [json.loads(line) for line in run.stdout.splitlines()]
    assert run.returncode == 0 and len(results) == len(cells), (
        f"the process ended (code {run.returncode}) after {len(results)} of {len(cells)} calls, in "
        f"{cells[len(results)] if len(results) < len(cells) else 'its exit'}: {run.stderr[-2000:]}")
    assert [r["status"] for r in results[:3]] == ["2.0", "default", OK]
    wrong = [f"{r['probe']} in {r['state']}: {r['status']}, the table says {want[r['state'], r['probe']]}"
             f" ({r['message']})" for r in results[3:] if r["status"] != want[r["state"], r["probe"]]]
    assert not wrong, "\n".join(wrong)
    # A refused call says which function and why; the instance still answers after every call.
    unnamed = [f"{r['probe']} in {r['state']}: {r['message']!r}" for r in results[3:]
               if r["status"] == ERROR and r["probe"].split(":")[0] not in r["message"]]
    assert not unnamed, "\n".join(unnamed)
    assert all(r["alive"] == OK for r in results[3:] if r["probe"] != "fmi2FreeInstance")


def test_non_finite_times_are_refused_and_the_clock_stays_checked(rigid_fmu):
    inst, log = messages_of(rigid_fmu, initialize=False)
    for start, stop in ((float("nan"), None), (float("inf"), None), (0.0, float("nan")), (1.0, 0.5)):
        with pytest.raises(FMICallException) as info:
            inst.fmu.setupExperiment(startTime=start, stopTime=stop)
        assert info.value.status == ERROR
    inst.fmu.setupExperiment(startTime=0.0)
    inst.initialize()
    for t, h in ((float("nan"), 1e-3), (float("inf"), 1e-3), (0.0, float("nan")), (0.0, float("inf"))):
        with pytest.raises(FMICallException) as info:
            inst.fmu.doStep(t, h)
        assert info.value.status == ERROR
    with pytest.raises(FMICallException):  # the communication-point check is still on
        inst.fmu.doStep(123.0, 1e-3)
    assert "currentCommunicationPoint = 123" in log[-1][2]
    inst.step(1e-3)
    np.testing.assert_array_equal(inst.fmu.getRealStatus(fmpy.fmi2.fmi2LastSuccessfulTime), 1e-3)
    assert sum("must be a finite time" in m for _, _, m in log) == 6
    assert sum("must be finite and > 0" in m for _, _, m in log) == 2
    inst.close()
    me, log = messages_of(rigid_fmu, kind="ModelExchange")
    me.fmu.enterContinuousTimeMode()
    with pytest.raises(FMICallException):
        me.fmu.setTime(float("nan"))
    assert "fmi2SetTime: time = nan, must be a finite time" in log[-1][2]
    me.close()


def test_a_step_past_the_stop_time_is_refused(rigid_fmu):
    inst, log = messages_of(rigid_fmu, initialize=False)
    inst.fmu.setupExperiment(startTime=0.0, stopTime=2e-3)
    inst.initialize()
    inst.step(1e-3)
    inst.step(1e-3)  # ends at the stop time: allowed
    with pytest.raises(FMICallException) as info:
        inst.fmu.doStep(2e-3, 1e-3)
    assert info.value.status == ERROR and "past the stop time" in log[-1][2]
    inst.close()


def _ad_and_central(inst, unknowns, knowns, read, write, eps=1e-6):
    """For each known: (AD column from fmi2GetDirectionalDerivative, central difference of ``read``)."""
    columns = []
    for known in knowns:
        base = inst.get(known)[0]
        ad = np.array(inst.fmu.getDirectionalDerivative(inst.vr(unknowns), inst.vr([known]), [1.0]))
        write(known, base + eps)
        plus = read()
        write(known, base - eps)
        minus = read()
        write(known, base)
        columns.append((known, ad, (plus - minus) / (2 * eps)))
    return columns


@pytest.mark.parametrize("name", ["rigid_fmu", "lumped_fmu"])
def test_initialization_jacobian_matches_finite_differences(name, request):
    # In initialization mode the knowns are the inputs and the parameters; the unknowns are the
    # states (computed by the initial equations), their derivatives and the outputs at the start.
    # Parameters inside their ranges on both sides of each difference.
    inst = Instance(request.getfixturevalue(name), {**THETA0, "payload": 0.3}, kind="ModelExchange",
                       initialize=False)
    inst.fmu.enterInitializationMode()
    md = inst.md
    unknowns = [u.variable.name for u in md.initialUnknowns]
    knowns = [*THETA0, "L", "l", "g", "payload", "tau[1]", "tau[3]"]

    def write(known, value):
        inst.set(**{known: value})

    columns = _ad_and_central(inst, unknowns, knowns, lambda: inst.get(*unknowns), write)
    for known, ad, central in columns:
        np.testing.assert_allclose(ad, central, rtol=1e-6, atol=1e-7 * max(1.0, np.abs(ad).max()), err_msg=known)
    assert all(np.abs(ad).max() > 0 for _, ad, _ in columns)  # every known moves something at the start
    with pytest.raises(FMICallException):  # the states are unknowns here, not knowns
        inst.fmu.getDirectionalDerivative(inst.vr(unknowns[:1]), inst.vr(["theta[1]"]), [1.0])
    inst.fmu.exitInitializationMode()
    with pytest.raises(FMICallException):  # after initialization the parameters are frozen
        inst.fmu.getDirectionalDerivative(inst.vr(["der(theta[1])"]), inst.vr(["payload"]), [1.0])
    inst.close()


@pytest.mark.parametrize("name", ["rigid_fmu", "lumped_fmu"])
def test_declared_initial_dependencies_match_the_initialization_jacobian(name, request):
    inst = Instance(request.getfixturevalue(name), THETA0, kind="ModelExchange", initialize=False)
    inst.fmu.enterInitializationMode()
    md = inst.md
    knowns = [v for v in md.modelVariables if v.type == "Real" and (v.causality == "input" or v.initial == "exact")]
    for unknown in md.initialUnknowns:
        declared = {v.name for v in unknown.dependencies}
        assert declared <= {v.name for v in knowns}
        values = inst.fmu.getDirectionalDerivative([unknown.variable.valueReference] * len(knowns),
                                                   [k.valueReference for k in knowns], [1.0] * len(knowns))
        for known in knowns:  # one known at a time
            value = inst.fmu.getDirectionalDerivative([unknown.variable.valueReference], [known.valueReference], [1.0])[0]
            if known.name not in declared:
                assert value == 0.0, f"{unknown.variable.name} depends on {known.name} but does not declare it"
        assert np.all(np.isfinite(values))
    inst.close()


@pytest.mark.parametrize("name", ["rigid_fmu", "lumped_fmu"])
def test_directional_derivatives_match_finite_differences(name, request):
    inst = Instance(request.getfixturevalue(name), THETA0, kind="ModelExchange")
    fmu = inst.fmu
    fmu.enterContinuousTimeMode()
    der_vr = [d.variable.valueReference for d in inst.md.derivatives]
    states = [d.variable.derivative.name for d in inst.md.derivatives]
    nx = len(der_vr)
    x0 = inst.get(*states) + 0.01 * np.arange(nx)  # away from rest, so the velocity terms count too

    def set_states(x):
        x = np.ascontiguousarray(x, dtype=float)
        fmu.setContinuousStates(x.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), nx)

    def write(known, value):
        if known in states:
            x = inst.get(*states)
            x[states.index(known)] = value
            set_states(x)
        else:
            inst.set(**{known: value})

    set_states(x0)
    columns = _ad_and_central(inst, [d.variable.name for d in inst.md.derivatives], states + ["tau[1]", "tau[2]", "tau[3]"],
                              lambda: np.array(fmu.getReal(der_vr)), write)
    for known, ad, central in columns:
        # Central differences are good to ~1e-8 of the column's scale (rounding, eps^2 truncation).
        np.testing.assert_allclose(ad, central, rtol=1e-6, atol=1e-7 * max(1.0, np.abs(ad).max()), err_msg=known)
    inst.close()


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


STATES = [f"{n}[{k}]" for n in ("theta", "omega", "p", "v") for k in (1, 2, 3)]


def run(inst, steps, h=1e-3):
    """The states after each of ``steps`` communication steps, one row per step."""
    rows = []
    for _ in range(steps):
        inst.step(h)
        rows.append(inst.get(*STATES))
    return np.array(rows)


@pytest.mark.parametrize("solver", [{}, DOPRI], ids=["rk4", "dopri"])
def test_serialized_state_round_trips_into_another_instance(rigid_fmu, solver):
    a = Instance(rigid_fmu, {**THETA0, **solver}, name="a")
    run(a, 30)
    blob, t = a.fmu.serializeFMUstate(a.fmu.getFMUstate()), a.time
    expected_rows = run(a, 40)
    b = Instance(rigid_fmu, name="b")  # different parameters and solver: all come from the blob
    b.fmu.setFMUstate(b.fmu.deSerializeFMUstate(blob))
    b.time = t  # the same communication points, to the last bit
    assert np.array_equal(run(b, 40), expected_rows)
    with pytest.raises(FMICallException):
        b.fmu.deSerializeFMUstate(blob[:-1])
    a.close()
    b.close()


def test_a_state_of_another_build_or_interface_is_refused(rigid_fmu, lumped_fmu):
    me = Instance(rigid_fmu, THETA0, kind="ModelExchange")
    me_blob = me.fmu.serializeFMUstate(me.fmu.getFMUstate())
    me_state = me.fmu.getFMUstate()
    lumped = Instance(lumped_fmu)
    rigid, log = messages_of(rigid_fmu)
    own = rigid.fmu.serializeFMUstate(rigid.fmu.getFMUstate())
    guid = rigid.md.guid.encode()
    other = guid[:-2] + (b"1" if guid[-2:-1] != b"1" else b"2") + b"}"
    other_build = own.replace(guid, other)  # same layout, another GUID
    assert other_build != own
    for blob in (other_build, lumped.fmu.serializeFMUstate(lumped.fmu.getFMUstate()), me_blob):
        with pytest.raises(FMICallException):
            rigid.fmu.deSerializeFMUstate(blob)
    with pytest.raises(FMICallException):  # an in-memory state of a Model Exchange instance of the same FMU
        rigid.fmu.setFMUstate(me_state)
    assert sum("not a state of this FMU" in m or "this FMU writes" in m for _, _, m in log) == 2
    assert sum("taken from a Model Exchange instance" in m for _, _, m in log) == 2
    rigid.step(1e-3)  # untouched by the refused states
    for inst in (me, lumped, rigid):
        inst.close()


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
