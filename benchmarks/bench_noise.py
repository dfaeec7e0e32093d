"""The sensor noise of a sweep sample: compiled draws (``normal.c``) against NumPy's, side by side.

    python benchmarks/bench_noise.py [--samples N] [--rounds R] [--updates U] [--tasks T] [--json PATH] [--quick]

A sample of ``monte_carlo_mismatch.yaml`` (10 s at 1 ms controller updates) draws 6 standard normal
values per update, U = 10,001 updates, from its own noise seed: what
:class:`delta_cosim.cosim.manipulators.SensorModel` does once per sample, seeding included. The
compiled way (:func:`delta_cosim.cosim.normal.standard_normal`) and NumPy's
(``numpy.random.default_rng(seed).standard_normal``) must return the same bits. They run in
alternating order, way by way and seed by seed, for R rounds (default 5) over the first N (default
50) seeds of the sweep, timed in CPU time (``time.thread_time``) so that other processes' load does
not count; the median of each way is given with the ratio. Back to back, the code and data of both
ways stay in the caches; inside a sweep task, after stepping, they do not, so ``in_task`` runs the
sweep's first T (default 120) tasks as a worker does (:func:`delta_cosim.sweep.tasks.execute` with a
shared set-up cache) with the two ways taking turns sample by sample, and gives each way's median
CPU time per sample. ``--quick``: 3 seeds, 1 round, 1,001 updates, 12 tasks of 0.2 s (CI). The load
average is printed with the figures: on a loaded machine both ways slow alike.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_step import add_output_options, machine, report  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SWEEP = ROOT / "scenarios" / "sweeps" / "monte_carlo_mismatch.yaml"


def noise_seeds(count: int) -> list[int]:
    """The noise seeds of the sweep's first ``count`` samples."""
    from delta_cosim.sweep import load_sweep
    from delta_cosim.sweep.samples import expand

    return [s.overrides["sensors.seed"] for s in expand(load_sweep(SWEEP))[:count]]


def ways() -> dict:
    """Each way's draws of one sample: (seed, shape) → array."""
    from delta_cosim.cosim.normal import standard_normal

    return {"compiled": standard_normal, "numpy": lambda seed, shape: np.random.default_rng(seed).standard_normal(shape)}


def timings(seeds: list[int], updates: int, rounds: int) -> tuple[dict, bool]:
    """CPU ms per sample of each way (every call), and whether both ways drew the same bits."""
    shape, spent, same = (updates, 6), {name: [] for name in ways()}, True
    order = list(ways().items())
    for i in range(rounds):
        for j, seed in enumerate(seeds):
            drawn = {}
            for name, draw in order if (i + j) % 2 == 0 else order[::-1]:
                start = time.thread_time()
                drawn[name] = draw(seed, shape)
                spent[name].append(1e3 * (time.thread_time() - start))
            same &= np.array_equal(drawn["compiled"].view(np.uint64), drawn["numpy"].view(np.uint64))
    return spent, same


def in_task(count: int, duration: float | None) -> dict:
    """Median CPU ms per sample of each way's noise inside the sweep's first ``count`` tasks, the
    ways taking turns sample by sample (see the module docstring)."""
    from bench_metrics import sweep_tasks
    from delta_cosim.cosim import manipulators
    from delta_cosim.cosim.setup_cache import SetupCache
    from delta_cosim.sweep.tasks import execute

    tasks, artifacts = sweep_tasks(SWEEP, duration)
    order, spent, cache = list(ways().items()), {name: [] for name in ways()}, SetupCache()
    original = manipulators.standard_normal

    def timed(seed, shape):
        name, draw = order[sum(map(len, spent.values())) % len(order)]
        start = time.thread_time()
        out = draw(seed, shape)
        spent[name].append(1e3 * (time.thread_time() - start))
        return out

    manipulators.standard_normal = timed  # SensorModel looks it up at each call
    try:
        for task in tasks[:count]:
            execute(task, artifacts, cache=cache)
    finally:
        manipulators.standard_normal = original
        cache.clear()
    ms = {name: statistics.median(values) for name, values in spent.items()}
    return {"tasks": count, "samples": sum(map(len, spent.values())), "ms_per_sample": ms,
            "ratio": ms["numpy"] / ms["compiled"]}


def table(result: dict) -> str:
    ms, draws = result["ms_per_sample"], result["draws_per_sample"]
    lines = [f"sensor noise of one sample: {draws:,} standard normal draws ({result['updates']:,} updates x 6),"
             f" median CPU time of {result['calls']} calls per way over {result['seeds']} seeds of"
             f" {SWEEP.name}, alternating ({result['machine']['cpu']}, load {result['load']})",
             f"{'':<12}{'ms/sample':>11}{'ns/draw':>9}",
             *(f"{name:<12}{ms[name]:11.3f}{1e6 * ms[name] / draws:9.2f}" for name in ("compiled", "numpy")),
             f"numpy / compiled: {result['ratio']:.2f}; the same bits: {'yes' if result['identical'] else 'NO'}"]
    t = result["in_task"]
    lines.append(f"inside {t['tasks']} sweep tasks ({t['samples']} samples, the ways in turn), median CPU ms per sample:"
                 f" compiled {t['ms_per_sample']['compiled']:.3f}, numpy {t['ms_per_sample']['numpy']:.3f},"
                 f" numpy / compiled {t['ratio']:.2f}")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=50, help="sweep seeds timed (default: %(default)s)")
    parser.add_argument("--rounds", type=int, default=5, help="alternating rounds (default: %(default)s)")
    parser.add_argument("--updates", type=int, default=10_001, help="controller updates per sample (default: %(default)s)")
    parser.add_argument("--tasks", type=int, default=120, help="sweep tasks run in_task (default: %(default)s)")
    add_output_options(parser, "3 seeds, 1 round, 1,001 updates, 12 tasks of 0.2 s (CI)")
    args = parser.parse_args(argv)
    from delta_cosim.cosim.normal import drawer

    if drawer() is None:
        raise SystemExit("bench_noise: the compiled draws need a C compiler (gcc, or $CC)")
    count, rounds, updates = (3, 1, 1_001) if args.quick else (args.samples, args.rounds, args.updates)
    seeds = noise_seeds(count)
    spent, same = timings(seeds, updates, rounds)
    ms = {name: statistics.median(values) for name, values in spent.items()}
    result = {"benchmark": "bench_noise", "machine": machine(), "seeds": len(seeds), "rounds": rounds,
              "updates": updates, "draws_per_sample": 6 * updates, "calls": len(spent["numpy"]),
              "ms_per_sample": ms, "ratio": ms["numpy"] / ms["compiled"], "identical": same,
              "in_task": in_task(12 if args.quick else args.tasks, 0.2 if args.quick else None),
              "load": " ".join(f"{x:.2f}" for x in os.getloadavg())}
    return report(result, table(result), args)


if __name__ == "__main__":
    sys.exit(main())
