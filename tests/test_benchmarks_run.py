"""The benchmarks still run: each once in ``--quick`` mode, its JSON complete and its numbers sane.

No timing is asserted (the figures depend on the machine and its load). What is asserted besides
the keys: the bare C loop and the master's two engines compute the same trajectory as each other
(three implementations of one algorithm), the naive and fmpy loops agree with them to rounding, the
FMU's RK4 step costs the four stage evaluations of the classic tableau (plus at most the glue's
derivative update), and every variant of the generated right-hand side gives the same dx.
"""
from __future__ import annotations

import importlib
import json
import math
import shutil
import sys
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="the benchmarks build C with gcc")


def bench(name: str):
    """Import ``benchmarks/<name>.py`` (the folder is not a package)."""
    if str(BENCHMARKS) not in sys.path:
        sys.path.insert(0, str(BENCHMARKS))
    return importlib.import_module(name)


def run_quick(name: str, tmp_path: Path) -> dict:
    out = tmp_path / f"{name}.json"
    assert bench(name).main(["--quick", "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    assert result["quick"] is True and result["benchmark"] == name
    assert {"cpu", "nproc", "python", "platform"} <= set(result["machine"])
    return result


def positive(value) -> bool:
    return isinstance(value, (int, float)) and math.isfinite(value) and value > 0


def test_bench_step_quick(tmp_path, rigid_fmu):
    result = run_quick("bench_step", tmp_path)
    assert [r["law"] for r in result["laws"]] == ["pid", "pd-smc", "pd-asmc"]
    for r in result["laws"]:
        for variant in ("master", "c_loop", "naive", "simulate_fmu", "master_python_engine", "master_jacobi",
                        "libcosim_ssp"):
            figures = r["us_per_step"][variant]
            assert positive(figures["median"]) and positive(figures["best"]), (r["law"], variant)
        assert all(positive(r["ratios"][k]) for k in ("a_over_b", "c_over_a", "d_over_a"))
        assert set(result["targets_met"][r["law"]]) == {"a_over_b", "c_over_a"}
        dev = r["max_deviation_vs_master"]
        # Same FMU binary, same compiled law, same order of operations: identical records.
        assert dev["c_loop"] <= 1e-12 and dev["c_loop_tau"] <= 1e-12 and dev["master_python_engine"] <= 1e-12
        # CasADi's virtual machine (naive) and fmpy's loop: the same arithmetic up to rounding.
        assert dev["naive"] <= 1e-8 and dev["simulate_fmu"] <= 1e-8
        # libcosim runs the exported SSP with the coupling of (j): the same trajectory.
        assert dev["libcosim_vs_jacobi_final_theta"] <= 1e-12


def test_bench_run_quick(tmp_path, rigid_fmu):
    result = run_quick("bench_run", tmp_path)
    phases = result["phases_s"]
    assert set(phases) == set(bench("bench_run").PHASES)
    assert all(math.isfinite(v) and v >= 0 for v in phases.values())
    for key in ("import", "fmu", "laws", "stepping", "files", "figures"):
        assert positive(phases[key]), key
    assert positive(result["total_s"]) and positive(result["cli_wall_s"]) and positive(result["python_startup_s"])
    assert sum(result["fractions"].values()) == pytest.approx(1.0)


def test_bench_fmu_rhs_quick(tmp_path, rigid_fmu):
    result = run_quick("bench_fmu_rhs", tmp_path)
    rk4, dopri = result["solvers"]["rk4"], result["solvers"]["dopri"]
    # Classic RK4: 4 stage evaluations per step, plus one if the glue refreshes der(x) after the step.
    assert rk4["rhs_evaluations_per_step"] in (4.0, 5.0)
    # Dormand–Prince 5(4): at least 6 new stages per accepted step plus k1 at the new input.
    assert dopri["rhs_evaluations_per_step"] >= 7.0
    assert positive(rk4["us_per_cosim_step"]) and positive(dopri["us_per_cosim_step"])
    assert set(result["variants"]) == {"qr", "qr + cse", "built", "built -O3 -march=native"}
    for name, v in result["variants"].items():
        assert positive(v["ns_per_evaluation"]) and positive(v["speedup_vs_qr"]), name
        assert v["casadi_instructions"] > 0
        # Every variant solves the same linear system: the same dx at every recorded state.
        assert v["max_scaled_deviation_vs_qr"] <= 1e-9, name


def test_bench_metrics_quick(tmp_path):
    result = run_quick("bench_metrics", tmp_path)
    assert result["identical"] is True  # the kernel and the NumPy reference, bit for bit
    assert result["windows"] == ["whole", "transient", "settled"]
    for job in ("measure", "whole_run"):
        assert all(positive(result["ms_per_record"][job][way]) for way in ("kernel", "reference"))
    # inside sweep tasks: right after each task's stepping, then at once again on the same record
    assert result["in_task"]["tasks"] == 3
    assert positive(result["in_task"]["after_stepping_ms"]) and positive(result["in_task"]["again_ms"])


def test_bench_metrics_against_a_checkout_quick(tmp_path):
    """--against times another checkout's measured_row in turn with this one's (here the same code,
    loaded a second time under another name): its rows the same bit for bit."""
    out = tmp_path / "against.json"
    assert bench("bench_metrics").main(["--quick", "--against", str(BENCHMARKS.parent), "--json", str(out)]) == 0
    against = json.loads(out.read_text())["against"]
    assert against["identical"] is True and against["tasks"] == 3
    assert positive(against["this_ms"]) and positive(against["other_ms"]) and positive(against["ratio"])


def test_bench_noise_quick(tmp_path):
    result = run_quick("bench_noise", tmp_path)
    assert result["identical"] is True  # the compiled draws and NumPy's, bit for bit
    assert result["draws_per_sample"] == 6 * result["updates"] and result["calls"] == 3
    assert all(positive(result["ms_per_sample"][way]) for way in ("compiled", "numpy")) and positive(result["ratio"])
    # inside sweep tasks: one noise table per sample (its three controllers share it), the ways in turn
    assert result["in_task"]["tasks"] == 12 and result["in_task"]["samples"] == 4
    assert all(positive(result["in_task"]["ms_per_sample"][way]) for way in ("compiled", "numpy"))
