"""Sweep timings against the targets: a task's overhead, efficiency, speed-up over serial, scale (``--json``).

    python benchmarks/bench_sweep.py [SWEEP.yaml] [--duration S] [--workers N] [--rounds R] [--scale SAMPLES] [--json PATH] [--quick]
    python benchmarks/bench_sweep.py [SWEEP.yaml] --per-task N [--duration S] [--json PATH] [--quick]

Default sweep ``scenarios/sweeps/monte_carlo_mismatch.yaml`` (600 runs), runs of 10 s. In one run:
the per-task timing below over 20 tasks, then 90 further tasks cached one after another as a worker
runs them (their overhead besides stepping is the ``overhead_ratio``), then the
whole sweep with figures, serially and on N (default 2) LocalCluster workers, alternating over R
rounds (side by side, so machine load hits both), then on a ``dask scheduler`` and N ``dask worker``
processes started on 127.0.0.1, and with ``--scale`` for SAMPLES Monte Carlo samples on the N
workers. Each sweep runs as ``delta-cosim sweep`` does, in a fresh interpreter (its drawing workers
forked as it starts, its peak RSS its own), into a fresh folder, so nothing resumes; the FMU and
the laws are built and the package is byte-compiled before timing (as ``pip install .`` compiles
it; an interpreter run with PYTHONDONTWRITEBYTECODE would otherwise compile every module it
imports from source at every start), the times include starting the cluster (and importing Dask).
Every sweep's rows must equal the serial one's. Printed and written: the raw timings (wall time,
phases: set-up, cluster start, tasks, cluster stop, tables, statistics, summary, report, figures
(waiting for them once the rest is written); the runs' own time; the client's CPU time and peak
RSS; the CPU time of the client and its ended children, i.e. the LocalCluster's and the drawing
workers) and the ratios computed from them: ``overhead_ratio`` (a cached task's time besides stepping
÷ stepping), ``efficiency`` (the stepping CPU time of all runs, as each task measured it, its row's
``stepping_s``, ÷ (wall time × workers)), ``stepping_ms_in_sweep`` and ``overhead_ratio_in_sweep``
(a run's stepping and its task's wall time besides it, on the workers), ``cpu_over_serial``
(the CPU time of the N-worker sweep ÷ the serial one's: what the cluster costs, nearly whatever
the load), ``speedup_over_serial``, ``peak_rss_mb`` and, with ``--scale``, ``scale.efficiency_large`` and
``scale.rss_mb_per_1000_runs``.

``--per-task N`` runs the first N tasks of the sweep serially in this process, each twice, side by
side: as a worker runs it (``execute`` with a :class:`SetupCache` shared by the tasks) and with no
cache (everything built afresh, as before the cache existed). Timers wrapped around the functions
``execute`` calls charge every millisecond to one phase (``bench_run.PhaseTimer``): ``overrides``
(the sample's scenario, or finding it in the cache), ``prepare`` (geometry, nominal model, laws'
gains and disturbance tables, or finding the sample's set-up in the cache), ``noise`` (drawing the
sensor noise of a sample: its standard normal draws),
``trajectory`` (building, the reachability check and sampling it on the grid), ``fmu`` (opening,
extracting, instantiating or resetting, and freeing or keeping the plant), ``laws`` (compiling or
re-pointing a law kernel, binding it and the C loop), ``stepping`` (the master loop), ``record``,
``metrics`` (measuring the record and flattening the metrics into the row's columns) and
``other``. Set-up is everything but stepping and metrics. With the cache a sample's controllers
share its set-up, so the cached ``overrides`` and ``prepare`` are a third of a sample's. After two
untimed warm-up tasks, a sample's tasks run one after another each way (as a worker runs them: a
cached task timed right after an uncached one would find the caches that one evicted), the two
ways alternating sample by sample, and their rows are compared: they must be identical. Then N
further tasks run cached one after another, as a worker runs its batch (:func:`worker_pass`). ``--quick`` runs 3 tasks of 0.2 s (CI).
"""
from __future__ import annotations

import argparse
import itertools
import math
import multiprocessing
import os
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

from delta_cosim.sweep import load_sweep, plan, run_sweep
from delta_cosim.sweep.artifacts import prepare

ROOT = Path(__file__).resolve().parents[1]
PHASES = ("overrides", "prepare", "noise", "trajectory", "fmu", "laws", "stepping", "record", "metrics", "other")
WAYS = ("uncached", "cached")
#: Monte Carlo samples of the sweep with ``--quick`` (the cluster way; runs of 0.2 s).
QUICK_SAMPLES = 4


@contextmanager
def timed_phases():
    """A PhaseTimer wrapped around what one task calls (attributes looked up at call time), for the
    ``with`` block only: the originals are put back after it, so a caller in the same process (the
    test suite) is left as it was."""
    import delta_cosim.cosim as cosim_pkg
    import delta_cosim.metric_windows as metric_windows
    import delta_cosim.scenario as scenario_pkg
    from bench_run import PhaseTimer
    from delta_cosim.control.kernel import LawKernel
    from delta_cosim.control.law import ControlLaw
    from delta_cosim.cosim import fastloop, manipulators, master, preparation
    from delta_cosim.fmi import FMU, Instance
    from delta_cosim.cosim.setup_cache import Pool, SetupCache

    timer, saved = PhaseTimer(), []
    for owner, name, phase in [
        (scenario_pkg, "with_overrides", "overrides"), (SetupCache, "scenario", "overrides"),
        (master, "prepare", "prepare"), (cosim_pkg, "prepare", "prepare"), (manipulators.SensorModel, "__init__", "noise"),
        (preparation, "build_trajectory", "trajectory"), (preparation, "sample_reference", "trajectory"),
        (preparation, "open_plant", "fmu"), (SetupCache, "plant", "fmu"), (FMU, "instantiate", "fmu"),
        (Instance, "close", "fmu"), (preparation.Prepared, "close", "fmu"),
        (preparation, "get_controller_law", "laws"), (ControlLaw, "compile", "laws"),
        (Pool, "take", "laws"), (LawKernel, "load", "laws"), (fastloop.FastLoop, "__init__", "laws"),
        (fastloop.FastLoop, "bind", "laws"),
        (master, "step_loop", "stepping"), (fastloop.FastLoop, "run", "stepping"),
        (master, "make_record", "record"),
        (metric_windows, "measured_row", "metrics"),
    ]:
        saved.append((owner, name, owner.__dict__[name] if isinstance(owner, type) else getattr(owner, name)))
        timer.wrap(owner, name, phase)
    try:
        yield timer
    finally:
        for owner, name, original in reversed(saved):
            setattr(owner, name, original)


def same_row(a: dict, b: dict) -> bool:
    """Rows equal in every column but the timings (NaN equal to NaN)."""
    from delta_cosim.sweep.tasks import reproducible

    return reproducible(a) == reproducible(b)


def per_task(sweep_path: str, n: int, duration: float | None, consecutive: int | None = None) -> dict:
    """Mean ms per task and phase, uncached and cached, over the first ``n`` tasks run alternately;
    then the next ``consecutive`` (default ``n``) tasks cached one after another, as a worker runs them
    (:func:`worker_pass`)."""
    from bench_step import machine
    from delta_cosim.cosim.setup_cache import SetupCache
    from delta_cosim.sweep.tasks import execute

    sweep = load_sweep(sweep_path)
    if duration is not None:
        sweep.spec.overrides["simulation.duration"] = duration
    tasks = plan(sweep)
    artifacts = prepare(sweep.scenario, sweep.controllers)  # builds the FMU and laws once, untimed
    cache = SetupCache()
    consecutive = n if consecutive is None else consecutive
    warm, timed, then = tasks[:2], tasks[2:2 + n], tasks[2 + n:2 + n + consecutive]
    if len(timed) < n or len(then) < consecutive:
        raise SystemExit(f"bench_sweep: {sweep.name} has {len(tasks)} tasks; --per-task N takes at most"
                         f" {(len(tasks) - 2) // 2}")
    for task in warm:  # loads libraries, fills the OS file cache and the cache's entries
        execute(task, artifacts, cache=None), execute(task, artifacts, cache=cache)
    totals = {way: dict.fromkeys(PHASES, 0.0) for way in WAYS}
    identical, statuses, kept = True, [], []
    # A sample's tasks run one after another each way, as on a worker (an uncached task between two
    # cached ones would leave them the caches it evicted); the ways alternate sample by sample, so
    # drift in machine load hits both.
    samples = [list(block) for _, block in itertools.groupby(timed, key=lambda task: task.sample.index)]
    with timed_phases() as timer:
        for i, block in enumerate(samples):
            rows = {}
            for way in WAYS if i % 2 == 0 else WAYS[::-1]:
                rows[way] = []
                for task in block:
                    before = dict(timer.totals)
                    start = time.perf_counter()
                    rows[way].append(execute(task, artifacts, cache=None if way == "uncached" else cache))
                    elapsed = time.perf_counter() - start
                    spent = {p: timer.totals.get(p, 0.0) - before.get(p, 0.0) for p in PHASES if p != "other"}
                    spent["other"] = elapsed - sum(spent.values())
                    for phase, seconds in spent.items():
                        totals[way][phase] += seconds
            identical &= all(same_row(a, b) for a, b in zip(rows["uncached"], rows["cached"]))
            statuses += [row["status"] for row in rows["cached"]]
            kept += rows["cached"]
    worker = worker_pass(then, artifacts, cache)
    cache.clear()
    windows = windows_cost([execute_record(task, artifacts) for task in timed[:10]])
    windows["statistics_ms"] = statistics_cost(sweep, kept)
    count = len(timed)
    ms = {way: {p: 1e3 * totals[way][p] / count for p in PHASES} for way in WAYS}
    summary = {way: phase_summary(ms[way]) for way in WAYS}
    ratios = {"total": summary["uncached"]["total_ms"] / summary["cached"]["total_ms"],
              "setup": summary["uncached"]["setup_ms"] / summary["cached"]["setup_ms"]}
    grid = artifacts.scenario.simulation
    return {"benchmark": "bench_sweep", "mode": "per_task", "machine": machine(), "sweep": sweep.name,
            "tasks": count, "duration_s": duration if duration is not None else grid.duration, "h_s": grid.h,
            "statuses": statuses, "rows_identical": identical, "ms_per_task": ms, "summary": summary,
            "ratios_uncached_over_cached": ratios, "worker": worker, "windows": windows,
            "windows_share_of_cached_task": windows["overhead_ms"] / summary["cached"]["total_ms"],
            "statistics_share_of_cached_task": windows["statistics_ms"] / summary["cached"]["total_ms"]}


def phase_summary(ms: dict) -> dict:
    """Total, set-up (all but stepping and metrics), stepping and metrics of one way's ms per phase."""
    total = sum(ms.values())
    return {"total_ms": total, "setup_ms": total - ms["stepping"] - ms["metrics"], "stepping_ms": ms["stepping"],
            "metrics_ms": ms["metrics"], "stepping_share": ms["stepping"] / total,
            "overhead_ratio": (total - ms["stepping"]) / ms["stepping"]}


def worker_pass(tasks, artifacts, cache) -> dict:
    """ms per task and phase of ``tasks`` run with ``cache`` one after another, as a sweep worker runs
    its batch: each sample's first controller builds the sample's set-up, its others find it, and no
    uncached run in between evicts the processor caches. This is the overhead the issue's target is
    about; the alternating comparison (:func:`per_task`) charges a cached task the caches an uncached
    one evicted just before it."""
    from delta_cosim.sweep.tasks import execute

    totals = dict.fromkeys(PHASES, 0.0)
    with timed_phases() as timer:
        start = time.perf_counter()
        for task in tasks:
            execute(task, artifacts, cache=cache)
        elapsed = time.perf_counter() - start
        for phase in PHASES:
            totals[phase] = timer.totals.get(phase, 0.0)
    totals["other"] = elapsed - sum(v for p, v in totals.items() if p != "other")
    ms = {p: 1e3 * v / len(tasks) for p, v in totals.items()}
    return {"tasks": len(tasks), "ms_per_task": ms, "summary": phase_summary(ms)}


def statistics_cost(sweep, rows, rounds: int = 3) -> float:
    """ms per task of the sweep's paired statistics over ``rows`` (best of ``rounds``); the cost per
    task does not grow with the number of samples (each comparison's work is per sample)."""
    from delta_cosim.sweep.outputs import statistics

    best = math.inf
    for _ in range(rounds):
        start = time.perf_counter()
        statistics(sweep, rows)
        best = min(best, 1e3 * (time.perf_counter() - start) / max(1, len(rows)))
    return best


def execute_record(task, artifacts):
    """The record one task computes (the same run as :func:`execute`'s)."""
    from delta_cosim.cosim import simulate
    from delta_cosim.scenario import with_overrides

    overrides = dict(task.sample.overrides) | {"plant.fmu": str(artifacts.local_fmu())}
    return simulate(with_overrides(artifacts.scenario, overrides), task.controller)


def windows_cost(records, rounds: int = 5) -> dict:
    """ms per record of the whole-run metrics alone and of the windowed ones, timed alternately on the
    same records (side by side, so machine load hits both): what the metric windows add to a task."""
    from delta_cosim.metric_windows import measure
    from delta_cosim.metrics import compute_metrics

    ways = [("whole_run_only_ms", compute_metrics), ("windowed_ms", measure)]
    best = dict.fromkeys(dict(ways), math.inf)
    for r in range(rounds):
        for name, fun in ways if r % 2 else ways[::-1]:
            start = time.perf_counter()
            for record in records:
                fun(record)
            best[name] = min(best[name], 1e3 * (time.perf_counter() - start) / len(records))
    return best | {"overhead_ms": best["windowed_ms"] - best["whole_run_only_ms"]}


def per_task_table(result: dict) -> str:
    """Phase by phase, the two ways side by side, then set-up, stepping and their ratio."""
    m, ms, s = result["machine"], result["ms_per_task"], result["summary"]
    lines = [f"sweep {result['sweep']}: mean ms per task over {result['tasks']} tasks of {result['duration_s']:g} s"
             f" simulated (h = {result['h_s']:g} s), serial, in-process ({m['cpu']}, Python {m['python']})",
             f"{'phase':<12}{'uncached':>10}{'cached':>10}{'ratio':>8}"]
    for phase in PHASES:
        u, c = ms["uncached"][phase], ms["cached"][phase]
        lines.append(f"{phase:<12}{u:10.2f}{c:10.2f}{u / c if c > 0 else math.inf:8.2f}")
    for key, label in (("total_ms", "total"), ("setup_ms", "set-up"), ("stepping_ms", "stepping"),
                       ("metrics_ms", "metrics")):
        u, c = s["uncached"][key], s["cached"][key]
        lines.append(f"{label:<12}{u:10.2f}{c:10.2f}{u / c:8.2f}")
    lines.append(f"stepping share of a task: {100 * s['uncached']['stepping_share']:.0f} % uncached,"
                 f" {100 * s['cached']['stepping_share']:.0f} % cached;"
                 f" rows identical: {'yes' if result['rows_identical'] else 'NO'}")
    wk = result["worker"]
    ws = wk["summary"]
    lines.append(f"as a worker runs them, {wk['tasks']} further tasks cached one after another: {ws['total_ms']:.2f} ms,"
                 f" stepping {ws['stepping_ms']:.2f} ms, overhead {100 * ws['overhead_ratio']:.0f} % of stepping ("
                 + ", ".join(f"{p} {v:.2f}" for p, v in wk["ms_per_task"].items() if p != "stepping" and v >= 0.005)
                 + ")")
    w = result["windows"]
    lines.append(f"metrics of a record, best of 5 side by side: whole run only {w['whole_run_only_ms']:.2f} ms,"
                 f" with the metric windows {w['windowed_ms']:.2f} ms: the windows add {w['overhead_ms']:.2f} ms,"
                 f" {100 * result['windows_share_of_cached_task']:.1f} % of a cached task; the paired statistics"
                 f" {w['statistics_ms']:.2f} ms per task ({100 * result['statistics_share_of_cached_task']:.1f} %)")
    return "\n".join(lines)


def load(sweep_path: str, duration: float, samples: int | None = None):
    """The sweep with its runs' duration (s) and, for a Monte Carlo sweep, its sample count set."""
    sweep = load_sweep(sweep_path)
    sweep.spec.overrides["simulation.duration"] = duration
    if samples is not None:
        if sweep.spec.monte_carlo is None:
            raise SystemExit(f"bench_sweep: {sweep.name} is not a Monte Carlo sweep; --scale needs one")
        sweep.spec.monte_carlo = sweep.spec.monte_carlo.model_copy(update={"samples": samples})
    return sweep


def timed_sweep(sweep, figures: bool, **where) -> dict:
    """One whole sweep into a fresh folder (``where``: ``serial=True``, ``workers=N`` or
    ``scheduler=ADDRESS``): its wall time, phases and the runs' own time (the rows' ``wall_s``), s,
    and the CPU time of this process meanwhile. The figure workers are started as ``delta-cosim
    sweep`` starts them, inside the timing."""
    from delta_cosim.report.pool import drawing_workers

    with tempfile.TemporaryDirectory() as out:
        start, cpu, everyone = time.perf_counter(), time.process_time(), cpu_of_all()
        with drawing_workers(figures, workers=min(2, os.cpu_count() or 1)):
            result = run_sweep(sweep, out, figures=figures, progress=False, **where)
        wall = time.perf_counter() - start
        client_cpu = time.process_time() - cpu
        for child in multiprocessing.active_children():  # the drawing workers, stopped without waiting
            child.join(timeout=30)
    return {"wall_s": wall, "phases_s": result.phases, "runs": len(result.rows), "client_cpu_s": client_cpu,
            "cpu_s": cpu_of_all() - everyone, "task_s": sum(r["wall_s"] for r in result.rows),
            "stepping_s": sum(r["stepping_s"] for r in result.rows if math.isfinite(r["stepping_s"])),  # (a failed run's is NaN)
            "rows": result.rows}


def cpu_of_all() -> float:
    """CPU time, s, of this process and of its children that have ended (the LocalCluster's workers
    and the drawing workers once the sweep is over; not the processes of a remote scheduler)."""
    import resource

    return sum(u.ru_utime + u.ru_stime for u in (resource.getrusage(resource.RUSAGE_SELF),
                                                 resource.getrusage(resource.RUSAGE_CHILDREN)))


def same_rows(a: list[dict], b: list[dict]) -> bool:
    """Two sweeps' rows equal row for row (:func:`same_row`)."""
    return len(a) == len(b) and all(same_row(x, y) for x, y in zip(a, b))


def child_sweep(sweep_path: str, duration: float, samples: int | None, where: str, keep_rows: bool = True) -> dict:
    """:func:`timed_sweep` with figures in a fresh interpreter, as ``delta-cosim sweep`` runs: its
    timings, the client's peak RSS (MB) and, with ``keep_rows``, its rows. ``where``: ``serial``,
    ``workers=N`` or ``scheduler=ADDRESS``.

    A fresh process per sweep, because a sweep leaves threads behind (Dask's), and the drawing
    workers are forked only from a process with one thread; and so that the peak RSS is this sweep's."""
    import json
    import pickle
    import subprocess

    with tempfile.TemporaryDirectory() as folder:
        rows_path = Path(folder) / "rows.pickle"
        args = [sys.executable, __file__, sweep_path, "--duration", str(duration), "--sweep-child", where,
                *(["--rows-out", str(rows_path)] if keep_rows else []), *([] if samples is None else ["--scale", str(samples)])]
        done = subprocess.run(args, capture_output=True, text=True, check=False)
        if done.returncode != 0:
            raise SystemExit(f"bench_sweep: the sweep ({where}) failed:\n{done.stderr[-3000:]}")
        timing = json.loads(done.stdout.strip().splitlines()[-1])
        if keep_rows:
            timing["rows"] = pickle.loads(rows_path.read_bytes())
    return timing


def sweep_child(sweep_path: str, duration: float, samples: int | None, where: str, rows_out: str | None) -> int:
    """:func:`child_sweep`'s child: build the FMU and laws (untimed), run the sweep, print one JSON line."""
    import json
    import pickle
    import resource

    sweep = load(sweep_path, duration, samples)
    prepare(sweep.scenario, sweep.controllers)
    way, _, value = where.partition("=")
    timing = timed_sweep(sweep, True, **({"serial": True} if way == "serial" else {way: int(value) if way == "workers" else value}))
    rows = timing.pop("rows")
    if rows_out:
        Path(rows_out).write_bytes(pickle.dumps(rows))
    # ru_maxrss is in kB on Linux: the client's own peak (the workers are other processes)
    print(json.dumps(timing | {"statuses": sorted({r["status"] for r in rows}),
                               "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
    return 0


def byte_compile() -> None:
    """Byte-compile the package into its ``__pycache__`` folders, as an install does (written even
    with PYTHONDONTWRITEBYTECODE set, which only stops the interpreter writing them at import)."""
    import compileall

    compileall.compile_dir(str(ROOT / "delta_cosim"), quiet=1)


def efficiency(timing: dict, workers: int) -> float:
    """The CPU time of every run's stepping, as the sweep's tasks measured it (their rows'
    ``stepping_s``), ÷ (wall time × workers): the share of the cores spent stepping."""
    return timing["stepping_s"] / (timing["wall_s"] * workers)


def cluster(sweep_path: str, duration: float, workers: int, rounds: int, scale: int | None, quick: bool) -> dict:
    """The issue's figures in one run: a task's overhead over its stepping (``--per-task`` way), the
    sweep serial and on ``workers`` LocalCluster workers with figures timed side by side (alternating
    over ``rounds``, each in a fresh interpreter), the same on a ``dask scheduler`` with ``dask
    worker`` processes on 127.0.0.1 (rows compared), and the client's peak RSS for ``scale`` samples."""
    from bench_step import machine
    from dask_processes import loopback_cluster

    tasks = per_task(sweep_path, 3 if quick else 20, duration, consecutive=3 if quick else 90)
    worker = tasks["worker"]["summary"]  # the tasks as a worker runs them
    samples = QUICK_SAMPLES if quick else None
    sweep = load(sweep_path, duration, samples)
    prepare(sweep.scenario, sweep.controllers)  # build once, outside the timings
    byte_compile()
    load_before = os.getloadavg()
    ways = {"serial": "serial", f"{workers} workers": f"workers={workers}"}
    timings = {way: [] for way in ways}
    for r in range(rounds):
        for way in (list(ways) if r % 2 == 0 else list(ways)[::-1]):
            timings[way].append(child_sweep(sweep_path, duration, samples, ways[way]))
    start = time.perf_counter()
    with loopback_cluster(workers) as address:
        started = time.perf_counter() - start
        remote = child_sweep(sweep_path, duration, samples, f"scheduler={address}")
    remote["processes_start_s"] = started  # before the sweep's own wall time: the user starts them once
    reference = timings["serial"][0]["rows"]
    identical = all(same_rows(t["rows"], reference) for t in [*[t for ts in timings.values() for t in ts], remote])
    for t in [*[t for ts in timings.values() for t in ts], remote]:
        del t["rows"]
    best = {way: min(ts, key=lambda t: t["wall_s"]) for way, ts in timings.items()}
    parallel = best[f"{workers} workers"]
    result = {"benchmark": "bench_sweep", "mode": "sweep", "machine": machine(),
              "load_average": load_before, "load_average_after": os.getloadavg(),
              "sweep": sweep.name, "runs": parallel["runs"], "duration_s": duration, "workers": workers,
              "rounds": rounds, "per_task": tasks, "rows_identical": identical,
              "timings": timings, "dask_processes": remote,
              "overhead_ratio": worker["overhead_ratio"],
              "efficiency": efficiency(parallel, workers),
              # a run's stepping as the sweep's workers measured it, beside the pass's above (ms)
              "stepping_ms_in_sweep": 1e3 * parallel["stepping_s"] / parallel["runs"],
              # a run's whole time on the workers over its stepping CPU time there
              "overhead_ratio_in_sweep": parallel["task_s"] / parallel["stepping_s"] - 1,
              # what the cluster costs in CPU time beyond running the same sweep in one process: CPU
              # time, unlike wall time, hardly changes with the machine's load
              "cpu_over_serial": parallel["cpu_s"] / best["serial"]["cpu_s"],
              "efficiency_dask_processes": efficiency(remote, workers),
              "speedup_over_serial": best["serial"]["wall_s"] / parallel["wall_s"],
              "peak_rss_mb": parallel["peak_rss_mb"]}
    if scale is not None:
        large = child_sweep(sweep_path, duration, scale, f"workers={workers}", keep_rows=False)
        result["scale"] = {"samples": scale, "small": parallel, "large": large,
                           "efficiency_small": efficiency(parallel, workers),
                           "efficiency_large": efficiency(large, workers),
                           "task_ms_small": 1e3 * parallel["task_s"] / parallel["runs"],
                           "task_ms_large": 1e3 * large["task_s"] / large["runs"],
                           "rss_mb_per_1000_runs": 1e3 * (large["peak_rss_mb"] - parallel["peak_rss_mb"])
                                                   / (large["runs"] - parallel["runs"])}
    return result


def cluster_table(result: dict) -> str:
    """The ratios against the issue's targets, then each timed sweep phase by phase."""
    w, pt = result["workers"], result["per_task"]["worker"]["summary"]
    lines = [f"sweep {result['sweep']}: {result['runs']} runs of {result['duration_s']:g} s simulated,"
             f" {w} workers, figures on, package byte-compiled ({result['machine']['cpu']}, {result['machine']['nproc']} cores,"
             f" load average {', '.join(f'{x:.1f}' for x in result['load_average'])} before the sweeps,"
             f" {', '.join(f'{x:.1f}' for x in result['load_average_after'])} after)",
             f"a cached task, {result['per_task']['worker']['tasks']} in a row as on a worker: {pt['total_ms']:.2f} ms,"
             f" stepping {pt['stepping_ms']:.2f} ms:"
             f" overhead {100 * result['overhead_ratio']:.0f} % of stepping (target <= 15 %)",
             f"on the {w} workers of the best sweep: a run steps {result['stepping_ms_in_sweep']:.2f} ms of CPU,"
             f" and its task takes {100 * result['overhead_ratio_in_sweep']:.0f} % more (wall time)",
             f"efficiency (stepping CPU of all runs, as the tasks measured it / (wall x {w})):"
             f" {100 * result['efficiency']:.0f} % on a LocalCluster,"
             f" {100 * result['efficiency_dask_processes']:.0f} % on dask processes (target >= 70 %)",
             f"CPU time of the client and its workers, {w} workers / serial: {result['cpu_over_serial']:.2f}"
             f" (the cluster's cost in CPU; with every core stepping, wall time follows CPU time)",
             f"speed-up {w} workers / serial, best of {result['rounds']} side by side:"
             f" {result['speedup_over_serial']:.2f}x (target >= 1.8x)",
             f"rows identical (serial, LocalCluster, dask processes): {'yes' if result['rows_identical'] else 'NO'}"]
    runs = [(f"{way} #{i + 1}", t) for way, ts in result["timings"].items() for i, t in enumerate(ts)]
    for name, t in [*runs, ("dask processes", result["dask_processes"])]:
        phases = ", ".join(f"{k} {v:.2f}" for k, v in t["phases_s"].items())
        lines.append(f"  {name:<16}{t['wall_s']:7.2f} s wall ({phases}); runs {t['task_s']:.2f} s;"
                     f" CPU {t['cpu_s']:.2f} s (client {t['client_cpu_s']:.2f} s), peak RSS {t['peak_rss_mb']:.0f} MB")
    lines.append(f"  (starting dask scheduler and {w} dask worker processes before: {result['dask_processes']['processes_start_s']:.2f} s)")
    if "scale" in result:
        sc = result["scale"]
        for key in ("small", "large"):
            t = sc[key]
            lines.append(f"  {t['runs']:>5} runs: {t['wall_s']:7.2f} s wall, peak client RSS {t['peak_rss_mb']:.0f} MB,"
                         f" {sc['task_ms_' + key]:.2f} ms per run, efficiency {100 * sc['efficiency_' + key]:.0f} %"
                         f" (target >= {70 if key == 'small' else 85} %)")
        phases = ", ".join(f"{k} {v:.2f}" for k, v in sc["large"]["phases_s"].items())
        lines.append(f"  {sc['large']['runs']:>5} runs, phases: {phases}; CPU {sc['large']['cpu_s']:.2f} s"
                     f" (client {sc['large']['client_cpu_s']:.2f} s)")
        lines.append(f"  the client's peak RSS grows by {sc['rss_mb_per_1000_runs']:.1f} MB per 1000 runs")
    return "\n".join(lines)


def main(argv=None) -> int:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_step import add_output_options, report

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sweep", nargs="?", default=str(ROOT / "scenarios" / "sweeps" / "monte_carlo_mismatch.yaml"))
    parser.add_argument("--duration", type=float, help="simulated seconds per run (default 10; 0.2 with --quick)")
    parser.add_argument("--workers", type=int, default=2, help="Dask workers (default 2)")
    parser.add_argument("--rounds", type=int, default=2, help="side-by-side rounds of serial and workers")
    parser.add_argument("--scale", type=int, metavar="SAMPLES", help="also the sweep with SAMPLES samples"
                                                                     " (e.g. 2000) on the workers: its"
                                                                     " efficiency and the client's peak RSS")
    parser.add_argument("--sweep-child", metavar="WHERE", help=argparse.SUPPRESS)
    parser.add_argument("--rows-out", help=argparse.SUPPRESS)
    parser.add_argument("--per-task", type=int, metavar="N", help="time N tasks serially in-process, phase by"
                                                                  " phase, with and without the set-up cache")
    add_output_options(parser, "runs of 0.2 s; 3 tasks with --per-task, 4 samples otherwise: to prove the script runs")
    args = parser.parse_args(argv)
    duration = 0.2 if args.quick else 10.0 if args.duration is None else args.duration
    if args.sweep_child:
        return sweep_child(args.sweep, duration, args.scale, args.sweep_child, args.rows_out)
    if args.per_task is None:
        result = cluster(args.sweep, duration, args.workers, 1 if args.quick else args.rounds, args.scale, args.quick)
        return report(result, cluster_table(result), args)
    result = per_task(args.sweep, 3 if args.quick else args.per_task, 0.2 if args.quick else args.duration)
    return report(result, per_task_table(result), args)


if __name__ == "__main__":
    sys.exit(main())
