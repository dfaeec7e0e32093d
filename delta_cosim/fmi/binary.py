"""An FMU's binary: extracted once, its loaded library reused by instance after instance.

After ``fmi2FreeInstance`` the fmpy ``FMU2Slave`` (or ``FMU2Model``: the library handle and its ~40
ctypes prototypes, a few ms to build) comes back here, and the next instance is made by
``fmi2Instantiate`` on it, as FMI 2.0 allows any number of instances of one loaded library. Only
after an ``fmi2Fatal`` is a binary given up: FMI 2.0 §2.1.3 allows no further call into it, so the
next instance loads a fresh extraction, a separate file with fresh global state.
"""
from __future__ import annotations

import shutil
import threading
from pathlib import Path

class Binaries:
    """The extractions of one FMU file and its idle loaded libraries.

    Parameters
    ----------
    path : Path
        The ``.fmu`` file.
    model_description
        Its fmpy model description.
    """

    def __init__(self, path: Path, model_description):
        self.path, self.model_description = path, model_description
        self.extractions: list[str] = []  # folders the FMU was extracted to, the current one last
        self.corrupted = False  # set when an instance returned fmi2Fatal
        self._idle: list = []  # slaves on the current extraction with no instance: loaded, reusable
        self._corrupt: set[str] = set()  # extractions whose binary returned fmi2Fatal
        self._lock = threading.Lock()

    @property
    def unzipdir(self) -> str:
        """Folder the FMU is extracted to: once, lazily, and afresh after an fmi2Fatal."""
        if not self.extractions or self.corrupted:
            import fmpy
            self.extractions.append(fmpy.extract(str(self.path)))
            self.corrupted = False
        return self.extractions[-1]

    def take(self, name: str, kind: str = "CoSimulation"):
        """An fmpy ``FMU2Slave`` (``FMU2Model`` for Model Exchange) on the current extraction, with no
        instance yet, for instance ``name``: one given back by :meth:`give_back` when there is one
        (its library loaded, its functions bound), else a new one, which loads the library."""
        from fmpy.fmi2 import FMU2Model, FMU2Slave
        from fmpy.fmi3 import FMU3Model, FMU3Slave

        unzipdir = self.unzipdir  # a fresh extraction after an fmi2Fatal, and then no idle slave
        if self.model_description.fmiVersion.startswith("3"):
            cls = FMU3Slave if kind == "CoSimulation" else FMU3Model
        else:
            cls = FMU2Slave if kind == "CoSimulation" else FMU2Model
        with self._lock:
            slave = next((s for s in self._idle if type(s) is cls), None)
            if slave is not None:
                self._idle.remove(slave)
        if slave is None:
            md = self.model_description
            iface = md.coSimulation if kind == "CoSimulation" else md.modelExchange
            return cls(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=iface.modelIdentifier,
                       instanceName=name)
        slave.instanceName = name
        return slave

    def give_back(self, slave) -> None:
        """Take back a slave whose instance was freed (or never made), for the next instance.

        Kept only while its extraction is the current, uncorrupted one, and only if the FMU does not
        declare ``canBeInstantiatedOnlyOncePerProcess``. One from an extraction an fmi2Fatal
        corrupted is dropped with no call into its library (unloading runs its code too); any other
        unloads its library.
        """
        slave.callbacks = None  # the finished instance's logger, kept alive by fmpy until now
        # A binary that may only be instantiated once per process may keep its state in globals:
        # it is unloaded, so the next instance starts from a freshly loaded library.
        md = self.model_description
        iface = md.coSimulation or md.modelExchange
        with self._lock:
            current = self.extractions[-1] if self.extractions else None
            if slave.unzipDirectory in self._corrupt:
                return
            if slave.unzipDirectory == current and not iface.canBeInstantiatedOnlyOncePerProcess:
                self._idle.append(slave)
                return
        slave.freeLibrary()

    def mark_corrupted(self, unzipdir: str) -> None:
        """After an fmi2Fatal on a binary from ``unzipdir``: no call goes into it again (FMI 2.0 §2.1.3),
        and the next instance loads a fresh extraction. The folder is removed now: nothing loads from it
        again (the library stays mapped), and an FMU kept open for a whole sweep would otherwise pile
        up one extraction per failing sample until the process ends."""
        with self._lock:
            self._corrupt.add(unzipdir)
            self.corrupted = True
            self._idle = [slave for slave in self._idle if slave.unzipDirectory != unzipdir]
        shutil.rmtree(unzipdir, ignore_errors=True)

    def close(self) -> None:
        """Unload the idle binaries and remove the extracted folders."""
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
