"""Reference trajectories: task- or joint-space motions and their joint-space references.

Built-in types, one module each: ``quintic_flower`` (:mod:`.flower`, the paper's path),
``adept_cycle`` (:mod:`.adept`, the pick-and-place benchmark), ``point_to_point`` (:mod:`.waypoints`)
and ``csv_spline`` (:mod:`.spline`). A type of one's own subclasses :class:`Trajectory` in a plugin
(:mod:`delta_cosim.plugins`) or registers with :func:`register_trajectory`.
"""
from __future__ import annotations

import re

from ..errors import DeltaCosimError
from .adept import AdeptCycle
from .base import KINEMATIC_FIELDS, Trajectory, TrajectorySample, kinematic_key
from .flower import QuinticFlower
from .profiles import quintic
from .spline import CsvSpline
from .waypoints import PointToPoint

BUILT_IN = (QuinticFlower, AdeptCycle, PointToPoint, CsvSpline)
_TYPES: dict[str, type[Trajectory]] = {cls.type: cls for cls in BUILT_IN}
_ORIGIN: dict[str, str] = {cls.type: "built-in" for cls in BUILT_IN}


def available_types() -> list[str]:
    """Names of the registered trajectory types, built-in first (entry points included)."""
    from ..plugins import TRAJECTORY_GROUP, load_entry_points

    load_entry_points(TRAJECTORY_GROUP)
    return list(_TYPES)


def trajectory_class(name: str) -> type[Trajectory]:
    """The trajectory type registered as ``name``.

    Raises
    ------
    DeltaCosimError
        For an unknown type; the message lists the known ones.
    """
    if name not in _TYPES:
        available_types()
    try:
        return _TYPES[name]
    except KeyError:
        raise DeltaCosimError(f"unknown trajectory type {name!r}; known types: {', '.join(_TYPES)}. A type of your"
                              " own needs its module in the scenario's plugins: list") from None


def missing_part(cls: type) -> str | None:
    """What a trajectory class lacks, in words, or None when it is complete."""
    if not isinstance(getattr(cls, "type", None), str) or not re.fullmatch(r"[a-z][a-z0-9_]*", cls.type):
        return f"a `type` name (lower-case letters, digits and '_'; it has {getattr(cls, 'type', None)!r})"
    from pydantic import BaseModel
    if not (isinstance(cls.Parameters, type) and issubclass(cls.Parameters, BaseModel)):
        return "`Parameters`, a pydantic model of its parameters"
    if cls.T is Trajectory.T:
        return "the property T (its duration, s)"
    if cls.task_space is Trajectory.task_space and cls.joint_space is Trajectory.joint_space:
        return "the method task_space(self, t) -> p, dp, ddp (or joint_space(self, t) -> theta, dtheta, ddtheta)"
    return None


def register_trajectory(cls: type[Trajectory], origin: str = "") -> type[Trajectory]:
    """Register a trajectory class under its ``type``; ``origin`` names it in messages. Returns it.

    Raises
    ------
    DeltaCosimError
        A class missing a part it needs (naming it), or a type name another class has.
    """
    origin = origin or f"class {cls.__name__}"
    problem = missing_part(cls)
    if problem:
        raise DeltaCosimError(f"trajectory {origin} lacks {problem}; add it (see delta_cosim.trajectories.Trajectory)")
    existing = _TYPES.get(cls.type)
    if existing is not None and existing is not cls:
        if existing.__qualname__ == cls.__qualname__ and _ORIGIN[cls.type] == origin:
            return existing
        owner = "the built-in type" if _ORIGIN[cls.type] == "built-in" else f"the type of {_ORIGIN[cls.type]}"
        raise DeltaCosimError(f"trajectory {origin} is named {cls.type!r}, which clashes with {owner} {cls.type!r};"
                              " give it another type name")
    _TYPES[cls.type], _ORIGIN[cls.type] = cls, origin
    return cls


def make_trajectory(name: str, geometry, parameters: dict) -> Trajectory:
    """A trajectory of type ``name`` on ``geometry`` with ``parameters`` (checked, reachable)."""
    return trajectory_class(name)(geometry, **parameters)


__all__ = ["Trajectory", "TrajectorySample", "QuinticFlower", "AdeptCycle", "PointToPoint", "CsvSpline",
           "KINEMATIC_FIELDS", "kinematic_key", "quintic", "available_types", "trajectory_class",
           "register_trajectory", "make_trajectory"]
