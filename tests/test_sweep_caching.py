"""The set-up cache of sweep tasks (``delta_cosim.cosim.setup_cache``): what it shares between runs
gives the same references, rows and records as building everything afresh, and a sample that
changes the robot, the trajectory, the grid or the FMU file gets its own entry.

Every comparison is against the uncached computation (``cache=None``: a new trajectory, a new
sampling, a new extraction of the FMU and a fresh load of its binary), bit for bit.
"""
import dataclasses
import math
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from delta_cosim.cosim import simulate
from delta_cosim.cosim.preparation import prepare
from delta_cosim.cosim.setup_cache import SetupCache
from delta_cosim.robot import DeltaGeometry
from delta_cosim.scenario import load_scenario, with_overrides
from delta_cosim.sweep import load_sweep, plan
from delta_cosim.sweep import artifacts as sweep_artifacts
from delta_cosim.sweep.tasks import execute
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
    keys = set(a) | set(b)
    return all(k == "wall_s" or a.get(k) == b.get(k) or (isinstance(a.get(k), float) and isinstance(b.get(k), float)
                                                          and math.isnan(a[k]) and math.isnan(b[k])) for k in keys)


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


def test_cached_sweep_tasks_give_the_rows_and_records_of_uncached_ones():
    # Monte Carlo over plant parameters, nominal masses and sensor noise: every task hits the
    # trajectory, reference and FMU entries, and reuses the loaded binary of the previous instance.
    sweep = load_sweep(ROOT / "scenarios" / "sweeps" / "monte_carlo_mismatch.yaml")
    sweep.spec.overrides["simulation.duration"] = 0.3
    tasks = plan(sweep)[:6]
    artifacts = sweep_artifacts.prepare(sweep.scenario, sweep.controllers)
    cache = SetupCache()
    cached = [execute(task, artifacts, cache=cache) for task in tasks]
    fresh = [execute(task, artifacts, cache=None) for task in tasks]
    assert [row["status"] for row in cached] == ["ok"] * len(tasks)
    assert all(same_row(a, b) for a, b in zip(cached, fresh))
    assert cache.plants.misses == 1 and cache.plants.hits == len(tasks) - 1
    assert cache.references.misses == 1 and cache.references.hits == len(tasks) - 1
    # The records themselves, signal by signal.
    overrides = dict(tasks[-1].sample.overrides) | {"plant.fmu": str(artifacts.local_fmu())}
    scenario = with_overrides(artifacts.scenario, overrides)
    a, b = simulate(scenario, tasks[-1].controller, cache=cache), simulate(scenario, tasks[-1].controller)
    assert a.status == b.status == "complete"
    for name, values in b.signals.items():
        assert np.array_equal(a.signals[name], values), name
    plant = prepare(scenario, cache=cache).plant
    assert len(plant.binaries.extractions) == 1 and len(plant.binaries._idle) == 1  # one extraction, one loaded binary kept
    cache.clear()
    assert not plant.binaries.extractions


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
