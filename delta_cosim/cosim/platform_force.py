"""A force on the platform as joint torques, τ = Jᵀ(θ)·F, evaluated at each step by compiled C.

By virtual work, a force F on the platform (N, {B}) does the work Fᵀ·δp = Fᵀ·J·δθ, so the joint
torques equivalent to it are τ = Jᵀ(θ)·F (N·m), with J = ∂p/∂θ at the plant's true joint angles. J
comes from the kinematics written once for floats and CasADi symbols (PHYSICS.md §2), and the
function is generated to C and compiled exactly as the control laws are, with the robot's kinematic
fields as an input, so one library serves every geometry. Both master loops call the same
compiled function on the same buffers, so their records stay bit-identical.
"""
from __future__ import annotations

from functools import lru_cache
from types import SimpleNamespace

import casadi as ca
import numpy as np

from ..robot.geometry import DerivedDimensions
from ..trajectories import KINEMATIC_FIELDS, kinematic_key

#: Inputs and output of the generated function, in its argument order.
INPUTS, OUTPUT = ("theta", "force", "kinematics"), "tau"
C_NAME = "platform_force_torque"


class _SymbolicGeometry(SimpleNamespace, DerivedDimensions):
    """Kinematic fields as CasADi symbols (the derived wB, uB, wP, uP follow)."""


@lru_cache(maxsize=1)
def function() -> ca.Function:
    """τ = Jᵀ(θ)·F as a CasADi Function of (θ rad, F N, (sB, sP, L, l) m) → τ N·m."""
    from ..robot import jacobian

    theta, force, kin = ca.SX.sym("theta", 3), ca.SX.sym("force", 3), ca.SX.sym("kinematics", len(KINEMATIC_FIELDS))
    geo = _SymbolicGeometry(**{name: kin[i] for i, name in enumerate(KINEMATIC_FIELDS)})
    tau = ca.mtimes(jacobian(geo, theta).T, force)
    return ca.Function(C_NAME, [theta, force, kin], [tau], list(INPUTS), [OUTPUT])


class PlatformForce:
    """Jᵀ(θ)·F on preallocated buffers, for a table of forces over the run's steps.

    Parameters
    ----------
    geometry : DeltaGeometry
        The plant's robot (its kinematic fields).
    table : ndarray, shape (n_steps + 1, 3)
        Force on the platform held over step n, N, {B}.

    Attributes
    ----------
    theta, force, tau : ndarray (3,)
        The function's buffers: joint angles (rad), force (N), joint torques (N·m).
    library_path : Path or None
        The compiled library (None without a compiler: the CasADi Function runs).
    """

    c_name = C_NAME

    def __init__(self, geometry, table: np.ndarray):
        from ..control.codegen import compile_function

        compiled = compile_function(function())
        self.library_path = compiled.library_path
        self.table = np.ascontiguousarray(table, dtype=float)
        self._function = compiled.function  # the buffer refers into it: keep it alive
        self._buffer, self._eval = compiled.function.buffer()
        self.theta, self.force, self.kinematics, self.tau = (np.zeros(3), np.zeros(3),
                                                             np.array(kinematic_key(geometry)), np.zeros(3))
        for i, array in enumerate((self.theta, self.force, self.kinematics)):
            self._buffer.set_arg(i, memoryview(array))
        self._buffer.set_res(0, memoryview(self.tau))
        self.inputs = (self.theta, self.force, self.kinematics)

    def add(self, n: int, theta: np.ndarray, u: np.ndarray) -> None:
        """u += Jᵀ(θ)·F[n] (N·m), with θ the plant's true joint angles at step n (allocates nothing)."""
        self.theta[:] = theta
        self.force[:] = self.table[n]
        self._eval()
        np.add(u, self.tau, out=u)
