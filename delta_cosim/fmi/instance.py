"""One FMU instance: by variable name for checks and tests, by raw function pointers in the hot loop.

By name (:meth:`Instance.get`, :meth:`Instance.set`, :meth:`Instance.step`) the instance goes
through fmpy's wrappers, which check and log every call. Bound to a plant layout
(:meth:`Instance.bind`), it calls the library's ``fmi2GetReal``/``fmi2SetReal``/``fmi2DoStep``
directly with value references resolved once and ctypes buffers allocated once: fmpy's
``getReal``/``setReal`` rebuild ctypes arrays per call, about 20 times slower. The compiled master
loop takes the same pointers (:meth:`Instance.c_handles`).

The instance's binary comes from its FMU's :class:`.binary.Binaries` and goes back there on
:meth:`Instance.close`; an ``fmi2Fatal`` gives it up instead.
"""
from __future__ import annotations

import ctypes
import functools
import itertools
import threading
from collections import deque

import numpy as np

from .description import PlantError
from .ports import PlantLayout, article

#: FMI 2.0 status codes (fmi2Status).
OK, WARNING, DISCARD, ERROR, FATAL, PENDING = range(6)
STATUS_NAMES = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")


class PlantStepError(PlantError):
    """The FMU returned Discard/Error/Fatal during the run (the record so far is kept)."""


def status_name(status: int) -> str:
    """``"Error"`` for 3, and so on; the number itself when it is no fmi2Status."""
    return STATUS_NAMES[status] if 0 <= status < len(STATUS_NAMES) else str(status)


def fmi_callbacks(logger):
    """FMI 2.0 callbacks whose logger calls ``logger(status, category, message)`` (text).

    fmpy's C proxy, which formats the FMU's printf-style messages, holds one Python logger per
    process. So every instance shares one (:func:`_dispatch`), and each instance's
    ``componentEnvironment`` (which the FMU passes back with each message) says whose message it
    is. The caller keeps the returned structure alive as long as an instance may call it, and calls
    :func:`release_callbacks` with it after the instance is freed.
    """
    from fmpy.fmi2 import fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions, calloc, free

    callbacks = fmi2CallbackFunctions()
    with _LOGGERS_LOCK:
        key = next(_KEYS)
        _LOGGERS[key] = logger
    callbacks.componentEnvironment = key
    callbacks.logger = _dispatcher()
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    try:
        from fmpy.logging import addLoggerProxy
        addLoggerProxy(ctypes.byref(callbacks))
    except Exception:  # pragma: no cover - the proxy library is optional in fmpy
        pass
    return callbacks


def release_callbacks(callbacks) -> None:
    """Forget the logger of ``callbacks`` (its instance is freed and logs no more)."""
    with _LOGGERS_LOCK:
        _LOGGERS.pop(callbacks.componentEnvironment, None)


_LOGGERS: dict[int, object] = {}
_LOGGERS_LOCK = threading.Lock()
_KEYS = itertools.count(1)


@functools.lru_cache(maxsize=1)
def _dispatcher():
    """The one ctypes logger every instance shares: it hands each message to its instance's logger."""
    from fmpy.fmi2 import fmi2CallbackLoggerTYPE

    def dispatch(env, instance, status, category, message):
        logger = _LOGGERS.get(env)
        if logger is not None:
            logger(status, (category or b"").decode("utf-8", "replace"), (message or b"").decode("utf-8", "replace"))

    return fmi2CallbackLoggerTYPE(dispatch)


#: The FMI 2.0 setter of each type a number can set (:meth:`Instance.set`).
SETTERS = {"Real": "fmi2SetReal", "Integer": "fmi2SetInteger", "Boolean": "fmi2SetBoolean"}


def value_groups(variables: dict, values: dict, plans: dict | None = None) -> list[tuple[str, object, int, object]]:
    """``values`` by variable name as one (setter, value references, count, values) per FMI type, as
    ctypes arrays, in first-seen order, for :meth:`Instance.restart`, one FMI call per type (the
    values an FMU stores are those :meth:`Instance.set` stores one by one). ``plans`` keeps the
    grouping of each tuple of names (:func:`group_plan`), so values of names seen before only fill arrays.

    Raises
    ------
    PlantError
        A variable of a type no number sets (as :meth:`Instance.set`).
    """
    names = tuple(values)
    plan = None if plans is None else plans.get(names)
    if plan is None:
        plan = group_plan(variables, names)
        if plans is not None:
            plans[names] = plan
    items = list(values.values())
    return [(setter, refs, count, array_type(*[convert(items[i]) for i in where]))
            for setter, refs, count, array_type, convert, where in plan]


def group_plan(variables: dict, names: tuple[str, ...]) -> list[tuple]:
    """How :func:`value_groups` groups values of ``names``: per FMI type in first-seen order its setter,
    value references (a ctypes array), count, ctypes array type, Python conversion and the names'
    positions."""
    from fmpy.fmi2 import fmi2Boolean, fmi2Integer, fmi2Real, fmi2ValueReference

    types = {"Real": (fmi2Real, float), "Integer": (fmi2Integer, int), "Boolean": (fmi2Boolean, bool)}
    groups: dict[str, tuple[list, list]] = {}
    for position, name in enumerate(names):
        var = variables[name]
        if var.type not in SETTERS:
            raise PlantError(f"variable {name!r} is {article(var.type)} {var.type}; only Real, Integer and Boolean"
                             " variables can be set from a number")
        refs, where = groups.setdefault(var.type, ([], []))
        refs.append(var.valueReference)
        where.append(position)
    return [(SETTERS[kind], (fmi2ValueReference * len(refs))(*refs), len(refs), types[kind][0] * len(refs),
             types[kind][1], tuple(where)) for kind, (refs, where) in groups.items()]


def _checked(function: str, status: int) -> None:
    """Raise what fmpy raises for an FMI call that returned more than fmi2Warning."""
    if status > WARNING:
        from fmpy.fmi1 import FMICallException
        raise FMICallException(function=function, status=status)


class Instance:
    """One instantiated FMU, its parameters set by name, optionally initialised and bound to a layout.

    Parameters
    ----------
    fmu : FMU, str or Path
        The opened FMU, or its file (opened once per process, :func:`.fmu.opened`).
    parameters : dict, optional
        Start values by variable name, set before initialisation, each through the setter of its
        type (Real, Integer, Boolean).
    kind : {"CoSimulation", "ModelExchange"}
    name : str
        The FMI instance name.
    start_time : float
        Time at initialisation, s.
    initialize : bool
        Enter and exit initialisation mode now (False leaves the instance in Instantiated state).
    logger : callable, optional
        ``logger(status, category, message)`` also receives the FMU's log messages; the last five
        are kept in :attr:`messages` either way, for error messages.
    layout : PlantLayout, optional
        Bind the hot-loop buffers to it (:meth:`bind`).

    Attributes
    ----------
    fmu : fmpy.fmi2.FMU2Slave or FMU2Model
        fmpy's binding of this instance, for calls the by-name API does not wrap.
    y : ndarray
        After :meth:`bind`: the outputs after :meth:`read`, in the layout's order (a view of the
        buffer the FMU writes into, valid until the next read).
    u : ndarray
        After :meth:`bind`: the torque inputs (N·m) that :meth:`write` sends.
    """

    def __init__(self, fmu, parameters: dict | None = None, *, kind: str = "CoSimulation", name: str = "instance",
                 start_time: float = 0.0, initialize: bool = True, logger=None, layout: PlantLayout | None = None):
        if not hasattr(fmu, "binaries"):
            from .fmu import opened
            fmu = opened(fmu)
        self.source, self.name, self.kind = fmu, name, kind
        self.messages: deque[str] = deque(maxlen=5)
        self._logger = logger
        self._callbacks = fmi_callbacks(self._log)
        self.fmu = fmu.binaries.take(name, kind)
        self._live = self._fatal = self._returned = self._failed = False
        self.keep = None  # set by FMU.instantiate(reuse=True): close() hands the instance to it instead
        self.layout, self._restart = None, None  # set by bind()
        self.time = start_time
        try:
            self._instantiate(start_time)
            self._live = True
            self.set(**(parameters or {}))
            if initialize:
                self.initialize()
            if layout is not None:
                self.bind(layout)
        except BaseException as exc:
            if getattr(exc, "status", None) == FATAL:  # fmpy's FMICallException
                self._lose()
            self.close()
            raise

    def restart(self, groups: list, layout: PlantLayout, logger=None, start_time: float = 0.0) -> None:
        """Make this used instance what ``__init__`` makes a new one, initialised with the parameters
        of ``groups`` (:func:`value_groups`): ``fmi2Reset`` (FMI 2.0 §2.1.6: the state after
        ``fmi2Instantiate``), then the same calls, the values set one call per type."""
        self.keep, self._logger = None, logger
        self.messages.clear()
        if self._restart is None:
            self.bind(layout)
        c, call = self._c, self._restart
        self.time = start_time
        # fmpy's wrappers would check and log each call in Python: the raw functions, in order, checked
        # as it checks them (the first that fails raises).
        calls = [("fmi2Reset", (c,)), ("fmi2SetupExperiment", (c, 0, 0.0, start_time, 0, 0.0))]
        calls += [(setter, (c, ctypes.addressof(refs), count, ctypes.addressof(items)))
                  for setter, refs, count, items in groups]
        calls += [("fmi2EnterInitializationMode", (c,)), ("fmi2ExitInitializationMode", (c,))]
        for name, args in calls:
            if (status := call[name](*args)) > WARNING:
                _checked(name, status)
        if layout is not self.layout and layout != self.layout:  # a sweep's runs share one layout object
            self.bind(layout)

    def _instantiate(self, start_time: float) -> None:
        self.fmu.instantiate(callbacks=self._callbacks)
        self.fmu.setupExperiment(startTime=start_time)

    def _log(self, status: int, category: str, message: str) -> None:
        self.messages.append(f"[{status_name(status)}] {message.strip()}")
        if self._logger is not None:
            self._logger(status, category, message)

    def last_message(self) -> str:
        """``"; FMU says: ..."`` with its last log line, or nothing, to end an error message."""
        return f"; FMU says: {self.messages[-1]}" if self.messages else ""

    # -- by name -----------------------------------------------------------------------------------
    @property
    def md(self):
        """The FMU's fmpy model description."""
        return self.source.model_description

    @property
    def variables(self) -> dict:
        """The FMU's variables by name."""
        return self.source.variables

    @property
    def time(self) -> float:
        """The communication point the FMU is at, s: t₀ + n·h over the steps of one size h since
        t₀ (counted, never accumulated), so 10,000 steps of 1 ms end at exactly 10 s."""
        return self._t0 + self._n * self._h

    @time.setter
    def time(self, value: float) -> None:
        self._t0, self._n, self._h = float(value), 0, 0.0

    def initialize(self) -> None:
        """Enter and exit initialisation mode (the FMU computes its consistent start here)."""
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def vr(self, names) -> list[int]:
        """Value references of the named variables."""
        return [self.variables[n].valueReference for n in names]

    def set(self, **values) -> None:
        """Set variables by name, each through the FMI setter of its type."""
        for name, value in values.items():
            var = self.variables[name]
            if var.type == "Real":
                self.fmu.setReal([var.valueReference], [float(value)])
            elif var.type == "Integer":
                self.fmu.setInteger([var.valueReference], [int(value)])
            elif var.type == "Boolean":
                self.fmu.setBoolean([var.valueReference], [bool(value)])
            else:
                raise PlantError(f"{self.source.path.name}: variable {name!r} is {article(var.type)} {var.type}; only"
                                 " Real, Integer and Boolean variables can be set from a number")

    def set_vector(self, name: str, values) -> None:
        """Set ``name[1]``, ``name[2]``, ... from an array."""
        self.set(**{f"{name}[{k + 1}]": v for k, v in enumerate(np.ravel(values))})

    def get(self, *names) -> np.ndarray:
        """Real values of the named variables, in order."""
        return np.array(self.fmu.getReal(self.vr(names)))

    def vector(self, name: str, n: int = 3) -> np.ndarray:
        """``name[1..n]`` as an array."""
        return self.get(*(f"{name}[{k + 1}]" for k in range(n)))

    def step(self, h: float) -> None:
        """One Co-Simulation communication step of ``h`` seconds from :attr:`time`."""
        t = self.time
        self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        if h != self._h:  # a new step size: count from here
            self._t0, self._n, self._h = t, 0, h
        self._n += 1

    # -- the hot loop ------------------------------------------------------------------------------
    def bind(self, layout: PlantLayout) -> None:
        """Prepare :meth:`read`, :meth:`write` and :meth:`do_step` for ``layout``."""
        self._prototypes(self.fmu.dll)
        component = self.fmu.component
        self._c = component if isinstance(component, int) else component.value
        outputs, inputs = layout.output_refs, layout.torque.refs
        self.layout, self._n_out, self._n_in = layout, len(outputs), len(inputs)
        self._buffers = ((ctypes.c_uint * len(outputs))(*outputs), (ctypes.c_double * len(outputs))(),
                         (ctypes.c_uint * len(inputs))(*inputs), (ctypes.c_double * len(inputs))())  # kept alive
        self._vr_out, self._y, self._vr_in, self._u = (ctypes.addressof(b) for b in self._buffers)
        self.y = np.ctypeslib.as_array(self._buffers[1])
        self.u = np.ctypeslib.as_array(self._buffers[3])
        self._handles = None

    def _prototypes(self, lib) -> None:
        """Fresh prototypes (not fmpy's wrappers, which check and log every call) on the loaded library."""
        # Pointers travel as plain integer addresses (c_void_p argtypes): ctypes converts an int much
        # faster than an array object, and the arrays below never move.
        ptr = ctypes.c_void_p
        exchange = ctypes.CFUNCTYPE(ctypes.c_int, ptr, ptr, ctypes.c_size_t, ptr)
        self._get_real = exchange(("fmi2GetReal", lib))
        self._set_real = exchange(("fmi2SetReal", lib))
        self._do_step = ctypes.CFUNCTYPE(ctypes.c_int, ptr, ctypes.c_double, ctypes.c_double, ctypes.c_int)(
            ("fmi2DoStep", lib)) if self.kind == "CoSimulation" else None  # a Model Exchange FMU has none
        if self.kind == "CoSimulation":  # the calls of :meth:`restart`
            state = ctypes.CFUNCTYPE(ctypes.c_int, ptr)
            self._restart = {name: state((name, lib)) for name in
                             ("fmi2Reset", "fmi2EnterInitializationMode", "fmi2ExitInitializationMode")}
            self._restart["fmi2SetupExperiment"] = ctypes.CFUNCTYPE(
                ctypes.c_int, ptr, ctypes.c_int, ctypes.c_double, ctypes.c_double, ctypes.c_int, ctypes.c_double)(
                ("fmi2SetupExperiment", lib))
            self._restart |= {setter: exchange((setter, lib)) for setter in SETTERS.values()}

    def c_handles(self) -> dict:
        """Addresses for the compiled loop: the instance, the three FMI functions, the buffers (fixed
        from :meth:`bind` on, through a :meth:`restart` too)."""
        if self._handles is None:
            address = lambda f: ctypes.cast(f, ctypes.c_void_p).value  # noqa: E731
            self._handles = {"component": self._c, "get_real": address(self._get_real),
                             "set_real": address(self._set_real), "do_step": address(self._do_step),
                             "vr_out": self._vr_out, "vr_in": self._vr_in, "n_out": self._n_out,
                             "n_in": self._n_in, "u": self._u}
        return dict(self._handles)

    def read(self, t: float | None = None) -> int:
        """Fill :attr:`y` from the FMU at time ``t`` (s, for the message); returns the FMI status
        (raises :class:`PlantStepError` unless OK/Warning)."""
        status = self._get_real(self._c, self._vr_out, self._n_out, self._y)
        if status > WARNING:
            self.raise_status("fmi2GetReal", status, t)
        return status

    def write(self, t: float | None = None) -> int:
        """Send :attr:`u` to the FMU's torque inputs at time ``t`` (s, for the message); returns the FMI
        status (raises unless OK/Warning)."""
        status = self._set_real(self._c, self._vr_in, self._n_in, self._u)
        if status > WARNING:
            self.raise_status("fmi2SetReal", status, t)
        return status

    def do_step(self, t: float, h: float) -> int:
        """Advance the FMU from ``t`` by ``h`` (s); raises :class:`PlantStepError` unless OK/Warning."""
        status = self._do_step(self._c, t, h, 1)
        if status > WARNING:
            self.raise_status("fmi2DoStep", status, t)
        return status

    def set_tunable(self, refs: tuple, values: tuple, names: str, t: float) -> int:
        """Set tunable Real parameters (value references ``refs``, called ``names``) to ``values`` at ``t`` (s).

        FMI 2.0 allows this between communication steps for ``tunable`` variables. A plant event, not the
        hot path: the buffers are built per call. Raises :class:`PlantStepError` (naming ``names``)
        unless the FMU answers OK/Warning.
        """
        vr, value = (ctypes.c_uint * len(refs))(*refs), (ctypes.c_double * len(values))(*values)
        status = self._set_real(self._c, ctypes.addressof(vr), len(refs), ctypes.addressof(value))
        if status > WARNING:
            self.raise_status(f"fmi2SetReal of tunable {names}", status, t)
        return status

    def raise_status(self, call: str, status: int, t: float | None) -> None:
        """Raise :class:`PlantStepError` for ``call`` having returned ``status`` (at ``t``, s); after
        fmi2Fatal the binary is given up first. The compiled loop reports its failures here too."""
        self._failed = True  # not kept for another run: it may be in the Error state
        when = f" at t = {t:.6g} s" if t is not None else ""
        what = "discarded the step" if status == DISCARD else f"returned {status_name(status)}"
        if status == FATAL:
            self._lose()
        raise PlantStepError(f"plant {self.source.path.name}: {call} {what}{when}{self.last_message()}")

    # -- lifecycle ---------------------------------------------------------------------------------
    def _lose(self) -> None:
        # FMI 2.0 §2.1.3: after fmi2Fatal no function of the FMU may be called, not even free, and every
        # instance of the loaded binary is corrupted: the next one loads a fresh copy.
        self._live, self._fatal = False, True
        self.source.binaries.mark_corrupted(self.fmu.unzipDirectory)

    def close(self) -> None:
        """Terminate and free the instance and give the loaded binary back to the FMU for the next one
        (safe to call twice, and after a failure); or, when its FMU keeps instances for reuse
        (:attr:`keep`) and nothing failed, hand it to the FMU as it is."""
        keep, self.keep = self.keep, None
        if keep is not None and self._live and not self._failed:
            keep(self)
            return
        slave = self.fmu
        if self._live:
            self._live = False
            # fmi2FreeInstance itself, not fmpy's freeInstance, which also unloads the library.
            for call in (slave.terminate, lambda: self._free(slave)):
                try:
                    call()
                except Exception:  # an instance in the error state may refuse terminate; free it anyway
                    pass
            slave.component = None
        release_callbacks(self._callbacks)
        if not self._fatal and not self._returned:
            self._returned = True
            self.source.binaries.give_back(slave)

    @staticmethod
    def _free(slave) -> None:
        slave.fmi2FreeInstance(slave.component)  # itself, not fmpy's freeInstance, which also unloads the library

    def __enter__(self) -> "Instance":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

