"""``benchmarks/bench_sweep.py --per-task`` still runs: its JSON is complete, every phase is counted
once, the cached and uncached ways give identical rows, and the ratios are those of the raw timings.
No timing is asserted."""
from __future__ import annotations

import importlib
import json
import math
import shutil
import sys
from pathlib import Path

import pytest

from cosim_helpers import require_extra

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.skipif(shutil.which("gcc") is None, reason="the sweep's stepping is the compiled loop")
def test_bench_sweep_per_task_quick(tmp_path):
    sys.path.insert(0, str(ROOT / "benchmarks"))
    bench = importlib.import_module("bench_sweep")
    out = tmp_path / "sweep.json"
    sweep = ROOT / "scenarios" / "sweeps" / "monte_carlo_mismatch.yaml"
    assert bench.main([str(sweep), "--per-task", "3", "--quick", "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    assert result["quick"] is True and result["mode"] == "per_task" and result["tasks"] == 3
    assert result["rows_identical"] is True and result["statuses"] == ["ok"] * 3
    for way in bench.WAYS:
        ms, summary = result["ms_per_task"][way], result["summary"][way]
        assert set(ms) == set(bench.PHASES) and ms["stepping"] > 0 and ms["metrics"] > 0
        assert summary["total_ms"] == pytest.approx(sum(ms.values()))
        assert summary["setup_ms"] + summary["stepping_ms"] + summary["metrics_ms"] == pytest.approx(summary["total_ms"])
        assert 0 < summary["stepping_share"] < 1
    assert all(math.isfinite(v) and v > 0 for v in result["ratios_uncached_over_cached"].values())
    worker = result["worker"]  # the further tasks run one after another, as on a worker
    assert worker["tasks"] == 3 and set(worker["ms_per_task"]) == set(bench.PHASES)
    total, stepping = sum(worker["ms_per_task"].values()), worker["ms_per_task"]["stepping"]
    assert worker["summary"]["overhead_ratio"] == pytest.approx((total - stepping) / stepping)


def test_the_timers_are_removed_after_the_benchmark():
    # The benchmark wraps package functions in timers; the rest of a test session must see the originals.
    sys.path.insert(0, str(ROOT / "benchmarks"))
    bench = importlib.import_module("bench_sweep")
    from delta_cosim.cosim import fastloop, master

    before = master.prepare, fastloop.FastLoop.__dict__["run"]
    with bench.timed_phases():
        assert master.prepare is not before[0]
    assert (master.prepare, fastloop.FastLoop.__dict__["run"]) == before


@pytest.mark.skipif(shutil.which("gcc") is None, reason="the sweep's stepping is the compiled loop")
def test_bench_sweep_targets_quick(tmp_path):
    # The whole-sweep way: serial, a LocalCluster and dask scheduler/worker processes give the same
    # rows, and the ratios are those of the raw timings written beside them.
    require_extra("distributed")
    sys.path.insert(0, str(ROOT / "benchmarks"))
    bench = importlib.import_module("bench_sweep")
    out = tmp_path / "sweep.json"
    assert bench.main(["--quick", "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    assert result["mode"] == "sweep" and result["rows_identical"] is True and result["workers"] == 2
    assert result["runs"] == 3 * bench.QUICK_SAMPLES
    parallel, serial = result["timings"]["2 workers"][0], result["timings"]["serial"][0]
    # the efficiency's stepping is the runs' own, each less than its task's wall time
    assert 0 < parallel["stepping_s"] < parallel["task_s"] and 0 < serial["stepping_s"] < serial["task_s"]
    assert result["efficiency"] == pytest.approx(parallel["stepping_s"] / (parallel["wall_s"] * 2))
    assert result["speedup_over_serial"] == pytest.approx(serial["wall_s"] / parallel["wall_s"])
    for timing in (parallel, serial, result["dask_processes"]):
        assert timing["runs"] == result["runs"] and {"set-up", "tasks", "tables", "figures"} <= set(timing["phases_s"])
        assert sum(timing["phases_s"].values()) <= timing["wall_s"] * 1.001  # the phases are parts of the wall time
    assert {"cluster start", "cluster stop"} <= set(parallel["phases_s"])
