"""The plant FMU's own step cost: right-hand-side evaluations per step and nanoseconds per evaluation.

    python benchmarks/bench_fmu_rhs.py [--steps 10000] [--loops 9] [--json PATH] [--quick]

On the rigid-body plant of ``scenarios/paper_comparison.yaml`` under PD-ASMC:

1. **Evaluations per step.** The FMU's own sources (``sources/`` in the ``.fmu``) are rebuilt with
   a counter in front of ``model_ode`` (``benchmarks/c/rhs_counter.c``) and run by the bare C loop
   (``benchmarks/c/cosim_loop.c``) with ``solver = 0`` (RK4) and ``solver = 1`` (Dormand–Prince
   with the FMU's default tolerances). Reported: evaluations per communication step and µs per
   co-simulation step (law and exchange included).
2. **Nanoseconds per evaluation** of ``model_ode`` (``benchmarks/c/rhs_time.c``), on the states and
   torques of that closed-loop run, for variants of the generated C:
   - ``qr`` (before): the ODE regenerated from the Modelica source with the coupled 9×9 block
     solved by CasADi's symbolic QR (``casadi.solve``), as the first builder did;
   - ``qr + cse``: the same with ``casadi.cse`` (common subexpression elimination) applied;
   - ``built`` (after): the FMU's ``model.c`` exactly as shipped;
   - ``built -O3 -march=native``: the same C, other compiler flags.
   All but the last are compiled at the builder's optimisation level (``builder.OPTIMIZATION``).
   Each variant's dx is compared with ``qr`` on every recorded state (they must agree to rounding;
   scaled by max(|dx|, 1)), and the CasADi instruction counts are listed.

``--quick`` runs a few hundred steps and two loops, to prove the script works (CI).
"""
from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import tempfile
from functools import lru_cache
from pathlib import Path

import numpy as np

from delta_cosim.fmu_build.builder import OPTIMIZATION, TRANSLATION_UNIT
from delta_cosim.fmu_build.codegen import GLUE_REALS, private_definitions

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_step import (C_DIR, ROOT, add_output_options, build_c, machine, prepared_paper,  # noqa: E402
                        report, run_c_loop, start_values)

MODEL = ROOT / "modelica" / "DeltaRobotRigid.mo"
LAW = "pd-asmc"
#: The builder's compiler flags for a plant FMU (delta_cosim.fmu_build.builder.compile_fmu_binary).
BUILT_FLAGS = (OPTIMIZATION,)
NATIVE_FLAGS = ("-O3", "-march=native")


def config_sizes(sources: Path) -> dict[str, int]:
    """NP, NX, NU of the model, from its generated ``config.h``."""
    text = (sources / "config.h").read_text()
    return {key: int(re.search(rf"#define {key} (\d+)", text).group(1)) for key in ("NP", "NX", "NU")}


def counted_fmu(sources: Path) -> Path:
    """The FMU's shared library rebuilt from its own sources with an evaluation counter on ``model_ode``."""
    with tempfile.TemporaryDirectory(prefix="bench-rhs-") as tmp:
        folder = Path(tmp)
        for item in sources.iterdir():
            shutil.copy(item, folder / item.name)
        # fmi2Functions.c includes model.c: the counter takes its place and includes the generated code.
        (folder / "model.c").rename(folder / "model_generated.c")
        shutil.copy(C_DIR / "rhs_counter.c", folder / "model.c")
        return build_c("fmu_counted", [folder / TRANSLATION_UNIT], BUILT_FLAGS, shared=True, includes=(folder,))


def closed_loop(prep, binary: Path, state_refs: tuple[int, ...]) -> tuple[dict, np.ndarray]:
    """Run PD-ASMC on the counted FMU; return the C loop's report and rows of (x, u) per step."""
    index = [law.name for law in prep.laws].index(LAW)
    outputs = prep.layout.theta.refs + prep.layout.omega.refs + state_refs
    printed, rows = run_c_loop(prep, index, 1, binary=binary, outputs=outputs)
    n_out = len(outputs)
    states = np.ascontiguousarray(np.hstack([rows[:, 6:n_out], rows[:, n_out:n_out + 3]]))
    return printed, states


def parameter_vector(prep, n_p: int) -> np.ndarray:
    """The Modelica parameters (value references 0..NP-1) as the run sets them."""
    p = np.zeros(n_p)
    for var in prep.plant.model_description.modelVariables:
        if var.valueReference < n_p and var.type == "Real" and var.start is not None:
            p[var.valueReference] = float(var.start)
    for vr, value in start_values(prep)[0]:
        if vr < n_p:
            p[vr] = float(value)
    return p


@lru_cache(maxsize=1)
def flat_model():
    """The rigid plant's flat DAE from its Modelica source (parsed once)."""
    from delta_cosim.fmu_build.frontend import load_modelica

    return load_modelica(MODEL)


def built_instructions() -> int:
    """CasADi instruction count of ``model_ode`` as the current builder makes it."""
    from delta_cosim.fmu_build.explicit import explicit_model

    return explicit_model(flat_model()).ode.n_instructions()


def qr_model_c(folder: Path, cse: bool) -> int:
    """Write ``folder/model.c``: the ODE with its coupled block solved by CasADi's symbolic QR
    (``casadi.solve``, the first builder's way), optionally with ``casadi.cse``; return its instruction count.
    """
    import casadi as ca

    from delta_cosim.fmu_build.explicit import solve_blocks

    dae = flat_model()
    names = [f"der({s.name})" for s in dae.states] + [s.name for s in dae.algebraics]
    # No sample points: solve_blocks then solves coupled blocks with casadi.solve (QR).
    dx = solve_blocks(dae.residual, ca.vertcat(dae.dx, dae.z), names, "the model equations")[:dae.x.numel()]
    ode = ca.Function("model_ode", [dae.t, dae.x, dae.u, dae.p], [ca.cse(dx) if cse else dx],
                      ["t", "x", "u", "p"], ["dx"])
    # The same generator options and static definitions as delta_cosim.fmu_build.codegen.write_sources.
    gen = ca.CodeGenerator("model.c", {"casadi_real": "double", "casadi_int": "long long int", "with_export": False})
    gen.add(ode)
    gen.generate(str(folder) + "/")
    (folder / "model.c").write_text(private_definitions((folder / "model.c").read_text()))
    return ode.n_instructions()


def rhs_time_binary(name: str, folder: Path, flags: tuple[str, ...]) -> Path:
    """``rhs_time`` built against ``folder/model.c`` (which it includes) with ``flags`` (cached)."""
    stem = "rhs_time_" + re.sub(r"\W+", "_", name)
    return build_c(stem, [C_DIR / "rhs_time.c"], flags, includes=(folder, C_DIR))


def time_once(binary: Path, params: Path, states: Path, out: Path) -> tuple[float, np.ndarray]:
    """One pass of ``binary`` over every state: ns per evaluation and the dx rows."""
    done = subprocess.run([str(binary), str(params), str(states), str(out), "1"], capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"bench_fmu_rhs: {binary.name} failed: {done.stderr.strip()}")
    return json.loads(done.stdout)["ns_per_evaluation"][0], np.fromfile(out)


def solver_run(steps: int, solver: int, keep_sources: Path) -> tuple[dict, dict, np.ndarray, np.ndarray]:
    """One closed-loop run on the counted FMU with ``solver``; its sources are copied to ``keep_sources``.

    Returns the solver figures, the model sizes, the Modelica parameters and the (x, u) rows.
    """
    prep = prepared_paper(steps, overrides={"plant.parameters.solver": solver})
    try:
        sources = Path(prep.plant.unzipdir) / "sources"
        sizes = config_sizes(sources)
        first_state = sizes["NP"] + len(GLUE_REALS)  # fmu/model.h: VR_X follows the parameters, rtol and atol
        state_refs = tuple(range(first_state, first_state + sizes["NX"]))
        loop_report, rows = closed_loop(prep, counted_fmu(sources), state_refs)
        params = parameter_vector(prep, sizes["NP"])
        variables = {v.name: v for v in prep.plant.model_description.modelVariables}
        shutil.copytree(sources, keep_sources, dirs_exist_ok=True)
    finally:
        prep.close()
    figures = {"rhs_evaluations_per_step": loop_report["rhs_evaluations"] / steps,
               "us_per_cosim_step": loop_report["step_us"][0]}
    if solver == 1:
        figures.update(rtol=float(variables["rtol"].start), atol=float(variables["atol"].start))
    return figures, sizes, params, rows


def run_benchmark(steps: int = 10_000, loops: int = 9) -> dict:
    """Evaluations per step (RK4, Dormand–Prince) and ns per evaluation of each model.c variant."""
    result = {"benchmark": "bench_fmu_rhs", "machine": machine(), "model": MODEL.name, "law": LAW,
              "steps": steps, "loops": loops, "statistic": "best", "solvers": {}}
    with tempfile.TemporaryDirectory(prefix="bench-rhs-") as tmp:
        sources = Path(tmp) / "sources"
        result["solvers"]["dopri"] = solver_run(steps, 1, sources)[0]
        result["solvers"]["rk4"], sizes, params, states = solver_run(steps, 0, sources)
        result["n_states"] = sizes["NX"]
        result["variants"] = time_variants(sources, params, states, loops)
    return result


def time_variants(sources: Path, params: np.ndarray, states: np.ndarray, loops: int) -> dict:
    """ns per ``model_ode`` evaluation of every variant, and its agreement with the shipped C."""
    variants = {}
    with tempfile.TemporaryDirectory(prefix="bench-rhs-") as tmp:
        folder = Path(tmp)
        params_path, states_path = folder / "params.bin", folder / "states.bin"
        params.tofile(params_path)
        states.tofile(states_path)
        built, qr, qr_cse = folder / "built", folder / "qr", folder / "qr_cse"
        for target in (built, qr, qr_cse):
            target.mkdir()
            for header in ("config.h", "model.h"):
                shutil.copy(sources / header, target / header)
        shutil.copy(sources / "model.c", built / "model.c")
        n_built = built_instructions()
        plan = [("qr", qr, BUILT_FLAGS, qr_model_c(qr, cse=False)),
                ("qr + cse", qr_cse, BUILT_FLAGS, qr_model_c(qr_cse, cse=True)),
                ("built", built, BUILT_FLAGS, n_built), ("built -O3 -march=native", built, NATIVE_FLAGS, n_built)]
        binaries = {name: rhs_time_binary(name, where, flags) for name, where, flags, _ in plan}
        # Interleaved rounds: a change of machine load hits every variant alike.
        ns = {name: [] for name in binaries}
        dx = {}
        for _ in range(loops):
            for name, binary in binaries.items():
                value, dx[name] = time_once(binary, params_path, states_path, folder / "dx.bin")
                ns[name].append(value)
        reference = dx["qr"]
        scale = np.maximum(np.abs(reference), 1.0)
        for name, _, flags, instructions in plan:
            variants[name] = {"ns_per_evaluation": min(ns[name]), "loops": ns[name], "flags": list(flags),
                              "casadi_instructions": instructions,
                              "max_scaled_deviation_vs_qr": float(np.max(np.abs(dx[name] - reference) / scale))}
    base = variants["qr"]["ns_per_evaluation"]
    for v in variants.values():
        v["speedup_vs_qr"] = base / v["ns_per_evaluation"]
    return variants


def table(result: dict) -> str:
    m = result["machine"]
    lines = [f"Plant FMU {result['model']} ({result['n_states']} states) under {result['law']}, "
             f"{result['steps']} steps of 1 ms ({m['cpu']}, {m['nproc']} cores, Python {m['python']})",
             f"{'solver':<8}{'rhs evals/step':>16}{'µs/co-sim step':>16}"]
    for label, s in result["solvers"].items():
        lines.append(f"{label:<8}{s['rhs_evaluations_per_step']:16.2f}{s['us_per_cosim_step']:16.2f}")
    lines += ["", f"{'model_ode variant':<26}{'ns/eval':>9}{'speed-up':>10}{'CasADi instr.':>15}{'max dev.':>10}"]
    for name, v in result["variants"].items():
        lines.append(f"{name:<26}{v['ns_per_evaluation']:9.1f}{v['speedup_vs_qr']:10.2f}"
                     f"{v['casadi_instructions']:15d}{v['max_scaled_deviation_vs_qr']:10.1e}")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=10_000, help="communication steps of the closed-loop run")
    parser.add_argument("--loops", type=int, default=9,
                        help="timed passes over all states per variant, in interleaved rounds; the best is kept")
    add_output_options(parser, "a few hundred steps, two loops: proves the script runs")
    args = parser.parse_args(argv)
    result = run_benchmark(*((300, 2) if args.quick else (args.steps, args.loops)))
    return report(result, table(result), args)


if __name__ == "__main__":
    sys.exit(main())
