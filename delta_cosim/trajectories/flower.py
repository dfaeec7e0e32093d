"""The quintic flower (PHYSICS.md §6), the paper's reference path.

Around a centre c = (xc, yc, zc):

    r(φ) = R·(1 − a + a·cos(nφ)),  x = xc + r cos φ,  y = yc + r sin φ,  z = zc + z_amplitude·sin(nφ)
    φ(t) = 2π·k·s(t/T),  s(τ) = 10τ³ − 15τ⁴ + 6τ⁵   (starts and ends at rest)
"""
from __future__ import annotations

import math

import numpy as np
from pydantic import Field

from ..fieldtypes import Finite, Whole
from .base import Parameters, Trajectory, Vector3
from .profiles import quintic


#: Most petals of a flower: far beyond any the robot can follow, and n·φ stays an exact float.
MAX_PETALS = 10_000


class FlowerParameters(Parameters):
    """Parameters of the quintic flower (SI)."""

    centre: Vector3 = Field(
        (0.0, 0.0, -0.30), description="flower centre (xc, yc, zc) in {B}, m; default mid-workspace")
    R: Finite = Field(0.06, gt=0, description="outer radius of the petals, m, > 0")
    a: Finite = Field(0.3, ge=0, le=1, description="petal depth, 1, in [0, 1] (0: a circle of radius R)")
    n: Whole = Field(5, ge=0, le=MAX_PETALS, description=f"number of petals, a whole number from 0 to {MAX_PETALS}"
                                                         " (more is no path a robot can follow)")
    k: Finite = Field(1.0, description="number of turns about the centre, 1")
    T: Finite = Field(10.0, gt=0, description="duration, s, > 0; at rest at the end point after T")
    z_amplitude: Finite = Field(0.0,
                               description="amplitude of the vertical oscillation z_amplitude·sin(nφ), m")


class QuinticFlower(Trajectory):
    """Flower-shaped reference path with a quintic time law (parameters: :class:`FlowerParameters`)."""

    type = "quintic_flower"
    Parameters = FlowerParameters
    hint = "reduce R or z_amplitude, or move the centre"

    @property
    def T(self) -> float:
        return self.params.T

    def task_space(self, t):
        """Position, velocity and acceleration of the path at times t (s): three (N, 3) arrays."""
        q = self.params
        t = np.atleast_1d(np.asarray(t, dtype=float))
        s, ds, dds = quintic(t / q.T)  # clipped: at rest (ds = dds = 0) before 0 and after T
        turn = 2 * math.pi * q.k
        phi, dphi, ddphi = turn * s, turn * ds / q.T, turn * dds / q.T**2
        R, a, n, hz = q.R, q.a, q.n, q.z_amplitude
        r = R * (1 - a + a * np.cos(n * phi))
        r1, r2 = -R * a * n * np.sin(n * phi), -R * a * n**2 * np.cos(n * phi)  # dr/dφ, d²r/dφ²
        c, sn = np.cos(phi), np.sin(phi)
        # Derivatives with respect to φ, then the chain rule: ẋ = x'·φ̇, ẍ = x''·φ̇² + x'·φ̈.
        first = np.stack([r1 * c - r * sn, r1 * sn + r * c, hz * n * np.cos(n * phi)], axis=1)
        second = np.stack([r2 * c - 2 * r1 * sn - r * c, r2 * sn + 2 * r1 * c - r * sn, -hz * n**2 * np.sin(n * phi)], axis=1)
        p = np.stack([q.centre[0] + r * c, q.centre[1] + r * sn, q.centre[2] + hz * np.sin(n * phi)], axis=1)
        return p, first * dphi[:, None], second * dphi[:, None] ** 2 + first * ddphi[:, None]
