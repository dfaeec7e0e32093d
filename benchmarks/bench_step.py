"""Microseconds per co-simulation step: our master against the bare C loop, the naive loop and fmpy.

    python benchmarks/bench_step.py [--steps 10000] [--repeats 5] [--statistic best|median] [--json PATH] [--quick]

For each law of ``scenarios/paper_comparison.yaml`` (pid, pd-smc, pd-asmc) on the rigid-body plant
FMU (RK4, h = 1 ms), in one process:

(a) **master**: ``delta_cosim.cosim`` exactly as ``delta-cosim run`` calls it (``run_controller``);
    only its stepping loop is timed: the compiled ``FastLoop.run`` it picks when gcc and compiled
    laws exist (plant calls, law, recorder, limit check). Its Python reference loop (``step_loop``,
    ``engine="python"``) is timed as well and reported beside it.
(b) **C loop**: ``benchmarks/c/cosim_loop.c``, built here with gcc as a shared library and called
    in this process. It dlopens the same FMU binary and the same compiled law library and does the
    same per-step work with no Python in the loop; the limit.
(c) **naive**: fmpy ``FMU2Slave.getReal``/``setReal``/``doStep`` and a plain CasADi ``Function``
    call with NumPy arguments every step, the loop a user would write first.
(d) **simulate_fmu**: fmpy's own ``simulate_fmu`` loop with the controller in its ``step_finished``
    callback. The callback runs the same compiled law kernel as (a), so d/a is the cost of fmpy's
    loop (its input handling, recorder and checked wrapper calls), not of the law.
(j) **jacobi**: (a) with ``simulation.coupling: jacobi``, the coupling of an FMI master; j/a shows
    that it costs no more per step.
(l) **libcosim**: the scenario's closed loop exported as an SSP (``scenario export``: plant,
    controller FMU, reference FMU) and stepped by libcosim (libcosimpy, the test extra), which is
    Jacobi-coupled; only ``execution.step`` is timed, with a last-value observer. e/a is a ratio, not
    a target, and its final θ is compared with (j)'s.

Then, through the master as in (a): (e) the plugin law of docs/laws.md, loaded as a file plugin and
compiled through the same code generation, beside pd-asmc; (f) the rigid plant run as Model
Exchange, integrated by the master with the RK4 of the CS FMUs (same substeps), beside its own
Co-Simulation step.

Each figure is the best (or, with ``--statistic median``, the median) of ``--repeats`` runs of
``--steps`` steps; both are in the JSON. Best is the default because on a shared machine other load
only ever adds time; the fast variants run in interleaved rounds so load changes hit them alike.
Targets (issue 7): a/b ≤ 3 and c/a ≥ 10. Each variant's trajectory is compared with the master's,
so the loops are known to compute the same thing. ``--quick`` runs a few hundred steps once or
twice to prove the script still works (CI); its figures mean nothing.

This module also holds what the other benchmarks share: :func:`machine`, :func:`build_c`,
:func:`prepared_paper`, :func:`run_c_loop`, :func:`add_output_options` and :func:`report`.
"""
from __future__ import annotations

import argparse
import ctypes
import hashlib
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from functools import lru_cache
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
C_DIR = Path(__file__).resolve().parent / "c"
PAPER = ROOT / "scenarios" / "paper_comparison.yaml"
LAWS = ("pid", "pd-smc", "pd-asmc")
TARGETS = {"a_over_b_max": 3.0, "c_over_a_min": 10.0}


# -- shared by the benchmarks -----------------------------------------------------------------------
def machine() -> dict:
    """Where the figures come from: CPU model, core count, Python and platform."""
    model = platform.processor() or "unknown"
    try:
        for line in subprocess.run(["lscpu"], capture_output=True, text=True).stdout.splitlines():
            if line.startswith("Model name:"):
                model = line.split(":", 1)[1].strip()
    except OSError:
        pass
    return {"cpu": model, "nproc": os.cpu_count(), "python": platform.python_version(),
            "platform": platform.platform()}


def build_dir() -> Path:
    """Cache folder of the benchmark binaries, ``bench/`` under the package's cache root."""
    from delta_cosim.cache import cache_root

    path = cache_root() / "bench"
    path.mkdir(parents=True, exist_ok=True)
    return path


def build_c(name: str, sources: list[Path], flags: tuple[str, ...] = ("-O2",), shared: bool = False,
            includes: tuple[Path, ...] = ()) -> Path:
    """Compile ``sources`` with the package's C compiler (``$CC``, default gcc:
    :func:`delta_cosim.native.compiler_command`) into ``<build_dir>/<name>-<hash>``, cached by
    content, command and flags; an executable unless ``shared``.

    The FMI 2.0 headers come from fmpy (``fmpy/c-code``); the ``.h`` and ``.c`` files of the
    ``includes`` folders are part of the hash too. Raises RuntimeError with the compiler's first error.
    """
    import fmpy

    from delta_cosim.native import compiler_command

    headers = Path(fmpy.__file__).parent / "c-code"
    command = [*compiler_command(), *flags, *(["-shared", "-fPIC"] if shared else []), f"-I{headers}",
               *(f"-I{p}" for p in includes)]
    # Hashed by content, not by folder: sources copied to a fresh temporary folder still hit the cache.
    digest = hashlib.sha256("\0".join(command[:-len(includes)] if includes else command).encode())
    for source in sources:
        digest.update(source.read_bytes())
    for folder in includes:
        for header in sorted([*folder.glob("*.h"), *folder.glob("*.c")]):
            digest.update(header.read_bytes())
    target = build_dir() / f"{name}-{digest.hexdigest()[:16]}{'.so' if shared else ''}"
    if not target.exists():
        tmp = target.with_name(target.name + f".{os.getpid()}.tmp")
        done = subprocess.run([*command, *map(str, sources), "-o", str(tmp), "-ldl", "-lm"],
                              capture_output=True, text=True)
        if done.returncode != 0:
            raise RuntimeError(f"{' '.join(compiler_command())} failed on {name}: {done.stderr.strip().splitlines()[0]}")
        os.replace(tmp, target)
    return target


def prepared_paper(steps: int, scenario: Path = PAPER, overrides: dict | None = None):
    """The paper scenario prepared for ``steps`` communication steps (FMU built, laws compiled).

    ``overrides`` are scenario overrides (``{"plant.parameters.solver": 1}``) applied on top.
    """
    from delta_cosim.cosim import prepare
    from delta_cosim.scenario import load_scenario, with_overrides

    base = load_scenario(scenario)
    s = with_overrides(base, {"simulation.duration": steps * base.simulation.h, **(overrides or {})})
    prep = prepare(s)
    if prep.grid.ratio != 1:
        raise SystemExit("bench_step: the benchmark loops run the law every step; use controller_period = h")
    return prep


def add_output_options(parser: argparse.ArgumentParser, quick_help: str) -> None:
    """The ``--json`` and ``--quick`` options every benchmark has."""
    parser.add_argument("--json", metavar="PATH", help="also write the results as JSON")
    parser.add_argument("--quick", action="store_true", help=quick_help)


def report(result: dict, text: str, args) -> int:
    """Print the table ``text``, write the JSON if asked (marking quick runs); exit code 0."""
    result["quick"] = args.quick
    print(text)
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2) + "\n")
    return 0


def summary(values: list[float]) -> dict:
    """Median and best of per-repeat µs per step."""
    return {"median": statistics.median(values), "best": min(values), "repeats": values}


# -- (a) our master ---------------------------------------------------------------------------------
def time_master(prep, index: int, repeats: int, engine: str = "auto"):
    """µs per step of the master's loop as ``run_controller`` drives it, and the last record.

    ``engine="auto"`` is what ``delta-cosim run`` uses (the compiled loop when gcc and a compiled law
    exist); ``"python"`` forces the reference Python loop. Only the loop is timed (``step_loop`` or
    ``FastLoop.run``, which ``run_controller`` looks up at call time); the whole call is timed too.
    """
    from delta_cosim.cosim import fastloop, master

    loops: list[float] = []

    def timing(function):
        def timed(*args, **kwargs):
            start = time.perf_counter()
            try:
                return function(*args, **kwargs)
            finally:
                loops.append(time.perf_counter() - start)
        return timed

    saved = master.step_loop, fastloop.FastLoop.run
    master.step_loop, fastloop.FastLoop.run = timing(saved[0]), timing(saved[1])
    calls = []
    try:
        for _ in range(repeats):
            start = time.perf_counter()
            record = master.run_controller(prep, index, engine=engine)
            calls.append(time.perf_counter() - start)
    finally:
        master.step_loop, fastloop.FastLoop.run = saved
    if not record.complete:
        raise SystemExit(f"bench_step: the master run did not complete: {record.message}")
    n = prep.grid.n_steps
    return [1e6 * t / n for t in loops], [1e6 * t / n for t in calls], record


# -- (b) the bare C loop ----------------------------------------------------------------------------
def fmu_binary(prep) -> Path:
    """The plant's shared library inside its extracted FMU."""
    import fmpy

    identifier = prep.plant.model_description.coSimulation.modelIdentifier
    return Path(prep.plant.unzipdir) / "binaries" / fmpy.platform / f"{identifier}{fmpy.sharedLibraryExtension}"


def start_values(prep) -> tuple[list, list]:
    """(value reference, value) of the Real and of the Integer start values the master sets."""
    reals, integers = [], []
    for name, value in prep.parameters.items():
        var = prep.plant.variables[name]
        (integers if var.type == "Integer" else reals).append((var.valueReference, value))
    reals += list(zip(prep.layout.start.refs, map(float, prep.theta0)))
    return reals, integers


def output_refs(prep) -> tuple[int, ...]:
    """Output value references in the master's order: the plant layout's (θ, θ̇, then p if mapped)."""
    return prep.layout.output_refs


def reference_table(prep) -> np.ndarray:
    """Rows n = 0..N of (θd, θ̇d, θ̈d), float64 C order, as the C loop reads it."""
    ref = prep.reference
    return np.ascontiguousarray(np.hstack([ref.theta, ref.dtheta, ref.ddtheta]), dtype=np.float64)


def c_loop_config(prep, index: int, repeats: int, folder: Path, binary: Path | None = None,
                  outputs: tuple[int, ...] | None = None) -> Path:
    """Write the config file of ``cosim_loop`` for controller ``index``; return its path.

    ``binary`` replaces the FMU's shared library (an instrumented build of the same sources);
    ``outputs`` the value references read each step (θ and θ̇ first: the law reads those).
    """
    ctl, law = prep.scenario.controllers[index], prep.laws[index]
    compiled = law.compiled()
    if compiled.library_path is None:
        raise SystemExit("bench_step: the law has no compiled library (no C compiler?)")
    reals, integers = start_values(prep)
    outputs = outputs or output_refs(prep)
    reference_table(prep).tofile(folder / "reference.bin")
    gains, nominal = law.gain_vector(ctl.gains), law.nominal_vector(prep.nominal)
    lines = [
        f"fmu_library {binary or fmu_binary(prep)}",
        f"guid {prep.plant.guid}",
        f"resource_uri {(Path(prep.plant.unzipdir) / 'resources').as_uri()}",
        f"law_library {compiled.library_path}",
        f"law_symbol {law.c_name}",
        f"steps {prep.grid.n_steps}", f"h {prep.grid.h!r}", f"repeats {repeats}",
        f"reals {len(reals)} " + " ".join(f"{vr} {float(v)!r}" for vr, v in reals),
        f"integers {len(integers)} " + " ".join(f"{vr} {int(v)}" for vr, v in integers),
        f"outputs {len(outputs)} " + " ".join(map(str, outputs)),
        "inputs 3 " + " ".join(map(str, prep.layout.torque.refs)),
        f"state_size {law.state_size}",
        f"gains {gains.size} " + " ".join(repr(float(g)) for g in gains),
        "nominal 13 " + " ".join(repr(float(v)) for v in nominal),
        f"dt {prep.grid.ratio * prep.grid.h!r}",
        f"reference {folder / 'reference.bin'}",
        f"record {folder / 'record.bin'}",
    ]
    path = folder / "config.txt"
    path.write_text("\n".join(lines) + "\n")
    return path


@lru_cache(maxsize=1)
def cosim_loop_library() -> ctypes.CDLL:
    """``benchmarks/c/cosim_loop.c``, built as a shared library and loaded into this process."""
    lib = ctypes.CDLL(str(build_c("cosim_loop", [C_DIR / "cosim_loop.c"], ("-O2",), shared=True, includes=(C_DIR,))))
    lib.cosim_loop_run.argtypes = [ctypes.c_char_p, ctypes.POINTER(ctypes.c_double), ctypes.c_int,
                                   ctypes.POINTER(ctypes.c_int), ctypes.POINTER(ctypes.c_longlong),
                                   ctypes.c_char_p, ctypes.c_size_t]
    lib.cosim_loop_run.restype = ctypes.c_int
    return lib


def run_c_loop(prep, index: int, repeats: int, binary: Path | None = None,
               outputs: tuple[int, ...] | None = None) -> tuple[dict, np.ndarray]:
    """Run the C loop in this process; return its figures and its record rows (y, τ, S) of the last repeat.

    The figures: ``step_us`` (µs per step, one per repeat) and ``rhs_evaluations`` (of the last
    repeat; -1 unless ``binary`` is the instrumented FMU build of ``bench_fmu_rhs.py``).
    """
    outputs = outputs or output_refs(prep)
    step_us, done = (ctypes.c_double * repeats)(), ctypes.c_int()
    evaluations, error = ctypes.c_longlong(), ctypes.create_string_buffer(600)
    with tempfile.TemporaryDirectory(prefix="bench-") as tmp:
        folder = Path(tmp)
        config = c_loop_config(prep, index, repeats, folder, binary, outputs)
        rc = cosim_loop_library().cosim_loop_run(str(config).encode(), step_us, repeats, ctypes.byref(done),
                                                 ctypes.byref(evaluations), error, len(error))
        if rc != 0:
            raise SystemExit(f"bench_step: {error.value.decode(errors='replace')}")
        width = len(outputs) + 6
        rows = np.fromfile(folder / "record.bin", dtype=np.float64).reshape(-1, width)
    return {"step_us": list(step_us[:done.value]), "rhs_evaluations": evaluations.value}, rows


# -- (c) and (d): fmpy ------------------------------------------------------------------------------
def fmpy_slave(prep, name: str):
    """An initialised fmpy ``FMU2Slave`` with the master's start values, through fmpy's own calls."""
    from fmpy.fmi2 import FMU2Slave

    md = prep.plant.model_description
    slave = FMU2Slave(guid=md.guid, unzipDirectory=prep.plant.unzipdir,
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    reals, integers = start_values(prep)
    slave.setReal([vr for vr, _ in reals], [float(v) for _, v in reals])
    if integers:
        slave.setInteger([vr for vr, _ in integers], [int(v) for _, v in integers])
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    return slave


def time_naive(prep, index: int, repeats: int) -> tuple[list[float], np.ndarray]:
    """(c): fmpy getReal/setReal/doStep and a CasADi Function call with NumPy arguments per step."""
    ctl, law = prep.scenario.controllers[index], prep.laws[index]
    f = law.function  # the symbolic Function, evaluated by CasADi's virtual machine
    gains, nominal, dt = law.gain_vector(ctl.gains), law.nominal_vector(prep.nominal), prep.grid.h
    ref, h, last = prep.reference, prep.grid.h, prep.grid.n_steps
    outputs, inputs = list(output_refs(prep)), list(prep.layout.torque.refs)
    theta, omega = prep.layout.theta.slice, prep.layout.omega.slice
    times = []
    for _ in range(repeats):
        slave = fmpy_slave(prep, "naive")
        rows = []
        state = np.zeros(law.state_size)
        start = time.perf_counter()
        for n in range(last + 1):
            y = slave.getReal(outputs)
            tau, S, state = f(y[theta], y[omega], ref.theta[n], ref.dtheta[n], ref.ddtheta[n], state, gains,
                              nominal, dt)
            tau = tau.full().ravel()
            slave.setReal(inputs, list(tau))
            rows.append(y)
            if n < last:
                slave.doStep(n * h, h)
        times.append(time.perf_counter() - start)
        slave.terminate()
        slave.freeInstance()
    return [1e6 * t / last for t in times], np.array(rows)


def time_simulate_fmu(prep, index: int, repeats: int) -> tuple[list[float], np.ndarray]:
    """(d): fmpy ``simulate_fmu`` with the compiled law kernel in its ``step_finished`` callback."""
    import fmpy

    ctl, law = prep.scenario.controllers[index], prep.laws[index]
    ref, h, last = prep.reference, prep.grid.h, prep.grid.n_steps
    outputs, inputs = list(output_refs(prep)), list(prep.layout.torque.refs)
    names = [*prep.layout.theta.names, *prep.layout.omega.names]
    theta, omega = prep.layout.theta.slice, prep.layout.omega.slice
    times = []
    for _ in range(repeats):
        kernel = law.compile(gains=ctl.gains, nominal=prep.nominal, dt=h)
        slave = fmpy_slave(prep, "simulate_fmu")

        def control(t: float) -> None:
            n = int(round(t / h))
            y = slave.getReal(outputs)
            kernel.theta[:], kernel.dtheta[:] = y[theta], y[omega]
            kernel.theta_d[:], kernel.dtheta_d[:], kernel.ddtheta_d[:] = ref.theta[n], ref.dtheta[n], ref.ddtheta[n]
            kernel()
            kernel.state[:] = kernel.state_next
            slave.setReal(inputs, kernel.tau.tolist())

        def step_finished(t, recorder) -> bool:
            control(t)
            return True

        start = time.perf_counter()
        control(0.0)  # τ(0) before the first step, as the master does
        result = fmpy.simulate_fmu(prep.plant.unzipdir, model_description=prep.plant.model_description,
                                   fmu_instance=slave, initialize=False, terminate=True, start_time=0.0,
                                   stop_time=last * h, output_interval=h, output=names,
                                   step_finished=step_finished)
        times.append(time.perf_counter() - start)
        slave.freeInstance()
    rows = np.column_stack([result[name] for name in names])
    return [1e6 * t / last for t in times], rows


# -- (l) libcosim running the exported SSP ------------------------------------------------------------
def time_libcosim(prep, index: int, repeats: int, folder: Path) -> tuple[list[float], np.ndarray] | None:
    """µs per step of libcosim stepping the SSP of controller ``index``, and its final θ; None without
    libcosimpy."""
    try:
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
        from libcosimpy.CosimObserver import CosimObserver
    except ImportError:
        return None
    from delta_cosim.export.ssp import PLANT, export_ssp

    log_output_level(CosimLogLevel.ERROR)
    archive = export_ssp(prep.scenario, prep.scenario.controllers[index].name, folder / f"loop{index}.ssp")
    n, times = prep.grid.n_steps, []
    for _ in range(repeats):
        execution = CosimExecution.from_ssp_file(str(archive))
        plant = execution.slave_index_from_instance_name(PLANT)
        refs = {v.name.decode(): v.reference for v in execution.slave_variables(plant)}
        observer = CosimObserver.create_last_value()
        execution.add_observer(observer)
        start = time.perf_counter()
        if not execution.step(n):
            raise SystemExit("bench_step: libcosim did not finish the run")
        times.append(time.perf_counter() - start)
        theta = observer.last_real_values(plant, [refs[name] for name in prep.layout.theta.names])
    return [1e6 * t / n for t in times], np.asarray(theta)


# -- the table --------------------------------------------------------------------------------------
def deviation(a: np.ndarray, b: np.ndarray) -> float:
    """Largest |difference| of θ, θ̇ (rad, rad/s) between two records of equal length."""
    n = min(len(a), len(b))
    return float(np.max(np.abs(a[:n, :6] - b[:n, :6]))) if n else float("nan")


def bench_law(prep, index: int, repeats: int, slow_repeats: int, statistic: str = "best", jacobi=None) -> dict:
    """All variants for controller ``index``: µs per step, ratios, agreement with the master.
    ``jacobi`` is the same scenario prepared with ``simulation.coupling: jacobi``."""
    master_us, master_call_us, python_us, c_us, jacobi_us = [], [], [], [], []
    # Interleaved rounds: a load change on a shared machine then hits every variant alike.
    for _ in range(repeats):
        loop_us, call_us, record = time_master(prep, index, 1)
        master_us += loop_us
        master_call_us += call_us
        loop_us, _, python_record = time_master(prep, index, 1, engine="python")
        python_us += loop_us
        c_report, c_rows = run_c_loop(prep, index, 1)
        c_us += c_report["step_us"]
        loop_us, _, jacobi_record = time_master(jacobi, index, 1)
        jacobi_us += loop_us
    master_rows = np.hstack([record.signals["theta"], record.signals["dtheta"]])
    python_rows = np.hstack([python_record.signals["theta"], python_record.signals["dtheta"]])
    naive_us, naive_rows = time_naive(prep, index, slow_repeats)
    sim_us, sim_rows = time_simulate_fmu(prep, index, slow_repeats)
    with tempfile.TemporaryDirectory(prefix="bench-ssp-") as folder:
        libcosim = time_libcosim(jacobi, index, slow_repeats, Path(folder))
    a, b, p, j = summary(master_us), summary(c_us), summary(python_us), summary(jacobi_us)
    c, d = summary(naive_us), summary(sim_us)
    a_, b_, c_, d_, p_, j_ = (x[statistic] for x in (a, b, c, d, p, j))
    e = summary(libcosim[0]) if libcosim else None
    n_out = len(output_refs(prep))
    return {
        "law": prep.laws[index].name, "controller": prep.scenario.controllers[index].name,
        "engine": record.extra.get("engine", "python"),
        "us_per_step": {"master": a, "c_loop": b, "naive": c, "simulate_fmu": d, "master_python_engine": p,
                        # run_controller as a whole: instantiation, loop, record (FK if needed)
                        "master_run_controller": summary(master_call_us), "master_jacobi": j, "libcosim_ssp": e},
        "ratios": {"a_over_b": a_ / b_, "c_over_a": c_ / a_, "d_over_a": d_ / a_, "python_engine_over_b": p_ / b_,
                   "j_over_a": j_ / a_, "l_over_a": e[statistic] / a_ if e else None},
        # Same FMU, same compiled law, same order of operations: the loops must agree to rounding.
        "max_deviation_vs_master": {"c_loop": deviation(c_rows, master_rows),
                                    "c_loop_tau": float(np.max(np.abs(c_rows[:, n_out:n_out + 3]
                                                                      - record.signals["tau"]))),
                                    "master_python_engine": deviation(python_rows, master_rows),
                                    "naive": deviation(naive_rows, master_rows),
                                    "simulate_fmu": deviation(sim_rows, master_rows),
                                    # libcosim is Jacobi-coupled: against (j), final θ (rad)
                                    "libcosim_vs_jacobi_final_theta": float(np.max(np.abs(
                                        libcosim[1] - jacobi_record.signals["theta"][-1]))) if libcosim else None},
    }


def run_benchmark(steps: int = 10_000, repeats: int = 5, slow_repeats: int | None = None,
                  laws=LAWS, statistic: str = "best") -> dict:
    """Measure every law; return the JSON-ready result."""
    # Under Jacobi coupling the Table 2 PID diverges (README): both runs use Kd = 3.75 for it.
    stable = {"controllers.PID.gains.Kd": 3.75}
    prep, jacobi = prepared_paper(steps, overrides=stable), prepared_paper(
        steps, overrides={**stable, "simulation.coupling": "jacobi"})
    try:
        names = [law.name for law in prep.laws]
        results = [bench_law(prep, names.index(law), repeats, slow_repeats or repeats, statistic, jacobi)
                   for law in laws]
    finally:
        prep.close()
        jacobi.close()
    met = {r["law"]: {"a_over_b": r["ratios"]["a_over_b"] <= TARGETS["a_over_b_max"],
                      "c_over_a": r["ratios"]["c_over_a"] >= TARGETS["c_over_a_min"]} for r in results}
    return {"benchmark": "bench_step", "machine": machine(), "scenario": str(PAPER.relative_to(ROOT)),
            "plant": prep.plant.path.name, "h_s": prep.grid.h, "steps": steps, "repeats": repeats,
            "statistic": statistic, "targets": TARGETS, "targets_met": met, "laws": results}


# -- (e), (f): a plugin law and a Model Exchange plant, each beside what it should cost as much as -----
def docs_plugin_law() -> str:
    """Load the plugin law of docs/laws.md (its ``my_laws.py`` block, run as a file plugin); its name."""
    import re

    from delta_cosim.plugins import load

    text = (ROOT / "docs" / "laws.md").read_text(encoding="utf-8")
    code = re.search(r"<!-- example:my_laws.py -->\n```python\n(.*?)```", text, re.S).group(1)
    path = build_dir() / "docs_my_laws.py"
    path.write_text(code)
    load(str(path), "bench_step")
    return re.search(r'name = "([^"]+)"', code).group(1)


def bench_reach(steps: int, repeats: int, statistic: str = "best") -> dict:
    """µs per step through the master: (e) the docs' plugin law beside pd-asmc (same codegen path),
    (f) the rigid plant as Model Exchange with the master's RK4 beside its own CS RK4 step (pd-asmc);
    the variants run in interleaved rounds."""
    plugin = docs_plugin_law()
    asmc = {"name": "PD-ASMC", "law": "pd-asmc",
            "gains": {"Kp": 375.0, "Kd": 7.5, "beta": 4.0, "delta": 2.0, "K": 1.0, "phi": 1.0}}
    laws = prepared_paper(steps, overrides={"controllers": [{"name": "plugin", "law": plugin}, asmc]})
    me = prepared_paper(steps, overrides={"controllers": [asmc], "plant.interface": "model-exchange"})
    cs = prepared_paper(steps, overrides={"controllers": [asmc]})
    times = {"plugin": [], "pd-asmc": [], "model_exchange": [], "co_simulation": []}
    try:
        for _ in range(repeats):
            times["plugin"] += time_master(laws, 0, 1)[0]
            times["pd-asmc"] += time_master(laws, 1, 1)[0]
            times["model_exchange"] += time_master(me, 0, 1)[0]
            times["co_simulation"] += time_master(cs, 0, 1)[0]
    finally:
        for prep in (laws, me, cs):
            prep.close()
    us = {name: summary(values) for name, values in times.items()}
    return {"plugin_law": plugin, "us_per_step": us,
            "plugin_over_builtin": us["plugin"][statistic] / us["pd-asmc"][statistic],
            "me_over_cs": us["model_exchange"][statistic] / us["co_simulation"][statistic]}


def reach_table(reach: dict, statistic: str) -> str:
    """The lines of (e) and (f)."""
    us = reach["us_per_step"]
    return "\n".join([
        f"(e) plugin law {reach['plugin_law']} (docs/laws.md, --plugin) {us['plugin'][statistic]:.2f} µs/step beside"
        f" pd-asmc {us['pd-asmc'][statistic]:.2f}: ratio {reach['plugin_over_builtin']:.2f} (target ≈ 1)",
        f"(f) rigid plant as Model Exchange, master's RK4 {us['model_exchange'][statistic]:.2f} µs/step beside its own"
        f" CS RK4 {us['co_simulation'][statistic]:.2f}: ratio {reach['me_over_cs']:.2f} (target ≤ 2), pd-asmc"])


def table(result: dict) -> str:
    """The printed table: µs per step (best or median) of each variant and the ratios."""
    m = result["machine"]
    lines = [f"µs per co-simulation step, {result['plant']}, h = {result['h_s'] * 1e3:g} ms, "
             f"{result['steps']} steps, {result['statistic']} of {result['repeats']} ({m['cpu']}, {m['nproc']} cores, "
             f"Python {m['python']})",
             f"{'law':<9}{'(a) master':>11}{'(b) C':>8}{'(c) naive':>11}{'(d) fmpy':>10}"
             f"{'a/b':>7}{'c/a':>7}{'d/a':>7}{'py loop':>9}{'(j) jacobi':>11}{'j/a':>6}{'(l) libcosim':>13}{'l/a':>6}"
             "   targets a/b ≤ 3, c/a ≥ 10"]
    st = result["statistic"]
    for r in result["laws"]:
        us, q, ok = r["us_per_step"], r["ratios"], result["targets_met"][r["law"]]
        marks = ", ".join(f"{k.replace('_over_', '/')} {'met' if v else 'MISSED'}" for k, v in ok.items())
        lines.append(f"{r['law']:<9}{us['master'][st]:11.2f}{us['c_loop'][st]:8.2f}"
                     f"{us['naive'][st]:11.2f}{us['simulate_fmu'][st]:10.2f}"
                     f"{q['a_over_b']:7.2f}{q['c_over_a']:7.1f}{q['d_over_a']:7.1f}"
                     f"{us['master_python_engine'][st]:9.2f}{us['master_jacobi'][st]:11.2f}{q['j_over_a']:6.2f}"
                     + (f"{us['libcosim_ssp'][st]:13.2f}{q['l_over_a']:6.1f}" if us["libcosim_ssp"] else f"{'-':>13}{'-':>6}")
                     + f"   {marks}")
    lines.append("(a) runs the master's engine that `delta-cosim run` picks (" +
                 ", ".join(sorted({r['engine'] for r in result['laws']})) +
                 "); 'py loop' is its Python reference loop (engine=\"python\"); (j) is (a) with Jacobi coupling, "
                 "(l) libcosim stepping the exported SSP (PID with Kd = 3.75 in every variant).")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=10_000, help="communication steps per run (default 10000)")
    parser.add_argument("--repeats", type=int, default=5, help="runs per variant (default 5)")
    parser.add_argument("--statistic", choices=("best", "median"), default="best",
                        help="per-variant figure the ratios use (default best: least disturbed by other load)")
    add_output_options(parser, "a few hundred steps, to prove the script runs")
    args = parser.parse_args(argv)
    from delta_cosim.native import compiler_command

    if shutil.which(compiler_command()[0]) is None:
        raise SystemExit("bench_step: a C compiler (gcc, or $CC) is needed to build the C loop")
    steps, repeats, slow = (300, 2, 1) if args.quick else (args.steps, args.repeats, args.repeats)
    result = run_benchmark(steps, repeats, slow, statistic=args.statistic)
    result["reach"] = bench_reach(steps, repeats, args.statistic)
    return report(result, table(result) + "\n" + reach_table(result["reach"], args.statistic), args)


if __name__ == "__main__":
    sys.exit(main())
