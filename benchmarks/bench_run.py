"""Where the wall time of ``delta-cosim run scenarios/paper_comparison.yaml`` goes, with warm caches.

    python benchmarks/bench_run.py [SCENARIO] [--repeats 3] [--duration S] [--no-figures] [--json PATH] [--quick]

Each repeat is a fresh Python process that runs the real command line (``delta_cosim.cli.main``)
with timers wrapped around the functions it calls, so every second lands in exactly one phase
(time inside a nested timed call is charged to the inner phase only):

- ``import``: importing the package and what it pulls in (numpy, casadi, fmpy, pydantic, ...), in
  the command's own order (numpy, the drawing worker's fork, the rest), up to the scenario's loading;
- ``scenario``: reading and validating the YAML;
- ``prepare``: geometry, nominal model, trajectory and its sampling on the grid;
- ``fmu``: finding the plant (the content-hash check of the cached build), reading its model
  description, extracting it, instantiating and initialising it once per controller;
- ``laws``: building the law Functions, generating their C and loading the cached libraries;
- ``stepping``: the master loops; ``record``: turning the recorder into a RunRecord;
- ``metrics``, ``metadata``, ``files`` (records, summary.json/.md, CSV, report.html);
- ``figures``: what the run spends on figures itself: preparing the drawing data, handing it to the
  drawing processes, and waiting for the drawing to finish once the files are written. The drawing
  runs in those processes (``delta_cosim.report.pool``) from the first figure job to the last; that
  span is printed as ``drawing``, outside the phases, because it overlaps ``files``;
- ``other``: the rest of the command (argument parsing, printing the table).

Side by side, in interleaved repeats, the same run the naive way (``naive``): figures drawn in the
run's own process after its files, and the CSV formatted by Python's ``repr``, value by value. The
ratio naive / ours is what the drawing processes and the C formatter buy.

The parent also times the plain command (``python -m delta_cosim run ...``) and a bare interpreter
start, so the phases can be checked against the real end-to-end wall time. One untimed run first
warms every cache (FMU build, compiled laws, the OS file cache). ``--quick`` runs 0.2 s of
simulated time once, to prove the script works (CI); its figures mean nothing.
"""
from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

T_START = time.perf_counter()  # before any import of the package: the import phase starts here

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "scenarios" / "paper_comparison.yaml"
PHASES = ("import", "scenario", "prepare", "fmu", "laws", "stepping", "record", "metrics", "metadata",
          "files", "figures", "other")


class PhaseTimer:
    """Wall time per phase, exclusive: a timed call nested in another is charged to its own phase."""

    def __init__(self):
        self.totals: dict[str, float] = defaultdict(float)
        self._stack: list[list] = []  # [phase, start, time spent in nested timed calls]

    def wrap(self, owner, name: str, phase: str) -> None:
        """Replace ``owner.name`` (function, method, class method or property) with a timed version of itself."""
        original = owner.__dict__[name] if isinstance(owner, type) else getattr(owner, name)
        if isinstance(original, property):
            setattr(owner, name, property(self._timed(original.fget, phase)))
        elif isinstance(original, classmethod):
            setattr(owner, name, classmethod(self._timed(original.__func__, phase)))
        else:
            setattr(owner, name, self._timed(original, phase))

    def _timed(self, function, phase: str):
        def timed(*args, **kwargs):
            self._stack.append([phase, time.perf_counter(), 0.0])
            try:
                return function(*args, **kwargs)
            finally:
                phase_, start, inner = self._stack.pop()
                elapsed = time.perf_counter() - start
                self.totals[phase_] += elapsed - inner
                if self._stack:
                    self._stack[-1][2] += elapsed
        timed.__wrapped__ = function
        return timed


def child(scenario: str, out: str, overrides: dict, naive: bool = False) -> dict:
    """Run the command line once with every phase timed; return the phase times (s).

    The command imports what it needs in its own order (numpy, then the drawing worker's fork, then
    the rest); the timers are put in place right after the fork, and the imports they need then
    are charged to ``import``. ``naive`` runs the naive way for comparison: figures drawn in this
    process after the files, and the CSV formatted in Python.
    """
    import os

    if naive:
        os.environ["DELTA_COSIM_OUTPUT_WORKERS"] = "0"
    import delta_cosim.cli as cli
    from delta_cosim.report import pool

    timer = PhaseTimer()
    submitted, collected = [], []  # the drawing's span: first figure job handed out, last one back
    instrumented = []  # when the timers were in place: the end of the import phase
    start_pool = pool.start

    def start_then_instrument(*args, **kwargs):
        start_pool(*args, **kwargs)
        instrument(timer, overrides, submitted, collected, naive)
        instrumented.append(time.perf_counter())

    pool.start = start_then_instrument
    code = cli.main(["run", scenario, "--out", out])
    end = time.perf_counter()
    if code != 0:
        raise SystemExit(f"bench_run: delta-cosim run exited {code}")
    phases = {p: timer.totals.get(p, 0.0) for p in PHASES}
    phases["import"] = instrumented[0] - T_START
    phases["other"] = end - instrumented[0] - sum(v for k, v in phases.items() if k != "import")
    return phases | {"drawing": max(collected) - min(submitted) if submitted else 0.0}


def instrument(timer: PhaseTimer, overrides: dict, submitted: list, collected: list, naive: bool) -> None:
    """Import the modules of the run and wrap the functions of each phase in ``timer``."""
    import delta_cosim.metric_windows as metric_windows
    import delta_cosim.scenario as scenario_pkg
    from delta_cosim.control.law import ControlLaw
    from delta_cosim.cosim import fastloop, master, preparation, runner
    from delta_cosim.fmi import FMU
    from delta_cosim.fmi.binary import Binaries
    import delta_cosim.report as report
    from delta_cosim.report import csv_native, figures, pool, writer

    if naive:
        csv_native.library = lambda: None  # the CSV formatted by Python's repr, value by value
    load = scenario_pkg.load_scenario
    if overrides:  # e.g. a shorter run of the same scenario (quick mode), or no figures
        def load(path, _load=load):
            return scenario_pkg.with_overrides(_load(path), overrides)
    scenario_pkg.load_scenario = load
    for owner, name, phase in [
        (scenario_pkg, "load_scenario", "scenario"),
        (runner, "prepare", "prepare"),
        (preparation, "plant_path", "fmu"), (preparation, "open_plant", "fmu"),
        (Binaries, "unzipdir", "fmu"), (FMU, "instantiate", "fmu"),
        (preparation, "get_controller_law", "laws"), (ControlLaw, "compile", "laws"),
        (fastloop, "library", "laws"), (fastloop.FastLoop, "__init__", "laws"), (fastloop.FastLoop, "bind", "laws"),
        (master, "step_loop", "stepping"), (fastloop.FastLoop, "run", "stepping"),
        (master, "make_record", "record"),
        (metric_windows, "measure", "metrics"), (writer, "measure", "metrics"),
        (runner, "run_metadata", "metadata"),
        (report, "write_run", "files"),
        (figures, "figure_jobs", "figures"), (pool, "submit", "figures"), (pool, "submit_all", "figures"),
        (pool, "result", "figures"),
    ]:
        timer.wrap(owner, name, phase)
    pool.submit_all = stamped(pool.submit_all, submitted, before=True)
    pool.submit = stamped(pool.submit, submitted, before=True)
    pool.result = stamped(pool.result, collected, before=False)


def stamped(function, stamps: list, before: bool):
    """``function`` that appends the time just before (or just after) each call to ``stamps``."""
    def call(*args, **kwargs):
        if before:
            stamps.append(time.perf_counter())
        value = function(*args, **kwargs)
        if not before:
            stamps.append(time.perf_counter())
        return value
    return call


def run_child(scenario: str, overrides: dict, naive: bool = False) -> dict:
    """One instrumented run in a fresh process, with scenario ``overrides`` applied."""
    with tempfile.TemporaryDirectory(prefix="bench-run-") as out:
        command = [sys.executable, __file__, "--child", scenario, "--out", out, "--overrides", json.dumps(overrides)]
        command += ["--naive"] if naive else []
        done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"bench_run: the timed run failed: {done.stderr.strip().splitlines()[-1:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def wall(command: list[str]) -> float:
    """Wall time (s) of one process."""
    start = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True)
    elapsed = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(f"bench_run: {' '.join(command)} failed: {done.stderr.strip().splitlines()[-1:]}")
    return elapsed


def run_benchmark(scenario: str = str(PAPER), repeats: int = 3, overrides: dict | None = None,
                  warm: bool = True) -> dict:
    """Median phase times over ``repeats`` fresh processes, ours and the naive way interleaved,
    plus the plain command's wall time."""
    from bench_step import machine

    overrides = overrides or {}
    if warm:
        run_child(scenario, overrides)  # builds/loads every cache; not counted
    runs, naive_runs = [], []
    for _ in range(repeats):  # interleaved, so a change of machine load hits both alike
        runs.append(run_child(scenario, overrides))
        naive_runs.append(run_child(scenario, overrides, naive=True))
    phases = {p: statistics.median(r[p] for r in runs) for p in PHASES}
    naive = {p: statistics.median(r[p] for r in naive_runs) for p in PHASES}
    with tempfile.TemporaryDirectory(prefix="bench-run-") as out:
        if not overrides:
            cli = [wall([sys.executable, "-m", "delta_cosim", "run", scenario, "--out", out]) for _ in range(repeats)]
        else:  # the plain command cannot override the scenario; time the instrumented child instead
            cli = [sum(r.values()) for r in runs]
    python = statistics.median(wall([sys.executable, "-c", "pass"]) for _ in range(3))
    total = sum(phases.values())
    return {"benchmark": "bench_run", "machine": machine(), "scenario": scenario, "overrides": overrides,
            "repeats": repeats, "statistic": "median", "phases_s": phases, "total_s": total,
            "fractions": {p: phases[p] / total for p in PHASES},
            "naive_phases_s": naive, "naive_total_s": sum(naive.values()),
            "naive_over_ours": sum(naive.values()) / total, "naive_runs": naive_runs,
            "drawing_s": statistics.median(r["drawing"] for r in runs), "cli_wall_s": statistics.median(cli), "python_startup_s": python, "runs": runs}


def table(result: dict) -> str:
    """Phase, seconds, share of the run."""
    m = result["machine"]
    shortened = "".join(f" ({k} = {v})" for k, v in result["overrides"].items())
    lines = [f"delta-cosim run {Path(result['scenario']).name}{shortened},"
             f" warm caches, median of {result['repeats']} fresh processes ({m['cpu']}, {m['nproc']} cores,"
             f" Python {m['python']})", f"{'phase':<10}{'ours s':>8}{'share':>8}{'naive s':>10}"]
    for phase in PHASES:
        lines.append(f"{phase:<10}{result['phases_s'][phase]:8.3f}{100 * result['fractions'][phase]:7.1f}%"
                     f"{result['naive_phases_s'][phase]:10.3f}")
    lines.append(f"{'total':<10}{result['total_s']:8.3f}{'':8}{result['naive_total_s']:10.3f}"
                 f"   naive / ours = {result['naive_over_ours']:.2f}"
                 f"   (+ {result['python_startup_s']:.3f} s interpreter start)")
    if result["drawing_s"]:
        lines.append(f"figures drawn by the drawing processes over {result['drawing_s']:.3f} s, side by side with `files`")
    if result["overrides"]:
        lines.append("(overrides given: the plain command cannot take them, so no separate wall time)")
    else:
        lines.append(f"plain `python -m delta_cosim run` wall time: {result['cli_wall_s']:.3f} s")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", default=str(PAPER))
    parser.add_argument("--repeats", type=int, default=3, help="timed fresh processes (default 3)")
    parser.add_argument("--duration", type=float, help="override simulation.duration, s")
    parser.add_argument("--no-figures", action="store_true", help="override output.figures = false")
    parser.add_argument("--json", metavar="PATH", help="also write the results as JSON")
    parser.add_argument("--quick", action="store_true", help="0.2 s simulated, one run: proves the script runs")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--out", help=argparse.SUPPRESS)
    parser.add_argument("--overrides", default="{}", help=argparse.SUPPRESS)
    parser.add_argument("--naive", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        print(json.dumps(child(args.scenario, args.out, json.loads(args.overrides), args.naive)))
        return 0
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_step import report

    overrides = {}
    if args.quick or args.duration is not None:
        overrides["simulation.duration"] = 0.2 if args.quick else args.duration
    if args.no_figures:
        overrides["output.figures"] = False
    result = run_benchmark(args.scenario, 1 if args.quick else args.repeats, overrides, warm=not args.quick)
    return report(result, table(result), args)


if __name__ == "__main__":
    sys.exit(main())
