"""Reference trajectories: task-space paths and their joint-space references (PHYSICS.md §6).

The quintic flower around a centre c = (xc, yc, zc):

    r(φ) = R·(1 − a + a·cos(nφ)),  x = xc + r cos φ,  y = yc + r sin φ,  z = zc + h·sin(nφ)
    φ(t) = 2π·k·s(t/T),  s(τ) = 10τ³ − 15τ⁴ + 6τ⁵   (starts and ends at rest)

Joint references come from the kinematics: θd = IK(p), θ̇d = J⁻¹ṗ, θ̈d = J⁻¹(p̈ − J̇ θ̇d).
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np

from .errors import DeltaCosimError, SingularityError, UnreachableError
from .robot import DeltaGeometry, inverse_kinematics, jacobian, jacobian_dot

#: The geometry fields a joint-space reference depends on: inverse kinematics, J and J̇ use the
#: triangle sides and the two link lengths only, never the masses or g. A cache of sampled
#: references keys on these (``tests/test_sweep_caching.py`` checks the claim field by field).
KINEMATIC_FIELDS = ("sB", "sP", "L", "l")


def kinematic_key(geometry: DeltaGeometry) -> tuple[float, ...]:
    """The values of :data:`KINEMATIC_FIELDS` of ``geometry`` (m), in that order."""
    return tuple(float(getattr(geometry, name)) for name in KINEMATIC_FIELDS)


@dataclass(frozen=True)
class TrajectorySample:
    """A trajectory sampled at times ``t`` (s): task space in {B} (m, m/s, m/s²), joints in rad, rad/s, rad/s²."""

    t: np.ndarray
    p: np.ndarray
    dp: np.ndarray
    ddp: np.ndarray
    theta: np.ndarray
    dtheta: np.ndarray
    ddtheta: np.ndarray

    def frozen(self) -> "TrajectorySample":
        """This sample with every array made read-only, so one shared by many runs cannot be altered."""
        for value in vars(self).values():
            value.flags.writeable = False
        return self


#: Most petals of a flower: far beyond any the robot can follow, and n·φ stays an exact float.
MAX_PETALS = 10_000


def quintic(tau):
    """Quintic time law s(τ) and its derivatives ds/dτ, d²s/dτ², with τ clipped to [0, 1]."""
    tau = np.clip(tau, 0.0, 1.0)
    return (10 * tau**3 - 15 * tau**4 + 6 * tau**5, 30 * tau**2 - 60 * tau**3 + 30 * tau**4, 60 * tau - 180 * tau**2 + 120 * tau**3)


def _finite(name: str, value) -> float:
    """``value`` as a float, or a one-line error naming the trajectory parameter."""
    try:  # true/false and text are not numbers, though float() would take them
        number = math.nan if isinstance(value, (bool, str)) else float(value)
    except (TypeError, ValueError):
        number = math.nan
    if not math.isfinite(number):
        raise DeltaCosimError(f"trajectory {name}={value!r} is not a finite number; give one in SI units (m, s)")
    return number


class QuinticFlower:
    """Flower-shaped reference path with a quintic time law.

    Parameters
    ----------
    geometry : DeltaGeometry
        Robot whose inverse kinematics turns the path into joint references.
    centre : sequence of 3 float
        Flower centre (xc, yc, zc) in {B}, m. Default (0, 0, −0.30): mid-workspace for Table 1.
    R : float
        Outer radius of the petals, m.
    a : float
        Petal depth, dimensionless in [0, 1] (0 gives a circle of radius R).
    n : int
        Number of petals.
    k : float
        Number of turns about the centre.
    T : float
        Duration, s; the reference rests at the end point for t > T.
    h : float
        Amplitude of the optional vertical oscillation, m.

    Raises
    ------
    DeltaCosimError
        On construction, for a parameter that is not a finite number, out of range, or (n) not whole.
    UnreachableError
        On construction, if any sampled point leaves the workspace (see :meth:`check_reachable`).
    """

    def __init__(self, geometry: DeltaGeometry, centre=(0.0, 0.0, -0.30), R: float = 0.06, a: float = 0.3,
                 n: int = 5, k: float = 1.0, T: float = 10.0, h: float = 0.0):
        self.geometry = geometry
        try:
            self.centre = tuple(_finite("centre", c) for c in centre)
        except (TypeError, ValueError):
            self.centre = ()
        if len(self.centre) != 3 or not np.all(np.isfinite(self.centre)):
            raise DeltaCosimError(f"trajectory centre {centre!r} must be three finite numbers (m)")
        self.R, self.a, self.k, self.T, self.h = (
            _finite(name, value) for name, value in (("R", R), ("a", a), ("k", k), ("T", T), ("h", h)))
        petals = _finite("n", n)
        if petals != round(petals) or not 0 <= petals <= MAX_PETALS:
            raise DeltaCosimError(f"trajectory n={n!r} must be a whole number of petals, 0 to {MAX_PETALS}"
                                  " (more is no path a robot can follow)")
        self.n = int(petals)
        for name in ("R", "T"):
            if not getattr(self, name) > 0:
                raise DeltaCosimError(f"trajectory {name}={getattr(self, name)} must be finite and > 0")
        if not 0.0 <= self.a <= 1.0:
            raise DeltaCosimError(f"trajectory petal depth a={self.a} must lie in [0, 1]")
        self.check_reachable()

    @property
    def key(self) -> tuple:
        """Everything :meth:`sample` depends on, hashable: the parameters and the robot's kinematics."""
        return ("quintic_flower", self.centre, self.R, self.a, self.n, self.k, self.T, self.h,
                kinematic_key(self.geometry))

    def on(self, geometry: DeltaGeometry) -> "QuinticFlower":
        """The same path on ``geometry``, a robot with the same kinematics (masses may differ).

        Reachability depends on the kinematics only, so the copy needs no new check.
        """
        if kinematic_key(geometry) != kinematic_key(self.geometry):
            raise ValueError(f"geometry {kinematic_key(geometry)} has other kinematics than {kinematic_key(self.geometry)}")
        if geometry == self.geometry:
            return self
        other = copy.copy(self)
        other.geometry = geometry
        return other

    def task_space(self, t):
        """Position, velocity and acceleration of the path at times t (s): three (N, 3) arrays."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        s, ds, dds = quintic(t / self.T)  # clipped: at rest (ds = dds = 0) before 0 and after T
        turn = 2 * math.pi * self.k
        phi, dphi, ddphi = turn * s, turn * ds / self.T, turn * dds / self.T**2
        R, a, n = self.R, self.a, self.n
        r = R * (1 - a + a * np.cos(n * phi))
        r1, r2 = -R * a * n * np.sin(n * phi), -R * a * n**2 * np.cos(n * phi)  # dr/dφ, d²r/dφ²
        c, sn = np.cos(phi), np.sin(phi)
        # Derivatives with respect to φ, then the chain rule: ẋ = x'·φ̇, ẍ = x''·φ̇² + x'·φ̈.
        first = np.stack([r1 * c - r * sn, r1 * sn + r * c, self.h * n * np.cos(n * phi)], axis=1)
        second = np.stack([r2 * c - 2 * r1 * sn - r * c, r2 * sn + 2 * r1 * c - r * sn, -self.h * n**2 * np.sin(n * phi)], axis=1)
        p = np.stack([self.centre[0] + r * c, self.centre[1] + r * sn, self.centre[2] + self.h * np.sin(n * phi)], axis=1)
        return p, first * dphi[:, None], second * dphi[:, None] ** 2 + first * ddphi[:, None]

    def sample(self, t) -> TrajectorySample:
        """Task-space and joint-space references at times t (s)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        p, dp, ddp = self.task_space(t)
        theta = inverse_kinematics(self.geometry, p)
        J = jacobian(self.geometry, theta)
        dtheta = np.linalg.solve(J, dp[..., None])[..., 0]
        Jd = jacobian_dot(self.geometry, theta, dtheta)
        ddtheta = np.linalg.solve(J, (ddp - np.einsum("nij,nj->ni", Jd, dtheta))[..., None])[..., 0]
        return TrajectorySample(t, p, dp, ddp, theta, dtheta, ddtheta)

    def check_reachable(self, samples: int = 2001):
        """Raise :class:`UnreachableError` naming the first time and point outside the workspace.

        The path is checked at ``samples`` evenly spaced times over [0, T], for reachability on the
        knee-out branch and for distance from singularities.
        """
        t = np.linspace(0.0, self.T, samples)
        p, _, _ = self.task_space(t)
        try:  # one vectorised pass; only on failure walk the samples to name the first bad time
            jacobian(self.geometry, inverse_kinematics(self.geometry, p))
            return
        except (UnreachableError, SingularityError):
            pass
        for tk, pk in zip(t, p):
            try:
                jacobian(self.geometry, inverse_kinematics(self.geometry, pk))
            except (UnreachableError, SingularityError) as exc:
                raise UnreachableError(
                    f"trajectory leaves the workspace at t = {tk:.4g} s, p = ({pk[0]:.4g}, {pk[1]:.4g}, {pk[2]:.4g}) m "
                    f"({type(exc).__name__.replace('Error', '').lower()}); reduce R or h, or move the centre"
                ) from None
