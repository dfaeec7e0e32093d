"""Point-to-point moves through waypoints, in Cartesian space (straight lines) or in joint space.

The reference starts at the first waypoint and moves to each next one rest to rest with a smooth
time law (quintic or septic, :mod:`.profiles`), dwelling ``dwell`` s at each waypoint reached.
Velocity and acceleration are zero at every waypoint, so the acceleration is continuous throughout.
"""
from __future__ import annotations

import numpy as np
from pydantic import Field

from ..errors import DeltaCosimError
from ..fieldtypes import Finite
from .base import Parameters, Trajectory, Vector3
from .profiles import PROFILES, profile

class PointToPointParameters(Parameters):
    """Parameters of point-to-point moves (SI)."""

    space: str = Field("cartesian", description="cartesian: waypoints are platform positions in {B}, m, joined by"
                                                " straight lines; joint: waypoints are joint angles, rad",
                       json_schema_extra={"enum": ["cartesian", "joint"]})
    waypoints: list[Vector3] = Field(min_length=2, description="at least two points, each three finite numbers (m or rad)")
    move_time: Finite | list[Finite] = Field(
        1.0, description="duration of each move, s, > 0: one number for every move, or one per move")
    dwell: Finite = Field(0.0, ge=0, description="rest at each waypoint reached, s, ≥ 0")
    profile: str = Field("quintic", description=f"time law of each move: one of {', '.join(PROFILES)}",
                         json_schema_extra={"enum": list(PROFILES)})


class PointToPoint(Trajectory):
    """Rest-to-rest moves through waypoints (parameters: :class:`PointToPointParameters`)."""

    type = "point_to_point"
    Parameters = PointToPointParameters
    hint = "move the waypoints inside the workspace (delta-cosim ik X Y Z checks one point)"

    def setup(self) -> None:
        q = self.params
        for name, allowed in (("space", ("cartesian", "joint")), ("profile", PROFILES)):
            if getattr(q, name) not in allowed:
                raise DeltaCosimError(f"trajectory point_to_point: {name}={getattr(q, name)!r} is not one of"
                                      f" {', '.join(allowed)}")
        moves = len(q.waypoints) - 1
        times = np.broadcast_to(np.asarray(q.move_time, dtype=float), (moves,)) if np.ndim(q.move_time) == 0 \
            else np.asarray(q.move_time, dtype=float)
        if times.shape != (moves,) or not np.all(np.isfinite(times)) or not np.all(times > 0):
            raise DeltaCosimError(f"trajectory point_to_point: move_time={q.move_time!r} must be one number > 0 s or"
                                  f" {moves} (one per move between the {moves + 1} waypoints)")
        self.points = np.asarray(q.waypoints, dtype=float)
        self.move_times = times
        # Move k starts after the earlier moves and a dwell at each waypoint reached before it.
        self.starts = np.concatenate([[0.0], np.cumsum(times[:-1] + q.dwell)])

    @property
    def T(self) -> float:
        return float(self.starts[-1] + self.move_times[-1] + self.params.dwell)

    def _motion(self, t):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        x = np.repeat(self.points[:1], len(t), axis=0)
        dx, ddx = np.zeros_like(x), np.zeros_like(x)
        for start, duration, a, b in zip(self.starts, self.move_times, self.points[:-1], self.points[1:]):
            s, ds, dds = profile(self.params.profile, (t - start) / duration)
            # Each move adds its displacement (b − a)·s; before it s = 0, after it s = 1.
            x = x + np.outer(s, b - a)
            dx = dx + np.outer(ds / duration, b - a)
            ddx = ddx + np.outer(dds / duration**2, b - a)
        return x, dx, ddx

    def task_space(self, t):
        return self._motion(t)

    def joint_space(self, t):
        return self._motion(t)

    @property
    def in_joint_space(self) -> bool:
        return self.params.space == "joint"
