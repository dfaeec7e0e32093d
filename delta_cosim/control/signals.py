"""The named inputs and outputs every control-law Function shares, with sizes and units.

One signature for every law (the co-simulation master calls them all the same way)::

    (theta, dtheta, theta_d, dtheta_d, ddtheta_d, state, gains, nominal, dt) -> (tau, S, state_next)

Joint quantities are per actuated joint i = 1..3, angles measured from the base plane, positive
downward (PHYSICS.md §1). Errors are e = theta_d − theta and de = dtheta_d − dtheta.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from types import SimpleNamespace

import casadi as ca

from ..robot.dynamics import NOMINAL_PARAMETERS, lumped_terms


@dataclass(frozen=True)
class Port:
    """One named input or output of a law Function."""

    name: str
    size: str  # "3", "state", "gains", "nominal" or "1": resolved per law by :func:`port_size`
    unit: str
    meaning: str


INPUTS = (
    Port("theta", "3", "rad", "measured joint angles"),
    Port("dtheta", "3", "rad/s", "measured joint velocities"),
    Port("theta_d", "3", "rad", "reference joint angles"),
    Port("dtheta_d", "3", "rad/s", "reference joint velocities"),
    Port("ddtheta_d", "3", "rad/s²", "reference joint accelerations"),
    Port("state", "state", "law-specific", "controller state at this step (e.g. the integral of e, rad·s)"),
    Port("gains", "gains", "per gain", "gain values, each gain 3 entries (joints 1..3), in gain order"),
    Port("nominal", "nominal", "SI", "nominal-model parameters: " + " ".join(NOMINAL_PARAMETERS)),
    Port("dt", "1", "s", "controller sample period (advances the state)"),
)

OUTPUTS = (
    Port("tau", "3", "N·m", "joint torque command"),
    Port("S", "3", "surface unit", "sliding surface value (zeros for a law without a surface)"),
    Port("state_next", "state", "law-specific", "controller state for the next step"),
)

INPUT_NAMES = tuple(p.name for p in INPUTS)
OUTPUT_NAMES = tuple(p.name for p in OUTPUTS)


def port_size(port: Port, state_size: int, n_gains: int) -> int:
    """Number of entries of ``port`` for a law with the given state size and gain count."""
    return {"3": 3, "1": 1, "state": state_size, "gains": 3 * n_gains,
            "nominal": len(NOMINAL_PARAMETERS)}[port.size]


def joint_symbols(name: str) -> ca.SX:
    """3×1 SX column with elements ``name1``, ``name2``, ``name3`` (joint-numbered, for printing)."""
    return ca.vertcat(*[ca.SX.sym(f"{name}{i + 1}") for i in range(3)])


class Signals:
    """The symbolic inputs of one law, plus the derived errors and nominal-model terms.

    Attributes
    ----------
    theta, dtheta, theta_d, dtheta_d, ddtheta_d : casadi.SX, 3×1
        As :data:`INPUTS`.
    state : casadi.SX, state_size×1
    gain_vector, nominal, dt : casadi.SX
    g : types.SimpleNamespace
        One 3×1 SX per gain name (``g.Kp`` ...), views into ``gain_vector``.
    e, de : casadi.SX, 3×1
        Tracking error θd − θ (rad) and its rate θ̇d − θ̇ (rad/s).
    """

    def __init__(self, gain_names: tuple[str, ...], state_size: int):
        for port in INPUTS:
            if port.size == "3":
                setattr(self, port.name, joint_symbols(port.name))
        self.state = ca.SX.sym("z", state_size)
        self.gain_vector = ca.vertcat(*[joint_symbols(name) for name in gain_names]) if gain_names else ca.SX(0, 1)
        self.g = SimpleNamespace(**{name: self.gain_vector[3 * k:3 * k + 3] for k, name in enumerate(gain_names)})
        self.nominal = ca.SX.sym("nominal", len(NOMINAL_PARAMETERS))
        self.dt = ca.SX.sym("dt")
        self.e = self.theta_d - self.theta
        self.de = self.dtheta_d - self.dtheta

    def inputs(self) -> list[ca.SX]:
        """The input symbols in the order of :data:`INPUT_NAMES`."""
        return [self.theta, self.dtheta, self.theta_d, self.dtheta_d, self.ddtheta_d, self.state,
                self.gain_vector, self.nominal, self.dt]

    @cached_property
    def terms(self) -> tuple[ca.SX, ca.SX, ca.SX]:
        """Nominal M(θ) (kg·m²), C(θ, θ̇) (kg·m²/s) and G(θ) (N·m), symbolic in the parameters."""
        return lumped_terms(self.nominal, self.theta, self.dtheta)

    def inverse_dynamics(self, ddtheta: ca.SX) -> ca.SX:
        """Nominal torque M θ̈ + C θ̇ + G (N·m) that produces joint accelerations ``ddtheta``."""
        M, C, G = self.terms
        return M @ ddtheta + C @ self.dtheta + G
