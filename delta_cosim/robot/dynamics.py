"""Nominal (controller) model: lumped masses, Codourey/Olsson with r = 2/3 (PHYSICS.md §3).

    Ib  = Im·kr² + L²(mb/3 + mc + r·mab)
    mnt = mn + payload + 3(1 − r)·mab
    M(θ) = Ib·I3 + mnt·JᵀJ,   C(θ, θ̇) = mnt·JᵀJ̇,   G(θ) = mnt·g·Jᵀẑ − L·g·(mb/2 + mc + r·mab)·cos θ
    M θ̈ + C θ̇ + G = τ

The terms are written once on component tuples (see :mod:`.backend`) and evaluate on floats, on
NumPy arrays of poses, and on CasADi symbols, including symbolic model parameters.
"""
from __future__ import annotations

import math
from functools import cached_property
from types import SimpleNamespace

import numpy as np

from . import backend as bk
from . import kinematics as kin
from .geometry import DeltaGeometry, DerivedDimensions

#: Order of the nominal-model parameter vector used by symbolic laws (SI units; r dimensionless,
#: payload kg, Im kg·m² (motor rotor inertia), kr gear ratio).
NOMINAL_PARAMETERS = ("sB", "sP", "L", "l", "mn", "mab", "mb", "mc", "g", "r", "payload", "Im", "kr")


class _Parameters(SimpleNamespace, DerivedDimensions):
    """Geometry and lumping parameters whose values may be CasADi symbols."""


def _lumped_masses(par):
    """Ib (kg·m²), mnt (kg) and the arms' gravity moment L·g·(mb/2 + mc + r·mab) (N·m) of §3."""
    Ib = par.Im * par.kr**2 + par.L**2 * (par.mb / 3 + par.mc + par.r * par.mab)
    mnt = par.mn + par.payload + 3 * (1 - par.r) * par.mab
    return Ib, mnt, par.L * par.g * (par.mb / 2 + par.mc + par.r * par.mab)


def _terms(par, theta, dtheta, legs):
    """(M, C, G) as component tuples for parameters ``par`` (attributes named as NOMINAL_PARAMETERS)
    at the pose whose kinematic leg terms are ``legs``."""
    ops = bk.ops_for(*theta)
    J = kin._jacobian_components(legs)
    Jd = kin._jacobian_dot_components(par, theta, dtheta, legs, J)
    Ib, mnt, arm = _lumped_masses(par)
    Jt = bk.transpose(J)
    JtJ, JtJd = bk.matmul(Jt, J), bk.matmul(Jt, Jd)
    M = tuple(tuple(mnt * JtJ[i][j] + (Ib if i == j else 0.0) for j in range(3)) for i in range(3))
    C = tuple(tuple(mnt * JtJd[i][j] for j in range(3)) for i in range(3))
    G = tuple(mnt * par.g * J[2][i] - arm * ops.cos(theta[i]) for i in range(3))
    return M, C, G


def lumped_terms(params, theta, dtheta):
    """Symbolic M (3×3), C (3×3) and G (3×1) for a CasADi parameter vector.

    Parameters
    ----------
    params : casadi.SX or MX, 13×1
        Values in the order of :data:`NOMINAL_PARAMETERS`.
    theta, dtheta : casadi.SX or MX, 3×1
        Joint angles (rad) and velocities (rad/s).
    """
    import casadi

    par = _Parameters(**{name: params[k] for k, name in enumerate(NOMINAL_PARAMETERS)})
    th, legs = kin._symbolic_pose(par, theta)
    M, C, G = _terms(par, th, bk.components(dtheta), legs)
    return bk.casadi_matrix(M), bk.casadi_matrix(C), casadi.vertcat(*G)


class NominalModel:
    """The lumped-mass model the controllers use.

    Parameters
    ----------
    geometry : DeltaGeometry
    r : float
        Share of each forearm's mass lumped at the elbow (the rest goes to the platform); 2/3.
    payload : float
        Payload carried by the platform, kg.
    Im, kr : float
        Motor rotor inertia (kg·m²) and gear ratio reflected to the joint as Im·kr².
    """

    def __init__(self, geometry: DeltaGeometry, r: float = 2.0 / 3.0, payload: float = 0.0, Im: float = 0.0, kr: float = 1.0):
        self.geometry = geometry
        self.r, self.payload, self.Im, self.kr = float(r), float(payload), float(Im), float(kr)
        if not 0.0 <= self.r <= 1.0:
            raise ValueError(f"lumping ratio r={r} must lie in [0, 1]")
        if self.payload < 0 or self.Im < 0 or not all(map(math.isfinite, (self.payload, self.Im, self.kr))):
            raise ValueError(f"nominal model payload={payload} kg and Im={Im} kg·m² must be finite and ≥ 0, "
                             f"kr={kr} finite")

    def parameter_vector(self) -> np.ndarray:
        """Parameter values in the order of :data:`NOMINAL_PARAMETERS`."""
        g = self.geometry
        return np.array([g.sB, g.sP, g.L, g.l, g.mn, g.mab, g.mb, g.mc, g.g, self.r, self.payload, self.Im, self.kr])

    @cached_property
    def _par(self) -> _Parameters:
        """The parameters as the numeric terms read them, made at the first evaluation (a sweep's
        controllers read only :meth:`parameter_vector`)."""
        return _Parameters(**dict(zip(NOMINAL_PARAMETERS, self.parameter_vector())))

    # -- numeric evaluation ---------------------------------------------------------------------
    def _numeric(self, theta, dtheta=None):
        th, single = kin._as_points(theta, "theta")
        dth = np.zeros_like(th) if dtheta is None else kin._as_points(dtheta, "dtheta")[0]
        thc, legs = kin._checked_pose(self.geometry, th)
        M, C, G = _terms(self._par, thc, tuple(dth.T), legs)
        M, C, G = kin._stack_matrix(M), kin._stack_matrix(C), np.stack(G, axis=-1)
        return (M[0], C[0], G[0]) if single else (M, C, G)

    def M(self, theta):
        """Inertia matrix M(θ), kg·m², shape (3, 3) (or (N, 3, 3))."""
        return self._numeric(theta)[0]

    def C(self, theta, dtheta):
        """Coriolis/centrifugal matrix C(θ, θ̇) (the vector is C θ̇), kg·m²/s."""
        return self._numeric(theta, dtheta)[1]

    def G(self, theta):
        """Gravity torque G(θ), N·m, shape (3,)."""
        return self._numeric(theta)[2]

    def forward_dynamics(self, theta, dtheta, tau):
        """Joint accelerations θ̈ = M⁻¹(τ − C θ̇ − G), rad/s²."""
        M, C, G = self._numeric(theta, dtheta)
        dth, tau = np.asarray(dtheta, float), np.asarray(tau, float)
        rhs = tau - np.einsum("...ij,...j->...i", C, dth) - G
        return np.linalg.solve(M, rhs[..., None])[..., 0]

    def inverse_dynamics(self, theta, dtheta, ddtheta):
        """Joint torques τ = M θ̈ + C θ̇ + G, N·m."""
        M, C, G = self._numeric(theta, dtheta)
        return np.einsum("...ij,...j->...i", M, np.asarray(ddtheta, float)) + np.einsum("...ij,...j->...i", C, np.asarray(dtheta, float)) + G

    def potential_energy(self, theta):
        """V(θ) = mnt·g·pz − L·g·(mb/2 + mc + r·mab)·Σ sin θi, J (so that ∂V/∂θ = G)."""
        th, single = kin._as_points(theta, "theta")
        pz = kin.forward_kinematics(self.geometry, th)[:, 2]
        _, mnt, arm = _lumped_masses(self._par)
        V = mnt * self._par.g * pz - arm * np.sin(th).sum(axis=1)
        return V[0] if single else V

    def energy(self, theta, dtheta):
        """Total energy ½θ̇ᵀMθ̇ + V(θ), J; conserved with τ = 0 and no friction."""
        M = self.M(theta)
        dth = np.asarray(dtheta, float)
        return 0.5 * np.einsum("...i,...ij,...j->...", dth, M, dth) + self.potential_energy(theta)

    # -- symbolic -------------------------------------------------------------------------------
    def casadi(self) -> dict:
        """CasADi Functions of this model (parameters fixed to this model's values).

        Returns
        -------
        dict
            ``"M"``: (theta) → M; ``"C"``: (theta, dtheta) → C; ``"G"``: (theta) → G;
            ``"forward_dynamics"``: (theta, dtheta, tau) → ddtheta; ``"inverse_dynamics"``:
            (theta, dtheta, ddtheta) → tau.
        """
        import casadi as ca

        th, dth, tau, ddth = (ca.SX.sym(n, 3) for n in ("theta", "dtheta", "tau", "ddtheta"))
        M, C, G = lumped_terms(ca.DM(self.parameter_vector()), th, dth)
        return {
            "M": ca.Function("M", [th], [M], ["theta"], ["M"]),
            "C": ca.Function("C", [th, dth], [C], ["theta", "dtheta"], ["C"]),
            "G": ca.Function("G", [th], [G], ["theta"], ["G"]),
            "forward_dynamics": ca.Function(
                "forward_dynamics", [th, dth, tau], [ca.solve(M, tau - C @ dth - G)], ["theta", "dtheta", "tau"], ["ddtheta"]
            ),
            "inverse_dynamics": ca.Function(
                "inverse_dynamics", [th, dth, ddth], [M @ ddth + C @ dth + G], ["theta", "dtheta", "ddtheta"], ["tau"]
            ),
        }

