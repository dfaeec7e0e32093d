"""The provided control laws (PHYSICS.md §5) and the registry that names them.

- ``pid``: PID with Khalil–Dombre gains, no model.
- ``pd-smc``: PD sliding surface, equivalent control from the nominal model, K·sign(S).
- ``pd-asmc``: PD surface plus the sign-preserving ξ = β|e|^δ·sign(e), K·tanh(S/φ).
- ``ismc``: integral sliding surface S = ė + Kd·e + Kp·∫e with K·sat(S/φ); with K = 0 it is
  exactly computed-torque control. It shows how few lines a new sliding law takes (docs/laws.md).
"""
from __future__ import annotations

import re

import casadi as ca

from .law import ControlLaw, Gain, LawError
from .signals import Signals
from .sliding import SlidingModeLaw


def khalil_dombre_gains(a: float = 0.05, omega: float = 50.0) -> dict[str, float]:
    """PID gains placing a triple closed-loop pole at −ω for the joint model a·θ̈ = τ.

    The characteristic polynomial a·s³ + Kd·s² + Kp·s + KI equals a·(s + ω)³ for Kp = 3aω²,
    Kd = 3aω and KI = aω³ (Khalil & Dombre; PHYSICS.md §5 corrects the paper's Kd = aω).

    Parameters
    ----------
    a : float
        Joint inertia of the tuning model, kg·m² (the paper's m_max = 0.05).
    omega : float
        Desired closed-loop pole magnitude, rad/s.

    Returns
    -------
    dict
        ``Kp`` (N·m/rad), ``KI`` (N·m/(rad·s)), ``Kd`` (N·m·s/rad).
    """
    return {"Kp": 3 * a * omega**2, "KI": a * omega**3, "Kd": 3 * a * omega}


_KD = khalil_dombre_gains()


class PID(ControlLaw):
    """τ = Kp·e + KI·∫e dt + Kd·ė (paper Fig. 3; eq. 12 with its missing I term)."""

    name = "pid"
    title = "PID, Khalil–Dombre tuning (a = 0.05 kg·m², ω = 50 rad/s), no model"
    source = "paper eq. 12 and Khalil–Dombre gains; PHYSICS.md §5"
    gains = (
        Gain("Kp", _KD["Kp"], "N·m/rad", "proportional gain, 3aω²"),
        Gain("KI", _KD["KI"], "N·m/(rad·s)", "integral gain, aω³"),
        Gain("Kd", _KD["Kd"], "N·m·s/rad", "derivative gain, 3aω"),
    )
    state_size = 3
    state_unit = "rad·s (∫e dt)"

    def torque(self, s: Signals) -> tuple[ca.SX, ca.SX]:
        return self._pid(s.e, s.de, s.state, s.g), ca.SX.zeros(3)

    @staticmethod
    def _pid(e, de, z, g):
        return g.Kp * e + g.KI * z + g.Kd * de

    def state_rate(self, e, de, z, g):
        return e

    def expression_lines(self) -> list[str]:
        from .inspection import display_symbols, rows

        e, de, z, g = display_symbols(self)
        return ["torque (no model):", *rows("tau", self._pid(e, de, z, g)),
                "state (integral of the error):", *rows("dz", self.state_rate(e, de, z, g))]


class PDSMC(SlidingModeLaw):
    """S = Kp·e + Kd·ė, τ = τc + K·sign(S) (paper eqs. 13–17)."""

    name = "pd-smc"
    title = "PD sliding-mode control, equivalent control from the nominal model, K·sign(S)"
    source = "paper eqs. 13–17; PHYSICS.md §5"
    surface_unit = "N·m"
    gains = (
        Gain("Kp", _KD["Kp"], "N·m/rad", "surface weight of e"),
        Gain("Kd", _KD["Kd"], "N·m·s/rad", "surface weight of ė (divides: must be > 0)", strict=True),
        Gain("K", 1.0, "N·m", "switching amplitude (the paper gives none)"),
    )

    def surface(self, e, de, z, g):
        return g.Kp * e + g.Kd * de

    def switching(self, S, g):
        return g.K * ca.sign(S)


class PDASMC(PDSMC):
    """S = Kp·e + Kd·ė + β|e|^δ·sign(e), τ = τc + K·tanh(S/φ) (paper eqs. 18–22, corrected)."""

    name = "pd-asmc"
    title = "PD adaptive sliding-mode control, sign-preserving ξ, K·tanh(S/φ) boundary layer"
    source = "paper eqs. 18–22 with PHYSICS.md §5 errata (ξ keeps the sign of e; ξ̇ has ė)"
    gains = PDSMC.gains + (
        Gain("beta", 4.0, "N·m/rad^δ", "weight of ξ = β|e|^δ·sign(e)"),
        Gain("delta", 2.0, "1", "exponent of ξ (≥ 1 keeps ξ̇ finite at e = 0)", minimum=1.0),
        Gain("phi", 1.0, "N·m", "boundary-layer width of tanh(S/φ)", strict=True),
    )

    def surface(self, e, de, z, g):
        return super().surface(e, de, z, g) + g.beta * ca.fabs(e) ** g.delta * ca.sign(e)

    def switching(self, S, g):
        return g.K * ca.tanh(S / g.phi)


class ISMC(SlidingModeLaw):
    """Integral sliding surface with a saturated switching term; K = 0 gives computed torque."""

    name = "ismc"
    title = "integral sliding-mode control, K·sat(S/φ); computed-torque control when K = 0"
    source = "docs/laws.md (the worked example of a new law)"
    surface_unit = "rad/s"
    state_size = 3
    state_unit = "rad·s (∫e dt)"
    gains = (
        Gain("Kp", 2500.0, "1/s²", "weight of ∫e (ωn², ωn = 50 rad/s)"),
        Gain("Kd", 100.0, "1/s", "weight of e (2ωn: critically damped)"),
        Gain("K", 1.0, "N·m", "switching amplitude"),
        Gain("phi", 0.1, "rad/s", "boundary-layer width of sat(S/φ)", strict=True),
    )

    def surface(self, e, de, z, g):
        return de + g.Kd * e + g.Kp * z

    def state_rate(self, e, de, z, g):
        return e

    def switching(self, S, g):
        return g.K * ca.fmin(1, ca.fmax(-1, S / g.phi))


_BUILT_IN = (PID(), PDSMC(), PDASMC(), ISMC())
_LAWS: dict[str, ControlLaw] = {law.name: law for law in _BUILT_IN}
#: Where each plugin law came from (``class NAME (file:line)``), for clash messages.
_ORIGIN: dict[str, str] = {law.name: "built-in" for law in _BUILT_IN}
_NAME = re.compile(r"[a-z][a-z0-9-]*")


def available_laws() -> list[str]:
    """Names of the registered laws, built-in first, then plugins (entry points included)."""
    from ..plugins import LAW_GROUP, load_entry_points

    load_entry_points(LAW_GROUP)
    return list(_LAWS)


def get_law(name: str) -> ControlLaw:
    """The law registered as ``name`` (one shared, stateless object per name).

    A name not registered yet is looked for in the installed packages' ``delta_cosim.laws``
    entry points (:mod:`delta_cosim.plugins`).

    Raises
    ------
    LawError
        If no law has that name; the message lists the known ones.
    """
    if name not in _LAWS:
        available_laws()
    try:
        return _LAWS[name]
    except KeyError:
        raise LawError(f"unknown control law {name!r}; known laws: {', '.join(_LAWS)}. A law of your own needs"
                       " its module in the scenario's plugins: list (or --plugin FILE), see docs/laws.md") from None


def registered(name: str) -> ControlLaw | None:
    """The law registered as ``name`` now, or None (without looking for entry points, as :func:`get_law` does)."""
    return _LAWS.get(name)


def register_law(law: ControlLaw) -> ControlLaw:
    """Add a user-defined law to the registry (see docs/laws.md); returns it.

    Registering the same class again returns the law registered first.
    """
    return register_plugin_law(law, f"class {type(law).__name__}")


def missing_part(law) -> str | None:
    """What a law class (or instance) lacks to define a law, in words, or None when it is complete."""
    cls = law if isinstance(law, type) else type(law)
    if not isinstance(getattr(law, "name", None), str) or not _NAME.fullmatch(law.name):
        return (f"a `name` (lower-case letters, digits and '-', starting with a letter; it has"
                f" {getattr(law, 'name', None)!r})")
    gains = getattr(law, "gains", ())
    if not isinstance(gains, tuple) or not all(isinstance(g, Gain) for g in gains):
        return "`gains` as a tuple of Gain(name, default, unit, meaning)"
    needed = (("surface", "surface(self, e, de, z, g), the sliding surface S"),
              ("switching", "switching(self, S, g), the switching term τd")) if issubclass(cls, SlidingModeLaw) \
        else (("torque", "torque(self, s) returning (τ, S)"),)
    base = SlidingModeLaw if issubclass(cls, SlidingModeLaw) else ControlLaw
    for attr, words in needed:
        if getattr(cls, attr) is getattr(base, attr):
            return f"the method {words}"
    if cls.state_size and cls.state_rate is ControlLaw.state_rate:
        return f"the method state_rate(self, e, de, z, g) (its state_size is {cls.state_size})"
    return None


def register_plugin_law(law, origin: str) -> ControlLaw:
    """Register a law class (instantiated here) or instance from a plugin; ``origin`` names it in messages.

    Raises
    ------
    LawError
        A class missing a part it needs (naming the part), or a name another law has.
    """
    cls = law if isinstance(law, type) else type(law)
    problem = missing_part(law)
    if problem:
        raise LawError(f"law {origin} lacks {problem}; add it (docs/laws.md, 'Defining a new law')")
    name = law.name
    existing = _LAWS.get(name)
    if existing is not None:
        built_in = _ORIGIN[name] == "built-in"
        if not built_in and (type(existing) is cls or (type(existing).__qualname__ == cls.__qualname__
                                                      and _ORIGIN[name] == origin)):
            return existing  # the same plugin loaded twice
        owner = "the built-in law" if built_in else f"the law of {_ORIGIN[name]}"
        raise LawError(f"law {origin} is named {name!r}, which clashes with {owner} {name!r}; give it another name")
    instance = law if not isinstance(law, type) else cls()
    _LAWS[name], _ORIGIN[name] = instance, origin
    return instance
