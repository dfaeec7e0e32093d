"""What every trajectory type shares: parameters with units and ranges, sampling, the workspace check.

A type subclasses :class:`Trajectory`, names itself (``type``), declares its parameters as a pydantic
model (``Parameters``: units and ranges in the field descriptions; the scenario's JSON schema is built
from them) and gives its motion either in task space (:meth:`Trajectory.task_space`: p, ṗ, p̈ in {B})
or in joint space (:meth:`Trajectory.joint_space`: θ, θ̇, θ̈). The other space follows from the
kinematics: θd = IK(p), θ̇d = J⁻¹ṗ, θ̈d = J⁻¹(p̈ − J̇θ̇d), or p = FK(θ), ṗ = Jθ̇, p̈ = Jθ̈ + J̇θ̇.
Before a run the whole path is checked for reachability and singular poses (:meth:`check_reachable`).
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from pydantic import BaseModel, ConfigDict, ValidationError

from ..errors import DeltaCosimError, SingularityError, UnreachableError
from ..fieldtypes import Finite
from ..robot import DeltaGeometry, forward_kinematics, inverse_kinematics, jacobian, jacobian_dot
from ..robot.kinematics import singularity_signs

#: The geometry fields a joint-space reference depends on: inverse kinematics, J and J̇ use the
#: triangle sides and the two link lengths only, never the masses or g. A cache of sampled
#: references keys on these (``tests/test_sweep_caching.py`` checks the claim field by field).
KINEMATIC_FIELDS = ("sB", "sP", "L", "l")

#: Spacing of the workspace check along a path, s (at least :data:`CHECK_SAMPLES` points).
CHECK_SPACING, CHECK_SAMPLES, CHECK_MAX = 1e-3, 2001, 200001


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


#: Three finite numbers (a point in {B}, m, or joint angles, rad); booleans and text are refused.
Vector3 = tuple[Finite, Finite, Finite]


class Parameters(BaseModel):
    """Base of the trajectory types' parameter models: unknown keys are errors, values are checked."""

    model_config = ConfigDict(extra="forbid", validate_default=True, frozen=True)


def parameter_error(kind: str, exc: ValidationError) -> DeltaCosimError:
    """A pydantic error on a trajectory's parameters as one line naming each field and its value."""
    parts = []
    for err in exc.errors(include_url=False)[:3]:
        field = ".".join(str(x) for x in err["loc"]) or "(parameters)"
        value = f"={err['input']!r}" if "input" in err and not isinstance(err["input"], dict) else ""
        parts.append(f"{field}{value}: {err['msg'].removeprefix('Value error, ')}")
    return DeltaCosimError(f"trajectory {kind}: " + "; ".join(parts))


class Trajectory:
    """Base of the trajectory types (see the module docstring).

    Parameters
    ----------
    geometry : DeltaGeometry
        The robot whose kinematics relate the two spaces.
    **parameters
        The type's parameters (its ``Parameters`` model: units, ranges, defaults).

    Raises
    ------
    DeltaCosimError
        A parameter out of range or of the wrong kind, named.
    UnreachableError
        The path leaves the workspace or passes a singular pose (:meth:`check_reachable`).
    """

    #: Registry name, the scenario's ``trajectory.type``.
    type = ""
    #: The pydantic model of the parameters.
    Parameters: type[BaseModel] = Parameters
    #: What to change when the path leaves the workspace (ends the error message).
    hint = "move the path towards the middle of the workspace"

    def __init__(self, geometry: DeltaGeometry, **parameters):
        self.geometry = geometry
        try:
            self.params = self.Parameters.model_validate(parameters)
        except ValidationError as exc:
            raise parameter_error(self.type, exc) from None
        self.setup()
        self.check_reachable()

    # -- what a type defines ------------------------------------------------------------------------
    def setup(self) -> None:
        """Precompute from ``self.params`` (and check what the model alone cannot); called once."""

    @property
    def T(self) -> float:
        """Duration, s; the reference rests at its end point afterwards."""
        raise NotImplementedError

    def task_space(self, t):
        """p, ṗ, p̈ at times t (s): three (N, 3) arrays in {B} (m, m/s, m/s²). Task-space types define it."""
        raise NotImplementedError

    def joint_space(self, t):
        """θ, θ̇, θ̈ at times t (s): three (N, 3) arrays (rad, rad/s, rad/s²). Joint-space types define it."""
        raise NotImplementedError

    def content_key(self) -> tuple:
        """What the motion depends on besides the parameters (a file's content, say); hashable."""
        return ()

    @classmethod
    def source_key(cls, parameters: dict) -> tuple:
        """:meth:`content_key` of the trajectory ``parameters`` would build, read without building it
        (a set-up cache keys on it, so an edited file is a new trajectory); hashable."""
        return ()

    # -- derived -------------------------------------------------------------------------------------
    @property
    def in_joint_space(self) -> bool:
        """Whether the type gives its motion in joint space."""
        return type(self).joint_space is not Trajectory.joint_space

    @cached_property
    def key(self) -> tuple:
        """Everything :meth:`sample` depends on, hashable: type, parameters, content, robot kinematics;
        worked out once (a trajectory does not change once built, and :meth:`on` keeps the kinematics)."""
        from ..cosim.setup_cache import freeze
        return (self.type, freeze(self.params.model_dump()), self.content_key(), kinematic_key(self.geometry))

    def on(self, geometry: DeltaGeometry) -> "Trajectory":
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

    def sample(self, t) -> TrajectorySample:
        """Task-space and joint-space references at times t (s)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        geo = self.geometry
        if self.in_joint_space:
            theta, dtheta, ddtheta = self.joint_space(t)
            p = np.atleast_2d(forward_kinematics(geo, theta))
            J = jacobian(geo, theta)
            dp = np.einsum("nij,nj->ni", J, dtheta)
            ddp = np.einsum("nij,nj->ni", J, ddtheta) + np.einsum("nij,nj->ni", jacobian_dot(geo, theta, dtheta), dtheta)
            return TrajectorySample(t, p, dp, ddp, theta, dtheta, ddtheta)
        p, dp, ddp = self.task_space(t)
        theta = inverse_kinematics(geo, p)
        J = jacobian(geo, theta)
        dtheta = np.linalg.solve(J, dp[..., None])[..., 0]
        Jd = jacobian_dot(geo, theta, dtheta)
        ddtheta = np.linalg.solve(J, (ddp - np.einsum("nij,nj->ni", Jd, dtheta))[..., None])[..., 0]
        return TrajectorySample(t, p, dp, ddp, theta, dtheta, ddtheta)

    def check_times(self) -> np.ndarray:
        """The times the workspace check visits: evenly spaced over [0, T], about 1 ms apart."""
        n = int(min(CHECK_MAX, max(CHECK_SAMPLES, math.ceil(self.T / CHECK_SPACING) + 1)))
        return np.linspace(0.0, self.T, n)

    def check_reachable(self) -> None:
        """Raise :class:`UnreachableError` naming the first time and pose that is unreachable or singular.

        The path is checked at :meth:`check_times`: a task-space point must have inverse kinematics on
        the knee-out branch, a joint-space pose forward kinematics, and both a Jacobian away from the
        singularities (:func:`delta_cosim.robot.singularity_measure`); and no two consecutive samples
        may lie on two sides of a singularity (:func:`~delta_cosim.robot.kinematics.singularity_signs`).
        """
        t = self.check_times()
        if self._pose_fails(t) is None:  # one vectorised pass; on failure, find the first bad time
            theta = self.joint_space(t)[0] if self.in_joint_space else inverse_kinematics(self.geometry, self.task_space(t)[0])
            # Far from a singularity at every sample, the path may still cross one between two.
            crossed = np.any(np.diff(singularity_signs(self.geometry, theta), axis=0) != 0, axis=1)
            if np.any(crossed):
                k = int(np.argmax(crossed)) + 1
                raise self._reach_error(t[k], SingularityError("crossed"), "crosses a singular pose")
            return
        for start in range(0, len(t), 256):  # blocks first, then the samples of the first bad block
            if self._pose_fails(t[start:start + 256]) is not None:
                for tk in t[start:start + 256]:
                    exc = self._pose_fails(np.array([tk]))
                    if exc is not None:
                        raise self._reach_error(tk, exc) from None

    def _pose_fails(self, t: np.ndarray):
        try:
            if self.in_joint_space:
                jacobian(self.geometry, self.joint_space(t)[0])
            else:
                jacobian(self.geometry, inverse_kinematics(self.geometry, self.task_space(t)[0]))
        except (UnreachableError, SingularityError) as exc:
            return exc
        return None

    def _reach_error(self, tk: float, exc: Exception, kind: str = "") -> UnreachableError:
        kind = kind or ("singular pose" if isinstance(exc, SingularityError) else "unreachable")
        if self.in_joint_space:
            th = self.joint_space(np.array([tk]))[0][0]
            pose = f"θ = ({th[0]:.4g}, {th[1]:.4g}, {th[2]:.4g}) rad"
        else:
            p = self.task_space(np.array([tk]))[0][0]
            pose = f"p = ({p[0]:.4g}, {p[1]:.4g}, {p[2]:.4g}) m"
        return UnreachableError(f"trajectory {self.type} leaves the workspace at t = {tk:.4g} s, {pose} ({kind});"
                                f" {self.hint}")
