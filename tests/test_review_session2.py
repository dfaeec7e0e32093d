"""Review of the output pool, sweep batching, the set-up cache and parameter ranges: failure paths.

Each test reproduces a fault found in review and checks the behaviour that must hold instead.
"""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_sweep_run import SCENARIO as SWEEP_SCENARIO

ROOT = Path(__file__).resolve().parents[1]


def alive(pid: int) -> bool:
    """Whether process ``pid`` exists and is not a zombie (a reparented zombie has exited)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


# A parent that starts the output pool as the command line does, reports its worker and then waits.
POOL_PARENT = """
import os, sys, time
os.environ["DELTA_COSIM_OUTPUT_WORKERS"] = "1"
from delta_cosim.report import pool
pool.start(figures=True)
print(pool.submit(os.getpid).result(timeout=60), flush=True)
time.sleep(600)
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the parent-death signal is Linux's")
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_output_workers_do_not_outlive_a_killed_parent(sig):
    # A worker left behind waits for jobs forever and keeps the parent's stdout and stderr open:
    # `subprocess.run(["delta-cosim", ...], capture_output=True, timeout=...)` then never returns.
    parent = subprocess.Popen([sys.executable, "-c", POOL_PARENT], stdout=subprocess.PIPE, text=True,
                              cwd=ROOT, start_new_session=True)
    worker = int(parent.stdout.readline())
    try:
        assert worker != parent.pid and alive(worker)
        parent.send_signal(sig)
        parent.wait(timeout=60)
        deadline = time.monotonic() + 60  # a bound on the wait, not a timing requirement
        while alive(worker) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not alive(worker), "the output worker outlived its parent"
        assert parent.stdout.read() == ""  # end of file: no process holds the pipe any more
    finally:
        if alive(worker):
            os.kill(worker, signal.SIGKILL)
        parent.stdout.close()


# The sweep tests' lumped-plant scenario, 0.1 s a run.
SWEEP_BASE = SWEEP_SCENARIO.replace("duration: 0.3", "duration: 0.1")


def kill_worker_running(keys):
    """A worker plugin: the worker process dies (as in a segfault) whenever it starts a task in ``keys``."""
    from distributed import WorkerPlugin

    class KillWorkerRunning(WorkerPlugin):  # local: cloudpickle sends it to the workers by value
        def __init__(self, keys):
            self.keys = set(keys)

        def transition(self, key, start, finish, *args, **kwargs):
            if finish == "executing" and key in self.keys:
                os._exit(1)

    return KillWorkerRunning(keys)


def radius_sweep(folder: Path, name: str, count: int):
    """A grid sweep of ``count`` flower radii over the short lumped-plant scenario, loaded."""
    from delta_cosim.sweep import load_sweep

    (folder / "base.yaml").write_text(SWEEP_BASE)
    values = ", ".join(f"{0.01 + 0.0005 * k:.4f}" for k in range(count))
    (folder / "sweep.yaml").write_text(f"name: {name}\nbase: base.yaml\n"
                                       f"grid:\n  R: {{path: trajectory.R, values: [{values}]}}\n")
    return load_sweep(folder / "sweep.yaml")


def run_with_deaths(sweep, out: Path, workers: int, deadly: list[str], config: dict):
    """``run_sweep`` on a LocalCluster of ``workers`` whose worker dies on starting any key in ``deadly``."""
    import logging

    import dask
    from distributed import Client, LocalCluster

    from delta_cosim.sweep import run_sweep

    with dask.config.set(config), \
            LocalCluster(n_workers=workers, threads_per_worker=1, dashboard_address=":0",
                         silence_logs=logging.CRITICAL) as cluster:
        with Client(cluster) as client:  # closed before the sweep's own client connects
            client.wait_for_workers(workers)
            client.register_plugin(kill_worker_running(deadly))
        return run_sweep(sweep, out, scheduler=cluster.scheduler_address, retries=0, figures=False)


def test_a_run_that_kills_its_worker_loses_only_its_own_row(tmp_path):
    # Runs travel to Dask in batches; a batch whose worker died too often must not take the other
    # runs of the batch with it (they would be reported lost, and the culprit hidden among them).
    from delta_cosim.sweep import plan
    from delta_cosim.sweep.runner import batches

    workers = 3
    sweep = radius_sweep(tmp_path, "batch_test", 32)
    tasks = plan(sweep)
    last = batches(tasks, workers)[-1]
    assert len(last) == 2  # the culprit (the very last run) shares its batch, second in it
    partner, culprit = last
    # Its batch dies, and so does the culprit run alone (the fixed runner's way of finding it).
    deadly = [f"sweep-{partner.key}-2", f"sweep-{culprit.key}-1"]
    # A task is given up at the first death of its worker, and a worker holds one task at a time, so
    # a death can take the run that caused it and nothing else.
    config = {"distributed.scheduler.allowed-failures": 0, "distributed.scheduler.worker-saturation": 1.0}
    result = run_with_deaths(sweep, tmp_path / "out", workers, deadly, config)
    status = {row["key"]: row["status"] for row in result.rows}
    assert len(status) == len(tasks)
    assert status.pop(culprit.key) == "lost"
    assert set(status.values()) == {"ok"}


def test_the_death_of_the_only_worker_loses_no_other_run(tmp_path):
    # With one worker, its death took the shared artifacts with it when they were scattered data:
    # every later run was reported lost. As a task's result they are recomputed on the new worker.
    from delta_cosim.sweep import plan
    from delta_cosim.sweep.runner import batches

    sweep = radius_sweep(tmp_path, "one_worker", 16)
    tasks = plan(sweep)
    first = batches(tasks, 1)[0]
    assert len(first) > 1
    result = run_with_deaths(sweep, tmp_path / "out", 1, [f"sweep-{first[0].key}-{len(first)}"],
                             {"distributed.scheduler.allowed-failures": 0})
    assert len(result.rows) == len(tasks)
    assert {row["status"] for row in result.rows} == {"ok"}  # the first batch's runs ran again one by one


def test_fatal_plant_errors_do_not_pile_up_extractions_with_the_cache(foreign_fmu):
    # A sweep keeps its opened FMU for the whole process; every fmi2Fatal makes the next instance
    # load a fresh extraction. The corrupted ones are never called again and must not pile up on
    # disk, one per failing sample, until the worker exits (or forever, if it is killed).
    from cosim_helpers import FOREIGN_PORTS, scenario_for
    from delta_cosim.cosim import simulate
    from delta_cosim.cosim.preparation import prepare
    from delta_cosim.cosim.setup_cache import SetupCache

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


def test_a_bound_given_by_another_parameter_is_left_out_not_refused(tmp_path):
    # FMI min/max are numbers, so a Modelica bound that names a parameter cannot be exported; such a
    # model built before bounds were carried into the FMU, and must still build (without that bound).
    from delta_cosim.fmu_build.frontend import load_modelica

    source = tmp_path / "Bounded.mo"
    source.write_text("""model Bounded
  parameter Real m_low(unit="kg", min=0) = 0.5 "smallest mass";
  parameter Real m(unit="kg", min=m_low, max=2) = 1 "mass";
  Real x(start=0);
equation
  der(x) = -x/m;
end Bounded;
""")
    bounds = {v.name: (v.min, v.max) for v in load_modelica(source).parameters}
    assert bounds == {"m_low": (0.0, None), "m": (None, 2.0)}
