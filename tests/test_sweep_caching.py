"""The set-up cache of sweep tasks (``delta_cosim.cosim.setup_cache``): what it shares between runs
(a sample's scenario and whole set-up, references, opened FMUs, law kernels, reset plant instances)
gives the same references, rows and records as building everything afresh, and a sample that
changes a value, the robot, the trajectory (or its file), the grid or the FMU file gets its own entry.

Every comparison is against the uncached computation (``cache=None``: a new trajectory, a new
sampling, a new extraction of the FMU and a fresh load of its binary), bit for bit.
"""
import dataclasses
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from delta_cosim.cosim import simulate
from delta_cosim.cosim.preparation import prepare, still_current
from delta_cosim.cosim.setup_cache import SetupCache
from delta_cosim.robot import DeltaGeometry
from delta_cosim.scenario import load_scenario, with_overrides
from delta_cosim.sweep import load_sweep, plan
from delta_cosim.sweep import artifacts as sweep_artifacts
from delta_cosim.sweep.tasks import execute, reproducible, task_overrides
from delta_cosim.trajectories import KINEMATIC_FIELDS, QuinticFlower, TrajectorySample

from cosim_helpers import FOREIGN_PORTS, scenario_for

ROOT = Path(__file__).resolve().parents[1]
REFERENCE_FIELDS = [f.name for f in dataclasses.fields(TrajectorySample)]


@pytest.fixture(scope="module")
def paper(rigid_fmu):
    """The paper scenario on the built rigid FMU, 0.2 s."""
    return with_overrides(load_scenario(ROOT / "scenarios" / "paper_comparison.yaml"),
                          {"plant.fmu": str(rigid_fmu), "plant.modelica": None, "simulation.duration": 0.2})


def same_sample(a, b) -> bool:
    return all(np.array_equal(getattr(a, name), getattr(b, name)) for name in REFERENCE_FIELDS)


def same_row(a: dict, b: dict) -> bool:
    return reproducible(a) == reproducible(b)


def test_the_reference_depends_on_the_kinematic_fields_and_no_other():
    # The cache keys references on KINEMATIC_FIELDS: changing any other field of the geometry must
    # leave the uncached sample bit-identical, and changing any of those must change it.
    base = DeltaGeometry.paper()
    t = np.linspace(0.0, 10.0, 401)
    reference = QuinticFlower(base).sample(t)
    for f in dataclasses.fields(DeltaGeometry):
        value = getattr(base, f.name)
        changed = dataclasses.replace(base, **{f.name: value * 1.03 if value else 0.01})
        same = same_sample(QuinticFlower(changed).sample(t), reference)
        assert same == (f.name not in KINEMATIC_FIELDS), f.name


VARIANTS = [
    {},
    {"robot.L": 0.155},                           # kinematics: upper arm
    {"robot.sP": 0.09},                           # kinematics: platform side
    {"trajectory.R": 0.05},                       # trajectory parameter
    {"trajectory.centre": [0.01, 0.0, -0.3]},
    {"simulation.duration": 0.3},                 # longer grid
    {"simulation.h": 0.0005},                     # finer grid (controller period stays 1 ms)
    {"robot.mn": 0.25, "robot.mb": 0.1},          # masses only: the same reference, on its own geometry
]


def test_a_changed_robot_trajectory_or_grid_gets_its_own_correct_reference(paper):
    cache = SetupCache(references=len(VARIANTS))
    references = []
    for _ in range(2):  # the second round hits every entry: each must still be its own scenario's
        for overrides in VARIANTS:
            scenario = with_overrides(paper, overrides)
            cached, fresh = prepare(scenario, cache=cache), prepare(scenario)
            try:
                assert same_sample(cached.reference, fresh.reference), overrides
                assert cached.trajectory.geometry == fresh.geometry == cached.geometry, overrides
                assert cached.grid == fresh.grid
                references.append(cached.reference)
            finally:
                cached.close(), fresh.close()
    distinct = len(VARIANTS) - 1  # the mass-only variant shares the base's reference
    assert cache.references.misses == distinct and cache.references.hits == 2 * len(VARIANTS) - distinct
    assert references[-1] is references[0]  # masses only: the very same arrays
    base = references[0]
    for reference, overrides in zip(references[1:distinct], VARIANTS[1:distinct]):
        assert not same_sample(reference, base), overrides
    cache.clear()


def test_a_cached_reference_cannot_be_altered(paper):
    cache = SetupCache()
    prep = prepare(paper, cache=cache)
    with pytest.raises(ValueError):
        prep.reference.theta[0, 0] = 1.0
    cache.clear()


def test_an_unreachable_sample_fails_every_time_and_is_not_kept(paper):
    from delta_cosim.scenario import ScenarioError

    cache, far = SetupCache(), with_overrides(paper, {"trajectory.R": 0.5})
    for _ in range(2):
        with pytest.raises(ScenarioError, match="leaves the workspace"):
            prepare(far, cache=cache)
    assert len(cache.trajectories) == 0


@pytest.fixture(scope="module")
def mismatch():
    """The Monte Carlo mismatch sweep (plant parameters, nominal masses, sensor noise) of 0.3 s, its
    first two samples' six tasks (three controllers each) and its artifacts."""
    sweep = load_sweep(ROOT / "scenarios" / "sweeps" / "monte_carlo_mismatch.yaml")
    sweep.spec.overrides["simulation.duration"] = 0.3
    return plan(sweep)[:6], sweep_artifacts.prepare(sweep.scenario, sweep.controllers)


def sample_scenario(cache, artifacts, task):
    """The task's scenario as :func:`execute` gets it from ``cache``."""
    overrides = task_overrides(task, artifacts)
    return cache.scenario(artifacts.scenario, overrides, lambda: with_overrides(artifacts.scenario, overrides))


def assert_same_records(a, b):
    assert a.status == b.status and set(a.signals) == set(b.signals) and np.array_equal(a.t, b.t)
    for name, values in b.signals.items():
        assert np.array_equal(a.signals[name], values), name
    timings = {"wall_time_s", "stepping_cpu_s"}
    assert {k: v for k, v in a.extra.items() if k not in timings} == {k: v for k, v in b.extra.items() if k not in timings}


def test_a_task_runs_on_this_machines_fmu_with_an_override_only_where_it_is_another(mismatch):
    tasks, artifacts = mismatch
    local = str(artifacts.local_fmu())
    assert str(artifacts.scenario.plant.fmu) == local and "plant.fmu" not in task_overrides(tasks[0], artifacts)
    elsewhere = dataclasses.replace(artifacts, scenario=with_overrides(artifacts.scenario, {"plant.fmu": "/elsewhere/p.fmu"}))
    assert task_overrides(tasks[0], elsewhere)["plant.fmu"] == local
    named = dataclasses.replace(tasks[0], sample=dataclasses.replace(
        tasks[0].sample, overrides=tasks[0].sample.overrides | {"plant.fmu": "/elsewhere/p.fmu"}))
    assert task_overrides(named, artifacts)["plant.fmu"] == local  # this machine's file wins, as before
    assert all(task_overrides(tasks[0], artifacts)[k] == v for k, v in tasks[0].sample.overrides.items())


def test_cached_sweep_tasks_give_the_rows_and_records_of_uncached_ones(mismatch):
    # Each sample's three controllers share its scenario and whole set-up (noise, reference, laws'
    # gains, the opened FMU); the second sample reuses the first one's law kernels, re-pointed, and
    # plant instances, reset; both give exactly the rows of everything built afresh.
    tasks, artifacts = mismatch
    cache = SetupCache()
    cached = [execute(task, artifacts, cache=cache) for task in tasks]
    fresh = [execute(task, artifacts, cache=None) for task in tasks]
    assert [row["status"] for row in cached] == ["ok"] * len(tasks)
    assert all(same_row(a, b) for a, b in zip(cached, fresh))
    # A sample's second and third controllers take its set-up as the first left it (sample_prepared),
    # without looking up its scenario or set-up again.
    assert (cache.scenarios.misses, cache.scenarios.hits) == (2, 0)
    assert (cache.prepared.misses, cache.prepared.hits) == (2, 0)
    assert (cache.plants.misses, cache.plants.hits) == (1, 1)
    assert (cache.references.misses, cache.references.hits) == (1, 0)  # the second sample took the first one's
    assert cache.kernels.made == 3  # one per law, for both samples
    # The records themselves, signal by signal, against a run with nothing cached.
    scenario = sample_scenario(cache, artifacts, tasks[-1])
    a = simulate(scenario, tasks[-1].controller, cache=cache)
    b = simulate(with_overrides(artifacts.scenario, dict(tasks[-1].sample.overrides) | {"plant.fmu": str(artifacts.local_fmu())}),
                 tasks[-1].controller)
    assert a.complete and cache.prepared.hits == 1
    assert_same_records(a, b)
    plant = prepare(scenario, cache=cache).plant
    assert len(plant.binaries.extractions) == 1 and sorted(plant._idle) == sorted(t.controller for t in tasks[:3])
    cache.clear()
    assert not plant.binaries.extractions and not plant._idle


CHANGES = [  # each with a controller it alters
    ({"plant.parameters.payload": 0.15}, "PID"),         # the plant
    ({"plant.parameters.bv": 0.02}, "PID"),
    ({"nominal.geometry.mn": 0.25}, "PD-SMC"),           # the controllers' model
    ({"sensors.seed": 7}, "PID"),                        # the noise
    ({"sensors.noise_std": 2e-4}, "PID"),
    ({"controllers.PID.gains.Kp": 300.0}, "PID"),        # a gain
    ({"controllers.PID.start": "bumpless"}, "PID"),      # the law's start state
    ({"disturbances": [{"time": 0.05, "joint": 2, "value": 0.3, "duration": 0.02}]}, "PID"),  # the disturbance table
    ({"simulation.duration": 0.15}, "PID"),              # the grid (and the tables on it)
    ({"robot.L": 0.16}, "PID"),                          # the geometry (the path's angles, the plant's L)
    ({"trajectory.T": 3.0}, "PID"),                      # the path
    ({"plant.initial_offset": [0.01, 0.0, 0.0]}, "PID"),  # the plant's start
    ({"plant.initial_velocity_offset": [0.0, 0.1, 0.0]}, "PID"),
]


@pytest.mark.parametrize("change, controller", CHANGES, ids=lambda c: next(iter(c)) if isinstance(c, dict) else "")
def test_a_sample_that_changes_a_value_gets_its_own_setup(paper, change, controller):
    # The sample before it left its whole set-up, noise and kernel in the cache: a stale hit would
    # give that sample's record (the change alters it), the cache must give this sample's.
    base = with_overrides(paper, {"sensors.noise_std": 1e-4, "sensors.seed": 3, "nominal.geometry": {}})
    cache, records = SetupCache(), []
    for overrides in ({}, change, {}, change):
        scenario = cache.scenario(base, overrides, lambda: with_overrides(base, overrides))
        records.append(simulate(scenario, controller, cache=cache))
    fresh = [simulate(with_overrides(base, overrides), controller) for overrides in ({}, change)]
    assert cache.prepared.misses == 2 and cache.prepared.hits == 2
    for record, expected in zip(records, fresh + fresh):
        assert_same_records(record, expected)
    assert not np.array_equal(fresh[0].signals["tau"], fresh[1].signals["tau"])  # the change matters
    cache.clear()


def test_a_samples_setup_shares_the_pieces_its_overrides_leave_alone(paper):
    # A sample's set-up takes the earlier sample's pieces whose sections its overrides leave alone,
    # and builds the others, each equal to a set-up built afresh.
    base = with_overrides(paper, {"nominal.geometry": {}})
    cache = SetupCache()

    def both(overrides):
        made = prepare(cache.scenario(base, overrides, lambda: with_overrides(base, overrides)), cache=cache)
        return made, prepare(with_overrides(base, overrides))

    shared = ("geometry", "trajectory", "grid", "reference", "windows", "disturbance", "laws", "gains", "theta0",
              "start_velocities")
    (a, _), (b, fresh) = both({"plant.parameters.payload": 0.1}), both({"plant.parameters.payload": 0.12,
                                                                         "nominal.geometry.mn": 0.21})
    assert all(getattr(a, name) is getattr(b, name) for name in shared)
    assert b.nominal.geometry.mn == fresh.nominal.geometry.mn == 0.21 != a.nominal.geometry.mn
    assert b.parameters == fresh.parameters != a.parameters
    (c, fresh), (d, fresh_d) = both({"metrics.windows": {"late": [0.1, None]}}), both({"simulation.duration": 0.1})
    assert c.grid is b.grid and c.windows is not b.windows and c.windows == fresh.windows and "late" in c.windows
    assert d.grid is not c.grid and d.grid == fresh_d.grid and len(d.reference.t) == len(fresh_d.reference.t)
    assert d.disturbance is not c.disturbance and d.windows == fresh_d.windows
    for made in (fresh, fresh_d):
        made.close()
    cache.clear()


def test_an_edited_csv_spline_file_is_a_new_trajectory(tmp_path, paper):
    # The trajectory and reference tables, and a sample's whole set-up, key on the file's content:
    # the same name with other waypoints gives the other reference.
    path = tmp_path / "waypoints.csv"
    path.write_text("t,x,y,z\n0,0,0,-0.30\n0.2,0.02,0.01,-0.29\n")
    scenario = with_overrides(paper, {"trajectory": {"type": "csv_spline", "file": str(path)}})
    cache = SetupCache()
    made = cache.scenario(scenario, {}, lambda: with_overrides(scenario, {}))
    before = [prepare(scenario, cache=cache).reference, prepare(made, cache=cache).reference]
    path.write_text("t,x,y,z\n0,0,0,-0.30\n0.2,-0.02,0.03,-0.31\n")
    after = [prepare(scenario, cache=cache).reference, prepare(made, cache=cache).reference]
    fresh = prepare(scenario).reference
    assert all(same_sample(reference, fresh) for reference in after)
    assert not any(same_sample(reference, fresh) for reference in before)
    assert cache.trajectories.misses == 2 and cache.prepared.misses == 2
    cache.clear()


@pytest.mark.parametrize("solver", [0, 1], ids=["rk4", "dopri"])
def test_a_reset_plant_instance_runs_as_a_new_one(paper, solver):
    # fmi2Reset then the parameters and initialisation again: the same records as a new instance,
    # run after run, whatever the previous run left in the solver (an adaptive step, its stages).
    scenario = with_overrides(paper, {"plant.parameters.solver": solver, "sensors.noise_std": 1e-4})
    cache = SetupCache()
    records = [simulate(scenario, name, cache=cache) for name in ("PD-ASMC", "PID", "PD-ASMC", "PID")]
    plant = prepare(scenario, cache=cache).plant
    assert plant.resettable and sorted(plant._idle) == ["PD-ASMC", "PID"]
    for record, name in zip(records, ("PD-ASMC", "PID") * 2):
        assert_same_records(record, simulate(scenario, name))
    cache.clear()


def test_another_tools_fmu_gets_a_new_instance_for_each_run(foreign_fmu):
    scenario = scenario_for(foreign_fmu, FOREIGN_PORTS, duration=0.05)
    cache = SetupCache()
    first, second = (simulate(scenario, "PID", engine="python", cache=cache) for _ in range(2))
    plant = prepare(scenario, cache=cache).plant
    assert not plant.resettable and not plant._idle and len(plant.binaries._idle) == 1
    assert_same_records(first, second)
    cache.clear()


def test_the_next_instance_reuses_the_loaded_binary(rigid_fmu):
    from delta_cosim.fmi import FMU

    fmu = FMU(rigid_fmu)
    try:
        first = fmu.binaries.take("a")
        fmu.binaries.give_back(first)
        assert fmu.binaries.take("b") is first and first.instanceName == "b"
    finally:
        fmu.close()


def test_a_binary_only_instantiable_once_per_process_is_reloaded_for_each_instance(tmp_path, rigid_fmu):
    # Such a binary may keep state in globals: each instance must start from a fresh load.
    import zipfile

    from delta_cosim.fmi import FMU

    once = tmp_path / "once.fmu"
    with zipfile.ZipFile(rigid_fmu) as src, zipfile.ZipFile(once, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "modelDescription.xml":
                data = data.replace(b"<CoSimulation ", b'<CoSimulation canBeInstantiatedOnlyOncePerProcess="true" ', 1)
            dst.writestr(item, data)
    fmu = FMU(once)
    try:
        assert fmu.model_description.coSimulation.canBeInstantiatedOnlyOncePerProcess
        first = fmu.binaries.take("a")
        fmu.binaries.give_back(first)
        second = fmu.binaries.take("b")
        assert not fmu.binaries._idle and second is not first
        fmu.binaries.give_back(second)
    finally:
        fmu.close()


def test_a_replaced_fmu_file_is_opened_afresh(tmp_path, rigid_fmu, lumped_fmu):
    from delta_cosim.fmi import FMU

    cache, path = SetupCache(plants=4), tmp_path / "plant.fmu"
    shutil.copy(rigid_fmu, path)
    first, owned = cache.plant(path, lambda: FMU(path))
    assert not owned and cache.plant(path, lambda: FMU(path))[0] is first
    staged = tmp_path / "staged.fmu"
    shutil.copy(lumped_fmu, staged)
    os.replace(staged, path)  # as a rebuild writes it: a new file under the same name
    second, _ = cache.plant(path, lambda: FMU(path))
    assert second is not first and second.guid == FMU(lumped_fmu).guid != first.guid
    cache.clear()


def test_a_samples_setup_is_built_again_for_a_replaced_fmu_file(tmp_path, paper, rigid_fmu, lumped_fmu):
    path = tmp_path / "plant.fmu"
    shutil.copy(rigid_fmu, path)
    scenario = with_overrides(paper, {"plant.fmu": str(path)})
    cache = SetupCache()
    made = cache.scenario(scenario, {}, lambda: with_overrides(scenario, {}))
    first = prepare(made, cache=cache)
    assert prepare(made, cache=cache) is first
    staged = tmp_path / "staged.fmu"
    shutil.copy(lumped_fmu, staged)
    os.replace(staged, path)  # a rebuild: a new file under the same name
    second, fresh = prepare(made, cache=cache), prepare(made)
    assert second is not first and second.plant.guid == fresh.plant.guid != first.plant.guid
    assert cache.prepared.misses == 2
    fresh.close(), cache.clear()


def test_a_samples_controllers_share_the_plant_its_first_run_found_and_the_next_sample_opens_a_replaced_one(
        tmp_path, paper, rigid_fmu, lumped_fmu):
    # sample_prepared hands a sample's set-up to its next controllers, on the plant FMU file as the
    # sample's first run found it; another sample object goes through the keyed tables, which read
    # the file's identity again.
    path = tmp_path / "plant.fmu"
    shutil.copy(rigid_fmu, path)
    scenario = with_overrides(paper, {"plant.fmu": str(path)})
    cache, sample, artifacts = SetupCache(), object(), object()

    def make():
        return prepare(cache.scenario(scenario, {}, lambda: with_overrides(scenario, {})), cache=cache)

    first = cache.sample_prepared(sample, artifacts, make, still_current)
    assert cache.sample_prepared(sample, artifacts, make, still_current) is first and cache.prepared.hits == 0
    other = object()
    assert cache.sample_prepared(other, artifacts, make, still_current) is first and cache.prepared.hits == 1
    staged = tmp_path / "staged.fmu"
    shutil.copy(lumped_fmu, staged)
    os.replace(staged, path)  # a rebuild: a new file under the same name
    assert cache.sample_prepared(other, artifacts, make, still_current) is first  # its next controller: as it began
    second, fresh = cache.sample_prepared(object(), artifacts, make, still_current), prepare(scenario)
    assert second is not first and second.plant.guid == fresh.plant.guid != first.plant.guid
    fresh.close(), cache.clear()
    assert not still_current(second)  # its plant FMU closed with the cache


def test_the_plant_table_is_bounded_and_closes_what_it_drops(rigid_fmu, lumped_fmu):
    from delta_cosim.fmi import FMU

    cache = SetupCache(plants=1)
    rigid, _ = cache.plant(rigid_fmu, lambda: FMU(rigid_fmu))
    folder = Path(rigid.unzipdir)
    cache.plant(lumped_fmu, lambda: FMU(lumped_fmu))
    assert len(cache.plants) == 1 and not folder.exists() and not rigid.binaries.extractions
    cache.clear()


def test_after_fmi2_fatal_a_cached_plant_loads_a_fresh_extraction(foreign_fmu):
    # As without the cache (test_master.py): the input of step 50 is refused with fmi2Fatal, and
    # the next run, in the next task, must not call into that binary again.
    refused = scenario_for(foreign_fmu, FOREIGN_PORTS, parameters="max_torque: 100.0",
                           extra="disturbances: [{time: 0.05, joint: 1, value: 300.0, duration: 0.2}]\n")
    cache = SetupCache()
    first = simulate(refused, "PID", engine="python", cache=cache)
    plant = prepare(refused, cache=cache).plant
    assert plant.binaries.corrupted and len(plant.binaries.extractions) == 1 and not plant.binaries._idle
    second = simulate(refused, "PID", engine="python", cache=cache)
    assert len(plant.binaries.extractions) == 2 and plant.binaries.extractions[0] != plant.binaries.extractions[1]
    fresh = simulate(refused, "PID", engine="python")
    assert first.message.endswith("fmi2SetReal returned Fatal at t = 0.05 s") and len(first.t) == 50
    for name, values in fresh.signals.items():
        assert np.array_equal(values, first.signals[name]) and np.array_equal(values, second.signals[name]), name
    folders = list(plant.binaries.extractions)
    cache.clear()
    assert not any(Path(f).exists() for f in folders)


def test_fatal_plant_errors_do_not_pile_up_extractions_with_the_cache(foreign_fmu):
    # A sweep keeps its opened FMU for the whole process; every fmi2Fatal makes the next instance
    # load a fresh extraction. The corrupted ones are never called again and must not pile up on
    # disk, one per failing sample, until the worker exits (or forever, if it is killed).
    refused = scenario_for(foreign_fmu, FOREIGN_PORTS, parameters="max_torque: 100.0",
                           extra="disturbances: [{time: 0.05, joint: 1, value: 300.0, duration: 0.2}]\n")
    cache = SetupCache()
    try:
        records = [simulate(refused, "PID", engine="python", cache=cache) for _ in range(3)]
        plant = prepare(refused, cache=cache).plant
        assert all(r.message.endswith("fmi2SetReal returned Fatal at t = 0.05 s") and len(r.t) == 50 for r in records)
        assert len(set(plant.binaries.extractions)) == 3  # each run after a fatal one had its own fresh copy
        assert not any(Path(folder).exists() for folder in plant.binaries.extractions)  # each gone with its fatal error
    finally:
        cache.clear()


def test_a_geometry_is_shared_by_equal_fields_and_built_for_others(paper):
    # build_geometry keeps one geometry per set of field values: the same values give the very object,
    # another value its own geometry, equal to the paper's with that field replaced.
    from delta_cosim.cosim.preparation import build_geometry, build_nominal

    longer = with_overrides(paper, {"robot.L": 0.16, "nominal.geometry": {"mn": 0.25}})
    assert build_geometry(paper) is build_geometry(with_overrides(paper, {}))
    assert build_geometry(paper) == DeltaGeometry.paper()
    assert build_geometry(longer) == dataclasses.replace(DeltaGeometry.paper(), L=0.16)
    assert build_nominal(longer, build_geometry(longer)).geometry == dataclasses.replace(DeltaGeometry.paper(), mn=0.25)
    # A refused value is refused as dataclasses.replace refuses it, every time.
    from delta_cosim.cosim.preparation import geometry_of
    from delta_cosim.robot.geometry import GeometryError

    for _ in range(2):
        with pytest.raises(GeometryError) as ours:
            geometry_of((("L", -0.1),))
        with pytest.raises(GeometryError) as theirs:
            dataclasses.replace(DeltaGeometry.paper(), L=-0.1)
        assert str(ours.value) == str(theirs.value)


def test_the_kept_compiled_loop_of_an_instance_serves_each_run_as_a_new_one(paper):
    # One instance and one kernel run a diverging sample (stopped at once), one with noise, and one with a disturbance and a shorter grid: each run's record is that of a fresh
    # loop (no cache), so nothing of the run before (its rows, tables or stop) carries over.
    from delta_cosim.cosim import fastloop

    base = with_overrides(paper, {"nominal.geometry": {}})
    samples = [{"simulation.limits.omega": 1e-6}, {"sensors.noise_std": 1e-4, "sensors.seed": 5},
               {"disturbances": [{"time": 0.05, "joint": 1, "value": 0.2, "duration": 0.02}], "simulation.duration": 0.1},
               {}]
    cache, loops = SetupCache(), set()
    for overrides in samples:
        scenario = cache.scenario(base, overrides, lambda: with_overrides(base, overrides))
        record = simulate(scenario, "PD-SMC", cache=cache)
        loops |= {id(rig.loop) for rigs in cache.kernels._idle.values() for rig in rigs}
        assert all(isinstance(rig.loop, fastloop.FastLoop) for rigs in cache.kernels._idle.values() for rig in rigs)
        assert_same_records(record, simulate(with_overrides(base, overrides), "PD-SMC"))
        assert record.complete == ("simulation.limits.omega" not in overrides)
    assert len(loops) == 1 and cache.kernels.made == 1  # one loop, re-pointed for every run
    cache.clear()


def test_a_measured_run_reuses_its_laws_recorder_and_a_returned_record_never_does(paper):
    # With measure, a run records into the tables its law's rig kept from the run before; each
    # measured record is that of a fresh run, and a record handed out shares no memory with them.
    from delta_cosim.cosim.master import simulate_prepared

    base = with_overrides(paper, {"nominal.geometry": {}})
    cache, tables = SetupCache(), []

    def copied(record):
        tables.append(record.signals["theta"].base)
        return {name: values.copy() for name, values in record.signals.items()}

    for overrides in ({"sensors.noise_std": 1e-4, "sensors.seed": 5}, {"plant.parameters.payload": 0.1}):
        prep = prepare(cache.scenario(base, overrides, lambda: with_overrides(base, overrides)), cache=cache)
        measured = simulate_prepared(prep, prep.controller_index("PD-SMC"), measure=copied)
        fresh = simulate(with_overrides(base, overrides), "PD-SMC")
        assert measured.keys() == fresh.signals.keys()
        assert all(np.array_equal(measured[name], fresh.signals[name]) for name in measured)
        handed = simulate_prepared(prep, prep.controller_index("PD-SMC"))
        assert all(not np.shares_memory(values, tables[-1]) for values in handed.signals.values())
        assert_same_records(handed, fresh)
    assert tables[0] is tables[1]  # the second measured run recorded into the first one's tables
    # Two controllers of one law take turns with its rig, each on its own plant instance.
    twice = with_overrides(base, {"controllers": [{"name": "A", "law": "pd-smc"}, {"name": "B", "law": "pd-smc"}]})
    prep = prepare(cache.scenario(twice, {}, lambda: with_overrides(twice, {})), cache=cache)
    fresh = {name: simulate(with_overrides(twice, {}), name) for name in ("A", "B")}
    for name in ("A", "B", "A", "B"):
        measured = simulate_prepared(prep, prep.controller_index(name), measure=copied)
        assert all(np.array_equal(measured[signal], values) for signal, values in fresh[name].signals.items())
    cache.clear()


def test_a_parameter_accepted_before_does_not_let_another_value_or_type_through(paper):
    # The plant FMU is opened once; the values it accepted are not checked again, but a value
    # outside its range, or true for a Real, is still refused, located at its field.
    from delta_cosim.scenario import ScenarioError

    cache = SetupCache()
    for value in (1.0, 0.05, 1.0):
        prepare(with_overrides(paper, {"plant.parameters.payload": value}), cache=cache)
    for value, refusal in ((-0.1, "-0.1 kg is outside the range"), (True, "give a number, not true")):
        with pytest.raises(ScenarioError, match=f"plant.parameters.payload: .*{refusal}"):
            prepare(with_overrides(paper, {"plant.parameters.payload": value}), cache=cache)
    cache.clear()


def test_a_samples_setup_kept_for_another_scenario_object_is_not_handed_out(paper):
    # A sample's key names its base by id; once that base's scenario entry is gone, a new base can
    # take the same id and overrides. The set-up kept under the key was built from the old sample's
    # scenario: the new one must get its own, built from itself.
    cache = SetupCache()
    old = cache.scenario(paper, {"sensors.seed": 5}, lambda: with_overrides(paper, {"sensors.seed": 5}))
    kept = prepare(old, cache=cache)
    (key,) = list(cache.prepared._items)
    other = with_overrides(paper, {"sensors.seed": 6})  # stands for the new base's sample under the same key
    built = cache.prepared_run(key, other, lambda: prepare(other))
    assert built is not kept and built.scenario is other
    again = cache.prepared_run(key, old, lambda: prepare(old))
    assert again.scenario is old  # and back, for the old one
    for made in (built, again):  # built without the cache: each owns its extracted FMU
        made.close()
    cache.clear()
