"""The plant FMU adapter: FMI 2.0 Co-Simulation over fmpy's low-level API, fast in the hot loop.

:class:`PlantFMU` opens and checks an FMU once (FMI version, Co-Simulation, the port map against its
variables); :meth:`PlantFMU.instantiate` returns a :class:`PlantInstance` that owns one FMU instance.
In the loop the instance calls the library's ``fmi2DoStep``/``fmi2SetReal``/``fmi2GetReal`` function
pointers directly with value references resolved once and ctypes buffers allocated once: fmpy's
convenience ``getReal``/``setReal`` rebuild ctypes arrays per call, ~20× slower (DESIGN.md).

Call order (FMI 2.0 §4.2.4): instantiate → setupExperiment → set parameters and start angles →
enterInitializationMode → exitInitializationMode → {read, write, step}* → terminate → freeInstance.

The loaded binary outlives its instances: after ``fmi2FreeInstance`` the fmpy ``FMU2Slave`` (the
library handle and its ~40 ctypes prototypes, a few ms to build) goes back to its :class:`PlantFMU`,
and the next instance is made by ``fmi2Instantiate`` on it, as FMI 2.0 allows any number of
instances of one loaded library. Only after an ``fmi2Fatal`` is the binary given up.
"""
from __future__ import annotations

import ctypes
import threading
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import DeltaCosimError, one_line
from ..ports import DEFAULT_POSITION, DEFAULT_START_VELOCITY, PORT_CAUSALITY, auto_names

#: FMI 2.0 status codes (fmi2Status).
OK, WARNING, DISCARD, ERROR, FATAL, PENDING = range(6)
STATUS_NAMES = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
#: FMI variable types a scenario's number can set (:meth:`PlantInstance._set_parameters`).
NUMBER_TYPES = ("Real", "Integer", "Boolean")


class PlantError(DeltaCosimError):
    """The plant FMU is missing, of the wrong kind, does not match the port map, or failed at run time."""


class PlantStepError(PlantError):
    """The FMU returned Discard/Error/Fatal during the run (the record so far is kept)."""


@dataclass(frozen=True)
class Port:
    """Value references of one three-joint signal, with the names they came from."""

    names: tuple[str, str, str]
    refs: tuple[int, int, int]


@dataclass(frozen=True)
class PortRefs:
    """The resolved port map: inputs, outputs (position None when FK must supply p), start parameters
    (start_velocity None when the FMU has none: it then starts at its own joint velocities)."""

    torque: Port
    theta: Port
    omega: Port
    position: Port | None
    start: Port
    start_velocity: Port | None = None


class PlantFMU:
    """An FMI 2.0 Co-Simulation FMU, opened and checked once, instantiable many times.

    Parameters
    ----------
    path : str or Path
        The ``.fmu`` file.
    where : str
        ``file:line`` of the scenario field that named it, for error messages.

    Raises
    ------
    PlantError
        The file is missing, not an FMU, not FMI 2.0, or has no Co-Simulation interface.
    """

    def __init__(self, path: str | Path, where: str = ""):
        import fmpy

        self.path = Path(path)
        prefix = f"{where}: " if where else ""
        if not self.path.is_file():
            raise PlantError(f"{prefix}plant FMU {self.path} not found; build it (`delta-cosim fmu build`) or fix the path")
        try:
            md = fmpy.read_model_description(str(self.path), validate=False)
        except Exception as exc:  # fmpy raises plain exceptions for a bad zip or XML
            raise PlantError(f"{prefix}{self.path} is not a readable FMU ({one_line(exc)})") from None
        if md.fmiVersion != "2.0":
            raise PlantError(f"{prefix}{self.path} is FMI {md.fmiVersion}; an FMI 2.0 Co-Simulation FMU is needed")
        if md.coSimulation is None:
            raise PlantError(f"{prefix}{self.path} has no Co-Simulation interface (Model Exchange only);"
                             " export it as FMI 2.0 Co-Simulation")
        self.model_description = md
        self.guid = md.guid
        self.variables = {v.name: v for v in md.modelVariables}
        self.extractions: list[str] = []  # folders the FMU was extracted to, the current one last
        self.corrupted = False  # set when an instance returned fmi2Fatal
        self._idle: list = []  # FMU2Slaves on the current extraction with no instance: loaded, reusable
        self._corrupt: set[str] = set()  # extractions whose binary returned fmi2Fatal
        self._lock = threading.Lock()

    @property
    def unzipdir(self) -> str:
        """Folder the FMU is extracted to: once, lazily, and afresh after an fmi2Fatal.

        FMI 2.0 says fmi2Fatal corrupts every instance of the loaded binary and allows no further
        call into it. A new extraction is a separate file, so the next instance loads its own copy
        of the shared library, with fresh global state, and the next controller can still run.
        """
        if not self.extractions or self.corrupted:
            import fmpy
            self.extractions.append(fmpy.extract(str(self.path)))
            self.corrupted = False
        return self.extractions[-1]

    def take_slave(self, name: str):
        """An fmpy ``FMU2Slave`` on the current extraction, with no instance yet, for instance ``name``.

        One given back by :meth:`give_back` when there is one (its library loaded, its functions
        bound), else a new one, which loads the library.
        """
        from fmpy.fmi2 import FMU2Slave

        unzipdir = self.unzipdir  # a fresh extraction after an fmi2Fatal, and then no idle slave
        with self._lock:
            slave = self._idle.pop() if self._idle else None
        if slave is None:
            md = self.model_description
            return FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier,
                             instanceName=name)
        slave.instanceName = name
        return slave

    def give_back(self, slave) -> None:
        """Take back a slave whose instance was freed (or never made), for the next instance.

        Kept only while its extraction is the current, uncorrupted one, and only if the FMU does not
        declare ``canBeInstantiatedOnlyOncePerProcess``. One from an extraction an
        fmi2Fatal corrupted is dropped with no call into its library (unloading runs its code too);
        one outliving :meth:`close` unloads its library.
        """
        slave.callbacks = None  # the finished instance's logger, kept alive by fmpy until now
        # A binary that may only be instantiated once per process may keep its state in globals:
        # it is unloaded, so the next instance starts from a freshly loaded library.
        once = self.model_description.coSimulation.canBeInstantiatedOnlyOncePerProcess
        with self._lock:
            current = self.extractions[-1] if self.extractions else None
            if slave.unzipDirectory in self._corrupt:
                return
            if slave.unzipDirectory == current and not once:
                self._idle.append(slave)
                return
        slave.freeLibrary()

    def mark_corrupted(self, unzipdir: str) -> None:
        """After an fmi2Fatal on a binary from ``unzipdir``: no call goes into it again (FMI 2.0 §2.1.3),
        and the next instance loads a fresh extraction. The folder is removed now: nothing loads from it
        again (the library stays mapped), and an FMU kept open for a whole sweep would otherwise pile
        up one extraction per failing sample until the process ends."""
        import shutil

        with self._lock:
            self._corrupt.add(unzipdir)
            self.corrupted = True
            self._idle = [slave for slave in self._idle if slave.unzipDirectory != unzipdir]
        shutil.rmtree(unzipdir, ignore_errors=True)

    def close(self) -> None:
        """Unload the idle binaries and remove the extracted folders."""
        import shutil
        with self._lock:
            idle, self._idle = self._idle, []
        for slave in idle:
            try:
                slave.freeLibrary()
            except Exception:  # pragma: no cover - dlclose of a loaded library does not fail
                pass
        for folder in self.extractions:
            shutil.rmtree(folder, ignore_errors=True)
        self.extractions.clear()

    def resolve(self, ports, where) -> PortRefs:
        """Check a scenario port map against the FMU's variables and return the value references.

        Parameters
        ----------
        ports : delta_cosim.scenario.PortMap
            The names to look up. ``position="auto"`` takes ``p[1..3]`` if the FMU has all three and
            otherwise leaves p to forward kinematics; ``start_velocity="auto"`` likewise takes
            ``omega0[1..3]`` or maps none. Explicit names must exist.
        where : callable
            ``where(field)`` returns ``file:line`` of ``plant.ports.<field>``.
        """
        position = ports.position
        if position == "auto":
            position = auto_names(DEFAULT_POSITION, self.variables)
        start_velocity = ports.start_velocity
        if start_velocity == "auto":
            start_velocity = auto_names(DEFAULT_START_VELOCITY, self.variables)
        return PortRefs(
            torque=self._port(ports.torque, "torque", where),
            theta=self._port(ports.theta, "theta", where),
            omega=self._port(ports.omega, "omega", where),
            position=None if position is None else self._port(position, "position", where),
            start=self._port(ports.start, "start", where),
            start_velocity=None if start_velocity is None else self._port(start_velocity, "start_velocity", where),
        )

    def _port(self, names, field, where) -> Port:
        causalities = (PORT_CAUSALITY[field],)
        refs = []
        for name in names:
            var = self.variables.get(name)
            if var is None:
                hint = ", ".join(sorted(v.name for v in self.variables.values() if v.causality in causalities)[:8])
                raise PlantError(f"{where(field)}: plant.ports.{field}: variable {name!r} not found in {self.path.name};"
                                 f" its {'/'.join(causalities)} variables include: {hint or 'none'}")
            if var.causality not in causalities or var.type != "Real":
                raise PlantError(f"{where(field)}: plant.ports.{field}: variable {name!r} of {self.path.name} has causality"
                                 f" {var.causality} and type {var.type}; a Real with causality"
                                 f" {' or '.join(causalities)} is needed")
            refs.append(var.valueReference)
        return Port(tuple(names), tuple(refs))

    def settable_parameters(self) -> set[str]:
        """Names of the parameters a scenario may set before initialisation: fixed or tunable ones of a
        type a number sets (so a scenario naming a String parameter fails at check time, located)."""
        return {n for n, v in self.variables.items() if v.causality == "parameter"
                and v.variability in ("fixed", "tunable") and v.type in NUMBER_TYPES}

    def tunable_parameters(self) -> set[str]:
        """Names of the Real parameters the FMU declares ``tunable``: an importer may set them between
        communication steps (FMI 2.0 §2.2.7), so a scenario's plant events may change them mid-run."""
        return {n for n, v in self.variables.items()
                if v.causality == "parameter" and v.variability == "tunable" and v.type == "Real"}

    def instantiate(self, refs: PortRefs, parameters: dict, theta0, name: str = "plant") -> "PlantInstance":
        """A new initialised instance with ``parameters`` and start angles ``theta0`` (rad) set.

        The start velocities, when the FMU has them, are among ``parameters``
        (:func:`.setup.start_velocity_parameters`)."""
        return PlantInstance(self, refs, parameters, theta0, name)


class PlantInstance:
    """One initialised FMU instance with the hot-loop calls ``read``, ``write`` and ``step``.

    Attributes
    ----------
    y : ndarray, shape (6,) or (9,)
        Outputs after :meth:`read`: θ (rad), θ̇ (rad/s) and, when mapped, p (m, base frame). A view of
        the ctypes buffer the FMU writes into, so it is only valid until the next read.
    u : ndarray, shape (3,)
        Torque inputs (N·m) that :meth:`write` sends; write into it, then call :meth:`write`.
    """

    def __init__(self, fmu: PlantFMU, refs: PortRefs, parameters: dict, theta0, name: str):
        from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
        from fmpy.fmi2 import fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, calloc, free

        self.fmu, self.name = fmu, name
        self.messages: deque[str] = deque(maxlen=5)  # the FMU's last log lines, for error messages
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = fmi2CallbackLoggerTYPE(self._log)
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        try:  # fmpy's C proxy formats the FMU's printf-style messages before they reach _log
            from fmpy.logging import addLoggerProxy
            addLoggerProxy(ctypes.byref(self._callbacks))
        except Exception:  # pragma: no cover - the proxy library is optional in fmpy
            pass
        self._slave = fmu.take_slave(name)
        self._live = self._fatal = self._returned = False
        try:
            self._slave.instantiate(callbacks=self._callbacks)
            self._live = True
            self._slave.setupExperiment(startTime=0.0)
            self._set_parameters(parameters)
            self._slave.setReal(list(refs.start.refs), [float(v) for v in theta0])
            self._slave.enterInitializationMode()
            self._slave.exitInitializationMode()
        except Exception as exc:
            if getattr(exc, "status", None) == FATAL:  # fmpy's FMICallException
                self._lose()
            self.close()
            raise PlantError(f"plant {fmu.path.name} failed to initialise ({one_line(exc)})"
                             f"{self._last_message()}; check its parameters with `delta-cosim fmu check`") from None
        self._bind(refs)

    def _log(self, env, instance, status, category, message) -> None:
        self.messages.append(f"[{STATUS_NAMES[status] if 0 <= status < 6 else status}] "
                             f"{(message or b'').decode('utf-8', 'replace').strip()}")

    def _last_message(self) -> str:
        return f"; FMU says: {self.messages[-1]}" if self.messages else ""

    def _set_parameters(self, parameters: dict) -> None:
        for name, value in parameters.items():
            var = self.fmu.variables[name]
            if var.type == "Real":
                self._slave.setReal([var.valueReference], [float(value)])
            elif var.type == "Integer":
                self._slave.setInteger([var.valueReference], [int(value)])
            elif var.type == "Boolean":
                self._slave.setBoolean([var.valueReference], [bool(value)])
            else:
                raise PlantError(f"plant parameter {name!r} is a {var.type}; only Real, Integer, Boolean can be set")

    def _bind(self, refs: PortRefs) -> None:
        # Fresh prototypes (not fmpy's wrappers, which check and log every call) on the loaded library.
        lib = self._slave.dll
        # Pointers travel as plain integer addresses (c_void_p argtypes): ctypes converts an int much
        # faster than an array object, and the arrays below never move.
        ptr = ctypes.c_void_p
        exchange = ctypes.CFUNCTYPE(ctypes.c_int, ptr, ptr, ctypes.c_size_t, ptr)
        self._get_real = exchange(("fmi2GetReal", lib))
        self._set_real = exchange(("fmi2SetReal", lib))
        self._do_step = ctypes.CFUNCTYPE(ctypes.c_int, ptr, ctypes.c_double, ctypes.c_double, ctypes.c_int)(
            ("fmi2DoStep", lib))
        self._c = self._slave.component if isinstance(self._slave.component, int) else self._slave.component.value
        outputs = refs.theta.refs + refs.omega.refs + (refs.position.refs if refs.position else ())
        self._n_out = len(outputs)
        self._buffers = ((ctypes.c_uint * len(outputs))(*outputs), (ctypes.c_double * len(outputs))(),
                         (ctypes.c_uint * 3)(*refs.torque.refs), (ctypes.c_double * 3)())  # kept alive here
        self._vr_out, self._y, self._vr_in, self._u = (ctypes.addressof(b) for b in self._buffers)
        self.y = np.ctypeslib.as_array(self._buffers[1])
        self.u = np.ctypeslib.as_array(self._buffers[3])

    def c_handles(self) -> dict:
        """Addresses for the compiled loop: the instance, the three FMI functions, the buffers."""
        address = lambda f: ctypes.cast(f, ctypes.c_void_p).value  # noqa: E731
        return {"component": self._c, "get_real": address(self._get_real), "set_real": address(self._set_real),
                "do_step": address(self._do_step), "vr_out": self._vr_out, "vr_in": self._vr_in,
                "n_out": self._n_out, "u": self._u}

    # -- the hot loop ------------------------------------------------------------------------------
    def read(self, t: float | None = None) -> int:
        """Fill :attr:`y` from the FMU at time ``t`` (s, for the message); returns the FMI status
        (raises :class:`PlantStepError` unless OK/Warning)."""
        status = self._get_real(self._c, self._vr_out, self._n_out, self._y)
        if status > WARNING:
            self._fail("fmi2GetReal", status, t)
        return status

    def write(self, t: float | None = None) -> int:
        """Send :attr:`u` to the FMU's torque inputs at time ``t`` (s, for the message); returns the FMI
        status (raises unless OK/Warning)."""
        status = self._set_real(self._c, self._vr_in, 3, self._u)
        if status > WARNING:
            self._fail("fmi2SetReal", status, t)
        return status

    def step(self, t: float, h: float) -> int:
        """Advance the FMU from ``t`` by ``h`` (s); raises :class:`PlantStepError` unless OK/Warning."""
        status = self._do_step(self._c, t, h, 1)
        if status > WARNING:
            self._fail("fmi2DoStep", status, t)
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
            self._fail(f"fmi2SetReal of tunable {names}", status, t)
        return status

    def _fail(self, call: str, status: int, t: float | None) -> None:
        when = f" at t = {t:.6g} s" if t is not None else ""
        what = "discarded the step" if status == DISCARD else f"returned {STATUS_NAMES[status] if status < 6 else status}"
        if status == FATAL:
            self._lose()
        raise PlantStepError(f"plant {self.fmu.path.name}: {call} {what}{when}{self._last_message()}")

    def _lose(self) -> None:
        # FMI 2.0 §2.1.3: after fmi2Fatal no function of the FMU may be called, not even free, and every
        # instance of the loaded binary is corrupted: the next one loads a fresh copy.
        self._live, self._fatal = False, True
        self.fmu.mark_corrupted(self._slave.unzipDirectory)

    def close(self) -> None:
        """Terminate and free the instance and give the loaded binary back to the FMU for the next one
        (safe to call twice, and after a failure)."""
        slave = self._slave
        if self._live:
            self._live = False
            # fmi2FreeInstance itself, not fmpy's freeInstance, which also unloads the library.
            for call in (slave.terminate, lambda: slave.fmi2FreeInstance(slave.component)):
                try:
                    call()
                except Exception:  # an instance in the error state may refuse terminate; free it anyway
                    pass
            slave.component = None
        if not self._fatal and not self._returned:
            self._returned = True
            self.fmu.give_back(slave)

    def __enter__(self) -> "PlantInstance":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
