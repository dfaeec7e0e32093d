"""Sliding-mode laws: the equivalent control derived by CasADi from the surface and the nominal model.

A sliding-mode law gives a surface S(e, ė, z) and a switching term τd(S). With the nominal dynamics
θ̈ = M⁻¹(τ − Cθ̇ − G) the surface rate Ṡ is affine in τ, and the equivalent control is

    τc = −(∂Ṡ/∂τ)⁻¹ · Ṡ|τ=0                                    (PHYSICS.md §5)

CasADi derives it without hand algebra. Ṡ depends on τ only through the error acceleration
ë = θ̈d − θ̈, so the chain rule splits the formula: CasADi computes Ṡ by forward-mode AD of S along
(ė, ë, ż), the error acceleration that keeps S on the surface, ë* = −(∂Ṡ/∂ë)⁻¹ Ṡ|ë=0, and τc is the
nominal torque that produces θ̈ = θ̈d − ë*:

    τc = M(θ)·(θ̈d − ë*) + C(θ, θ̇)·θ̇ + G(θ)

which is the formula above with ∂Ṡ/∂τ = −(∂Ṡ/∂ë)·M⁻¹, without inverting M. ``law verify`` checks the
result independently: the nominal forward dynamics under τc give Ṡ = 0.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from types import SimpleNamespace

import casadi as ca

from .law import ControlLaw, LawError
from .signals import Signals, joint_symbols


@dataclass(frozen=True)
class Derivation:
    """Symbolic pieces of a sliding law in error coordinates (for evaluation and for printing)."""

    S: ca.SX         # the surface
    S_rate: ca.SX    # Ṡ as a function of ë (symbol ``dde``)
    dde_star: ca.SX  # the error acceleration that makes Ṡ = 0
    tau_d: ca.SX     # the switching term


class SlidingModeLaw(ControlLaw):
    """A law τ = τc + τd with τc derived from :meth:`surface` (see the module docstring)."""

    has_surface = True

    def surface(self, e: ca.SX, de: ca.SX, z: ca.SX, g: SimpleNamespace) -> ca.SX:
        """The sliding surface S (3×1) of the error e (rad), its rate de (rad/s) and the state z."""
        raise NotImplementedError

    def switching(self, S: ca.SX, g: SimpleNamespace) -> ca.SX:
        """The switching (robust) term τd (3×1, N·m) as a function of S."""
        raise NotImplementedError

    def derive(self, e: ca.SX, de: ca.SX, z: ca.SX, g: SimpleNamespace) -> Derivation:
        """Derive Ṡ, ë* and τd for pure symbols e, de, z and gains ``g`` (see the module docstring)."""
        dde = joint_symbols("dde")
        S = ca.SX(self.surface(e, de, z, g))
        z_rate = ca.SX(self.state_rate(e, de, z, g))
        S_rate = ca.jtimes(S, ca.vertcat(e, de, z), ca.vertcat(de, dde, z_rate))
        gain = ca.jacobian(S_rate, dde)  # ∂Ṡ/∂ë
        if ca.depends_on(gain, dde):
            raise LawError(f"law {self.name!r}: Ṡ is not affine in the acceleration; the equivalent "
                           "control needs a surface whose rate is linear in ë")
        dde_star = -ca.solve(gain, ca.substitute(S_rate, dde, ca.SX.zeros(3)))
        return Derivation(S, S_rate, ca.simplify(dde_star), ca.SX(self.switching(S, g)))

    @cached_property
    def _error_function(self) -> ca.Function:
        # The derivation needs pure symbols; the law Function then calls it on e = θd − θ etc.
        e, de = joint_symbols("e"), joint_symbols("de")
        s = Signals(self.gain_names, self.state_size)
        d = self.derive(e, de, s.state, s.g)
        return ca.Function("sliding", [e, de, s.state, s.gain_vector], [d.S, d.dde_star, d.tau_d])

    def _equivalent_control(self, s: Signals) -> tuple[ca.SX, ca.SX, ca.SX]:
        """(τc, S, τd) for the symbolic signals ``s``."""
        # τc: the nominal torque producing θ̈ = θ̈d − ë*, i.e. −(∂Ṡ/∂τ)⁻¹ Ṡ|τ=0 (module docstring).
        S, dde_star, tau_d = self._error_function(s.e, s.de, s.state, s.gain_vector)
        return s.inverse_dynamics(s.ddtheta_d - dde_star), S, tau_d

    def torque(self, s: Signals) -> tuple[ca.SX, ca.SX]:
        tau_c, S, tau_d = self._equivalent_control(s)
        return tau_c + tau_d, S

    @cached_property
    def equivalent_function(self) -> ca.Function:
        """Like :attr:`function`, but its ``tau`` output is τc alone (no switching term)."""
        return self._function(self.c_name + "_eq", lambda s: self._equivalent_control(s)[:2])

    def expression_lines(self) -> list[str]:
        from .inspection import display_symbols, rows

        e, de, z, g = display_symbols(self)
        d = self.derive(e, de, z, g)
        return [
            "sliding surface:", *rows("S", d.S),
            "surface rate (AD of S along ė, ë, ż):", *rows("dS", d.S_rate),
            "equivalent control, derived: tau_c = -(dS/dtau)^-1 · dS|tau=0, i.e.",
            "  tau_c = M(theta)·(ddtheta_d - dde*) + C(theta, dtheta)·dtheta + G(theta)   with",
            *rows("dde*", d.dde_star),
            "switching term:", *rows("tau_d", d.tau_d),
            "tau = tau_c + tau_d",
        ]
