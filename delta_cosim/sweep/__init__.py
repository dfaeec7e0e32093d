"""Parameter sweeps on dask.distributed: grids and seeded Monte Carlo over a base scenario.

>>> from delta_cosim.sweep import load_sweep, run_sweep
>>> sweep = load_sweep("scenarios/sweeps/robustness_payload.yaml")   # doctest: +SKIP
>>> result = run_sweep(sweep, out_dir="runs/sweeps/payload", workers=2)   # doctest: +SKIP

Each sample × controller is one task; rows are appended to ``results.jsonl`` as they arrive, so a
rerun into the same folder resumes. Outputs: ``sweep_results.csv``, ``sweep_summary.md``, figures.
"""
from .runner import SweepResult, plan, run_sweep
from .samples import Sample, expand
from .spec import Sweep, SweepError, load_sweep, sweep_from_text

__all__ = ["load_sweep", "sweep_from_text", "run_sweep", "plan", "expand", "Sweep", "Sample",
           "SweepResult", "SweepError"]
