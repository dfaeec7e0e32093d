"""Model Exchange plants: the master integrates the FMU. Our FMUs run as Model Exchange with RK4
give their Co-Simulation records bit for bit (the same RK4 code, fmu/solver.c, compiled into the
master's stepper, the same right-hand side, the same substeps: so the tolerance is zero); with
Dormand–Prince they agree to the tolerance; time and state events of an ME-only FMU are located and
handled as FMI 2.0 prescribes (against the closed-form solution); `fmu check` and `--plant` take an
ME-only FMU."""
import math
import re
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from delta_cosim.cosim import simulate
from delta_cosim.cosim.master import run_controller
from delta_cosim.cosim.preparation import prepare
from delta_cosim.fmi import PlantError
from delta_cosim.fmi.model_exchange import Integrator, MEInstance
from delta_cosim.scenario import with_overrides

from cosim_helpers import FOREIGN_PORTS, one_line_error, scenario_for, scenario_text


def as_model_exchange(scenario, **integrator):
    return with_overrides(scenario, {"plant.interface": "model-exchange",
                                     **{f"plant.integrator.{k}": v for k, v in integrator.items()}})


@pytest.mark.parametrize("substeps", [1, 3])
@pytest.mark.parametrize("which", ["rigid", "lumped"])
def test_our_fmus_as_model_exchange_give_the_co_simulation_records_bit_for_bit(which, substeps, rigid_fmu, lumped_fmu):
    fmu = {"rigid": rigid_fmu, "lumped": lumped_fmu}[which]
    cs = scenario_for(fmu, parameters=f"solver: 0, n_substeps: {substeps}",
                      extra="disturbances: [{time: 0.1, force: [0.0, 2.0, -3.0], duration: 0.05}]\n")
    me = as_model_exchange(cs, substeps=substeps)
    prep_cs, prep_me = prepare(cs), prepare(me)
    try:
        assert (prep_cs.interface, prep_me.interface) == ("co-simulation", "model-exchange")
        for index in range(3):
            for engine in ("python", "c"):
                a, b = run_controller(prep_cs, index, engine=engine), run_controller(prep_me, index, engine=engine)
                assert a.complete and b.complete and b.extra["engine"] == engine
                for name, values in a.signals.items():
                    assert np.array_equal(values, b.signals[name]), (name, engine)
    finally:
        prep_cs.close()
        prep_me.close()


def test_dormand_prince_in_the_master_agrees_with_the_fmus_own(rigid_fmu):
    cs = scenario_for(rigid_fmu, parameters="solver: 1, rtol: 1.0e-9, atol: 1.0e-12")
    me = as_model_exchange(cs, method="dopri", rtol=1e-9, atol=1e-12)
    a, b = simulate(cs, "PD-ASMC"), simulate(me, "PD-ASMC")
    # Same Dormand–Prince code and controller; the stepper starts its step size afresh per run as the
    # FMU does, so only rounding separates them.
    np.testing.assert_allclose(b.theta, a.theta, rtol=0, atol=1e-12)
    # and both agree with RK4 at 1 ms to the RK4 truncation error (h⁴-small on this smooth motion)
    c = simulate(as_model_exchange(cs, method="rk4", substeps=4), "PD-ASMC")
    np.testing.assert_allclose(c.theta, a.theta, rtol=0, atol=1e-9)


@pytest.fixture(scope="module")
def event_fmu(tmp_path_factory):
    sys.path.insert(0, str(Path(__file__).with_name("fixtures")))
    from event_fmu import build_event_fmu
    return build_event_fmu(tmp_path_factory.mktemp("event"))


def ball(t, g=9.81, e=0.8, h0=1.0, t_kick=0.2505, kick=2.0):
    """The closed form of EventBall: fall, a kick at t_kick, the first bounce at t_b."""
    hk, vk = h0 - g * t_kick**2 / 2, -g * t_kick + kick
    t_b = t_kick + (vk + math.sqrt(vk**2 + 2 * g * hk)) / g      # hk + vk·s − g s²/2 = 0
    vb = -(vk - g * (t_b - t_kick)) * e
    if t < t_kick:
        return h0 - g * t**2 / 2, -g * t
    if t < t_b:
        s = t - t_kick
        return hk + vk * s - g * s**2 / 2, vk - g * s
    s = t - t_b
    return vb * s - g * s**2 / 2, vb - g * s


@pytest.mark.parametrize("integrator", [Integrator("rk4", 2), Integrator("dopri", 1, 1e-10, 1e-12)], ids=["rk4", "dopri"])
def test_time_and_state_events_are_located_and_handled(event_fmu, integrator):
    h = 1e-3
    with MEInstance(event_fmu, {"t_kick": 0.2505}, integrator=integrator) as inst:
        rows = []
        for k in range(800):
            inst.do_step(k * h, h)
            rows.append(inst.get("h", "v", "bounces"))
        events = inst.events
    rows = np.array(rows)
    expected = np.array([ball((k + 1) * h) for k in range(800)])
    # Constant acceleration is a quadratic, which RK4 and Dormand–Prince integrate exactly: what is
    # left is where the events were placed (bisection to 1e-12 s; the kick at 0.2505 s, inside a step).
    np.testing.assert_allclose(rows[:, :2], expected, rtol=0, atol=1e-9)
    assert rows[-1, 2] == 1 and events == 2     # one bounce, one kick


def model_exchange_only(fmu: Path, folder: Path) -> Path:
    """A copy of ``fmu`` whose model description declares only Model Exchange."""
    out = folder / f"{fmu.stem}ME.fmu"
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(out, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "modelDescription.xml":
                data = re.sub(rb"<CoSimulation[^>]*?(/>|>.*?</CoSimulation>)", b"", data, flags=re.S)
            dst.writestr(item, data)
    return out


def test_fmu_check_and_plant_take_a_model_exchange_only_fmu(lumped_fmu, tmp_path, capsys):
    from delta_cosim.cli import main

    only = model_exchange_only(lumped_fmu, tmp_path)
    assert main(["fmu", "check", str(only)]) == 0
    out = capsys.readouterr().out
    assert "FAIL" not in out and re.search(r"PASS.*smoke.*Model Exchange steps", out), out
    path = tmp_path / "s.yaml"
    path.write_text(scenario_text(lumped_fmu))
    assert main(["scenario", "check", str(path), "--plant", str(only)]) == 0
    assert "interface   model-exchange, integrated by the master: rk4" in capsys.readouterr().out
    # --plant with the ME-only copy runs it the only way it can be run, with the same records
    base = scenario_for(lumped_fmu)
    np.testing.assert_array_equal(simulate(base, "PID", plant=only).theta, simulate(base, "PID").theta)
    # asking for the interface it lacks is a located error
    cs_only = scenario_text(only).replace("plant:\n", "plant:\n  interface: co-simulation\n", 1)
    (tmp_path / "cs.yaml").write_text(cs_only)
    err = one_line_error(capsys, ["scenario", "check", str(tmp_path / "cs.yaml")])
    assert f"cs.yaml:3: plant.interface: {only.name} offers model-exchange, not co-simulation" in err


def test_model_exchange_on_a_co_simulation_only_fmu_is_refused(foreign_fmu):
    scenario = as_model_exchange(scenario_for(foreign_fmu, FOREIGN_PORTS))
    with pytest.raises(PlantError, match=r"offers co-simulation, not model-exchange; set plant.interface to co-simulation"):
        prepare(scenario)


def test_a_plant_event_in_model_exchange_goes_through_event_mode(lumped_fmu):
    cs = scenario_for(lumped_fmu, extra="plant_events: [{time: 0.1, parameter: payload, value: 0.2}]\n")
    a, b = simulate(cs, "PD-ASMC"), simulate(as_model_exchange(cs), "PD-ASMC")
    calm = simulate(scenario_for(lumped_fmu), "PD-ASMC")
    assert not np.array_equal(a.theta, calm.theta)          # the payload changed the motion
    np.testing.assert_array_equal(a.theta, b.theta)         # the same way in both interfaces
