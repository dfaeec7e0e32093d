"""Run a scenario from Python, get its arrays and a DataFrame back, and draw one custom figure.

    python examples/python_api.py [--duration S] [--out DIR]

The same steps as the README's "Python API" section: the paper comparison (shortened with
--duration), each controller's record as NumPy arrays and as a pandas DataFrame, the run folder
read back with ``delta_cosim.load_run``, and a figure of our own: |e| of joint 1 per controller.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

import delta_cosim
from delta_cosim.cosim import run
from delta_cosim.report import summary_table
from delta_cosim.scenario import load_scenario, with_overrides

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "paper_comparison.yaml"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0, help="simulated time, s")
    parser.add_argument("--out", default="runs/python_api", help="run folder")
    args = parser.parse_args()

    scenario = with_overrides(load_scenario(SCENARIO), {"simulation.duration": args.duration, "output.figures": False})
    result = run(scenario, out_dir=args.out)                  # co-simulate, write the run folder
    print(summary_table(result.metrics))                       # the table `delta-cosim run` prints

    record = result.record("PD-ASMC")                         # arrays: t (N,), each signal (N, 3), SI units
    rmse = np.sqrt(np.mean(record.signals["e"] ** 2, axis=0))
    print(f"PD-ASMC joint RMSE over t = 0–{record.t[-1]:g} s: {rmse} rad")

    frame = result.to_dataframe("PID")                        # pandas: t, theta_1, ..., p_d_3
    print(frame[["t", "e_1", "tau_1"]].describe().loc[["mean", "max"]])
    print("units:", {c: frame.attrs["units"][c] for c in ("t", "e_1", "tau_1")})

    saved = delta_cosim.load_run(args.out)                    # the same result, read back exactly
    assert np.array_equal(saved.record("PD-ASMC").signals["tau"], record.signals["tau"])

    fig = Figure(figsize=(6.0, 3.0), layout="constrained")    # a figure of our own
    ax = fig.add_subplot()
    for rec in saved.records:
        ax.semilogy(rec.t, 1e3 * np.abs(rec.signals["e"][:, 0]) + 1e-9, lw=0.8, label=rec.controller)
    ax.set(xlabel="time t (s)", ylabel="|e₁| (mrad)", title="Joint 1 error, paper gains")
    ax.legend()
    path = Path(args.out) / "custom_error.png"
    fig.savefig(path, dpi=120)
    print(f"custom figure: {path}")


if __name__ == "__main__":
    main()
