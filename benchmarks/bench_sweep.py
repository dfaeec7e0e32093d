"""Sweep timings: wall time on 1 and 2 Dask workers, or where one task's time goes (``--per-task``).

    python benchmarks/bench_sweep.py [SWEEP.yaml] [--duration S] [--workers 1 2 4]
    python benchmarks/bench_sweep.py [SWEEP.yaml] --per-task N [--duration S] [--json PATH] [--quick]

Cluster mode: the FMU and the laws are built before timing (as the first sweep on a machine would,
once), and each timing runs into a fresh folder so nothing resumes. The times include starting the
cluster: that is what a user waits for.

``--per-task N`` runs the first N tasks of the sweep serially in this process, each twice, side by
side: as a worker runs it (``execute`` with a :class:`SetupCache` shared by the tasks) and with no
cache (everything built afresh, as before the cache existed). Timers wrapped around the functions
``execute`` calls charge every millisecond to one phase (``bench_run.PhaseTimer``): ``overrides``
(the sample's scenario), ``prepare`` (geometry, nominal model, laws' gains), ``trajectory``
(building, the reachability check and sampling it on the grid), ``fmu`` (opening, extracting,
instantiating and freeing the plant), ``laws`` (binding the compiled law and the C loop),
``stepping`` (the master loop), ``record``, ``metrics`` and ``other``. Set-up is everything but
stepping and metrics. The two ways alternate task by task after two untimed warm-up tasks, and
their rows are compared: they must be identical. ``--quick`` runs 3 tasks of 0.2 s (CI).
"""
from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

from delta_cosim.sweep import load_sweep, plan, run_sweep
from delta_cosim.sweep.artifacts import prepare

ROOT = Path(__file__).resolve().parents[1]
PHASES = ("overrides", "prepare", "trajectory", "fmu", "laws", "stepping", "record", "metrics", "other")
WAYS = ("uncached", "cached")


@contextmanager
def timed_phases():
    """A PhaseTimer wrapped around what one task calls (attributes looked up at call time), for the
    ``with`` block only: the originals are put back after it, so a caller in the same process (the
    test suite) is left as it was."""
    import delta_cosim.metric_windows as metric_windows
    import delta_cosim.scenario as scenario_pkg
    from bench_run import PhaseTimer
    from delta_cosim.control.law import ControlLaw
    from delta_cosim.cosim import fastloop, master, preparation
    from delta_cosim.fmi import FMU, Instance
    from delta_cosim.cosim.setup_cache import SetupCache

    timer, saved = PhaseTimer(), []
    for owner, name, phase in [
        (scenario_pkg, "with_overrides", "overrides"),
        (master, "prepare", "prepare"),
        (preparation, "build_trajectory", "trajectory"), (preparation, "sample_reference", "trajectory"),
        (preparation, "open_plant", "fmu"), (SetupCache, "plant", "fmu"), (FMU, "instantiate", "fmu"),
        (Instance, "close", "fmu"), (preparation.Prepared, "close", "fmu"),
        (preparation, "get_controller_law", "laws"), (ControlLaw, "compile", "laws"),
        (fastloop.FastLoop, "__init__", "laws"),
        (master, "step_loop", "stepping"), (fastloop.FastLoop, "run", "stepping"),
        (master, "make_record", "record"),
        (metric_windows, "measure", "metrics"),
    ]:
        saved.append((owner, name, owner.__dict__[name] if isinstance(owner, type) else getattr(owner, name)))
        timer.wrap(owner, name, phase)
    try:
        yield timer
    finally:
        for owner, name, original in reversed(saved):
            setattr(owner, name, original)


def same_row(a: dict, b: dict) -> bool:
    """Rows equal in every column but the wall time (NaN equal to NaN)."""
    def same(x, y):
        return x == y or (isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y))
    return set(a) == set(b) and all(k == "wall_s" or same(a[k], b[k]) for k in a)


def per_task(sweep_path: str, n: int, duration: float | None) -> dict:
    """Mean ms per task and phase, uncached and cached, over the first ``n`` tasks run alternately."""
    from bench_step import machine
    from delta_cosim.cosim.setup_cache import SetupCache
    from delta_cosim.sweep.tasks import execute

    sweep = load_sweep(sweep_path)
    if duration is not None:
        sweep.spec.overrides["simulation.duration"] = duration
    tasks = plan(sweep)
    artifacts = prepare(sweep.scenario, sweep.controllers)  # builds the FMU and laws once, untimed
    cache = SetupCache()
    warm, timed = tasks[:2], tasks[2:2 + n]
    if len(timed) < n:
        raise SystemExit(f"bench_sweep: {sweep.name} has {len(tasks)} tasks; --per-task N takes at most {len(tasks) - 2}")
    for task in warm:  # loads libraries, fills the OS file cache and the cache's entries
        execute(task, artifacts, cache=None), execute(task, artifacts, cache=cache)
    totals = {way: dict.fromkeys(PHASES, 0.0) for way in WAYS}
    identical, statuses, kept = True, [], []
    with timed_phases() as timer:
        for i, task in enumerate(timed):
            rows = {}
            order = WAYS if i % 2 == 0 else WAYS[::-1]  # alternate, so drift in machine load hits both
            for way in order:
                before = dict(timer.totals)
                start = time.perf_counter()
                rows[way] = execute(task, artifacts, cache=None if way == "uncached" else cache)
                elapsed = time.perf_counter() - start
                spent = {p: timer.totals.get(p, 0.0) - before.get(p, 0.0) for p in PHASES if p != "other"}
                spent["other"] = elapsed - sum(spent.values())
                for phase, seconds in spent.items():
                    totals[way][phase] += seconds
            identical &= same_row(rows["uncached"], rows["cached"])
            statuses.append(rows["cached"]["status"])
            kept.append(rows["cached"])
    cache.clear()
    windows = windows_cost([execute_record(task, artifacts) for task in timed[:10]])
    windows["statistics_ms"] = statistics_cost(sweep, kept)
    count = len(timed)
    ms = {way: {p: 1e3 * totals[way][p] / count for p in PHASES} for way in WAYS}
    summary = {}
    for way in WAYS:
        total = sum(ms[way].values())
        setup = total - ms[way]["stepping"] - ms[way]["metrics"]
        summary[way] = {"total_ms": total, "setup_ms": setup, "stepping_ms": ms[way]["stepping"],
                        "metrics_ms": ms[way]["metrics"], "stepping_share": ms[way]["stepping"] / total}
    ratios = {"total": summary["uncached"]["total_ms"] / summary["cached"]["total_ms"],
              "setup": summary["uncached"]["setup_ms"] / summary["cached"]["setup_ms"]}
    grid = artifacts.scenario.simulation
    return {"benchmark": "bench_sweep", "mode": "per_task", "machine": machine(), "sweep": sweep.name,
            "tasks": count, "duration_s": duration if duration is not None else grid.duration, "h_s": grid.h,
            "statuses": statuses, "rows_identical": identical, "ms_per_task": ms, "summary": summary,
            "ratios_uncached_over_cached": ratios, "windows": windows,
            "windows_share_of_cached_task": windows["overhead_ms"] / summary["cached"]["total_ms"],
            "statistics_share_of_cached_task": windows["statistics_ms"] / summary["cached"]["total_ms"]}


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
    w = result["windows"]
    lines.append(f"metrics of a record, best of 5 side by side: whole run only {w['whole_run_only_ms']:.2f} ms,"
                 f" with the metric windows {w['windowed_ms']:.2f} ms: the windows add {w['overhead_ms']:.2f} ms,"
                 f" {100 * result['windows_share_of_cached_task']:.1f} % of a cached task; the paired statistics"
                 f" {w['statistics_ms']:.2f} ms per task ({100 * result['statistics_share_of_cached_task']:.1f} %)")
    return "\n".join(lines)


def cluster(sweep_path: str, duration: float, workers: list[int]) -> None:
    """Wall time of the whole sweep on each worker count, the speed-ups, and on the most workers
    the same sweep with one Dask task per run (the naive way) beside the batched one (printed)."""
    from delta_cosim.sweep import runner

    sweep = load_sweep(sweep_path)
    sweep.spec.overrides["simulation.duration"] = duration
    prepare(sweep.scenario, sweep.controllers)  # build once, outside the timings
    print(f"sweep {sweep.name}: {len(plan(sweep))} tasks of {duration:g} s simulated each")

    def timed(n: int) -> float:
        with tempfile.TemporaryDirectory() as out:
            start = time.perf_counter()
            run_sweep(sweep, out, workers=n, figures=False, progress=False)
            return time.perf_counter() - start

    times = {n: timed(n) for n in workers}
    for n in workers:
        print(f"  {n} worker(s): {times[n]:7.2f} s wall")
    base, most = workers[0], max(workers)
    for n in workers[1:]:
        print(f"  speed-up {base} -> {n} workers: {times[base] / times[n]:.2f}x")
    batch, runner.MAX_BATCH = runner.MAX_BATCH, 1
    try:
        single = timed(most)
    finally:
        runner.MAX_BATCH = batch
    print(f"  {most} worker(s), one Dask task per run: {single:7.2f} s wall;"
          f" batches of up to {batch} runs are {single / times[most]:.2f}x faster")


def main(argv=None) -> int:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_step import add_output_options, report

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sweep", nargs="?", default=str(ROOT / "scenarios" / "sweeps" / "robustness_payload.yaml"))
    parser.add_argument("--duration", type=float, help="simulated seconds per run (default: 2 on the cluster,"
                                                       " the sweep's own with --per-task)")
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--per-task", type=int, metavar="N", help="time N tasks serially in-process, phase by"
                                                                  " phase, with and without the set-up cache")
    add_output_options(parser, "with --per-task: 3 tasks of 0.2 s, to prove the script runs")
    args = parser.parse_args(argv)
    if args.per_task is None:
        cluster(args.sweep, 2.0 if args.duration is None else args.duration, args.workers)
        return 0
    result = per_task(args.sweep, 3 if args.quick else args.per_task, 0.2 if args.quick else args.duration)
    return report(result, per_task_table(result), args)


if __name__ == "__main__":
    sys.exit(main())
