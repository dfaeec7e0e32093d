"""delta-cosim: co-simulation of delta parallel robots with Modelica plant FMUs and CasADi laws.

The public names for geometry, kinematics, the nominal model and reading run folders
(:func:`load_run`) live here; the trajectory, control
laws, FMU build, co-simulation and sweeps are in their subpackages (``delta_cosim.trajectories``,
``delta_cosim.control``, ``delta_cosim.fmu_build``, ``delta_cosim.cosim``, ``delta_cosim.sweep``).
"""
from .errors import DeltaCosimError, GeometryError, SingularityError, UnreachableError
from .robot import (
    NominalModel,
    DeltaGeometry,
    forward_kinematics,
    inverse_kinematics,
    jacobian,
    jacobian_dot,
    singularity_measure,
)

__version__ = "0.1.0"  # the package version (pyproject.toml reads it from here)

__all__ = [
    "DeltaGeometry", "NominalModel", "inverse_kinematics", "forward_kinematics", "jacobian",
    "jacobian_dot", "singularity_measure", "DeltaCosimError", "UnreachableError", "SingularityError",
    "GeometryError", "load_run",
]


def load_run(run_dir):
    """Read a run folder back as the :class:`~delta_cosim.records.RunResult` the run returned
    (records, metrics, metadata, scenario); see :func:`delta_cosim.report.saved.load_run`."""
    from .report.saved import load_run as _load_run

    return _load_run(run_dir)
