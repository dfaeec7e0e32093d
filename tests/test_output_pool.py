"""The output pool draws the same figures as the calling process would, and loses none to a dead worker."""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from delta_cosim.report import pool, write_run

from cosim_helpers import REPORT_SCENARIO, ROOT, synthetic_records

STEMS = ("joint_errors", "torques", "rmse", "cartesian_errors", "path_3d")


def write(out, workers, monkeypatch):
    monkeypatch.setenv(pool.WORKERS_ENV, str(workers))
    pool.stop()
    pool.start(figures=True)
    return write_run(out, synthetic_records(), {"plant_guid": "{synthetic}"}, REPORT_SCENARIO)


@pytest.fixture(autouse=True)
def fresh_pool():
    yield
    pool.stop()  # later tests start their own


@pytest.fixture
def workers_possible():
    if pool.start_method() is None:  # e.g. `pytest` run by path with threads left by earlier tests
        pytest.skip("no output workers can start in this process; figures are drawn in-process")


def test_pool_figures_are_byte_identical_to_in_process_ones(tmp_path, monkeypatch, workers_possible):
    in_process = write(tmp_path / "here", 0, monkeypatch)
    assert pool._pool is None  # nothing was forked: the reference really is in-process
    pooled = write(tmp_path / "pool", 1, monkeypatch)
    assert pool._pool is not None
    assert [p.name for p in pooled] == [p.name for p in in_process]
    for stem in STEMS:
        assert (tmp_path / "pool" / f"{stem}.png").read_bytes() == (tmp_path / "here" / f"{stem}.png").read_bytes()


@pytest.fixture
def copies_possible(workers_possible):
    if not sys.platform.startswith("linux"):
        pytest.skip("the worker forks its copies on Linux only; elsewhere it draws alone")


def test_two_drawing_processes_draw_the_same_figures_as_the_calling_process(tmp_path, monkeypatch, copies_possible):
    in_process = write(tmp_path / "here", 0, monkeypatch)
    pooled = write(tmp_path / "two", 2, monkeypatch)
    assert pool.draw_processes() == 2
    assert [p.name for p in pooled] == [p.name for p in in_process]
    for stem in STEMS:
        assert (tmp_path / "two" / f"{stem}.png").read_bytes() == (tmp_path / "here" / f"{stem}.png").read_bytes()


def wait_until(path: Path) -> None:
    deadline = time.monotonic() + 60  # a bound on the wait, not a timing requirement
    while not path.exists() and time.monotonic() < deadline:
        time.sleep(0.01)


def rendezvous(worker: int, marker: str) -> int:
    """A call of a batch: in a copy of the worker, leave ``marker`` and die; in the worker itself,
    wait for the marker (so the copy has surely taken the other call), then return its pid."""
    if os.getpid() != worker:
        Path(marker).touch()
        os.kill(os.getpid(), signal.SIGKILL)
    wait_until(Path(marker))
    return os.getpid()


def start_two(monkeypatch) -> int:
    """Start the pool with two drawing processes; the worker's pid."""
    monkeypatch.setenv(pool.WORKERS_ENV, "2")
    pool.stop()
    pool.start(figures=True)
    return pool.submit(os.getpid).result(timeout=60)


def test_a_call_lost_with_a_copy_of_the_worker_is_redone_by_the_worker(tmp_path, monkeypatch, copies_possible):
    worker = start_two(monkeypatch)
    calls = [(rendezvous, (worker, str(tmp_path / "copy-died")))] * 2
    assert pool.gather(pool.submit_all(calls), calls) == [worker, worker]
    assert (tmp_path / "copy-died").exists()  # the copy took one call, and died in it
    assert pool.submit(os.getpid).result(timeout=60) == worker  # the worker still serves


def fail_where(worker: int) -> None:
    raise ValueError("in the copy" if os.getpid() != worker else "in the worker")


def test_an_error_in_a_copy_reaches_the_caller(monkeypatch, copies_possible):
    worker = start_two(monkeypatch)
    calls = [(fail_where, (worker,))] * 4
    futures = pool.submit_all(calls)
    messages = {str(f.exception(timeout=60)) for f in futures}
    assert messages <= {"in the copy", "in the worker"} and messages
    with pytest.raises(ValueError):
        pool.gather(futures, calls)


def wait_then_leave(go: str, done: str) -> None:
    wait_until(Path(go))
    Path(done).touch()


def test_a_cancelled_batch_begins_no_further_call(tmp_path, monkeypatch, copies_possible):
    start_two(monkeypatch)
    calls = [(wait_then_leave, (str(tmp_path / "go"), str(tmp_path / f"done{i}"))) for i in range(6)]
    futures = pool.submit_all(calls)
    pool.cancel(futures)
    (tmp_path / "go").touch()
    pool.submit(os.getpid).result(timeout=60)  # the worker has finished with the batch
    assert len(list(tmp_path.glob("done*"))) <= 2  # at most the calls begun before the cancel, one per process
    assert all(f.cancelled() for f in futures)


@pytest.mark.parametrize("processes", [1, 2])
def test_a_call_supplied_late_is_run_and_one_given_up_frees_the_process_waiting_for_it(monkeypatch, processes,
                                                                                     workers_possible):
    monkeypatch.setenv(pool.WORKERS_ENV, str(processes))
    pool.stop()
    pool.start(figures=True)
    worker = pool.submit(os.getpid).result(timeout=60)
    calls = [(os.getpid, ()), (os.getpid, ())]
    futures = pool.submit_all(calls[:1], late=1)
    pool.supply(futures, calls[1:])
    assert os.getpid() not in pool.gather(futures, calls)  # both drawn by the pool's processes
    given_up = pool.submit_all(calls[:1], late=1)
    pool.cancel(given_up)  # its late call never comes
    assert pool.submit(os.getpid).result(timeout=60) == worker  # no process was left waiting for it
    assert given_up[-1].cancelled()


def test_a_killed_worker_loses_no_file(tmp_path, monkeypatch, workers_possible):
    write(tmp_path / "ref", 0, monkeypatch)
    monkeypatch.setenv(pool.WORKERS_ENV, "1")
    pool.start(figures=True)
    pid = pool.submit(os.getpid).result(timeout=30)
    os.kill(pid, signal.SIGKILL)
    paths = write_run(tmp_path / "run", synthetic_records(), {"plant_guid": "{synthetic}"}, REPORT_SCENARIO)
    for stem in STEMS:
        assert (tmp_path / "run" / f"{stem}.png").read_bytes() == (tmp_path / "ref" / f"{stem}.png").read_bytes()
    assert all(p.exists() for p in paths)


def test_workers_ignore_ctrl_c(monkeypatch, workers_possible):
    # Ctrl-C reaches the whole process group; the parent decides, and a worker must not die mid-file.
    monkeypatch.setenv(pool.WORKERS_ENV, "1")
    pool.stop()
    pool.start(figures=True)
    pid = pool.submit(os.getpid).result(timeout=30)
    assert pid != os.getpid()
    os.kill(pid, signal.SIGINT)
    assert pool.submit(os.getpid).result(timeout=30) == pid  # the same worker, still serving


def test_no_workers_inside_a_daemonic_process(monkeypatch):
    import multiprocessing

    monkeypatch.delenv(pool.WORKERS_ENV, raising=False)
    monkeypatch.setattr(multiprocessing.current_process(), "daemon", True, raising=False)
    assert pool.worker_count() == 0


def test_the_command_line_starts_no_worker_for_a_run_without_figures(tmp_path, monkeypatch, rigid_fmu):
    from cosim_helpers import scenario_text
    from delta_cosim.cli import main

    monkeypatch.setenv(pool.WORKERS_ENV, "1")
    pool.stop()
    path = tmp_path / "s.yaml"
    path.write_text(scenario_text(rigid_fmu, duration=0.05))  # output: {figures: false}
    assert main(["run", str(path), "--out", str(tmp_path / "a")]) == 0
    assert pool._pool is None  # started early by the command line, stopped once the scenario said no
    assert main(["run", str(path), "--out", str(tmp_path / "b"), "--no-figures"]) == 0
    assert pool._pool is None and not list((tmp_path / "b").glob("*.png"))


def test_the_library_run_starts_no_process_unless_its_caller_opens_the_workers(tmp_path, monkeypatch, rigid_fmu,
                                                                              workers_possible):
    import multiprocessing

    from cosim_helpers import scenario_for
    from delta_cosim.cosim import run
    from delta_cosim.scenario import with_overrides

    monkeypatch.setenv(pool.WORKERS_ENV, "1")
    pool.stop()
    scenario = with_overrides(scenario_for(rigid_fmu, duration=0.05), {"output.figures": True})
    before = set(multiprocessing.active_children())
    here = run(scenario, out_dir=tmp_path / "here")
    assert pool._pool is None and not set(multiprocessing.active_children()) - before  # drawn in this process
    with pool.drawing_workers():  # asked for: the caller's workers, for this block only
        assert pool._pool is not None
        pooled = run(scenario, out_dir=tmp_path / "pooled")
    assert pool._pool is None
    pngs = sorted(p.name for p in here.paths if p.suffix == ".png")
    assert pngs and pngs == sorted(p.name for p in pooled.paths if p.suffix == ".png")
    for name in pngs:
        assert (tmp_path / "here" / name).read_bytes() == (tmp_path / "pooled" / name).read_bytes()


def test_the_command_line_stops_its_workers_when_it_ends(tmp_path, monkeypatch, rigid_fmu, workers_possible):
    from cosim_helpers import scenario_text
    from delta_cosim.cli import main

    monkeypatch.setenv(pool.WORKERS_ENV, "1")
    pool.stop()
    path = tmp_path / "s.yaml"
    path.write_text(scenario_text(rigid_fmu, duration=0.05).replace("output: {figures: false}", "output: {figures: true}"))
    assert main(["run", str(path), "--out", str(tmp_path / "run")]) == 0
    assert pool._pool is None and list((tmp_path / "run").glob("*.png"))


def test_a_relative_run_folder_is_the_callers_even_after_a_change_of_directory(tmp_path, monkeypatch):
    # The worker starts in one working directory; the next run is asked for from another.
    monkeypatch.setenv(pool.WORKERS_ENV, "1")
    pool.stop()
    (tmp_path / "first").mkdir()
    (tmp_path / "second").mkdir()
    monkeypatch.chdir(tmp_path / "first")
    pool.start(figures=True)
    monkeypatch.chdir(tmp_path / "second")
    paths = write_run("run", synthetic_records(), {"plant_guid": "{synthetic}"}, REPORT_SCENARIO)
    assert all(not p.is_absolute() and (tmp_path / "second" / p).exists() for p in paths)
    assert {f"{stem}.png" for stem in STEMS} <= {p.name for p in paths}
    assert not (tmp_path / "first" / "run").exists()


def test_start_method_forks_only_single_threaded_and_never_spawns_an_unguarded_script(monkeypatch):
    import sys
    import threading
    import types

    script = types.ModuleType("__main__")
    script.__file__, script.__spec__ = "/somewhere/user_script.py", None  # run as `python user_script.py`
    module = types.ModuleType("__main__")
    module.__file__, module.__spec__ = "/somewhere/pkg/__main__.py", object()  # run as `python -m pkg`
    notebook = types.ModuleType("__main__")  # no file at all
    monkeypatch.setattr(threading, "active_count", lambda: 1)
    monkeypatch.setitem(sys.modules, "__main__", script)
    assert pool.start_method() == ("fork" if sys.platform.startswith("linux") else None)
    monkeypatch.setattr(threading, "active_count", lambda: 3)
    assert pool.start_method() is None  # spawn would re-run the script's unguarded code
    for main in (module, notebook):
        monkeypatch.setitem(sys.modules, "__main__", main)
        assert pool.start_method() == "spawn"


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


# The command line as `delta-cosim run` starts it, noting what was imported when the worker forked.
EARLY_FORK = """
import sys
heavy = ("scipy", "pydantic", "casadi", "fmpy", "yaml", "matplotlib")
from delta_cosim.report import pool
from delta_cosim.cli import main
loaded = ["numpy"] if "numpy" in sys.modules else []
start = pool.start
def noting_start(*args, **kwargs):
    loaded.extend(m for m in heavy if m in sys.modules)
    start(*args, **kwargs)
pool.start = noting_start
code = main(["run", sys.argv[1], "--out", sys.argv[2], "-q"])
print(code, "imported:" + ",".join(loaded))
"""


def test_the_command_line_forks_its_drawing_worker_before_the_heavy_imports(tmp_path, rigid_fmu):
    # matplotlib's import in the worker then overlaps the run's own imports and set-up.
    from cosim_helpers import scenario_text

    path = tmp_path / "s.yaml"
    path.write_text(scenario_text(rigid_fmu, duration=0.05).replace("output: {figures: false}", "output: {figures: true}"))
    done = subprocess.run([sys.executable, "-c", EARLY_FORK, str(path), str(tmp_path / "run")], capture_output=True,
                          text=True, cwd=ROOT, env={**os.environ, pool.WORKERS_ENV: "2"})
    code, loaded = done.stdout.splitlines()[-1].split(" imported:")
    assert code == "0", done.stderr
    assert loaded == "", f"imported before the drawing worker was forked: {loaded}"
    assert list((tmp_path / "run").glob("*.png"))


def test_a_run_hands_out_the_figures_of_its_records_before_it_computes_the_metrics(tmp_path, monkeypatch, rigid_fmu):
    # They are drawn while the metrics are computed; the metrics' own figure (rmse) follows them.
    import delta_cosim.metric_windows as metric_windows
    from cosim_helpers import scenario_for
    from delta_cosim.cosim import run
    from delta_cosim.report import figures, write_run
    from delta_cosim.scenario import with_overrides

    monkeypatch.setenv(pool.WORKERS_ENV, "0")
    pool.stop()
    events = []
    measure, submit_all, supply = metric_windows.measure, pool.submit_all, pool.supply
    stems = lambda calls: tuple(args[3] for _, args in calls)  # noqa: E731  (draw_and_save's stem argument)
    monkeypatch.setattr(metric_windows, "measure", lambda *a, **k: events.append("metrics") or measure(*a, **k))
    monkeypatch.setattr(pool, "submit_all", lambda calls, late=0: events.append(stems(calls)) or submit_all(calls, late))
    monkeypatch.setattr(pool, "supply", lambda futures, calls: events.append(stems(calls)) or supply(futures, calls))
    scenario = with_overrides(scenario_for(rigid_fmu, duration=0.05), {"output.figures": True})
    result = run(scenario, out_dir=tmp_path / "run")
    drawn = [p.stem for p in result.paths if p.suffix == ".png"]
    assert drawn == list(figures.RUN_FIGURES)  # in the order the run lists them, rmse among them
    assert events == [tuple(s for s in drawn if s != "rmse"), *["metrics"] * len(result.records), ("rmse",)]
    again = write_run(tmp_path / "again", result.records, dict(result.metadata), result.scenario, metrics=result.metrics)
    assert [p.name for p in again if p.suffix == ".png"] == [p.name for p in result.paths if p.suffix == ".png"]
    for stem in drawn:  # handed out in one go instead: the same figures
        assert (tmp_path / "again" / f"{stem}.png").read_bytes() == (tmp_path / "run" / f"{stem}.png").read_bytes()
