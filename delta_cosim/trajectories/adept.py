"""The Adept cycle, the pick-and-place benchmark delta robots are rated on.

From the pick point A, 25 mm up, 305 mm across, 25 mm down to the place point B, and back the same
way, in one cycle time. Each axis moves rest to rest with a smooth time law (quintic: continuous
acceleration; septic: continuous jerk too), and the horizontal move starts while the lift is still
rising and ends while the descent has begun (``overlap``), which rounds the corners: the path never
stops there unless ``overlap`` is 0. Move times scale with √distance, the time-optimal scaling under
an acceleration bound, so the lift and the traverse reach comparable accelerations.

Within half a cycle of length Th (there, then back mirrored), with lift time t_v and traverse time t_h:

    t_v = c·√height,  t_h = c·√width,  2·t_v + t_h − 2·overlap·t_v = Th
    z: up over [0, t_v], down over [Th − t_v, Th];  x: across over [(1 − overlap)·t_v, Th − (1 − overlap)·t_v]

The path lies in the vertical plane through ``centre`` at ``direction`` degrees from the x axis;
``centre`` is the midpoint of A and B.
"""
from __future__ import annotations

import math

import numpy as np
from pydantic import Field

from ..errors import DeltaCosimError
from ..fieldtypes import Finite, Whole
from .base import Parameters, Trajectory, Vector3
from .profiles import PROFILES, peak, profile


class AdeptParameters(Parameters):
    """Parameters of the Adept cycle (SI; the standard cycle's 25 / 305 / 25 mm by default)."""

    centre: Vector3 = Field(
        (0.0, 0.0, -0.29),
        description="midpoint of the pick and place points in {B}, m (their height is the pick height)")
    width: Finite = Field(0.305, gt=0, description="horizontal distance pick to place, m, > 0")
    height: Finite = Field(0.025, gt=0, description="lift above the pick height, m, > 0")
    direction: Finite = Field(0.0, description="direction of the traverse from the x axis, degrees")
    cycle_time: Finite = Field(1.0, gt=0, description="time of one cycle there and back, s, > 0")
    cycles: Whole = Field(1, ge=1, description="number of cycles; the duration is cycles · cycle_time")
    overlap: Finite = Field(0.5, ge=0, lt=1, description="share of the lift (and descent) overlapped by the traverse,"
                                                         " 1, in [0, 1); 0 stops at the corners")
    profile: str = Field("quintic", description=f"time law of each axis: one of {', '.join(PROFILES)}",
                         json_schema_extra={"enum": list(PROFILES)})
    jerk_max: Finite | None = Field(None, gt=0,
                                   description="bound on |jerk| of each axis, m/s³; null: none. A cycle faster"
                                               " than the bound allows is refused, naming the shortest one that meets it")


class AdeptCycle(Trajectory):
    """The Adept pick-and-place cycle (parameters: :class:`AdeptParameters`)."""

    type = "adept_cycle"
    Parameters = AdeptParameters
    hint = "move the centre, reduce width or height, or change direction"

    def setup(self) -> None:
        q = self.params
        if q.profile not in PROFILES:
            raise DeltaCosimError(f"trajectory adept_cycle: profile={q.profile!r} is not one of {', '.join(PROFILES)}")
        half = q.cycle_time / 2
        c = half / (2 * (1 - q.overlap) * math.sqrt(q.height) + math.sqrt(q.width))
        self.t_lift, self.t_across = c * math.sqrt(q.height), c * math.sqrt(q.width)
        self.start_across = (1 - q.overlap) * self.t_lift
        angle = math.radians(q.direction)
        self.axis = np.array([math.cos(angle), math.sin(angle), 0.0])
        if q.jerk_max is not None:
            worst = self.peak_jerk()
            if worst > q.jerk_max:
                # Jerk scales as distance / time³, so the cycle time that meets the bound is exact.
                shortest = q.cycle_time * (worst / q.jerk_max) ** (1 / 3)
                raise DeltaCosimError(f"trajectory adept_cycle: cycle_time={q.cycle_time:g} s needs a jerk of"
                                      f" {worst:.4g} m/s³ > jerk_max={q.jerk_max:g} m/s³ with the {q.profile} profile;"
                                      f" use cycle_time ≥ {shortest:.4g} s (or the septic profile, or a larger bound)")

    @property
    def T(self) -> float:
        return self.params.cycles * self.params.cycle_time

    def peak_jerk(self) -> float:
        """The largest |jerk| of the lift and the traverse, m/s³."""
        q = self.params
        unit = peak(q.profile, 3)
        return max(unit * q.height / self.t_lift**3, unit * q.width / self.t_across**3)

    def _move(self, distance: float, t0: float, duration: float, t):
        s, ds, dds = profile(self.params.profile, (t - t0) / duration)
        return distance * s, distance * ds / duration, distance * dds / duration**2

    def task_space(self, t):
        """Position, velocity and acceleration at times t (s): three (N, 3) arrays in {B}."""
        q = self.params
        t = np.atleast_1d(np.asarray(t, dtype=float))
        half = q.cycle_time / 2
        local = np.clip(t, 0.0, self.T)
        local = np.where(local >= self.T, 0.0, np.mod(local, q.cycle_time))  # after the last cycle: at A
        back = local >= half
        tau = np.where(back, local - half, local)
        up = self._move(q.height, 0.0, self.t_lift, tau)
        down = self._move(-q.height, half - self.t_lift, self.t_lift, tau)
        across = self._move(q.width, self.start_across, self.t_across, tau)
        sign = np.where(back, -1.0, 1.0)  # back: the mirror image of the way there
        base = np.where(back, q.width / 2, -q.width / 2)
        p = np.zeros((len(t), 3))
        derivatives = []
        for k in range(3):
            horizontal = (base + sign * across[0]) if k == 0 else sign * across[k]
            vertical = up[k] + down[k] + (q.centre[2] if k == 0 else 0.0)
            p = horizontal[:, None] * self.axis + vertical[:, None] * np.array([0.0, 0.0, 1.0])
            if k == 0:
                p = p + np.array([q.centre[0], q.centre[1], 0.0])
            derivatives.append(p)
        return tuple(derivatives)
