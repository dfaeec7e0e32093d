"""Delta-robot kinematics (PHYSICS.md §2), written once for floats/NumPy and CasADi symbols.

Frames and conventions: base frame {B} with origin at the base-triangle centroid, z up, platform
below (z < 0), leg 1 along −y; joint angle θi from the base plane, positive downward; platform
position p of the platform centre in {B}, m. Joint angles in rad.

Numeric inputs of shape (3,) give results of shape (3,) (or (3, 3)); shape (N, 3) gives (N, 3)
(or (N, 3, 3)). A CasADi 3×1 ``SX``/``MX`` input gives a CasADi expression, with no checks.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..errors import SingularityError, UnreachableError
from . import backend as bk
from .geometry import SQRT3

#: Outward unit vector of each leg in the base plane (leg 1 along −y, then 120° apart).
LEG_DIRECTIONS = ((0.0, -1.0, 0.0), (SQRT3 / 2, 0.5, 0.0), (-SQRT3 / 2, 0.5, 0.0))
#: Smallest accepted value of the singularity measure of :func:`singularity_measure`.
SINGULARITY_TOLERANCE = 1e-4


# ---- geometry of one leg -----------------------------------------------------------------------
def base_joint(geo, i):
    """Base joint Bi = wB·ui, m."""
    return bk.scale(geo.wB, LEG_DIRECTIONS[i])


def platform_joint(geo, i):
    """Offset Pi of platform joint i from the platform centre (a platform vertex), m."""
    return ((0.0, -geo.uP, 0.0), (geo.sP / 2, geo.wP, 0.0), (-geo.sP / 2, geo.wP, 0.0))[i]


def upper_arm(geo, i, theta_i):
    """Upper-arm vector Li(θi) = L(cos θi·ui − sin θi·ẑ), m."""
    ops = bk.ops_for(theta_i)
    c, s = ops.cos(theta_i), ops.sin(theta_i)
    u = LEG_DIRECTIONS[i]
    return (geo.L * c * u[0], geo.L * c * u[1], -geo.L * s)


def upper_arm_derivative(geo, i, theta_i):
    """di = ∂Li/∂θi = L(−sin θi·ui − cos θi·ẑ), m/rad (so Ėi = di·θ̇i and ∂di/∂θi = −Li)."""
    ops = bk.ops_for(theta_i)
    c, s = ops.cos(theta_i), ops.sin(theta_i)
    u = LEG_DIRECTIONS[i]
    return (-geo.L * s * u[0], -geo.L * s * u[1], -geo.L * c)


def elbow(geo, i, theta_i):
    """Elbow Ei = Bi + Li, m."""
    return bk.add(base_joint(geo, i), upper_arm(geo, i, theta_i))


def forearm(geo, i, theta_i, p):
    """Forearm vector li = p + Pi − Ei (‖li‖ = l on a consistent pose), m."""
    return bk.sub(bk.add(p, platform_joint(geo, i)), elbow(geo, i, theta_i))


def constraint_residual(geo, theta, p):
    """Φi = ‖li‖² − l² for each leg, m² (zero on a consistent pose)."""
    return tuple(bk.dot(li, li) - geo.l**2 for li in (forearm(geo, i, theta[i], p) for i in range(3)))


# ---- inverse kinematics ------------------------------------------------------------------------
def _ik_coefficients(geo, i, p):
    """E, F, G of Ei cos θ + Fi sin θ + Gi = 0 (PHYSICS.md §2), for leg i.

    Expanding ‖q − Li(θ)‖² = l² with q = p + Pi − Bi gives E = −2L(q·ui), F = 2L·qz,
    G = ‖q‖² + L² − l²; these are the paper's E/F/G with its errata corrected.
    """
    q = bk.sub(bk.add(p, platform_joint(geo, i)), base_joint(geo, i))
    return -2.0 * geo.L * bk.dot(q, LEG_DIRECTIONS[i]), 2.0 * geo.L * q[2], bk.dot(q, q) + geo.L**2 - geo.l**2


def _ik_components(geo, p):
    """Knee-out joint angles and the discriminants E²+F²−G² (≥ 0 where reachable)."""
    thetas, margins = [], []
    for i in range(3):
        E, F, G = _ik_coefficients(geo, i, p)
        ops = bk.ops_for(E, F, G)
        radius = ops.sqrt(E * E + F * F)
        # cos(θ − atan2(F, E)) = −G/√(E²+F²). For z < 0 (F < 0) the "+" root has the larger cos θ,
        # i.e. the elbow farther out: the knee-out branch. No division by G − E is needed.
        if bk.is_symbolic(radius):
            ratio = -G / radius
        else:  # out of reach gives |ratio| > 1: clamp here, the caller reports it from the margin
            ratio = np.clip(-G / np.where(radius > 0, radius, np.inf), -1.0, 1.0)
        thetas.append(ops.atan2(F, E) + ops.acos(ratio))
        margins.append(E * E + F * F - G * G)
    return tuple(thetas), tuple(margins)


def inverse_kinematics(geometry, p):
    """Joint angles θ (rad) of the knee-out branch that place the platform centre at p.

    Parameters
    ----------
    geometry : DeltaGeometry
    p : array_like, shape (3,) or (N, 3), or CasADi 3×1
        Platform-centre position in {B}, m.

    Returns
    -------
    ndarray, shape (3,) or (N, 3), or CasADi 3×1
        θ in rad, each in (−π/2, π/2).

    Raises
    ------
    UnreachableError
        If a point is out of reach (Ei² + Fi² < Gi² for some leg), has no knee-out solution, or is
        not below the base (z ≥ 0); the message names the first such point.
    """
    if bk.is_symbolic(p):
        import casadi

        thetas, _ = _ik_components(geometry, bk.components(p))
        return casadi.vertcat(*thetas)
    pts, single = _as_points(p, "p")
    thetas, margins = _ik_components(geometry, (pts[:, 0], pts[:, 1], pts[:, 2]))
    theta = np.stack(thetas, axis=1)
    theta = (theta + np.pi) % (2 * np.pi) - np.pi
    bad = (np.min(np.stack(margins, axis=1), axis=1) < 0) | (pts[:, 2] >= 0) | (np.max(np.abs(theta), axis=1) >= np.pi / 2)
    if np.any(bad):
        k = int(np.argmax(bad))
        raise UnreachableError(f"point p = {_fmt(pts[k])} m is outside the workspace (no knee-out inverse kinematics); choose a point inside the workspace")
    return theta[0] if single else theta


# ---- forward kinematics ------------------------------------------------------------------------
def _fk_components(geo, theta):
    """Platform position (lower three-sphere intersection) and the squared height term (≥ 0 if real)."""
    A = [bk.sub(elbow(geo, i, theta[i]), platform_joint(geo, i)) for i in range(3)]
    a, b = bk.sub(A[1], A[0]), bk.sub(A[2], A[0])
    n = bk.cross(a, b)
    nn = bk.dot(n, n)
    # Circumcentre of A1A2A3: the point p0 of the plane satisfying both sphere-difference equations.
    w = bk.cross(bk.sub(bk.scale(bk.dot(a, a), b), bk.scale(bk.dot(b, b), a)), n)
    p0 = bk.add(A[0], bk.scale(1.0 / (2.0 * nn), w))
    r0 = bk.sub(p0, A[0])
    height2 = geo.l**2 - bk.dot(r0, r0)
    ops = bk.ops_for(height2)
    # p = p0 + s·n, with s chosen so that p lies below the plane of the centres (lower solution).
    # (numerically, an unreachable pose gives height2 < 0: clamp here, the caller reports it)
    h2 = height2 if bk.is_symbolic(height2) else np.maximum(height2, 0.0)
    s = -ops.sqrt(h2 / nn) * ops.sign(n[2])
    return bk.add(p0, bk.scale(s, n)), height2


def forward_kinematics(geometry, theta):
    """Platform-centre position for joint angles θ: the three-sphere intersection, lower solution.

    Parameters
    ----------
    geometry : DeltaGeometry
    theta : array_like, shape (3,) or (N, 3), or CasADi 3×1
        Joint angles, rad.

    Returns
    -------
    ndarray, shape (3,) or (N, 3), or CasADi 3×1
        p in {B}, m.

    Raises
    ------
    UnreachableError
        If the forearms cannot close (the spheres do not intersect), naming θ.
    """
    if bk.is_symbolic(theta):
        import casadi

        p, _ = _fk_components(geometry, bk.components(theta))
        return casadi.vertcat(*p)
    th, single = _as_points(theta, "theta")
    with np.errstate(divide="ignore", invalid="ignore"):
        p, height2 = _fk_components(geometry, (th[:, 0], th[:, 1], th[:, 2]))
    p = np.stack(p, axis=1)
    bad = ~(height2 >= 0) | ~np.all(np.isfinite(p), axis=1)
    if np.any(bad):
        k = int(np.argmax(bad))
        raise UnreachableError(f"joint angles theta = {_fmt(th[k])} rad have no forward kinematics (the forearms cannot close); choose angles of an assembled pose")
    return p[0] if single else p


# ---- velocity kinematics -----------------------------------------------------------------------
class _LegTerms(NamedTuple):
    """What the velocity kinematics of a pose needs, computed once: A, diag(B), the di, det A, adj A."""

    A: tuple    # rows liᵀ (the forearm vectors), m
    Bd: tuple   # li·di, m²/rad
    d: tuple    # di = ∂Li/∂θi, m/rad
    detA: object  # det A, m³
    adjA: tuple   # adj A (A⁻¹ = adj A / det A), m²


def _leg_terms(geo, theta, p):
    """The :class:`_LegTerms` of joint angles θ with platform position p (components)."""
    A = tuple(forearm(geo, i, theta[i], p) for i in range(3))
    d = tuple(upper_arm_derivative(geo, i, theta[i]) for i in range(3))
    return _LegTerms(A, tuple(bk.dot(A[i], d[i]) for i in range(3)), d, bk.det3(A), bk.adjugate3(A))


def _jacobian_components(legs):
    """J = A⁻¹B = adj(A)·diag(B) / det A."""
    return tuple(tuple(legs.adjA[r][c] * legs.Bd[c] / legs.detA for c in range(3)) for r in range(3))


def _jacobian_dot_components(geo, theta, dtheta, legs, J):
    """J̇ = A⁻¹(Ḃ − Ȧ J), reusing the leg terms and J of the pose."""
    dp = bk.matvec(J, dtheta)
    # l̇i = ṗ − di θ̇i ; Ȧ rows are l̇iᵀ ; Ḃii = l̇i·di − li·Li θ̇i  (PHYSICS.md §2)
    dli = [bk.sub(dp, bk.scale(dtheta[i], legs.d[i])) for i in range(3)]
    dB = [bk.dot(dli[i], legs.d[i]) - bk.dot(legs.A[i], upper_arm(geo, i, theta[i])) * dtheta[i] for i in range(3)]
    dAJ = bk.matmul(tuple(dli), J)
    rhs = tuple(tuple((dB[r] if r == c else 0.0) - dAJ[r][c] for c in range(3)) for r in range(3))
    return tuple(tuple(v / legs.detA for v in row) for row in bk.matmul(legs.adjA, rhs))


def _singularity_measure(geometry, legs):
    A = legs.A
    volume = np.abs(legs.detA) / np.sqrt(bk.dot(A[0], A[0]) * bk.dot(A[1], A[1]) * bk.dot(A[2], A[2]))
    return np.minimum(volume, np.min(np.abs(np.stack(legs.Bd, axis=1)), axis=1) / (geometry.l * geometry.L))


def singularity_measure(geometry, theta):
    """Singularity measure m = min(|det A| / Π‖li‖, min|li·di| / (l·L)) in [0, 1]; 0 at a singularity.

    A is the matrix of forearm rows liᵀ (the parallel, or forward, singularity: its normalised volume
    |det A|/Π‖li‖ is 1 for orthogonal forearms and 0 when they are coplanar); B = diag(li·di) is the
    serial (inverse) one, zero when a forearm is in line with its upper arm. Both of PHYSICS.md §2.
    Numeric input only, shape (3,) or (N, 3).
    """
    th, single = _as_points(theta, "theta")
    measure = _measured_pose(geometry, th)[2]
    return measure[0] if single else measure


def singularity_signs(geometry, theta) -> np.ndarray:
    """Signs of det A and of each li·di at joint angles θ (N, 3): shape (N, 4), entries ±1 (or 0).

    Between two poses where a sign differs the motion crossed a singularity, however far from it
    both poses are; a path check compares consecutive samples with it.
    """
    th, _ = _as_points(theta, "theta")
    _, legs, _ = _measured_pose(geometry, th)
    return np.sign(np.column_stack([legs.detA, *legs.Bd]))


def _measured_pose(geometry, th):
    """Components of numeric θ (N, 3), their leg terms (p from FK) and the singularity measure (N,)."""
    thc = tuple(th.T)
    legs = _leg_terms(geometry, thc, tuple(forward_kinematics(geometry, th).T))
    return thc, legs, _singularity_measure(geometry, legs)


def _checked_pose(geometry, th):
    """Components of numeric θ (N, 3) and their leg terms (p from FK), after the singularity check.

    Raises
    ------
    SingularityError
        If :func:`singularity_measure` is below ``SINGULARITY_TOLERANCE`` at some θ, naming it.
    """
    thc, legs, measure = _measured_pose(geometry, th)
    bad = measure < SINGULARITY_TOLERANCE
    if np.any(bad):
        k = int(np.argmax(bad))
        raise SingularityError(
            f"theta = {_fmt(th[k])} rad is at a singularity: measure min(|det A|/Π‖li‖, min|li·di|/(l·L)) = "
            f"{measure[k]:.3g} < {SINGULARITY_TOLERANCE:g}; move away from the workspace boundary"
        )
    return thc, legs


def _symbolic_pose(geometry, theta):
    """Components of symbolic θ and their leg terms (p from FK), with no checks."""
    thc = bk.components(theta)
    p, _ = _fk_components(geometry, thc)
    return thc, _leg_terms(geometry, thc, p)


def jacobian(geometry, theta):
    """Velocity Jacobian J = A⁻¹B with ṗ = J θ̇ (m/rad).

    Returns ndarray (3, 3) or (N, 3, 3), or a CasADi 3×3 for symbolic θ.

    Raises
    ------
    SingularityError
        If :func:`singularity_measure` is below ``SINGULARITY_TOLERANCE`` (numeric input only).
    """
    if bk.is_symbolic(theta):
        _, legs = _symbolic_pose(geometry, theta)
        return bk.casadi_matrix(_jacobian_components(legs))
    th, single = _as_points(theta, "theta")
    _, legs = _checked_pose(geometry, th)
    J = _stack_matrix(_jacobian_components(legs))
    return J[0] if single else J


def jacobian_dot(geometry, theta, dtheta):
    """Time derivative J̇ = A⁻¹(Ḃ − Ȧ J) of the Jacobian along the motion θ̇ (m/rad/s).

    Same shapes as :func:`jacobian`; θ̇ has the shape of θ (rad/s).
    """
    if bk.is_symbolic(theta, dtheta):
        th, legs = _symbolic_pose(geometry, theta)
        J = _jacobian_components(legs)
        return bk.casadi_matrix(_jacobian_dot_components(geometry, th, bk.components(dtheta), legs, J))
    th, single = _as_points(theta, "theta")
    dth, _ = _as_points(dtheta, "dtheta")
    thc, legs = _checked_pose(geometry, th)
    J = _jacobian_components(legs)
    Jd = _stack_matrix(_jacobian_dot_components(geometry, thc, tuple(dth.T), legs, J))
    return Jd[0] if single else Jd


# ---- helpers -----------------------------------------------------------------------------------
def _stack_matrix(m):
    return np.stack([np.stack(row, axis=-1) for row in m], axis=1)


def _as_points(x, name):
    arr = np.asarray(x, dtype=float)
    if arr.shape == (3,):
        return arr[None, :], True
    if arr.ndim == 2 and arr.shape[1] == 3:
        return arr, False
    raise ValueError(f"{name} must have shape (3,) or (N, 3), got {arr.shape}")


def _fmt(v):
    return "(" + ", ".join(f"{x:.6g}" for x in v) + ")"
