"""Delta-robot geometry and link masses (PHYSICS.md §1), in SI units."""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

from ..errors import GeometryError

SQRT3 = math.sqrt(3.0)


class DerivedDimensions:
    """Triangle dimensions derived from the sides ``sB`` and ``sP`` (works on floats and symbols)."""

    @property
    def wB(self):
        """Distance from the base centre to a base side, m (√3/6·sB)."""
        return SQRT3 / 6.0 * self.sB

    @property
    def uB(self):
        """Distance from the base centre to a base vertex, m (√3/3·sB)."""
        return SQRT3 / 3.0 * self.sB

    @property
    def wP(self):
        """Distance from the platform centre to a platform side, m (√3/6·sP)."""
        return SQRT3 / 6.0 * self.sP

    @property
    def uP(self):
        """Distance from the platform centre to a platform vertex, m (√3/3·sP)."""
        return SQRT3 / 3.0 * self.sP


#: Fields that may be zero (the elbow mass is not given in the paper and defaults to 0).
_MAY_BE_ZERO = {"mc"}


@dataclass(frozen=True)
class DeltaGeometry(DerivedDimensions):
    """Dimensions and masses of a delta robot, base frame {B} of PHYSICS.md §1.

    Parameters
    ----------
    sB, sP : float
        Sides of the base and platform equilateral triangles, m.
    L, l : float
        Upper-arm length and forearm (parallelogram) length, m.
    mn : float
        Moving-platform mass, kg.
    mab : float
        Mass of one forearm (parallelogram), kg.
    mb : float
        Mass of one upper arm, kg.
    mc : float
        Elbow point mass, kg (may be 0).
    g : float
        Gravitational acceleration, m/s², acting along −z of {B}.

    Raises
    ------
    GeometryError
        For a non-finite or non-positive value (naming the field) or a geometry that cannot assemble.
    """

    sB: float
    sP: float
    L: float
    l: float  # noqa: E741 (the paper's name)
    mn: float
    mab: float
    mb: float
    mc: float = 0.0
    g: float = 9.81

    def __post_init__(self):
        for name in FIELD_NAMES:
            value = getattr(self, name)
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise GeometryError(f"geometry field {name}={value!r} is not a number; give it in SI units") from None
            if not math.isfinite(value):
                raise GeometryError(f"geometry field {name}={value} is not finite; give a finite value in SI units")
            if value < 0 or (value == 0 and name not in _MAY_BE_ZERO):
                bound = "≥ 0" if name in _MAY_BE_ZERO else "> 0"
                raise GeometryError(f"geometry field {name}={value} must be {bound} (SI units)")
            object.__setattr__(self, name, value)
        # Each leg spans the horizontal offset |wB − uP| between its base joint and platform joint;
        # with L + l shorter than that, no pose below the base exists.
        offset = abs(self.wB - self.uP)
        if offset >= self.L + self.l:
            raise GeometryError(
                f"geometry cannot assemble: L + l = {self.L + self.l:g} m must exceed the base-to-platform "
                f"joint offset |wB − uP| = {offset:g} m (fields L, l, sB, sP)"
            )

    @classmethod
    def paper(cls) -> "DeltaGeometry":
        """Paper Table 1 with PHYSICS.md §1's corrections (WB/UB un-swapped; mc = 0, g = 9.81)."""
        return cls(sB=0.415, sP=0.086, L=0.150, l=0.300, mn=0.1873, mab=0.0531, mb=0.088, mc=0.0, g=9.81)

    def as_dict(self) -> dict[str, float]:
        """Field values by name (SI units)."""
        return {name: getattr(self, name) for name in FIELD_NAMES}


#: :class:`DeltaGeometry`'s field names, in order (read once: validating and listing them is done per set-up).
FIELD_NAMES = tuple(f.name for f in fields(DeltaGeometry))
