"""A Model Exchange plant: the master integrates the FMU, as our Co-Simulation FMUs integrate themselves.

:class:`MEInstance` is an :class:`~.instance.Instance` of kind ModelExchange with the interface the
master loops use (``read``, ``write``, ``do_step``, ``set_tunable``, ``c_handles``). Its step is
``me_stepper.c`` (see there for the FMI 2.0 calling sequence and the event handling), compiled
together with the solvers our CS FMUs carry (``fmu/solver.c``): fixed-step RK4 with the same
substeps, or adaptive Dormand–Prince 5(4). So a plant FMU run as Model Exchange with RK4 and n
substeps takes exactly the arithmetic of its own Co-Simulation step with n substeps.

After initialisation (FMI 2.0 §3.2.3) the instance is in event mode: the discrete states are
iterated (``fmi2NewDiscreteStates`` until none is needed), then continuous-time mode. A tunable
parameter changes in event mode, so a plant event enters it, sets the parameter and iterates again.
"""
from __future__ import annotations

import ctypes
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import NamedTuple

import numpy as np

from .description import PlantError
from .instance import WARNING, Instance

SOURCE = Path(__file__).with_name("me_stepper.c")
METHODS = {"rk4": 0, "dopri": 1}

_p, _d, _l, _i = ctypes.c_void_p, ctypes.c_double, ctypes.c_long, ctypes.c_int


class Stepper(ctypes.Structure):
    """Mirror of ``MEStepper`` in ``me_stepper.c``; checked against the C at load (:func:`library`)."""

    _fields_ = [
        ("component", _p), ("set_time", _p), ("set_states", _p), ("get_states", _p), ("get_derivatives", _p),
        ("get_indicators", _p), ("completed", _p), ("enter_event_mode", _p), ("enter_continuous_time_mode", _p),
        ("new_discrete_states", _p), ("get_real", _p), ("set_real", _p), ("nx", _l), ("nz", _l),
        ("x", _p), ("x0", _p), ("z", _p), ("z0", _p), ("work", _p), ("method", _i), ("substeps", _l),
        ("rtol", _d), ("atol", _d), ("h_dopri", _d), ("time_event", _i), ("next_event_time", _d),
        ("events", _l), ("failed", _i),
    ]


#: The FMI 2.0 functions the stepper calls, by Stepper field.
FMI_FUNCTIONS = {"set_time": "fmi2SetTime", "set_states": "fmi2SetContinuousStates",
                 "get_states": "fmi2GetContinuousStates", "get_derivatives": "fmi2GetDerivatives",
                 "get_indicators": "fmi2GetEventIndicators", "completed": "fmi2CompletedIntegratorStep",
                 "enter_event_mode": "fmi2EnterEventMode", "enter_continuous_time_mode": "fmi2EnterContinuousTimeMode",
                 "new_discrete_states": "fmi2NewDiscreteStates", "get_real": "fmi2GetReal", "set_real": "fmi2SetReal"}


class EventInfo(NamedTuple):
    """fmi2EventInfo as fmpy's ``newDiscreteStates`` returns it (a tuple in the struct's order)."""

    newDiscreteStatesNeeded: bool
    terminateSimulation: bool
    nominalsOfContinuousStatesChanged: bool
    valuesOfContinuousStatesChanged: bool
    nextEventTimeDefined: bool
    nextEventTime: float


@dataclass(frozen=True)
class Integrator:
    """How the master integrates a Model Exchange plant.

    Attributes
    ----------
    method : {"rk4", "dopri"}
        Fixed-step RK4, or adaptive Dormand–Prince 5(4).
    substeps : int
        RK4 substeps per communication step (as the CS FMUs' ``n_substeps``).
    rtol, atol : float
        Dormand–Prince tolerances (relative, absolute in the states' units).
    """

    method: str = "rk4"
    substeps: int = 1
    rtol: float = 1e-8
    atol: float = 1e-10


@lru_cache(maxsize=1)
def library() -> ctypes.CDLL:
    """``me_stepper.c`` with the CS solvers (``fmu/solver.c``), built once and cached, its struct checked.

    Raises
    ------
    delta_cosim.native.CompilerError
        Without a working C compiler (a Model Exchange plant needs one).
    """
    from ..control.codegen import CFLAGS, cache_dir
    from ..fmu_build.builder import GLUE_DIR
    from ..native import cached_library, check_struct_mirror

    source = SOURCE.read_text(encoding="utf-8") + "\n" + (Path(GLUE_DIR) / "solver.c").read_text(encoding="utf-8")
    lib = ctypes.CDLL(str(cached_library(cache_dir(), "me_stepper", source, (*CFLAGS, f"-I{GLUE_DIR}"))))
    lib.me_field.argtypes, lib.me_field.restype = [_l, ctypes.POINTER(_l)], ctypes.c_char_p
    lib.me_stepper_size.restype = _l
    for name in ("me_do_step",):
        getattr(lib, name).argtypes, getattr(lib, name).restype = [_p, _d, _d, _i], _i
    check_struct_mirror(Stepper, lib.me_field, lib.me_stepper_size, "model_exchange.py's Stepper (me_stepper.c)")
    return lib


class MEInstance(Instance):
    """A Model Exchange instance the master integrates (parameters as for :class:`~.instance.Instance`).

    Parameters
    ----------
    fmu : FMU
        The opened FMU (it must offer Model Exchange).
    parameters : dict
        Start values by name, set before initialisation.
    integrator : Integrator
        Method, substeps, tolerances.
    name, logger, layout
        As for :class:`~.instance.Instance`.

    Attributes
    ----------
    events : int
        Events handled since initialisation (time, state and step events; plant events included).
    """

    def __init__(self, fmu, parameters: dict | None = None, *, integrator: Integrator = Integrator(),
                 name: str = "plant", logger=None, layout=None):
        self.integrator = integrator
        super().__init__(fmu, parameters, kind="ModelExchange", name=name, logger=logger, layout=layout)

    def initialize(self) -> None:
        """Initialisation mode, then the event iteration and continuous-time mode (FMI 2.0 §3.2.3), and
        the stepper set up on the FMU's states and event indicators."""
        super().initialize()
        info = self._settle()
        md = self.md
        nx, nz = md.numberOfContinuousStates, md.numberOfEventIndicators
        lib, dll = library(), self.fmu.dll
        self._arrays = [np.zeros(max(1, n)) for n in (nx, nx, nz, nz, 9 * nx)]  # x x0 z z0 work (DOPRI_WORK)
        x, x0, z, z0, work = self._arrays
        integrator = self.integrator
        if integrator.method not in METHODS:
            raise PlantError(f"plant.integrator.method {integrator.method!r} is not one of {', '.join(METHODS)}")
        self.stepper = Stepper(
            component=self._component(), nx=nx, nz=nz, x=x.ctypes.data, x0=x0.ctypes.data, z=z.ctypes.data,
            z0=z0.ctypes.data, work=work.ctypes.data, method=METHODS[integrator.method],
            substeps=integrator.substeps, rtol=integrator.rtol, atol=integrator.atol, h_dopri=0.0,
            time_event=bool(info.nextEventTimeDefined), next_event_time=info.nextEventTime,
            **{field: ctypes.cast(getattr(dll, name), _p).value for field, name in FMI_FUNCTIONS.items()})
        if nx:
            self.fmu.getContinuousStates(x.ctypes.data_as(ctypes.POINTER(_d)), nx)
        if nz:
            self.fmu.getEventIndicators(z0.ctypes.data_as(ctypes.POINTER(_d)), nz)
        self._step = lib.me_do_step

    def _component(self) -> int:
        component = self.fmu.component
        return component if isinstance(component, int) else component.value

    def _settle(self) -> EventInfo:
        """In event mode: iterate the discrete states until none is needed, then continuous-time mode."""
        info = EventInfo(*self.fmu.newDiscreteStates())
        while info.newDiscreteStatesNeeded and not info.terminateSimulation:
            info = EventInfo(*self.fmu.newDiscreteStates())
        if info.terminateSimulation:
            raise PlantError(f"plant {self.source.path.name} asked to terminate during its event iteration"
                             f"{self.last_message()}")
        self.fmu.enterContinuousTimeMode()
        return info

    @property
    def events(self) -> int:
        """Events handled by the stepper so far."""
        return int(self.stepper.events)

    def do_step(self, t: float, h: float) -> int:
        """Integrate the FMU from ``t`` by ``h`` (s); raises :class:`~.instance.PlantStepError` on failure."""
        status = self._step(ctypes.addressof(self.stepper), t, h, 1)
        if status > WARNING:
            code = self.stepper.failed
            why = (f"the FMU returned status {-code}" if code < 0 else
                   "step size underflow or too many steps; loosen rtol/atol" if code == 1 else
                   "non-finite states; reduce the step size or check the inputs")
            self.raise_status(f"Model Exchange integration ({self.integrator.method}: {why})", 3, t)
        return status

    def set_tunable(self, refs: tuple, values: tuple, names: str, t: float) -> int:
        """Set tunable parameters in event mode (where FMI 2.0 allows it for Model Exchange), iterate
        the discrete states, and continue with the states as the FMU then has them."""
        self.fmu.enterEventMode()
        status = super().set_tunable(refs, values, names, t)
        info = self._settle()
        s = self.stepper
        if info.valuesOfContinuousStatesChanged and s.nx:
            self.fmu.getContinuousStates(ctypes.cast(s.x, ctypes.POINTER(_d)), s.nx)
        if s.nz:
            self.fmu.getEventIndicators(ctypes.cast(s.z0, ctypes.POINTER(_d)), s.nz)
        s.time_event, s.next_event_time = bool(info.nextEventTimeDefined), info.nextEventTime
        s.events += 1
        return status

    def c_handles(self) -> dict:
        """For the compiled loop: the stepper in place of the component, its step and exchange functions."""
        handles = super().c_handles()
        lib = library()
        address = lambda f: ctypes.cast(f, _p).value  # noqa: E731
        handles.update(component=ctypes.addressof(self.stepper), do_step=address(lib.me_do_step),
                       get_real=address(lib.me_get_real), set_real=address(lib.me_set_real))
        return handles
