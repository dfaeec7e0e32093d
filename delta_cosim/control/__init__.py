"""Control laws as CasADi expressions, generated into C and compiled for the co-simulation loop.

>>> from delta_cosim.control import get_law
>>> law = get_law("pd-asmc")
>>> kernel = law.compile(gains={"K": 2.0}, dt=1e-3)   # doctest: +SKIP
>>> kernel.theta[:] = ...; kernel(); kernel.tau        # doctest: +SKIP

See :mod:`.signals` for the shared signature, :mod:`.sliding` for the derivation of the equivalent
control, :mod:`.codegen` for compilation and caching, and docs/laws.md for defining a new law.
"""
from .codegen import CompilerMissingWarning
from .kernel import LawKernel
from .law import ControlLaw, Gain, LawError
from .laws import available_laws, get_law, khalil_dombre_gains, register_law
from .sliding import SlidingModeLaw

__all__ = ["get_law", "available_laws", "register_law", "khalil_dombre_gains", "ControlLaw",
           "SlidingModeLaw", "Gain", "LawKernel", "LawError", "CompilerMissingWarning"]
