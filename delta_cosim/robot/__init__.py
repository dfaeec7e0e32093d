"""Geometry, kinematics and nominal dynamics of the delta robot, numeric and CasADi-symbolic."""
from .dynamics import NOMINAL_PARAMETERS, NominalModel, lumped_terms
from .geometry import DeltaGeometry
from .kinematics import (
    constraint_residual,
    forward_kinematics,
    inverse_kinematics,
    jacobian,
    jacobian_dot,
    singularity_measure,
)

__all__ = [
    "DeltaGeometry", "NominalModel", "NOMINAL_PARAMETERS", "lumped_terms", "inverse_kinematics",
    "forward_kinematics", "jacobian", "jacobian_dot", "singularity_measure", "constraint_residual",
]
