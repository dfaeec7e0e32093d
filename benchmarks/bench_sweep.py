"""Wall time of one sweep on a LocalCluster with 1 and with 2 workers, and the speed-up ratio.

    python benchmarks/bench_sweep.py [SWEEP.yaml] [--duration S] [--workers 1 2 4]

The FMU and the laws are built before timing (as the first sweep on a machine would, once), and
each timing runs into a fresh folder so nothing resumes. The times include starting the cluster:
that is what a user waits for.
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from delta_cosim.sweep import load_sweep, plan, run_sweep
from delta_cosim.sweep.artifacts import prepare

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sweep", nargs="?", default=str(ROOT / "scenarios" / "sweeps" / "robustness_payload.yaml"))
    parser.add_argument("--duration", type=float, default=2.0, help="simulated seconds per run (default 2)")
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    args = parser.parse_args()

    sweep = load_sweep(args.sweep)
    sweep.spec.overrides["simulation.duration"] = args.duration
    prepare(sweep.scenario, sweep.controllers)  # build once, outside the timings
    print(f"sweep {sweep.name}: {len(plan(sweep))} tasks of {args.duration:g} s simulated each")
    times = {}
    for n in args.workers:
        with tempfile.TemporaryDirectory() as out:
            start = time.perf_counter()
            result = run_sweep(sweep, out, workers=n, figures=False, progress=False)
            times[n] = time.perf_counter() - start
        print(f"  {n} worker(s): {times[n]:7.2f} s wall  ({result.ran} tasks)")
    base = args.workers[0]
    for n in args.workers[1:]:
        print(f"  speed-up {base} -> {n} workers: {times[base] / times[n]:.2f}x")


if __name__ == "__main__":
    main()
