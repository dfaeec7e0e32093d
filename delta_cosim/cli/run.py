"""``delta-cosim run SCENARIO``: co-simulate a scenario's controllers and write the run folder."""
from __future__ import annotations

import logging
import sys


def _tqdm_bar(total: int, description: str):
    from tqdm import tqdm

    return tqdm(total=total, desc=description, unit="step", unit_scale=True, leave=False, file=sys.stderr)


FIGURE_FORMATS = ("png", "svg", "pdf")


def _formats(text: str) -> list[str]:
    """``--formats png,svg`` → ["png", "svg"]; anything else is a one-line argparse error."""
    import argparse

    formats = [f.strip().lower() for f in text.split(",") if f.strip()]
    bad = [f for f in formats if f not in FIGURE_FORMATS]
    if bad or not formats:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a comma-separated list of {', '.join(FIGURE_FORMATS)}")
    return formats


def _run(args) -> int:
    import numpy  # noqa: F401  (before the fork: the drawing workers need it too, and share it)

    from ..report import pool

    # The command owns the drawing workers: forked before the heavy imports below (scipy, pydantic,
    # casadi, fmpy: ~0.3 s), so their own import of matplotlib is over by the time the figures are
    # wanted; stopped as soon as the scenario turns figures off, and in any case when the command ends.
    with pool.drawing_workers(figures=not args.no_figures):
        from ..cosim import run
        from ..report import summary_table
        from ..scenario import load_scenario, with_overrides

        scenario = load_scenario(args.scenario)
        # Output switches on the command line win over the scenario's `output` section.
        output = {"output.figures": False} if args.no_figures else {}
        output.update({"output.mat": True} if args.mat else {})
        if args.formats and not args.no_figures:  # asking for formats asks for figures
            output.update({"output.formats": args.formats, "output.figures": True})
        scenario = with_overrides(scenario, output) if output else scenario
        if not scenario.output.figures:
            pool.stop()
        # A progress bar only on a terminal: logs and CI stay clean.
        progress = _tqdm_bar if sys.stderr.isatty() else None
        result = run(scenario, out_dir=args.out, controllers=args.controller or None, plant=args.plant,
                     progress=progress, engine=args.engine, convergence=args.convergence)
    print(summary_table(result.metrics))
    print(window_rankings(result.metrics))
    conv = result.metadata.get("convergence")
    if conv:
        flagged = conv["not_converged"]
        print(f"step convergence (h → h/2): {len(flagged)} metric(s) changed by more than"
              f" {100 * conv['tolerance']:g} %; rankings "
              + ("unchanged in every window" if all(conv["rankings"]["unchanged"].values()) else "CHANGED")
              + " (summary.md lists them)")
    print(f"\nwritten to {result.out_dir}/ (summary.json, summary.md, time series"
          f"{', figures' if scenario.output.figures else ''})")
    for message in result.metadata["incomplete"].values():
        logging.getLogger("delta_cosim").warning("incomplete: %s", message)
    if result.interrupted:  # 128 + the signal, as a shell reports it
        return 143 if result.interrupted == "SIGTERM" else 130
    return 0 if result.status == "complete" else 1


def window_rankings(metrics: dict) -> str:
    """One line per metric window: the controllers ranked by total joint RMSE (rad)."""
    from ..metric_windows import ranking_text, rankings

    return "\n".join(f"ranking in window {w}: {ranking_text(order, metrics, w) or '—'}"
                     for w, order in rankings(metrics).items())


def register(sub) -> None:
    """Add the ``run`` subcommand."""
    parser = sub.add_parser("run", help="run a scenario: co-simulate its controllers, write summary, CSV and figures")
    parser.add_argument("scenario", metavar="SCENARIO", help="scenario YAML file (see scenarios/)")
    parser.add_argument("--out", metavar="DIR", help="run folder (default: the scenario's output.folder or runs/<name>)")
    parser.add_argument("--controller", metavar="NAME", action="append",
                        help="run only this controller (repeatable)")
    parser.add_argument("--plant", metavar="FMU", help="plant FMU (or .mo model) replacing the scenario's")
    parser.add_argument("--no-figures", action="store_true", help="write no figures (output.figures: false)")
    parser.add_argument("--mat", action="store_true", help="also write MATLAB .mat time series (output.mat: true)")
    parser.add_argument("--formats", metavar="LIST", type=_formats,
                        help="draw figures in these formats, comma-separated: png, svg, pdf (output.formats)")
    parser.add_argument("--convergence", action="store_true",
                        help="also run with the plant's step halved (same controller period, FMU substeps doubled) and"
                             " report in summary.md which metrics and rankings change by more than 1 %%")
    parser.add_argument("--engine", choices=("auto", "c", "python"), default="auto",
                        help="step loop: compiled C (records bit-identical to the Python loop, ~7x faster per step),"
                             " the Python loop, or auto (C when gcc is available)")
    parser.set_defaults(func=_run, leave_at_once=True)  # it starts no process or thread an exit handler must stop
