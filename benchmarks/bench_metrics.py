"""Milliseconds per record of a run's metrics: the compiled kernel against the NumPy reference.

    python benchmarks/bench_metrics.py [SWEEP.yaml] [--records N] [--rounds R] [--json PATH] [--quick]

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
bit for bit (``identical``). ``--quick`` measures 3 records of 0.2 s once (CI); its figures mean nothing.
The records are measured one after the other, hot in the caches: inside a sweep task, right after
stepping, the same work costs more (``bench_sweep.py --per-task`` times it there).
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_step import add_output_options, machine, report  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SWEEP = ROOT / "scenarios" / "sweeps" / "monte_carlo_mismatch.yaml"
WAYS = ("kernel", "reference")


def records_of(sweep_path: Path, count: int, duration: float | None) -> list:
    """The records of the sweep's first ``count`` tasks (the FMU and laws built first)."""
    from delta_cosim.cosim import simulate
    from delta_cosim.scenario import with_overrides
    from delta_cosim.sweep import load_sweep, plan
    from delta_cosim.sweep.artifacts import prepare

    sweep = load_sweep(sweep_path)
    if duration is not None:
        sweep.spec.overrides["simulation.duration"] = duration
    artifacts = prepare(sweep.scenario, sweep.controllers)
    out = []
    for task in plan(sweep)[:count]:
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
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sweep", nargs="?", default=str(SWEEP), help="sweep file (default: %(default)s)")
    parser.add_argument("--records", type=int, default=12, help="records measured (default: %(default)s)")
    parser.add_argument("--rounds", type=int, default=7, help="alternating rounds (default: %(default)s)")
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
              "windows": windows, "rounds": rounds, "identical": same, "ms_per_record": timings(records, rounds)}
    return report(result, table(result), args)


if __name__ == "__main__":
    sys.exit(main())
