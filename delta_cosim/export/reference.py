"""The reference trajectory as an FMI 2.0 Co-Simulation FMU.

The FMU carries the master's own samples of the trajectory on the run's grid (θd, θ̇d, θ̈d in joint
space and p_d in {B}), so an importer that reads it at the grid times gets the values our master
feeds its controllers, bit for bit; between grid times it interpolates linearly. It has no inputs:
it reads time from its own clock (the communication points it is stepped through).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .block import BlockSpec, Real, build_block_fmu
from .controller import joint_names

#: The reference FMU's outputs: (name, TrajectorySample field, unit, meaning), 3 entries each.
REFERENCE_OUTPUTS = (
    ("theta_d", "theta", "rad", "reference joint angle"),
    ("theta_dot_d", "dtheta", "rad/s", "reference joint velocity"),
    ("theta_ddot_d", "ddtheta", "rad/s2", "reference joint acceleration"),
    ("p_d", "p", "m", "reference platform position in {B}, axis"),
)


def reference_table(sample) -> np.ndarray:
    """(N, 12) float64: per grid time θd, θ̇d, θ̈d, p_d, the rows the FMU outputs."""
    return np.ascontiguousarray(np.hstack([getattr(sample, field) for _, field, _, _ in REFERENCE_OUTPUTS]),
                                dtype="<f8")


def reference_spec(sample, h: float, name: str = "Reference", description: str = "") -> BlockSpec:
    """The block of a trajectory ``sample`` taken at t_n = n·h (s)."""
    table = reference_table(sample)
    outputs = tuple(Real(n, unit, f"{meaning} {j + 1}") for out, _, unit, meaning in REFERENCE_OUTPUTS
                    for j, n in enumerate(joint_names(out)))
    return BlockSpec(
        name=name, description=description or f"delta-cosim reference trajectory, {len(table)} samples of {h:g} s",
        parameters=(), inputs=(), outputs=outputs, state=(), implementation="table_block.c", period=0.0,
        time_varying=True, step_size=float(h), stop_time=float((len(table) - 1) * h),
        defines={"TABLE_ROWS": len(table), "TABLE_STEP": repr(float(h))},
        resources={"reference.bin": table.tobytes()})


def export_reference(sample, h: float, out_dir: Path | str, name: str = "Reference") -> Path:
    """Build the reference FMU of ``sample`` (taken every ``h`` s from 0) into ``out_dir``."""
    return build_block_fmu(reference_spec(sample, h, name), out_dir)
