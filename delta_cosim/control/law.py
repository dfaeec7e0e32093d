"""The control-law base class: a CasADi Function over the shared signature, its gains and compilation.

A concrete law says only what is particular to it: its gains and either its torque (``torque``) or,
for a sliding-mode law, its surface and switching term (:class:`~.sliding.SlidingModeLaw`). This
class turns that into the named CasADi Function of :mod:`.signals`, validates gains, compiles the
Function to C and hands out :class:`~.kernel.LawKernel` objects. Laws hold no run state: the
controller state (e.g. the PID integral) is an input and an output of the Function.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np

from ..errors import DeltaCosimError
from ..robot.dynamics import NOMINAL_PARAMETERS
from .codegen import CompiledFunction, compile_function
from .kernel import LawKernel
from .signals import INPUT_NAMES, OUTPUT_NAMES, Signals


class LawError(DeltaCosimError, ValueError):
    """A control law, gain or nominal model given by the user is unknown or invalid."""


@dataclass(frozen=True)
class Gain:
    """A per-joint gain of a law: its default, unit and admissible range."""

    name: str
    default: float
    unit: str
    meaning: str
    minimum: float = 0.0
    strict: bool = False  # True: the value must exceed ``minimum`` (e.g. a divisor)

    def admissible(self, value: float) -> bool:
        """Whether ``value`` is finite and within the gain's range."""
        return math.isfinite(value) and (value > self.minimum if self.strict else value >= self.minimum)

    def expectation(self) -> str:
        """The range in words, for error messages."""
        return f"a finite number {'>' if self.strict else '≥'} {self.minimum:g} {self.unit}"


class ControlLaw:
    """Base of all laws. Subclasses set the class attributes and implement :meth:`torque`.

    Attributes
    ----------
    name : str
        Registry name (``"pd-asmc"``).
    title, source : str
        One-line description and where the law comes from (paper equations, PHYSICS.md section).
    gains : tuple of Gain
        The law's gains, in the order of the ``gains`` input vector (3 entries each).
    state_size : int
        Length of the controller state.
    state_unit, surface_unit : str
        Units of the state and of the sliding surface S.
    has_surface : bool
        Whether S is a real sliding surface (zeros otherwise).
    """

    name = ""
    title = ""
    source = ""
    gains: tuple[Gain, ...] = ()
    state_size = 0
    state_unit = "-"
    surface_unit = "-"
    has_surface = False

    # -- what a law defines ------------------------------------------------------------------------
    def torque(self, s: Signals) -> tuple[ca.SX, ca.SX]:
        """Return (τ in N·m, S) for the symbolic signals ``s``; S is zeros for a law without a surface."""
        raise NotImplementedError

    def state_rate(self, e: ca.SX, de: ca.SX, z: ca.SX, g) -> ca.SX:
        """Time derivative ż of the controller state; the Function advances z ← z + dt·ż."""
        return ca.SX(0, 1)

    def expression_lines(self) -> list[str]:
        """Readable expressions of the law for :meth:`show` (overridden by each kind of law)."""
        return []

    # -- derived -------------------------------------------------------------------------------
    @property
    def gain_names(self) -> tuple[str, ...]:
        return tuple(g.name for g in self.gains)

    def default_gains(self) -> dict[str, float]:
        """The default gain values (the same for each joint)."""
        return {g.name: g.default for g in self.gains}

    @property
    def c_name(self) -> str:
        """The C identifier of the generated function."""
        return "law_" + self.name.replace("-", "_")

    @cached_property
    def function(self) -> ca.Function:
        """The law as a CasADi Function with the named inputs and outputs of :mod:`.signals`."""
        return self._function(self.c_name, self.torque)

    def _function(self, c_name: str, torque) -> ca.Function:
        """A Function of the shared signature whose (τ, S) come from ``torque(signals)``."""
        s = Signals(self.gain_names, self.state_size)
        tau, S = torque(s)
        state_next = s.state + s.dt * self.state_rate(s.e, s.de, s.state, s.g)
        # Dense outputs: the kernel's buffers hold every entry, structural zeros included.
        outputs = [ca.densify(ca.SX(x)) for x in (tau, S, state_next)]
        return ca.Function(c_name, s.inputs(), outputs, list(INPUT_NAMES), list(OUTPUT_NAMES))

    @cached_property
    def _compiled(self) -> CompiledFunction:
        return compile_function(self.function)

    def compiled(self) -> CompiledFunction:
        """The law's generated C and compiled library (built once per process, cached on disk)."""
        return self._compiled

    # -- values --------------------------------------------------------------------------------
    def gain_vector(self, gains: Mapping[str, object] | None = None) -> np.ndarray:
        """The ``gains`` input vector: defaults overridden by ``gains``, each a number or 3 numbers.

        Raises
        ------
        LawError
            For an unknown gain name, a value of the wrong shape, or one out of range.
        """
        values = self.default_gains()
        unknown = sorted(set(gains or {}) - set(values))
        if unknown:
            raise LawError(f"law {self.name!r} has no gain {unknown[0]!r}; its gains are "
                           f"{', '.join(self.gain_names)}")
        columns = []
        for gain in self.gains:
            raw = (gains or {}).get(gain.name, gain.default)
            try:
                value = np.broadcast_to(np.asarray(raw, dtype=float), (3,))
            except (TypeError, ValueError):
                raise LawError(f"law {self.name!r}: gain {gain.name!r} = {raw!r} must be one number or "
                               f"3 numbers (joints 1..3), each {gain.expectation()}") from None
            bad = [v for v in value if not gain.admissible(float(v))]
            if bad:
                raise LawError(f"law {self.name!r}: gain {gain.name!r} = {bad[0]:g} is not allowed; "
                               f"expected {gain.expectation()} ({gain.meaning})")
            columns.append(value)
        return np.concatenate(columns) if columns else np.zeros(0)

    def effective_gains(self, gains: Mapping[str, object] | None = None) -> dict[str, float | list[float]]:
        """The gains a run uses, defaults included: one number when all joints share it, else three."""
        return self.gains_of(self.gain_vector(gains))

    def gains_of(self, vector: np.ndarray) -> dict[str, float | list[float]]:
        """:meth:`effective_gains` of a :meth:`gain_vector`."""
        rows = np.reshape(vector, (len(self.gains), 3)).tolist()
        return {g.name: row[0] if row[0] == row[1] == row[2] else row for g, row in zip(self.gains, rows)}

    @staticmethod
    def nominal_vector(nominal=None) -> np.ndarray:
        """The ``nominal`` input vector from a NominalModel, a 13-vector, or None (paper geometry)."""
        if nominal is None:
            from ..robot import DeltaGeometry, NominalModel

            nominal = NominalModel(DeltaGeometry.paper())
        vector = nominal.parameter_vector() if hasattr(nominal, "parameter_vector") else np.asarray(nominal, float)
        if vector.shape != (len(NOMINAL_PARAMETERS),) or not all(map(math.isfinite, vector.tolist())):
            raise LawError(f"nominal model must be a NominalModel or {len(NOMINAL_PARAMETERS)} finite numbers "
                           f"in the order {' '.join(NOMINAL_PARAMETERS)}; got shape {vector.shape}")
        return vector

    def compile(self, gains: Mapping[str, object] | None = None, nominal=None, dt: float = 1e-3) -> LawKernel:
        """Return an allocation-free kernel of this law with gains, nominal model and dt bound.

        Parameters
        ----------
        gains : mapping, optional
            Gain values overriding :meth:`default_gains`; each one number or 3 (joints 1..3).
        nominal : NominalModel or array_like (13,), optional
            The controller's model; default the lumped model of the paper geometry.
        dt : float
            Controller sample period, s (advances the state: z ← z + dt·ż).
        """
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise LawError(f"law {self.name!r}: dt = {dt!r} must be a finite number of seconds > 0")
        return LawKernel(self.name, self.compiled(), self.gain_vector(gains), self.nominal_vector(nominal), float(dt))

    def show(self, c: bool = False) -> str:
        """The inspection text: ports with units, gains, expressions, operation count, generated C."""
        from .inspection import law_text

        return law_text(self, include_c=c)

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.name!r}>"
