"""Rest-to-rest time laws s(τ) on τ ∈ [0, 1], s(0) = 0, s(1) = 1, with their first three derivatives.

- ``quintic``: s = 10τ³ − 15τ⁴ + 6τ⁵; velocity and acceleration vanish at both ends, so a motion
  made of such pieces has continuous acceleration; its jerk jumps at the ends (peak 60/T³ per unit).
- ``septic``: s = 35τ⁴ − 84τ⁵ + 70τ⁶ − 20τ⁷; jerk vanishes at the ends too, so the jerk is
  continuous as well, for a larger peak acceleration (7.51 against 5.77 per unit; :func:`peak`).

τ is clipped to [0, 1], so before and after the move the derivatives are zero.
"""
from __future__ import annotations

import numpy as np

_COEFFICIENTS = {
    "quintic": {3: 10.0, 4: -15.0, 5: 6.0},
    "septic": {4: 35.0, 5: -84.0, 6: 70.0, 7: -20.0},
}

PROFILES = tuple(_COEFFICIENTS)


def _derivative(coefficients: dict[int, float], order: int, tau: np.ndarray) -> np.ndarray:
    total = np.zeros_like(tau)
    for power, c in coefficients.items():
        if power >= order:
            factor = float(np.prod(range(power - order + 1, power + 1)))
            total = total + c * factor * tau ** (power - order)
    return total


def profile(name: str, tau, order: int = 2):
    """s(τ) and its derivatives up to ``order`` (≤ 3) with respect to τ, τ clipped to [0, 1]."""
    tau = np.clip(np.asarray(tau, dtype=float), 0.0, 1.0)
    inside = (tau > 0.0) & (tau < 1.0)
    out = [_derivative(_COEFFICIENTS[name], 0, tau)]
    for k in range(1, order + 1):
        out.append(np.where(inside, _derivative(_COEFFICIENTS[name], k, tau), 0.0))
    return tuple(out)


def peak(name: str, order: int) -> float:
    """max |dᵏs/dτᵏ| over [0, 1] (order 1: speed, 2: acceleration, 3: jerk), per unit distance and time."""
    tau = np.linspace(0.0, 1.0, 20001)
    return float(np.max(np.abs(_derivative(_COEFFICIENTS[name], order, tau))))


def quintic(tau):
    """Quintic time law s(τ) and its derivatives ds/dτ, d²s/dτ², with τ clipped to [0, 1]."""
    return profile("quintic", tau)
