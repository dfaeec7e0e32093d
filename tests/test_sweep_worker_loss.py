"""Sweeps on Dask when workers die: a run that kills its worker loses only its own row, and the
death of the only worker loses no other run (the sweep's shared artifacts are recomputed)."""
import os
from pathlib import Path

from cosim_helpers import SWEEP_SCENARIO, require_extra

require_extra("distributed")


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


#: Run in a fresh interpreter, single-threaded as the command line is, so the sweep's first worker is
#: forked from it and runs the function patched here: the run ``sys.argv[3]``-th kills its worker, as
#: a segfaulting FMU would. Prints the start method and the rows' statuses as JSON.
FORKED_SWEEP = """
import json, os, sys
import dask
from delta_cosim.sweep import load_sweep, plan, run_sweep, runner

sweep = load_sweep(sys.argv[1])
culprit = plan(sweep)[int(sys.argv[3])]
execute = runner.execute

def crashing(task, artifacts):
    if task.key == culprit.key:
        with open(sys.argv[4], "w") as died:
            died.write(str(os.getpid()))
        os._exit(1)
    return execute(task, artifacts)

runner.execute = crashing
start = runner.worker_start_method()
with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
    result = run_sweep(sweep, sys.argv[2], workers=1, retries=0, figures=False)
print(json.dumps({"start": start, "pid": os.getpid(), "statuses": [row["status"] for row in result.rows],
                  "keys": [row["key"] for row in result.rows]}))
"""


def test_a_forked_worker_that_dies_is_replaced_and_the_sweep_loses_nothing(tmp_path):
    # `--workers N` from the command line: the sweep's own LocalCluster, whose first workers are
    # forked (on Linux). The replacement is spawned (a fork now could inherit a lock held by a busy
    # thread), a fresh interpreter without the patch, where the batch's runs, run again one by one,
    # complete.
    import json
    import subprocess
    import sys

    import pytest

    from delta_cosim.sweep.store import ResultStore

    if not sys.platform.startswith("linux"):
        pytest.skip("workers are forked on Linux only")
    radius_sweep(tmp_path, "forked", 8)
    died = tmp_path / "died"
    done = subprocess.run([sys.executable, "-c", FORKED_SWEEP, str(tmp_path / "sweep.yaml"), str(tmp_path / "out"),
                           "9", str(died)],  # sample 4's second controller, amid its batch
                          capture_output=True, text=True, timeout=300, check=True)
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert result["start"] == "fork"
    assert died.exists() and int(died.read_text()) != result["pid"]  # a worker died, not the sweep's process
    assert result["statuses"] == ["ok"] * 16
    stored = ResultStore(tmp_path / "out").load()  # every row reached the results file as it came
    assert {key: row["status"] for key, row in stored.items()} == dict.fromkeys(result["keys"], "ok")


def test_workers_are_spawned_from_a_process_with_threads_of_its_own():
    # A fork copies only the calling thread: a lock held by another one would stay locked in the child.
    import threading

    from delta_cosim.sweep.runner import worker_start_method

    release = threading.Event()
    helper = threading.Thread(target=release.wait, name="an application's thread")
    helper.start()
    try:
        assert worker_start_method() is None
    finally:
        release.set()
        helper.join()
