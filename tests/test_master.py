"""The co-simulation master against real plant FMUs: tracking, hold, manipulators, swapping, stops."""
import json

import numpy as np
import pytest

from delta_cosim import DeltaGeometry, forward_kinematics
from delta_cosim.cosim import run, simulate
from delta_cosim.cosim.manipulators import DisturbanceSchedule, SensorModel
from delta_cosim.cosim.preparation import prepare
from delta_cosim.scenario import Disturbance, Sensors, with_overrides

from cosim_helpers import FOREIGN_PORTS, scenario_for


@pytest.fixture(scope="session")
def foreign(foreign_fmu):
    return scenario_for(foreign_fmu, FOREIGN_PORTS)


@pytest.fixture(scope="session")
def lumped(lumped_fmu):
    return scenario_for(lumped_fmu)


@pytest.fixture(scope="session")
def lumped_records(lumped):
    return {c.name: simulate(lumped, c.name) for c in lumped.controllers}


def reference_scales(scenario):
    """Joint jerk bound of the reference (rad/s³) and the nominal inertia's eigenvalue range (kg·m²)."""
    prep = prepare(scenario)
    prep.close()
    ref, n = prep.reference, prep.grid.n_steps + 1
    jerk = np.abs(np.diff(ref.ddtheta[:n], axis=0)).max() / prep.grid.h
    eig = np.linalg.eigvalsh(prep.nominal.M(ref.theta[:n]))
    return jerk, eig.min(), eig.max(), prep.grid.h


def test_sliding_mode_laws_track_a_nominal_plant(lumped, lumped_records):
    # The lumped plant is the controllers' nominal model, so the equivalent control is exact and
    # only the zero-order hold disturbs the surface: over one step θ̈d moves by jerk·h while the
    # plant's θ̈ does not, leaving a mean surface rate Kd·jerk·h/2.
    jerk, m_min, m_max, h = reference_scales(lumped)
    Kp, Kd, K, phi = 375.0, 7.5, 1.0, 1.0
    # PD-ASMC: inside the boundary layer the switching term pulls S back at Kd·K/(φ·M), so
    # |S| ≲ jerk·h·φ·M/(2K), and ė + (Kp/Kd)e = S/Kd gives |e| ≤ |S|/Kp. A factor 3 covers the
    # coupling between joints that the scalar estimate ignores.
    asmc_bound = 3 * jerk * h * phi * m_max / (2 * K * Kp)
    # PD-SMC: K·sign(S) held for a step moves S by up to Kd·K·h/M: the chattering band.
    smc_bound = Kd * K * h / (m_min * Kp)
    asmc, smc = lumped_records["PD-ASMC"], lumped_records["PD-SMC"]
    assert asmc.complete and smc.complete
    assert np.abs(asmc.e).max() < asmc_bound
    assert np.abs(smc.e).max() < smc_bound
    assert asmc_bound < 1e-5 and smc_bound < 1e-2  # the bounds themselves are small on this path


def test_record_grid_signals_and_initial_state(lumped, lumped_records):
    rec = lumped_records["PD-ASMC"]
    n = len(rec.t)
    assert n == 301 and np.array_equal(rec.t, np.arange(n) * 0.001)  # t = n·h, not accumulated
    np.testing.assert_array_equal(rec.e, rec.theta_d - rec.theta)
    np.testing.assert_array_equal(rec.de, rec.dtheta_d - rec.dtheta)
    np.testing.assert_allclose(rec.theta[0], rec.theta_d[0], atol=1e-12)  # starts at θd(0)
    # The lumped FMU outputs p itself: it must be forward kinematics of its joints.
    np.testing.assert_allclose(rec.p, forward_kinematics(DeltaGeometry.paper(), rec.theta), atol=1e-9)
    assert not lumped_records["PID"].has_surface and np.all(lumped_records["PID"].S == 0)
    offset = with_overrides(lumped, {"plant.initial_offset": [0.01, -0.02, 0.0], "simulation.duration": 0.01})
    start = simulate(offset, "PID")
    np.testing.assert_allclose(start.theta[0], start.theta_d[0] + [0.01, -0.02, 0.0], atol=1e-12)


def test_three_plants_swap(lumped, lumped_records, foreign, rigid_fmu):
    # Foreign FMU (pythonfmu, own names, no position output) and the lumped FMU (Modelica → C) are
    # independent implementations of PHYSICS.md §3: under the same controller they must agree.
    alien = simulate(foreign, "PD-ASMC")
    ours = lumped_records["PD-ASMC"]
    prep = prepare(foreign)
    prep.close()
    assert alien.complete and prep.layout.position is None  # so p below is forward kinematics
    np.testing.assert_allclose(alien.theta, ours.theta, atol=1e-8)
    np.testing.assert_allclose(alien.p, ours.p, atol=1e-8)  # FK of θ against the FMU's own p output
    # The rigid multibody plant behind the same YAML, swapped in as with --plant.
    rigid = simulate(lumped, "PD-ASMC", plant=rigid_fmu)
    assert rigid.complete and np.abs(rigid.e).max() < 1e-4
    assert np.abs(rigid.theta - ours.theta).max() > 1e-9  # a different plant, not the same numbers
    # Its platform output satisfies the loop-closure constraints with the joint angles.
    np.testing.assert_allclose(rigid.p, forward_kinematics(DeltaGeometry.paper(), rigid.theta), atol=1e-7)


def test_torque_is_held_between_controller_updates(lumped):
    held = simulate(with_overrides(lumped, {"simulation.controller_period": 0.004, "simulation.duration": 0.1}),
                    "PD-SMC")
    tau = held.tau[:100].reshape(25, 4, 3)
    assert np.all(tau == tau[:, :1, :])                    # zero-order hold over the 4 steps
    assert np.all(np.any(tau[1:, 0] != tau[:-1, 0], axis=1))  # and a new value at every update


def test_disturbance_pulse_acts_from_its_start(lumped, lumped_records):
    pulse = with_overrides(lumped, {"disturbances": [{"time": 0.1, "joint": 2, "value": 0.5, "duration": 0.05}]})
    hit, calm = simulate(pulse, "PD-ASMC"), lumped_records["PD-ASMC"]
    n0 = 100
    np.testing.assert_array_equal(hit.theta[:n0 + 1], calm.theta[:n0 + 1])  # causal: nothing before t0
    assert np.abs(hit.e[n0 + 5:150, 1]).max() > 10 * np.abs(calm.e[n0 + 5:150, 1]).max()
    table = hit.tau_dist
    assert table[:, 1].sum() * 0.001 == pytest.approx(0.5 * 0.05) and not table[:, [0, 2]].any()
    assert not hit.force.any()


def test_disturbance_schedule_and_sensor_model():
    sched = DisturbanceSchedule([Disturbance(time=0.01, joint=1, value=2.0, duration=0.005),
                                 Disturbance(time=0.012, joint=1, value=1.0, duration=0.1)], 20, 0.001)
    assert sched.torque[10:12, 0].tolist() == [2.0, 2.0] and sched.torque[12:15, 0].tolist() == [3.0] * 3
    assert sched.torque[15:, 0].tolist() == [1.0] * 6 and np.flatnonzero(sched.edges).tolist() == [10, 12, 15]
    counts = 4096
    sensors = SensorModel(Sensors(encoder_counts_per_rev=counts, noise_std=1e-3, velocity_noise_std=2e-2, seed=7),
                          20000)
    q = 2 * np.pi / counts
    theta, omega = np.array([0.3, -0.2001, 0.05]), np.array([1.0, 0.0, -1.0])
    out_t, out_w = np.empty(3), np.empty(3)
    samples = []
    for k in range(20000):
        sensors.measure(k, theta, omega, out_t, out_w)
        samples.append(np.concatenate([out_t, out_w]))
    samples = np.array(samples)
    quantized = np.round(theta / q) * q
    assert np.all(np.abs(quantized - theta) <= q / 2)
    np.testing.assert_allclose(samples[:, :3].mean(axis=0), quantized, atol=5e-5)  # 5σ/√N
    np.testing.assert_allclose(samples[:, :3].std(axis=0), 1e-3, rtol=0.03)
    np.testing.assert_allclose(samples[:, 3:].std(axis=0), 2e-2, rtol=0.03)
    again = SensorModel(Sensors(encoder_counts_per_rev=counts, noise_std=1e-3, velocity_noise_std=2e-2, seed=7), 5)
    assert np.array_equal(again.theta_noise, sensors.theta_noise[:5])  # the seed fixes the noise
    clean = SensorModel(Sensors(encoder_counts_per_rev=counts), 1)
    clean.measure(0, theta, omega, out_t, out_w)
    np.testing.assert_allclose(out_t / q, np.round(theta / q), atol=1e-9)  # integer counts
    assert np.array_equal(out_w, omega)


def test_noisy_sensors_degrade_tracking_reproducibly(lumped, lumped_records):
    noisy = with_overrides(lumped, {"sensors": {"noise_std": 1e-4, "seed": 3}})
    a, b = simulate(noisy, "PD-ASMC"), simulate(noisy, "PD-ASMC")
    assert np.array_equal(a.tau, b.tau)
    assert np.abs(a.e).max() > 3 * np.abs(lumped_records["PD-ASMC"].e).max()
    assert np.abs(a.e).max() < 1e-3


def test_unmodelled_payload_hurts_and_a_known_one_does_not(lumped):
    heavy = {"plant.parameters.payload": 0.3, "simulation.duration": 0.2}
    unknown = simulate(with_overrides(lumped, heavy), "PD-ASMC")
    known = simulate(with_overrides(lumped, {**heavy, "nominal.payload": 0.3}), "PD-ASMC")
    assert np.abs(unknown.e).max() > 10 * np.abs(known.e).max()


def test_divergence_keeps_the_record_and_marks_it_incomplete(lumped, tmp_path):
    # 1000 N·m on a 0.005 kg·m² arm: the joint leaves its range within a few milliseconds.
    kick = with_overrides(lumped, {"disturbances": [{"time": 0.05, "joint": 1, "value": 1000.0, "duration": 0.2}]})
    result = run(kick, out_dir=tmp_path, controllers=["PID", "PD-ASMC"])
    pid, asmc = result.records
    for rec in (pid, asmc):
        assert rec.status == "incomplete" and "controller" in rec.message
        assert 50 < len(rec.t) < 301  # stopped after the kick, kept what came before
        assert "diverged at t = " in rec.message or "fmi2DoStep" in rec.message
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "incomplete" and summary["metadata"]["status"] == "incomplete"
    rows = (tmp_path / "PID.csv").read_text().strip().splitlines()
    assert len(rows) == len(pid.t) + 1


def test_ctrl_c_stops_the_run_and_keeps_the_record(lumped, tmp_path):
    class InterruptingBar:
        def __init__(self, total, description):
            self.done, self.fired = 0, False

        def update(self, k):
            self.done += k
            if self.done >= 1000 and not self.fired:  # one Ctrl-C, as a user would press it
                self.fired = True
                raise KeyboardInterrupt

        def close(self):
            pass

    # Longer than one chunk of the compiled loop, which honours Ctrl-C between chunks.
    long = with_overrides(lumped, {"simulation.duration": 3.0})
    result = run(long, out_dir=tmp_path, progress=InterruptingBar)
    assert result.interrupted and len(result.records) == 1  # the other controllers did not start
    rec = result.records[0]
    assert rec.status == "incomplete" and "Ctrl-C" in rec.message and 1000 <= len(rec.t) < 3001
    assert json.loads((tmp_path / "summary.json").read_text())["status"] == "incomplete"
    with pytest.raises(KeyboardInterrupt):
        simulate(long, "PID", progress=InterruptingBar)


def test_same_scenario_twice_gives_the_same_summary(lumped, tmp_path):
    def summary(folder):
        run(lumped, out_dir=folder)
        doc = json.loads((folder / "summary.json").read_text())
        assert doc["metadata"].pop("wall_time_s") > 0
        return doc

    first, second = summary(tmp_path / "a"), summary(tmp_path / "b")
    assert first == second and first["status"] == "complete"
    assert set(first["controllers"]) == {"PID", "PD-SMC", "PD-ASMC"}


MANIPULATORS = {"sensors": {"encoder_counts_per_rev": 4096, "noise_std": 1e-4, "velocity_noise_std": 1e-3, "seed": 2},
                "disturbances": [{"time": 0.1, "joint": 2, "value": 0.3, "duration": 0.05}]}


@pytest.mark.parametrize("overrides, pid_status", [
    ({**MANIPULATORS, "simulation.controller_period": 0.002}, "incomplete"),
    # PID at 500 Hz is unstable on this arm (Kd·T/M ≈ 3 > 2): both loops must stop at the same row.
    ({"simulation.controller_period": 0.002, "controllers.PID.gains.KI": 0.0}, "incomplete"),
    ({**MANIPULATORS, "simulation.coupling": "jacobi", "controllers.PID.gains.Kd": 3.75}, "complete"),
], ids=["manipulators", "plain", "jacobi"])
def test_compiled_loop_gives_the_python_loops_records_bit_for_bit(lumped, overrides, pid_status):
    from delta_cosim.cosim.master import run_controller

    prep = prepare(with_overrides(lumped, overrides))
    statuses = []
    try:
        for index in range(3):
            slow = run_controller(prep, index, engine="python")
            fast = run_controller(prep, index, engine="c")
            assert (slow.extra["engine"], fast.extra["engine"]) == ("python", "c")
            assert (slow.status, slow.message) == (fast.status, fast.message)
            for name, values in slow.signals.items():
                assert np.array_equal(values, fast.signals[name]), name
            statuses.append(fast.status)
    finally:
        prep.close()
    # PID (no model) at 500 Hz diverges in both cases; the model-based laws do not.
    assert statuses == [pid_status, "complete", "complete"]


@pytest.mark.parametrize("period", [0.001, 0.002])
def test_jacobi_coupling_applies_the_previous_updates_torque(lumped, period):
    """With Jacobi coupling the torque the plant gets at update k is the law evaluated, independently
    here, on what the record holds at update k − 1 (θ, θ̇, references); at t_0 it is update 0's."""
    from delta_cosim.control import get_law

    scenario = with_overrides(lumped, {"simulation.coupling": "jacobi", "simulation.controller_period": period})
    record = simulate(scenario, "PD-SMC")
    assert record.status == "complete" and record.extra["coupling"] == "jacobi"
    ratio = round(period / 1e-3)
    prep = prepare(scenario)
    prep.close()
    ctl = scenario.controller("PD-SMC")
    kernel = get_law("pd-smc").compile(gains=ctl.gains, nominal=prep.nominal, dt=period)
    s, ref = record.signals, prep.reference

    def law_at(n):
        kernel.theta[:], kernel.dtheta[:] = s["theta"][n], s["dtheta"][n]
        kernel.theta_d[:], kernel.dtheta_d[:], kernel.ddtheta_d[:] = ref.theta[n], ref.dtheta[n], ref.ddtheta[n]
        kernel()
        return kernel.tau.copy()

    updates = range(0, len(record.t), ratio)
    assert np.array_equal(s["tau"][0], law_at(0))
    for n in list(updates)[1:]:
        assert np.array_equal(s["tau"][n], law_at(n - ratio)), n
        assert np.array_equal(s["tau"][n + ratio - 1 if n + ratio - 1 < len(record.t) else n], s["tau"][n])  # held
    gauss = simulate(lumped if period == 0.001 else with_overrides(lumped, {"simulation.controller_period": period}),
                     "PD-SMC")
    assert gauss.extra["coupling"] == "gauss-seidel" and not np.array_equal(gauss.signals["theta"], s["theta"])


@pytest.mark.parametrize("name", ["paper_comparison", "no_mismatch", "payload_mismatch", "friction", "adept_industrial"])
def test_shipped_scenarios_run(name, rigid_fmu, lumped_fmu):
    # Their plants are Modelica files: this goes through the build-on-first-use path (cached here).
    from pathlib import Path

    from delta_cosim.scenario import load_scenario

    path = Path(__file__).parents[1] / "scenarios" / f"{name}.yaml"
    short = with_overrides(load_scenario(path), {"simulation.duration": 0.05})
    for ctl in short.controllers:
        rec = simulate(short, ctl.name)
        assert rec.complete and len(rec.t) == 51 and np.abs(rec.e).max() < 1e-2, rec.message


def test_robot_geometry_reaches_plant_reference_and_model(lumped, lumped_records):
    # A longer upper arm: the trajectory's IK, the nominal model and the plant FMU's own parameters
    # must all change together, or the FMU's p output would disagree with FK of its joints.
    longer = with_overrides(lumped, {"robot.L": 0.16, "simulation.duration": 0.2})
    rec = simulate(longer, "PD-ASMC")
    geometry = DeltaGeometry(**{**DeltaGeometry.paper().as_dict(), "L": 0.16})
    np.testing.assert_allclose(rec.p, forward_kinematics(geometry, rec.theta), atol=1e-9)
    assert np.abs(rec.theta_d[0] - lumped_records["PD-ASMC"].theta_d[0]).max() > 1e-3
    assert np.abs(rec.e).max() < 3 * np.abs(lumped_records["PD-ASMC"].e).max() + 1e-7


def test_a_discarded_step_stops_the_run_with_the_time(foreign_fmu):
    # The foreign FMU discards (fmi2Discard) a step that would make a joint faster than max_rate.
    scenario = scenario_for(foreign_fmu, FOREIGN_PORTS, parameters="max_rate: 20.0",
                            extra="disturbances: [{time: 0.05, joint: 1, value: 300.0, duration: 0.2}]\n")
    rec = simulate(scenario, "PID")
    assert rec.status == "incomplete" and len(rec.t) == 51  # steps 0..50 recorded, the 51st refused
    assert rec.message.endswith("ForeignDelta.fmu: fmi2DoStep discarded the step at t = 0.05 s")
    assert np.isfinite(rec.theta).all()



@pytest.fixture(scope="module")
def refused_input(foreign_fmu):
    """The foreign plant with a 300 N·m pulse from t = 0.05 s that its max_torque makes it refuse.

    It refuses with fmi2Fatal (pythonfmu's answer to an exception in a setter), at step 50's write.
    """
    return scenario_for(foreign_fmu, FOREIGN_PORTS, parameters="max_torque: 100.0",
                        extra="disturbances: [{time: 0.05, joint: 1, value: 300.0, duration: 0.2}]\n")


def test_after_a_fatal_plant_error_the_next_controller_still_runs(refused_input, tmp_path):
    # FMI 2.0 allows no further call on an instance after fmi2Fatal, not even freeing it; calling
    # one anyway crashed the process once the next controller's instance was made.
    result = run(refused_input, out_dir=tmp_path / "run", engine="python")
    assert [len(r.t) for r in result.records] == [50, 50, 50]  # the input of step 50 was refused
    assert all(r.message.endswith("fmi2SetReal returned Fatal at t = 0.05 s") for r in result.records)


def test_after_fmi2_fatal_the_next_instance_loads_a_fresh_copy_of_the_binary(refused_input):
    # FMI 2.0: fmi2Fatal corrupts every instance of the loaded binary. The next controller gets a
    # new extraction (a separate copy of the shared library), and so the same record again.
    from delta_cosim.cosim.master import run_controller

    prep = prepare(refused_input)
    try:
        first = run_controller(prep, 0, engine="python")
        assert prep.plant.binaries.corrupted and len(prep.plant.binaries.extractions) == 1
        second = run_controller(prep, 0, engine="python")
        assert len(prep.plant.binaries.extractions) == 2 and prep.plant.binaries.extractions[0] != prep.plant.binaries.extractions[1]
    finally:
        prep.close()
    assert not prep.plant.binaries.extractions
    for name, values in first.signals.items():
        assert np.array_equal(values, second.signals[name]), name


def test_a_refused_input_stops_both_loops_at_the_same_row(refused_input):
    # fmi2SetReal fails at the pulse's first step, before that step is recorded: the compiled loop
    # must keep the same rows as the Python loop, where the recorder comes after the write.
    from delta_cosim.cosim.master import run_controller

    prep = prepare(refused_input)
    try:
        fast, slow = (run_controller(prep, 0, engine=engine) for engine in ("c", "python"))
    finally:
        prep.close()
    assert fast.extra["engine"] == "c" and (slow.status, slow.message) == (fast.status, fast.message)
    # Both name the time of the refused write (the pulse's start), as fmi2DoStep failures do.
    assert slow.message.endswith("fmi2SetReal returned Fatal at t = 0.05 s") and len(slow.t) == len(fast.t) == 50
    for name, values in slow.signals.items():
        assert np.array_equal(values, fast.signals[name]), name


def test_a_controller_that_cannot_start_keeps_the_earlier_records(lumped, tmp_path, monkeypatch):
    # Fault injection on the plant's instantiation (not the part under test): the second controller's
    # instance is refused, as a licence-limited or crashed plant would; the first one's run is kept.
    from delta_cosim.fmi import FMU, PlantError

    real, calls = FMU.start, []  # what a run's set-up instantiates its plant with

    def refuse_the_second(self, *args, **kwargs):
        calls.append(1)
        if len(calls) == 2:
            raise PlantError("plant refused a second instance")
        return real(self, *args, **kwargs)

    monkeypatch.setattr(FMU, "start", refuse_the_second)
    result = run(lumped, out_dir=tmp_path, controllers=["PID", "PD-SMC", "PD-ASMC"])
    assert [r.controller for r in result.records] == ["PID"] and result.records[0].complete
    assert result.status == "incomplete"
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "incomplete" and "second instance" in summary["metadata"]["incomplete"]["PD-SMC"]
    assert "PD-SMC did not run" in (tmp_path / "summary.md").read_text()
    assert len((tmp_path / "PID.csv").read_text().splitlines()) == len(result.records[0].t) + 1


PICKUP = [{"time": 0.1, "parameter": "payload", "value": 0.2}]  # s, FMU parameter, kg


def test_a_plant_event_changes_the_plant_from_its_step_on(lumped, lumped_records):
    # The lumped FMU is the nominal model as a plant (PHYSICS.md §3), so NominalModel gives its θ̈ for
    # either payload: the step after the pick-up must gain h·Δθ̈ of velocity, and nothing before it.
    from delta_cosim import NominalModel

    picked = simulate(with_overrides(lumped, {"plant_events": PICKUP}), "PID")
    calm, n, h = lumped_records["PID"], 100, 0.001
    for name, values in calm.signals.items():
        np.testing.assert_array_equal(picked.signals[name][:n + 1], values[:n + 1], err_msg=name)
    theta, dtheta, tau = calm.theta[n], calm.dtheta[n], calm.tau[n]  # the same state and held τ in both
    geometry = DeltaGeometry.paper()
    ddtheta = [NominalModel(geometry, payload=m).forward_dynamics(theta, dtheta, tau) for m in (0.0, 0.2)]
    np.testing.assert_allclose(picked.dtheta[n + 1] - calm.dtheta[n + 1], h * (ddtheta[1] - ddtheta[0]), rtol=1e-2)
    # PID is not told: the extra gravity torque ΔG is a step load on each joint loop. Its PD part
    # alone would settle at e = ΔG/Kp; the integral keeps the peak below that and winds it out.
    gravity_step = NominalModel(geometry, payload=0.2).G(theta) - NominalModel(geometry).G(theta)
    offset, extra = gravity_step / 375.0, picked.e[n + 1:] - calm.e[n + 1:]  # Kp = 375 N·m/rad
    peak = np.abs(extra).max(axis=0)
    assert np.all(np.sign(extra[np.abs(extra).argmax(axis=0), range(3)]) == np.sign(offset))
    assert np.all((0.4 * np.abs(offset) < peak) & (peak < np.abs(offset)))
    assert np.all(np.abs(extra[-1]) < 0.5 * peak)


def test_a_plant_event_at_the_start_is_the_parameter_set_from_the_start(lumped):
    # Set between initialisation and the first step, or before initialisation: the same plant.
    short = {"simulation.duration": 0.1}
    event = simulate(with_overrides(lumped, {**short, "plant_events": [{**PICKUP[0], "time": 0.0}]}), "PD-ASMC")
    start = simulate(with_overrides(lumped, {**short, "plant.parameters.payload": 0.2}), "PD-ASMC")
    for name, values in start.signals.items():
        np.testing.assert_array_equal(event.signals[name], values, err_msg=name)


def test_compiled_loop_matches_the_python_loop_across_plant_events(lumped):
    from delta_cosim.cosim.fastloop import CHUNK
    from delta_cosim.cosim.master import run_controller

    # Two changes at one step, one inside a chunk and one on a chunk boundary of the compiled loop.
    events = [{"time": 0.05, "parameter": "payload", "value": 0.3}, {"time": 0.05, "parameter": "bv", "value": 0.01},
              {"time": CHUNK * 0.001, "parameter": "payload", "value": 0.1}]
    prep = prepare(with_overrides(lumped, {"plant_events": events, "simulation.duration": (CHUNK + 100) * 0.001}))
    try:
        assert prep.events.steps == [50, CHUNK]
        for index in range(3):
            slow, fast = (run_controller(prep, index, engine=engine) for engine in ("python", "c"))
            assert (slow.extra["engine"], fast.extra["engine"]) == ("python", "c") and fast.complete
            for name, values in slow.signals.items():
                assert np.array_equal(values, fast.signals[name]), name
    finally:
        prep.close()


def test_payload_pickup_scenario_runs_and_records_its_event(rigid_fmu, tmp_path):
    from pathlib import Path

    from delta_cosim.scenario import load_scenario

    path = Path(__file__).parents[1] / "scenarios" / "payload_pickup.yaml"
    base = load_scenario(path)
    assert [(e.parameter, e.value) for e in base.plant_events] == [("payload", 0.2)] and base.nominal.payload == 0
    short = with_overrides(base, {"simulation.duration": 0.05, "plant_events.0.time": 0.02,
                                  "output.figures": False})
    result = run(short, out_dir=tmp_path)
    assert result.status == "complete" and all(len(r.t) == 51 for r in result.records)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["metadata"]["plant_events"] == [
        {"time_s": 0.02, "step": 20, "parameter": "payload", "value": 0.2, "before": 0.0}]
    assert "payload 0 → 0.2 at t = 0.02 s" in (tmp_path / "summary.md").read_text()


def test_plant_events_snap_to_the_grid_and_apply_in_time_order(lumped):
    # Listed out of order, one off the grid: n = round(time / h); each change knows the value it replaces.
    events = [{"time": 0.2, "parameter": "payload", "value": 0.3}, {"time": 0.1004, "parameter": "payload", "value": 0.1},
              {"time": 0.0996, "parameter": "bv", "value": 0.01}]
    prep = prepare(with_overrides(lumped, {"plant_events": events, "plant.parameters.bv": 0.002}))
    prep.close()
    assert [c.as_dict(0.001) for c in prep.events.changes] == [
        {"time_s": 0.1, "step": 100, "parameter": "payload", "value": 0.1, "before": 0.0},  # the FMU's start value
        {"time_s": 0.1, "step": 100, "parameter": "bv", "value": 0.01, "before": 0.002},   # the scenario's
        {"time_s": 0.2, "step": 200, "parameter": "payload", "value": 0.3, "before": 0.1}]
    vr = prep.plant.variables
    assert prep.events.at[100] == ((vr["payload"].valueReference, vr["bv"].valueReference), (0.1, 0.01), "payload, bv")


def test_a_complete_runs_record_takes_its_tables_whole_and_a_stopped_ones_their_first_rows(lumped):
    # make_record hands a complete run the shared reference, time grid and recorder tables as they
    # are (no view made per run), and a run stopped early views of the rows it recorded; either way
    # the values are those of the tables and of θd − θ, the compiled loop's errors recomputed here.
    from delta_cosim.cosim.master import run_controller

    kick = with_overrides(lumped, {"disturbances": [{"time": 0.05, "joint": 1, "value": 1000.0, "duration": 0.2}]})
    for scenario, complete in ((lumped, True), (kick, False)):
        prep = prepare(scenario)
        try:
            rec = run_controller(prep, prep.controller_index("PD-ASMC"), engine="c")
        finally:
            prep.close()
        n, ref = len(rec.t), prep.reference
        assert rec.complete == complete and (n == prep.grid.n_steps + 1) == complete
        for name, table in (("theta_d", ref.theta), ("dtheta_d", ref.dtheta), ("p_d", ref.p)):
            assert (rec.signals[name] is table) == complete and np.shares_memory(rec.signals[name], table)
            assert np.array_equal(rec.signals[name], table[:n])
        assert (rec.t is prep.grid.t) == complete and np.array_equal(rec.t, np.arange(n) * prep.grid.h)
        assert all(values.shape == (n, 3) for values in rec.signals.values())
        assert rec.theta.base is rec.e.base is rec.tau.base  # one recorder block
        np.testing.assert_array_equal(rec.e, rec.theta_d - rec.theta)
        np.testing.assert_array_equal(rec.de, rec.dtheta_d - rec.dtheta)
