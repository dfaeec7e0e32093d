"""An FMI 2.0 (or 3.0 Co-Simulation) FMU, opened once and instantiable many times: the importer's entry point.

:class:`FMU` reads and checks the model description (:mod:`.description`), resolves a port map into
the named plant layout (:mod:`.ports`), keeps the extracted binary for reuse (:mod:`.binary`) and
makes instances (:mod:`.instance`): the plant's, initialised with parameters and start angles, or
one driven by variable name for checks and tests.

Call order of a plant instance (FMI 2.0 §4.2.4): instantiate → setupExperiment → set parameters and
start angles → enterInitializationMode → exitInitializationMode → {read, write, step}* → terminate →
freeInstance.
"""
from __future__ import annotations

import atexit
import os
import threading
from collections import deque
from functools import cached_property
from pathlib import Path
from types import MappingProxyType
from typing import Mapping

from ..errors import one_line
from ..fieldtypes import field_names
from .binary import Binaries
from .description import PlantError, check_runnable_archive, read_description, settable_parameters, tunable_parameters
from .instance import Instance, status_name, value_groups
from .instance3 import instance_type
from .ports import PlantLayout, PortsDoNotFit, resolve_layout
from .ranges import declared_range


class FMU:
    """An FMI 2.0 FMU file, opened and checked once.

    Parameters
    ----------
    path : str or Path
        The ``.fmu`` file.
    where : str
        ``file:line`` of the scenario field that named it, for error messages.
    co_simulation : bool
        Require a Co-Simulation interface (the plant's; ``fmu check`` reads any FMI 2.0 FMU).

    Raises
    ------
    PlantError
        The file is missing, not an FMU, not FMI 2.0, or has no Co-Simulation interface.
    """

    def __init__(self, path: str | Path, where: str = "", co_simulation: bool = True):
        self.path = Path(path)
        self.model_description = md = read_description(self.path, where, co_simulation)
        self.guid = md.guid
        self.variables = {v.name: v for v in md.modelVariables}
        self.binaries = Binaries(self.path, md)
        self._binary_checked: set[bool] = set()
        self._idle: dict[str, list[Instance]] = {}  # reusable plant instances by name (:meth:`instantiate`)
        self._last_groups = None
        self._group_plans: dict[tuple, list] = {}  # :func:`.instance.group_plan` by variable names
        #: Parameter values (name, type, value) a set-up checked against this FMU's declared types and ranges.
        self.accepted: set[tuple] = set()
        self._closed = False
        self._layouts: dict[tuple, PlantLayout] = {}  # resolved port maps (:meth:`resolve`), by their names
        self._settable = self._tunable = None
        self._ranges: dict[str, object] = {}  # declared ranges by variable name (:meth:`declared_range`)
        self._idle_lock = threading.Lock()

    @cached_property
    def resettable(self) -> bool:
        """Whether a used plant instance may serve the next run after ``fmi2Reset``: for FMI 2.0
        Co-Simulation FMUs built by this project, whose ``fmi2Reset`` restores every value and
        solver state a new instance has (``fmu/fmi2Functions.c``, ``reset_values``). Another tool's
        reset is not trusted to, so its runs get new instances."""
        md = self.model_description
        return (md.fmiVersion == "2.0" and md.coSimulation is not None
                and (md.generationTool or "").startswith("delta-cosim fmu build ("))

    def check_binary(self, model_exchange: bool = False, where: str = "") -> None:
        """Refuse the FMU unless it holds a shared library for this platform for the interface a run uses
        (:func:`.description.check_runnable_archive`), before anything is extracted; checked once per interface."""
        if model_exchange in self._binary_checked:
            return
        md = self.model_description
        interface = md.modelExchange if model_exchange else md.coSimulation
        check_runnable_archive(self.path, interface.modelIdentifier, f"{where}: " if where else "", md.fmiVersion)
        self._binary_checked.add(model_exchange)

    @property
    def unzipdir(self) -> str:
        """The folder of the current extraction (see :class:`.binary.Binaries`)."""
        return self.binaries.unzipdir

    def resolve(self, ports, where) -> PlantLayout:
        """Check a scenario port map against the FMU's variables and return the plant layout.

        Parameters
        ----------
        ports : delta_cosim.scenario.PortMap
            The names to look up (:func:`.ports.resolve_layout`).
        where : callable
            ``where(field)`` returns ``file:line`` of ``plant.ports.<field>``.

        Raises
        ------
        PlantError
            Naming the first variable that is missing or of the wrong kind, at its YAML line.
        """
        # The names (strings and tuples of them) role by role: a pydantic model holds its field values in
        # its __dict__ in its fields' order, read there at once.
        pydantic = hasattr(ports, "__pydantic_fields_set__")
        key = tuple(ports.__dict__.values()) if pydantic else tuple(getattr(ports, role) for role in field_names(type(ports)))
        try:
            layout = self._layouts.get(key)
        except TypeError:  # a map whose fields are not all names: resolved every time
            layout, key = None, None
        if layout is not None:
            return layout
        try:
            layout = resolve_layout(ports, self.variables, self.path.name)
        except PortsDoNotFit as exc:
            problem = exc.problems[0]
            raise PlantError(f"{where(problem.role)}: plant.ports.{problem.role}: {problem.text}") from None
        if key is not None:
            self._layouts[key] = layout
        return layout

    @property
    def interfaces(self) -> tuple[str, ...]:
        """The FMI interfaces the FMU offers: ``co-simulation`` and/or ``model-exchange``."""
        md = self.model_description
        return tuple(name for name, iface in (("co-simulation", md.coSimulation), ("model-exchange", md.modelExchange))
                     if iface is not None)

    def declared_range(self, name: str):
        """:func:`.ranges.declared_range` of variable ``name`` (read once per FMU)."""
        try:
            return self._ranges[name]
        except KeyError:
            declared = self._ranges[name] = declared_range(self.variables[name])
            return declared

    def settable_parameters(self) -> frozenset[str]:
        """Names of the parameters a scenario may set (:func:`.description.settable_parameters`)."""
        if self._settable is None:
            self._settable = frozenset(settable_parameters(self.variables))
        return self._settable

    def tunable_parameters(self) -> frozenset[str]:
        """Names of the tunable Real parameters (:func:`.description.tunable_parameters`)."""
        if self._tunable is None:
            self._tunable = frozenset(tunable_parameters(self.variables))
        return self._tunable

    def instantiate(self, layout: PlantLayout, parameters: dict, theta0, name: str = "plant",
                    integrator=None, reuse: bool = False) -> Instance:
        """A new initialised plant instance with ``parameters`` and start angles ``theta0`` (rad) set,
        bound to ``layout`` for the hot loop: Co-Simulation, or with ``integrator``
        (:class:`.model_exchange.Integrator`) Model Exchange integrated by the master.

        The start velocities, when the FMU has them, are among ``parameters``
        (:func:`delta_cosim.cosim.prepare.start_velocity_parameters`). With ``reuse`` and a
        :attr:`resettable` FMU the instance, once closed without a failure, is kept, and a later
        ``reuse`` call for the same ``name`` gets it back through ``fmi2Reset`` (:meth:`Instance.restart`),
        in the state a new one has; :meth:`close` frees the kept ones.

        Raises
        ------
        PlantError
            The FMU refused to instantiate or initialise, with its last log message.
        """
        return self.start(layout, start_values(layout, parameters, theta0), name=name, integrator=integrator,
                          reuse=reuse)

    def start(self, layout: PlantLayout, values: Mapping, name: str = "plant", integrator=None,
              reuse: bool = False) -> Instance:
        """:meth:`instantiate` with the parameters and start angles as one mapping by variable name
        (a read-only ``MappingProxyType`` that a set-up hands to each of its runs is recognised again,
        without comparing its values)."""
        said: deque[str] = deque(maxlen=1)  # the FMU's last word, should it refuse

        def log(status, category, message):
            said.append(f"[{status_name(status)}] {message.strip()}")

        try:
            if integrator is not None:
                from .model_exchange import MEInstance
                return MEInstance(self, dict(values), integrator=integrator, name=name, layout=layout, logger=log)
            if reuse and self.resettable:
                return self._reused(name, values, layout, log)
            return instance_type(self)(self, dict(values), name=name, layout=layout, logger=log)
        except PlantError:
            raise
        except Exception as exc:
            last = f"; FMU says: {said[-1]}" if said else ""
            raise PlantError(f"plant {self.path.name} failed to initialise ({one_line(exc)}){last};"
                             " check its parameters with `delta-cosim fmu check`") from None

    def _reused(self, name: str, values: dict, layout: PlantLayout, logger) -> Instance:
        """A kept instance called ``name`` restarted with ``values``, else a new one; either is kept
        again when closed (:meth:`Instance.close`)."""
        with self._idle_lock:
            self._closed = False  # in use again (a closed FMU extracts afresh)
            idle = self._idle.get(name)
            instance = idle.pop() if idle else None
        if instance is not None:
            try:
                instance.restart(self._value_groups(values), layout, logger)
            except Exception:  # a failed restart: a new instance gives the error a new one gives
                instance.close()
                instance = None
        if instance is None:
            instance = Instance(self, values, name=name, layout=layout, logger=logger)
        instance.keep = self._keep
        return instance

    def _value_groups(self, values: Mapping) -> list:
        """:func:`.instance.value_groups` of ``values``, the last ones kept for the same read-only mapping
        (a set-up hands its one ``MappingProxyType`` to each of its runs), the grouping by names kept too."""
        last = self._last_groups
        if last is not None and last[0] is values and isinstance(values, MappingProxyType):  # read-only: unchanged
            return last[1]
        groups = value_groups(self.variables, values, self._group_plans)
        self._last_groups = (values, groups)
        return groups

    def _keep(self, instance: Instance) -> None:
        with self._idle_lock:
            if not self._closed:
                self._idle.setdefault(instance.name, []).append(instance)
                return
        instance.close()  # closed while it ran: freed, as without reuse

    def close(self) -> None:
        """Free the kept instances, unload the idle binaries and remove the extracted folders (an
        instance still running is freed when it closes)."""
        with self._idle_lock:
            idle, self._idle, self._closed = [i for kept in self._idle.values() for i in kept], {}, True
        for instance in idle:
            instance.close()
        self.binaries.close()


def start_values(layout: PlantLayout, parameters: Mapping, theta0) -> dict:
    """What a plant instance starts from: ``parameters`` and the start angles ``theta0`` (rad, set to
    the layout's start parameters) by variable name."""
    return {**parameters, **{start: float(value) for start, value in zip(layout.start.names, theta0)}}


def file_key(path: Path) -> tuple | None:
    """The identity of a file's content as the file system tells it cheaply (one ``stat``: the file's
    device and inode, so a replaced file is another, its size and modification time, so a rewritten
    one is too, and the name it was given), or None if it has none."""
    try:
        st = os.stat(path)
    except (OSError, ValueError):
        return None
    return str(path), st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns


_OPENED: dict[tuple, FMU] = {}
_OPENED_LOCK = threading.Lock()


def opened(path: str | Path) -> FMU:
    """The FMU at ``path`` opened once per file version in this process (any FMI 2.0 FMU, for
    checks and tests); its extractions are removed at exit."""
    key = file_key(Path(path)) or (str(path),)
    with _OPENED_LOCK:
        fmu = _OPENED.get(key)
    if fmu is None:
        fmu = FMU(path, co_simulation=False)
        with _OPENED_LOCK:
            fmu = _OPENED.setdefault(key, fmu)
    return fmu


@atexit.register
def _close_opened() -> None:
    for fmu in _OPENED.values():
        fmu.close()
