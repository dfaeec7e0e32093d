"""Waypoints from a CSV file, interpolated by a C² cubic spline, so the reference acceleration exists.

The file has a header row and one row per waypoint: ``t, x, y, z`` (s, m: platform positions in
{B}) or ``t, theta1, theta2, theta3`` (s, rad: joint angles); times strictly increasing from the
first row's. The spline (``scipy.interpolate.CubicSpline``) has continuous position, velocity and
acceleration; its end conditions are ``clamped`` (at rest at both ends, the default), ``natural``
(zero acceleration at both ends) or ``not-a-knot``. Time is counted from the first row; after the
last row the reference rests at the last waypoint.
"""
from __future__ import annotations

import csv
import hashlib
from pathlib import Path

import numpy as np
from pydantic import Field, ValidationInfo, field_validator

from ..errors import DeltaCosimError
from .base import Parameters, Trajectory

COLUMNS = {"cartesian": ("t", "x", "y", "z"), "joint": ("t", "theta1", "theta2", "theta3")}
END_CONDITIONS = ("clamped", "natural", "not-a-knot")


class SplineParameters(Parameters):
    """Parameters of a CSV spline."""

    file: Path = Field(description="CSV file with a header t,x,y,z (s, m) or t,theta1,theta2,theta3 (s, rad);"
                                   " relative to the scenario file")
    end: str = Field("clamped", description=f"end conditions of the spline: one of {', '.join(END_CONDITIONS)}"
                                            " (clamped: at rest at both ends)",
                     json_schema_extra={"enum": list(END_CONDITIONS)})

    @field_validator("file")
    @classmethod
    def _relative_to_scenario(cls, value: Path, info: ValidationInfo) -> Path:
        base = (info.context or {}).get("base_dir")
        return value if value.is_absolute() or base is None else (Path(base) / value).resolve()


def read_waypoints(path: Path) -> tuple[str, np.ndarray, np.ndarray]:
    """The space (``cartesian`` or ``joint``), times (s) and points of a waypoint CSV, with located errors."""
    try:
        with open(path, newline="", encoding="utf-8") as handle:
            rows = [row for row in csv.reader(handle) if row and not row[0].lstrip().startswith("#")]
    except OSError as exc:
        raise DeltaCosimError(f"trajectory csv_spline: cannot read {path} ({exc.strerror or exc}); check the path")
    header = tuple(cell.strip() for cell in rows[0]) if rows else ()
    space = next((name for name, columns in COLUMNS.items() if header == columns), None)
    if space is None:
        raise DeltaCosimError(f"{path}:1: the header must be {','.join(COLUMNS['cartesian'])} or"
                              f" {','.join(COLUMNS['joint'])}, not {','.join(header) or 'empty'}")
    values = []
    for number, row in enumerate(rows[1:], start=2):
        try:
            values.append([float(cell) for cell in row])
        except ValueError:
            raise DeltaCosimError(f"{path}:{number}: {','.join(row)} is not four numbers") from None
        if len(values[-1]) != 4 or not np.all(np.isfinite(values[-1])):
            raise DeltaCosimError(f"{path}:{number}: a row is four finite numbers ({','.join(header)})")
    if len(values) < 2:
        raise DeltaCosimError(f"{path}: at least two waypoints are needed, the file has {len(values)}")
    data = np.asarray(values)
    step = np.diff(data[:, 0])
    if np.any(step <= 0):
        k = int(np.argmax(step <= 0))
        raise DeltaCosimError(f"{path}:{k + 3}: time {data[k + 1, 0]:g} s does not increase (previous row {data[k, 0]:g} s);"
                              " times must increase strictly")
    return space, data[:, 0] - data[0, 0], data[:, 1:]


def file_digest(path) -> str | None:
    """sha256 of the file's bytes, or None when it cannot be read (building the spline then says why)."""
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except (OSError, TypeError, ValueError):
        return None


class CsvSpline(Trajectory):
    """Waypoints of a CSV file through a C² cubic spline (parameters: :class:`SplineParameters`)."""

    type = "csv_spline"
    Parameters = SplineParameters
    hint = "move the waypoints inside the workspace"

    def setup(self) -> None:
        from scipy.interpolate import CubicSpline

        q = self.params
        if q.end not in END_CONDITIONS:
            raise DeltaCosimError(f"trajectory csv_spline: end={q.end!r} is not one of {', '.join(END_CONDITIONS)}")
        self.space, self.times, self.points = read_waypoints(q.file)
        self._digest = file_digest(q.file)
        self.spline = CubicSpline(self.times, self.points, axis=0, bc_type=q.end)

    @property
    def T(self) -> float:
        return float(self.times[-1])

    def content_key(self) -> tuple:
        return (self._digest,)

    @classmethod
    def source_key(cls, parameters: dict) -> tuple:
        return (file_digest(parameters.get("file", "")),)

    @property
    def in_joint_space(self) -> bool:
        return self.space == "joint"

    def _motion(self, t):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        inside = (t >= 0) & (t <= self.T)
        tc = np.clip(t, 0.0, self.T)
        x = self.spline(tc)
        # Outside [0, T] the reference rests at the end waypoint.
        dx = np.where(inside[:, None], self.spline(tc, 1), 0.0)
        ddx = np.where(inside[:, None], self.spline(tc, 2), 0.0)
        return x, dx, ddx

    def task_space(self, t):
        return self._motion(t)

    def joint_space(self, t):
        return self._motion(t)
