"""Sweeps end to end on the lumped plant: a 2-worker LocalCluster equals the serial run, a failing
sample is recorded and the sweep goes on, a rerun resumes, and the outputs parse."""
import json
import logging
import math
import os
import threading
import time
from pathlib import Path

import pytest

from delta_cosim.sweep import load_sweep, run_sweep

from cosim_helpers import SWEEP_SCENARIO, comparable_rows, read_sweep_table, require_extra

ROOT = Path(__file__).resolve().parents[1]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


# R = 1 m leaves the workspace: that sample must fail with its reason, the others run.
SWEEP = """
name: test_sweep
base: base.yaml
grid:
  R: {path: trajectory.R, values: [0.02, 1.0, 0.04]}
"""


@pytest.fixture(scope="module")
def sweep_file(tmp_path_factory):
    folder = tmp_path_factory.mktemp("sweep")
    (folder / "base.yaml").write_text(SWEEP_SCENARIO)
    (folder / "sweep.yaml").write_text(SWEEP)
    return folder / "sweep.yaml"


@pytest.fixture(scope="module")
def serial(sweep_file, tmp_path_factory):
    out = tmp_path_factory.mktemp("serial")
    return run_sweep(load_sweep(sweep_file), out, serial=True)


def test_failing_sample_is_recorded_and_the_rest_run(serial):
    status = {(r["sample"], r["controller"]): r["status"] for r in serial.rows}
    assert status == {("s00000", "PID"): "ok", ("s00000", "PD-ASMC"): "ok",
                      ("s00001", "PID"): "failed", ("s00001", "PD-ASMC"): "failed",
                      ("s00002", "PID"): "ok", ("s00002", "PD-ASMC"): "ok"}
    failed = [r for r in serial.rows if r["status"] == "failed"]
    assert all("leaves the workspace" in r["reason"] and math.isnan(r["joint_rmse_total"]) for r in failed)
    good = [r for r in serial.rows if r["status"] == "ok"]
    assert all(0 < r["joint_rmse_total"] < 0.05 for r in good)  # rad: tracking, not diverging


def test_a_row_times_its_runs_stepping_within_its_task(serial):
    # The step loop's CPU time is part of the task's wall time (one thread); a failed sample never stepped.
    for row in serial.rows:
        if row["status"] == "ok":
            assert 0 < row["stepping_s"] < row["wall_s"]
        else:
            assert math.isnan(row["stepping_s"]) and row["wall_s"] > 0


def test_local_cluster_with_two_workers_equals_serial(sweep_file, serial, tmp_path):
    require_extra("distributed")
    cluster = run_sweep(load_sweep(sweep_file), tmp_path, workers=2, figures=False)
    assert cluster.ran == 6 and comparable_rows(cluster.rows) == comparable_rows(serial.rows)


def test_a_dask_scheduler_and_two_worker_processes_give_the_local_clusters_rows(sweep_file, tmp_path):
    # A user's cluster: `dask scheduler` and `dask worker` started as separate processes on the
    # loopback interface, the sweep run by the CLI with --scheduler, rows compared with a LocalCluster's.
    require_extra("distributed")
    import subprocess
    import sys

    from cosim_helpers import loopback_cluster

    from distributed import Client

    local = run_sweep(load_sweep(sweep_file), tmp_path / "local", workers=2, figures=False)
    with loopback_cluster(workers=2) as address:
        with Client(address) as client:  # started as the README advises: set up for sweeps as they start
            faults = page_fault_counter()
            state = client.run(lambda: ("delta_cosim.metric_kernel" in sys.modules, faults()))
        assert all(loaded and faults < 500 for loaded, faults in state.values()), state
        done = subprocess.run([sys.executable, "-m", "delta_cosim", "sweep", str(sweep_file), "--scheduler", address,
                               "--out", str(tmp_path / "remote"), "--no-figures"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    remote = run_sweep(load_sweep(sweep_file), tmp_path / "remote", serial=True, figures=False)  # reads them back
    assert remote.ran == 0 and remote.skipped == 6
    assert comparable_rows(remote.rows) == comparable_rows(local.rows)


def page_fault_counter():
    """``faults(n=50)``: the page faults of allocating and freeing a record-sized array (10,001 × 6
    doubles) ``n`` times in the calling process: a few dozen when glibc keeps such blocks in its
    heap, about 120 each (6,000) when every one is mapped afresh, as it is once
    MALLOC_TRIM_THRESHOLD_ is set (Dask's nanny sets it). Made here, so it travels to a worker by
    value (this module is not importable there)."""
    def faults(n: int = 50) -> int:
        import resource

        import numpy as np

        before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
        for _ in range(n):
            np.ones((10001, 6)).sum()
        return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before
    return faults


def test_sweep_workers_keep_record_sized_arrays_in_their_heap():
    require_extra("distributed")
    from delta_cosim.sweep.runner import _client

    with _client(1, None, 1) as client:  # the sweep's own LocalCluster, as run_sweep starts it
        faults = list(client.run(page_fault_counter()).values())
    assert len(faults) == 1 and faults[0] < 500, faults


def kill_a_busy_worker(client, killed: list, timeout: float = 60.0) -> None:
    """Wait until a worker is running a sweep task, then end its process as a crash would."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not killed:
        for worker, keys in client.processing().items():
            if any(str(k).startswith("sweep-") for k in keys):
                killed.append(worker)
                try:
                    client.run(os._exit, 1, workers=[worker])
                except Exception:  # the worker dies before it can answer
                    pass
                return
        time.sleep(0.01)


def test_tasks_of_a_lost_worker_are_retried(sweep_file, serial, tmp_path):
    require_extra("distributed")
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=":0",
                      silence_logs=logging.CRITICAL) as cluster, Client(cluster) as client:
        killed = []
        killer = threading.Thread(target=kill_a_busy_worker, args=(client, killed))
        killer.start()
        result = run_sweep(load_sweep(sweep_file), tmp_path, scheduler=cluster.scheduler_address, figures=False)
        killer.join()
    assert killed, "no worker was killed while busy; the test did not exercise a loss"
    assert comparable_rows(result.rows) == comparable_rows(serial.rows)


def test_rerun_resumes_and_skips_finished_tasks(sweep_file, serial, tmp_path):
    out = tmp_path / "resume"
    out.mkdir()
    lines = (serial.out_dir / "results.jsonl").read_text().splitlines()
    # Keep four finished tasks and a torn last line, as if the sweep had been interrupted.
    (out / "results.jsonl").write_text("\n".join(lines[:4]) + "\n" + lines[4][:30])
    again = run_sweep(load_sweep(sweep_file), out, serial=True, figures=False)
    assert (again.ran, again.skipped) == (2, 4)
    assert comparable_rows(again.rows) == comparable_rows(serial.rows)
    assert run_sweep(load_sweep(sweep_file), out, serial=True, figures=False).ran == 0


def test_outputs_parse(serial):
    table, units = read_sweep_table(serial.out_dir / "sweep_results.csv")
    assert len(table) == 6 and table[0]["param.R"] == "0.02"
    by_key = {r["key"]: r for r in serial.rows}
    for row in table:
        if row["status"] == "ok":
            assert float(row["joint_rmse_total"]) == by_key[row["key"]]["joint_rmse_total"]
    assert not (serial.out_dir / "sweep_results.parquet").exists()  # the CSV is the table; Parquet on request
    stored = [json.loads(line) for line in (serial.out_dir / "results.jsonl").read_text().splitlines()]
    assert {r["key"] for r in stored} == set(by_key)
    summary = (serial.out_dir / "sweep_summary.md").read_text()
    assert "90% interval" in summary and "s00001 PID (failed)" in summary
    assert "Paired comparisons" in summary and (serial.out_dir / "sweep_statistics.json").exists()
    for stem in ("distributions", "wins", "metrics_vs_R"):
        assert (serial.out_dir / f"{stem}.png").read_bytes()[:8] == PNG_MAGIC


def test_parquet_on_request_holds_the_rows_of_the_csv(sweep_file, serial, tmp_path):
    require_extra("pyarrow")
    import pyarrow.parquet as pq
    (tmp_path / "results.jsonl").write_text((serial.out_dir / "results.jsonl").read_text())
    again = run_sweep(load_sweep(sweep_file), tmp_path, serial=True, figures=False, parquet=True)
    assert again.ran == 0 and tmp_path / "sweep_results.parquet" in again.files
    table, units = read_sweep_table(tmp_path / "sweep_results.csv")
    parquet = pq.read_table(tmp_path / "sweep_results.parquet")
    assert parquet.column_names == list(units) and [r["key"] for r in parquet.to_pylist()] == [r["key"] for r in table]
    assert {f.name: (f.metadata or {}).get(b"unit", b"").decode() or None for f in parquet.schema} == units
    parquet = parquet.to_pylist()
    for row, back in zip(table, parquet):
        if row["status"] == "ok":
            assert back["joint_rmse_total"] == float(row["joint_rmse_total"]) and back["param.R"] == float(row["param.R"])


def test_the_table_names_its_si_units_and_the_summary_says_how_its_own_relate(serial):
    from delta_cosim.metric_table import SWEEP_METRICS

    table, units = read_sweep_table(serial.out_dir / "sweep_results.csv")
    # SI units, as the metrics are computed (PHYSICS.md §7), the parameter's as its scenario field declares
    assert units["joint_rmse_total"] == units["joint_rmse_2"] == units["settled.joint_max_abs_error_total"] == "rad"
    assert units["cartesian_rmse_total"] == "m" and units["torque_effort_1"] == "N²·m²·s"
    assert units["chattering_surface_sign_change_rate_3"] == "1/s" and units["wall_s"] == units["duration_s"] == "s"
    assert units["param.R"] == "m" and units["controller"] is None and units["key"] is None
    # the summary's medians in mrad are the table's values in rad, times 1000
    summary = (serial.out_dir / "sweep_summary.md").read_text()
    assert ("shows the total joint RMSE in mrad and the total Cartesian RMSE in mm; `sweep_results.csv` holds every"
            " value in SI units, named in its header (`joint_rmse_total (rad)`)") in summary
    assert SWEEP_METRICS[0].column == "joint_rmse_total" and SWEEP_METRICS[0].sweep.unit == "mrad"
    for controller in ("PID", "PD-ASMC"):
        values = sorted(float(r["joint_rmse_total"]) for r in table if r["controller"] == controller
                        and r["status"] == "ok")
        median = 1e3 * (values[0] + values[1]) / 2  # two complete samples
        line = next(x for x in summary.splitlines() if x.startswith(f"| {controller} |"))
        assert line.split(" | ")[4].startswith(f"{median:.4g} [")


def test_batches_hold_whole_samples_in_order_and_shrink_to_the_end():
    from delta_cosim.sweep import samples
    from delta_cosim.sweep.runner import MAX_BATCH, batches
    from delta_cosim.sweep.tasks import Task

    tasks = [Task(f"k{s}{c}", samples.Sample(s, {}, {}), c, "pid") for s in range(200) for c in "abc"]
    for workers in (1, 2, 7, 64):
        cut = batches(tasks, workers)
        assert [t for batch in cut for t in batch] == tasks
        assert all(len(batch) % 3 == 0 for batch in cut)  # a sample's three controllers travel together
        assert max(map(len, cut)) <= MAX_BATCH
        sizes = [len(batch) for batch in cut]
        assert sizes == sorted(sizes, reverse=True) and sizes[-1] == 3  # the last batch: one sample
        # the work left after any batch is at least the batch, spread over the workers: none waits long
        assert all(len(batch) <= max(3, sum(sizes[i:]) // workers) for i, batch in enumerate(cut))
    few = [Task(f"k{s}", samples.Sample(s, {}, {}), "a", "pid") for s in range(3)]
    assert batches(few, 2) == [[t] for t in few]  # few tasks: one per Dask task


def test_sweep_figures_drawn_by_the_pool_equal_those_drawn_here(serial, sweep_file, tmp_path, monkeypatch):
    from delta_cosim.report import pool
    from delta_cosim.sweep.figures import write_sweep_figures

    monkeypatch.setenv(pool.WORKERS_ENV, "0")
    pool.stop()
    paths = write_sweep_figures(load_sweep(sweep_file), serial.rows, tmp_path)
    assert paths and all(p.parent == tmp_path for p in paths)
    for path in paths:  # `serial` drew its figures in the output pool's workers
        assert path.read_bytes() == (serial.out_dir / path.name).read_bytes(), path.name


def test_a_sweep_writes_a_self_contained_report_with_its_summary_and_figures(serial):
    page = (serial.out_dir / "report.html").read_text()
    figures = sorted(p.stem for p in serial.out_dir.glob("*.png"))
    assert figures and all(f'<figure id="{stem}">' in page for stem in figures)
    assert page.count("data:image/png;base64,") == len(figures)
    heading = (serial.out_dir / "sweep_summary.md").read_text().splitlines()[0].lstrip("# ")
    assert f"<h1>{heading}</h1>" in page.replace("&#x27;", "'") and "<table>" in page


def test_the_table_text_is_what_the_csv_module_writes(serial):
    """The results table's lines (float columns by the C formatter) equal ``csv.writer``'s text, byte
    for byte, on the sweep's own rows and on rows with what CSV must quote or cannot format in C:
    reasons with commas, quotes and line breaks, None and missing values, ints, bools, ±0, NaN, ±inf,
    subnormal and huge floats, a column mixing floats and ints."""
    import csv
    import io

    from delta_cosim.sweep.outputs import table_lines

    def by_csv(columns, rows):
        out = io.StringIO()
        csv.writer(out).writerows([row.get(c, "") for c in columns] for row in rows)
        return out.getvalue()

    columns = list(serial.rows[0])
    assert table_lines(columns, serial.rows) == by_csv(columns, serial.rows)
    odd = [{"reason": 'a, "quoted"\nline', "x": -0.0, "y": math.nan, "z": 5e-324, "w": 1, "v": None, "u": True},
           {"reason": "plain\r", "x": math.inf, "y": 1.7976931348623157e308, "z": 1e-13, "w": 2.5, "u": False},
           {"reason": "", "x": -math.inf, "y": 0.1 + 0.2, "z": 123456789012345680.0, "w": 3, "v": "t"}]
    columns = ["reason", "x", "y", "z", "w", "v", "u", "absent"]
    assert table_lines(columns, odd) == by_csv(columns, odd)
    assert table_lines(columns, []) == ""


def test_the_results_file_lines_are_what_json_dumps_writes(serial):
    """``results.jsonl``'s lines (the floats of rows alike formatted together in C) equal
    ``json.dumps(row, default=str)``, byte for byte, on the sweep's own rows and on rows with what
    JSON spells its own way or the formatter leaves to Python: NaN, ±inf, ±0, subnormal and huge
    floats, strings to escape, non-ASCII and ``%``, bools, big ints, None, lists and dicts, keys
    with quotes; mixed with rows of other keys or types, a non-string key and an empty row."""
    import json

    from delta_cosim.sweep.store import FEWEST_TOGETHER, json_lines

    def by_json(rows):
        return "".join(json.dumps(row, default=str) + "\n" for row in rows)

    assert json_lines(serial.rows) == by_json(serial.rows)
    floats = [math.nan, math.inf, -math.inf, -0.0, 0.0, 5e-324, 1.7976931348623157e308, 1e-13, 1e16, 0.1 + 0.2]
    texts = ['x "q"\n\t', "é ü", "%s %d", "", "\\"]
    others = [True, False, None, 2**70, -7, [1.5, None], {"k": 1.0}]
    alike = [{"a": floats[k % 10], 'b"%': floats[(k + 3) % 10], "c": texts[k % 5], "d": floats[(k + 7) % 10],
              "e": others[k % 7]} for k in range(3 * FEWEST_TOGETHER)]
    # rows alike in keys and types: the same kind of others at each position, floats at theirs
    alike = [row | {"e": others[0]} for row in alike] + [row | {"e": others[3]} for row in alike]
    mixed = alike[:5] + [{}, {1: 2.0}, {"a": 1.0}] + alike[5:] + [{"a": 1, "b": 2.5}] * FEWEST_TOGETHER
    assert json_lines(alike) == by_json(alike)
    assert json_lines(mixed) == by_json(mixed)
    assert json_lines([]) == ""


def test_the_summary_names_the_window_and_each_controllers_start(serial, sweep_file):
    import yaml

    summary = (serial.out_dir / "sweep_summary.md").read_text()
    base = yaml.safe_load((sweep_file.parent / "base.yaml").read_text())
    starts = ", ".join(f"{c['name']} {c.get('start', 'zero')}" for c in base["controllers"])
    assert "on the whole run (window `whole`" in summary and f"starts: {starts}." in summary
    # a sweep that varies a start says so
    varied = SWEEP.replace("grid:\n", "grid:\n  start: {path: controllers.0.start, values: [zero, bumpless]}\n")
    (sweep_file.parent / "varied.yaml").write_text(varied)
    from delta_cosim.sweep.outputs import summary_text

    assert "(varied by the sweep: controllers.0.start)" in summary_text(load_sweep(sweep_file.parent / "varied.yaml"),
                                                                         serial.rows)
