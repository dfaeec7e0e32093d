"""Milliseconds per record of a run's metrics: the compiled kernel against the NumPy reference.

    python benchmarks/bench_metrics.py [SWEEP.yaml] [--records N] [--rounds R] [--tasks T] [--against CHECKOUT]
                                        [--json PATH] [--quick]

Records: the first N (default 12) tasks of the sweep (default ``scenarios/sweeps/monte_carlo_mismatch.yaml``:
PID, PD-SMC and PD-ASMC in turn, 10 s runs at h = 1 ms, its windows whole, transient [0, 0.5] s and
settled [0.5, 10] s), simulated once, untimed. Then, in R (default 7) alternating rounds so that machine
load hits both alike, the best ms per record of:

- ``measure``: every metric of every window and the settling time as the flat row of a sweep table:
  what a sweep task spends on metrics (:func:`delta_cosim.metric_windows.measured_row`; for the
  reference, :func:`~delta_cosim.metric_windows.flatten_measured` of
  :func:`~delta_cosim.metric_windows.measure`, the same row);
- ``whole_run``: :func:`delta_cosim.metrics.compute_metrics` alone (the whole run, no windows);
- ``windows_add``: the difference, what the metric windows cost a task;

each by the compiled kernel (``metric_kernel.c``, the default) and by the NumPy reference
(``reference=True``, what runs without a C compiler), and their ratio. Both ways' results are compared
bit for bit (``identical``). ``--quick`` measures 3 records of 0.2 s once and 3 tasks (CI); its figures mean nothing.
The records are measured one after the other, hot in the caches. Inside a sweep task, right after
stepping, the same work costs more, so ``in_task`` runs the next N tasks of the sweep as a worker
does (:func:`delta_cosim.sweep.tasks.execute` with a shared set-up cache, after two untimed ones)
and gives the median CPU time (``time.thread_time``) of each task's ``measured_row`` right after its
stepping, and of the same call at once again, its data then warm in the caches.

``--against CHECKOUT`` also times another checkout's ``measured_row`` (its ``delta_cosim`` loaded under
another name, with its own kernel build) on the same tasks: each task's record is measured by both
right after stepping, which of them first alternating task by task, and each one's calls in first
place count (``against``: medians, their ratio, and whether every row is the same bit for bit).
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_step import add_output_options, machine, report  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SWEEP = ROOT / "scenarios" / "sweeps" / "monte_carlo_mismatch.yaml"
WAYS = ("kernel", "reference")


def sweep_tasks(sweep_path: Path, duration: float | None) -> tuple[list, object]:
    """The sweep's tasks and its prepared artifacts (the FMU and laws built)."""
    from delta_cosim.sweep import load_sweep, plan
    from delta_cosim.sweep.artifacts import prepare

    sweep = load_sweep(sweep_path)
    if duration is not None:
        sweep.spec.overrides["simulation.duration"] = duration
    return plan(sweep), prepare(sweep.scenario, sweep.controllers)


def records_of(sweep_path: Path, count: int, duration: float | None) -> list:
    """The records of the sweep's first ``count`` tasks."""
    from delta_cosim.cosim import simulate
    from delta_cosim.scenario import with_overrides

    tasks, artifacts = sweep_tasks(sweep_path, duration)
    out = []
    for task in tasks[:count]:
        overrides = dict(task.sample.overrides) | {"plant.fmu": str(artifacts.local_fmu())}
        out.append(simulate(with_overrides(artifacts.scenario, overrides), task.controller))
    return out


def identical(a, b) -> bool:
    """Equal in structure and every bit of every float (NaN equal to NaN, the sign of zero counted)."""
    if isinstance(a, dict):
        return isinstance(b, dict) and list(a) == list(b) and all(identical(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return isinstance(b, list) and len(a) == len(b) and all(identical(x, y) for x, y in zip(a, b))
    if isinstance(a, float):
        return isinstance(b, float) and ((math.isnan(a) and math.isnan(b)) or
                                         (a == b and math.copysign(1, a) == math.copysign(1, b)))
    return a == b


def timings(records, rounds: int) -> dict:
    """Best ms per record of each measurement and way, the ways alternating round by round."""
    from delta_cosim.metric_windows import flatten_measured, measure, measured_row
    from delta_cosim.metrics import compute_metrics

    jobs = {"measure": lambda r, ref: flatten_measured(measure(r, reference=True)) if ref else measured_row(r),
            "whole_run": lambda r, ref: compute_metrics(r, reference=ref)}
    best = {job: dict.fromkeys(WAYS, math.inf) for job in jobs}
    for i in range(rounds):
        for way in WAYS if i % 2 == 0 else WAYS[::-1]:
            for job, fun in jobs.items():
                start = time.perf_counter()
                for record in records:
                    fun(record, way == "reference")
                best[job][way] = min(best[job][way], 1e3 * (time.perf_counter() - start) / len(records))
    best["windows_add"] = {way: best["measure"][way] - best["whole_run"][way] for way in WAYS}
    return best


def run_tasks(sweep_path: Path, count: int, duration: float | None, measured_row, timings) -> None:
    """Run tasks 0..count + 1 of the sweep as a worker does (:func:`delta_cosim.sweep.tasks.execute` with
    a shared set-up cache), ``metric_windows.measured_row`` replaced by ``measured_row``; the lists
    ``timings`` are emptied after the first two, which warm the libraries and the cache."""
    import delta_cosim.metric_windows as metric_windows
    from delta_cosim.cosim.setup_cache import SetupCache
    from delta_cosim.sweep.tasks import execute

    tasks, artifacts = sweep_tasks(sweep_path, duration)
    original, cache = metric_windows.measured_row, SetupCache()
    metric_windows.measured_row = measured_row  # execute looks it up at each call
    try:
        for i, task in enumerate(tasks[:count + 2]):
            if i == 2:
                for times in timings:
                    times.clear()
            execute(task, artifacts, cache=cache)
    finally:
        metric_windows.measured_row = original
        cache.clear()


def in_task(sweep_path: Path, count: int, duration: float | None) -> dict:
    """Median CPU ms of ``measured_row`` in tasks ``2..count + 1`` of the sweep, run as a worker runs them,
    right after stepping and at once again (see the module docstring)."""
    import statistics

    import delta_cosim.metric_windows as metric_windows

    original, spent = metric_windows.measured_row, {"after_stepping": [], "again": []}

    def timed(*args, **kwargs):
        for key in spent:
            start = time.thread_time()
            row = original(*args, **kwargs)
            spent[key].append(time.thread_time() - start)
        return row

    run_tasks(sweep_path, count, duration, timed, spent.values())
    return {"tasks": len(spent["again"]), **{f"{key}_ms": 1e3 * statistics.median(times) for key, times in spent.items()}}


def checkout_module(checkout: Path, name: str = "delta_cosim_against"):
    """The ``metric_windows`` module of another checkout's ``delta_cosim``, loaded as package ``name``."""
    import importlib
    import importlib.util

    package = Path(checkout).resolve() / "delta_cosim"
    spec = importlib.util.spec_from_file_location(name, package / "__init__.py", submodule_search_locations=[str(package)])
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return importlib.import_module(f"{name}.metric_windows")


def same_row(a: dict, b: dict) -> bool:
    """Rows with the same keys in one order and the same values, floats bit for bit."""
    return list(a) == list(b) and all(identical(a[key], b[key]) for key in a)


def in_task_against(sweep_path: Path, count: int, duration: float | None, other) -> dict:
    """Median CPU ms of this checkout's and ``other``'s ``measured_row`` on tasks ``2..count + 1``, each
    called right after stepping, which first alternating task by task (see the module docstring)."""
    import statistics

    import delta_cosim.metric_windows as metric_windows

    ways = {"this": metric_windows.measured_row, "other": other.measured_row}
    first, turn, same = {way: [] for way in ways}, [0], [True]

    def timed(record, *args, **kwargs):
        order = list(ways) if turn[0] % 2 == 0 else list(ways)[::-1]
        turn[0] += 1
        rows = {}
        for place, way in enumerate(order):
            start = time.thread_time()
            rows[way] = ways[way](record, *args, **kwargs)
            if place == 0:
                first[way].append(time.thread_time() - start)
        same[0] = same[0] and same_row(rows["this"], rows["other"])
        return rows["this"]

    run_tasks(sweep_path, count, duration, timed, first.values())
    ms = {way: 1e3 * statistics.median(times) for way, times in first.items()}
    return {"tasks": count, "this_ms": ms["this"], "other_ms": ms["other"], "ratio": ms["this"] / ms["other"],
            "identical": same[0]}


def table(result: dict) -> str:
    ms, m = result["ms_per_record"], result["machine"]
    lines = [f"metrics of {result['records']} records of {result['duration_s']:g} s (h = {result['h_s']:g} s,"
             f" windows {', '.join(result['windows'])}), ms per record, best of {result['rounds']} alternating"
             f" rounds ({m['cpu']}, Python {m['python']})",
             f"{'':<34}{'kernel':>9}{'NumPy':>9}{'NumPy/kernel':>14}"]
    for job, label in (("measure", "measure + flat row (a sweep task)"), ("whole_run", "whole run only"),
                       ("windows_add", "what the windows add")):
        k, r = ms[job]["kernel"], ms[job]["reference"]
        lines.append(f"{label:<34}{k:9.3f}{r:9.3f}{r / k if k > 0 else math.inf:14.2f}")
    lines.append(f"kernel and NumPy reference bit-identical on every record: {'yes' if result['identical'] else 'NO'}")
    t = result["in_task"]
    lines.append(f"inside {t['tasks']} sweep tasks, measured_row (kernel), median CPU ms: {t['after_stepping_ms']:.3f} right"
                 f" after stepping, {t['again_ms']:.3f} at once again (load {result['load']})")
    if "against" in result:
        a = result["against"]
        lines.append(f"against {a['checkout']}, {a['tasks']} tasks taking turns, measured_row right after stepping,"
                     f" median CPU ms: this {a['this_ms']:.3f}, that {a['other_ms']:.3f}, ratio {a['ratio']:.3f};"
                     f" rows bit-identical: {'yes' if a['identical'] else 'NO'}")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sweep", nargs="?", default=str(SWEEP), help="sweep file (default: %(default)s)")
    parser.add_argument("--records", type=int, default=12, help="records measured (default: %(default)s)")
    parser.add_argument("--rounds", type=int, default=7, help="alternating rounds (default: %(default)s)")
    parser.add_argument("--tasks", type=int, default=40, help="sweep tasks timed in_task (default: %(default)s)")
    parser.add_argument("--against", metavar="CHECKOUT", help="also time this other checkout's measured_row, task by"
                        " task in turns (--tasks 300 or more: the machine's speed swings)")
    add_output_options(parser, "3 records of 0.2 s, one round (CI)")
    args = parser.parse_args(argv)
    from delta_cosim.metric_kernel import kernel
    from delta_cosim.metric_windows import flatten_measured, measure, measured_row

    if kernel() is None:
        raise SystemExit("bench_metrics: the metrics kernel needs a C compiler (gcc, or $CC)")
    count, rounds, duration = (3, 1, 0.2) if args.quick else (args.records, args.rounds, None)
    records = records_of(Path(args.sweep), count, duration)
    same = all(identical(measure(r), measure(r, reference=True)) and
               identical(measured_row(r), flatten_measured(measure(r, reference=True))) for r in records)
    windows = [w[0] for w in records[0].extra.get("windows") or []]
    result = {"benchmark": "bench_metrics", "machine": machine(), "sweep": Path(args.sweep).stem,
              "records": len(records), "duration_s": float(records[0].t[-1]), "h_s": float(records[0].t[1]),
              "windows": windows, "rounds": rounds, "identical": same, "ms_per_record": timings(records, rounds),
              "in_task": in_task(Path(args.sweep), 3 if args.quick else args.tasks, duration),
              "load": " ".join(f"{x:.2f}" for x in os.getloadavg())}
    if args.against:
        result["against"] = {"checkout": args.against, **in_task_against(
            Path(args.sweep), 3 if args.quick else args.tasks, duration, checkout_module(Path(args.against)))}
    return report(result, table(result), args)


if __name__ == "__main__":
    sys.exit(main())
