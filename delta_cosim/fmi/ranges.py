"""Declared ranges of FMU variables: the ``min``/``max`` an FMI 2.0 model description gives.

Any FMU may declare them, on the variable or on its ``declaredType`` (FMI 2.0 §2.2.3: a variable's
own attribute overrides its type's). fmpy reads both as strings, or None when absent, and does not
merge them; :func:`declared_range` does. The master checks every value a run sets against these
ranges before instantiating (:mod:`delta_cosim.cosim.preparation`), and ``fmu check`` checks each start
value (:mod:`.check`). Bounds are inclusive, as in FMI and Modelica.
"""
from __future__ import annotations

from dataclasses import dataclass

#: The variable types whose min/max are numbers (FMI 2.0 §2.2.7; Boolean and String have none).
BOUNDED_TYPES = ("Real", "Integer", "Enumeration")


@dataclass(frozen=True)
class Range:
    """Inclusive bounds of one variable, in its ``unit`` (``low``/``high`` None: unbounded that side)."""

    low: float | None
    high: float | None
    unit: str = ""

    def contains(self, value: float) -> bool:
        """Whether ``low <= value <= high``."""
        return (self.low is None or value >= self.low) and (self.high is None or value <= self.high)

    def quantity(self, value: float) -> str:
        """``value`` with the unit, for messages (``-0.1 kg``; no unit for ``1`` or none)."""
        return f"{value:.12g}{self._unit}"

    def text(self, name: str) -> str:
        """The range as a condition on ``name``: ``payload ≥ 0 kg``, ``0 ≤ r ≤ 1``."""
        low = None if self.low is None else f"{self.low:.12g}"
        high = None if self.high is None else f"{self.high:.12g}"
        if low is not None and high is not None:
            return f"{low} ≤ {name} ≤ {high}{self._unit}"
        return f"{name} ≥ {low}{self._unit}" if low is not None else f"{name} ≤ {high}{self._unit}"

    @property
    def _unit(self) -> str:
        return f" {self.unit}" if self.unit not in ("", "1") else ""


def _number(text) -> float | None:
    """A bound attribute as a float; an absent or unreadable one is no bound (``fmu check``'s XML
    validation reports malformed attributes)."""
    try:
        return None if text is None else float(text)
    except (TypeError, ValueError):
        return None


def declared_range(var) -> Range | None:
    """The declared range of an fmpy ``ScalarVariable``, or None when it declares no bound.

    The variable's own ``min``/``max`` win over those of its ``declaredType``, attribute by attribute;
    the unit is taken the same way.
    """
    if var.type not in BOUNDED_TYPES:
        return None
    declared = getattr(var, "declaredType", None)

    def attribute(key):
        own = getattr(var, key, None)
        return own if own is not None or declared is None else getattr(declared, key, None)

    low, high = _number(attribute("min")), _number(attribute("max"))
    if low is None and high is None:
        return None
    return Range(low, high, attribute("unit") or "")
