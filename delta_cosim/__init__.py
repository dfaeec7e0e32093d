"""delta-cosim: co-simulation of delta parallel robots with Modelica plant FMUs and CasADi laws.

The public names for geometry, kinematics, the nominal model and reading run folders
(:func:`load_run`) live here; the trajectory, control
laws, FMU build, co-simulation and sweeps are in their subpackages (``delta_cosim.trajectories``,
``delta_cosim.control``, ``delta_cosim.fmu_build``, ``delta_cosim.cosim``, ``delta_cosim.sweep``).

The geometry and kinematics names are imported on first use (they bring numpy): importing the
package, or the command line, costs nothing before a command needs them.
"""
from .errors import DeltaCosimError, GeometryError, SingularityError, UnreachableError

__version__ = "0.1.0"  # the package version (pyproject.toml reads it from here)

__all__ = [
    "DeltaGeometry", "NominalModel", "inverse_kinematics", "forward_kinematics", "jacobian",
    "jacobian_dot", "singularity_measure", "DeltaCosimError", "UnreachableError", "SingularityError",
    "GeometryError", "load_run",
]

#: The names of :mod:`delta_cosim.robot` re-exported here, imported when first asked for.
_ROBOT_NAMES = {"NominalModel", "DeltaGeometry", "forward_kinematics", "inverse_kinematics", "jacobian",
                "jacobian_dot", "singularity_measure"}


def __getattr__(name: str):
    if name in _ROBOT_NAMES:
        from . import robot

        return getattr(robot, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | _ROBOT_NAMES)


def load_run(run_dir):
    """Read a run folder back as the :class:`~delta_cosim.records.RunResult` the run returned
    (records, metrics, metadata, scenario); see :func:`delta_cosim.report.saved.load_run`."""
    from .report.saved import load_run as _load_run

    return _load_run(run_dir)
