"""A small driver for one FMU instance over fmpy's low-level API, by variable name.

Used by ``fmu check`` (smoke step) and the FMU tests; the co-simulation master has its own,
allocation-free adapter for the hot loop.
"""
from __future__ import annotations

import functools
from pathlib import Path

import numpy as np


def _callbacks(logger):
    """FMI callbacks whose logger calls ``logger(status, category, message)`` with a formatted message."""
    from ctypes import byref

    from fmpy import calloc, free
    from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                           fmi2CallbackLoggerTYPE)
    from fmpy.logging import addLoggerProxy

    def log(env, name, status, category, message):
        logger(status, category.decode(), message.decode())

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(log)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    # fmpy's C proxy formats the printf-style message before Python sees it.
    addLoggerProxy(byref(callbacks))
    _KEEP_ALIVE.append((callbacks, log))
    return callbacks


#: ctypes callbacks must outlive every instance that may call them; they are tiny, so keep them all.
_KEEP_ALIVE: list = []


@functools.lru_cache(maxsize=16)
def _unpacked(path: str, mtime_ns: int):
    """(model description, unzip directory) of an FMU, extracted once per file version."""
    import atexit
    import shutil

    from fmpy import extract, read_model_description

    unzipdir = extract(path)
    atexit.register(shutil.rmtree, unzipdir, ignore_errors=True)  # the libraries stay loaded until exit
    return read_model_description(path), unzipdir


def unpacked(path) -> tuple:
    """(fmpy model description, unzip directory) of the FMU at ``path``, extracted once per file
    version in this process; the directory is removed at exit."""
    path = Path(path).resolve()
    return _unpacked(str(path), path.stat().st_mtime_ns)


class FmuInstance:
    """One instantiated FMU, initialized with the given parameters (by name).

    Parameters
    ----------
    path : path
        The ``.fmu`` file.
    parameters : dict, optional
        Start values by variable name, set before initialization (Integers for Integer variables).
    kind : {"CoSimulation", "ModelExchange"}
    start_time : float
        Time at initialization, s.
    logger : callable, optional
        ``logger(status, category, message)`` receives the FMU's log messages (default: fmpy prints them).
        fmpy's C proxy that formats them is one per process, so the logger given last receives the
        messages of every instance in the process.
    initialize : bool
        Enter and exit initialization mode now (False leaves the instance in Instantiated state).
    instance_name : str
        The FMI instance name, passed to fmi2Instantiate.
    """

    def __init__(self, path, parameters=None, kind="CoSimulation", start_time=0.0, initialize=True,
                 instance_name="instance", logger=None):
        from fmpy.fmi2 import FMU2Model, FMU2Slave

        self.md, unzipdir = unpacked(path)
        self.variables = {v.name: v for v in self.md.modelVariables}
        cls, iface = (FMU2Slave, self.md.coSimulation) if kind == "CoSimulation" else (FMU2Model, self.md.modelExchange)
        self.fmu = cls(guid=self.md.guid, unzipDirectory=unzipdir, modelIdentifier=iface.modelIdentifier,
                       instanceName=instance_name)
        self.fmu.instantiate(callbacks=_callbacks(logger) if logger else None)
        self.time = start_time
        self.fmu.setupExperiment(startTime=start_time)
        self.set(**(parameters or {}))
        if initialize:
            self.initialize()

    def initialize(self):
        """Enter and exit initialization mode (the FMU computes its consistent start here)."""
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def vr(self, names):
        """Value references of the named variables."""
        return [self.variables[n].valueReference for n in names]

    def set(self, **values):
        """Set variables by name; Integer variables take ints."""
        for name, value in values.items():
            var = self.variables[name]
            if var.type == "Integer":
                self.fmu.setInteger([var.valueReference], [int(value)])
            else:
                self.fmu.setReal([var.valueReference], [float(value)])

    def set_vector(self, name, values):
        """Set ``name[1]``, ``name[2]``, ... from an array."""
        self.set(**{f"{name}[{k + 1}]": v for k, v in enumerate(np.ravel(values))})

    def get(self, *names) -> np.ndarray:
        """Real values of the named variables, in order."""
        return np.array(self.fmu.getReal(self.vr(names)))

    def vector(self, name, n=3) -> np.ndarray:
        """``name[1..n]`` as an array."""
        return self.get(*(f"{name}[{k + 1}]" for k in range(n)))

    def step(self, h):
        """One communication step of ``h`` seconds (Co-Simulation); time counts from the FMU's own."""
        self.fmu.doStep(currentCommunicationPoint=self.time, communicationStepSize=h)
        self.time += h

    def close(self):
        """Terminate and free the instance."""
        try:
            self.fmu.terminate()
        finally:
            self.fmu.freeInstance()
