"""``delta-cosim sweep SWEEP.yaml [--workers N | --scheduler ADDRESS] [--out DIR]``."""
from __future__ import annotations

import argparse
import sys


def register(subparsers) -> None:
    """Add the ``sweep`` subcommand."""
    parser = subparsers.add_parser(
        "sweep", help="run a parameter sweep (grid / Monte Carlo) on Dask",
        description="Run every sample x controller of a sweep file as a dask.distributed task, "
                    "aggregate the rows as they arrive, and write sweep_results.csv, sweep_summary.md "
                    "and figures. Rerunning into the same folder resumes.")
    parser.add_argument("sweep_file", metavar="SWEEP.yaml", help="the sweep file (scenarios/sweeps/*.yaml)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, metavar="N", help="LocalCluster worker processes (default: CPU count)")
    where.add_argument("--scheduler", metavar="ADDRESS", help="use an existing Dask scheduler, e.g. tcp://host:8786")
    where.add_argument("--serial", action="store_true", help="run in this process without Dask")
    parser.add_argument("--out", metavar="DIR", help="output folder (default runs/sweeps/<name>)")
    parser.add_argument("--retries", type=int, default=None, metavar="N",
                        help="resubmissions of a task whose worker died (default 2)")
    parser.add_argument("--no-figures", action="store_true", help="skip the figures")
    parser.add_argument("--parquet", action="store_true",
                        help="also write the results table as sweep_results.parquet (needs the parquet extra)")
    parser.add_argument("--check", action="store_true", help="validate the sweep file, print its size, run nothing")
    parser.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    """Load, check and run the sweep; print where the results went."""
    from ..errors import DeltaCosimError
    from ..sweep import load_sweep, run_sweep
    from ..report.writer import check_folder
    from ..sweep.check import check_sweep
    from ..sweep.runner import out_folder
    from ..sweep.runner import DEFAULT_RETRIES
    from ..sweep.stats import ok_rows

    if args.workers is not None and args.workers < 1:
        raise DeltaCosimError(f"--workers {args.workers}: give at least 1 worker")
    if args.retries is not None and args.retries < 0:
        raise DeltaCosimError(f"--retries {args.retries}: give 0 or more resubmissions")
    sweep = load_sweep(args.sweep_file)
    if args.check:  # counted, not built; the base set up and the paths checked as a run would
        check_sweep(sweep)
        check_folder(*out_folder(sweep, args.out))
        print(f"{args.sweep_file}: OK, {sweep.n_samples} samples x {len(sweep.controllers)} controllers"
              f" = {sweep.n_tasks} tasks")
        return 0
    result = run_sweep(sweep, out_dir=args.out, workers=args.workers, scheduler=args.scheduler,
                       serial=args.serial, figures=not args.no_figures, parquet=args.parquet,
                       retries=DEFAULT_RETRIES if args.retries is None else args.retries)
    good = len(ok_rows(result.rows))
    print(f"sweep {sweep.name}: {len(result.rows)} of {sweep.n_tasks} tasks stored ({result.ran} run now, "
          f"{result.skipped} resumed), {good} complete, {len(result.rows) - good} not")
    print(f"results: {result.out_dir / 'sweep_summary.md'}")
    ran = [r for r in result.rows if r["status"] not in ("failed", "lost")]
    if result.rows and not ran:
        print(f"delta-cosim: error: every task of sweep {sweep.name} failed; the reasons are in"
              f" {result.out_dir / 'sweep_results.csv'} (first: {result.rows[0]['reason']})", file=sys.stderr)
        return 1
    return 0
