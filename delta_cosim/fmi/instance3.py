"""One FMI 3.0 Co-Simulation instance behind the same interface as an FMI 2.0 :class:`.Instance`.

The FMI 3.0 calls differ from FMI 2.0's in their arguments only where this importer is concerned:
``fmi3GetFloat64``/``fmi3SetFloat64`` take the number of values as well, ``fmi3DoStep`` reports
events, termination and early return through four more pointers, the start time goes to
``fmi3EnterInitializationMode`` and the logger receives formatted text. So a plant that is FMI 3.0
is instantiated, read, written and stepped here, by name and in the hot loop, with the same port
maps and layouts; the compiled loop calls the FMI 3.0 functions by their own signatures
(``c_handles()["fmi3"]``).
"""
from __future__ import annotations

import ctypes

import numpy as np

from .description import PlantError
from .instance import WARNING, Instance


def instance_type(fmu) -> type:
    """The instance class for ``fmu``: :class:`Instance3` for FMI 3.0, else :class:`.Instance`."""
    return Instance3 if fmu.model_description.fmiVersion.startswith("3") else Instance


#: The FMI 3.0 function of each FMI 2.0 call the compiled loop names when it reports a failure.
FMI3_CALLS = {"fmi2GetReal": "fmi3GetFloat64", "fmi2SetReal": "fmi3SetFloat64", "fmi2DoStep": "fmi3DoStep"}


class Instance3(Instance):
    """An FMI 3.0 Co-Simulation instance (see :class:`.Instance` for the parameters and attributes)."""

    def raise_status(self, call: str, status: int, t: float | None) -> None:
        super().raise_status(FMI3_CALLS.get(call, call), status, t)

    def _instantiate(self, start_time: float) -> None:
        from fmpy.fmi3 import fmi3Error

        def log(env, status, category, message):
            self._log(int(status), (category or b"").decode("utf-8", "replace"),
                      (message or b"").decode("utf-8", "replace"))

        if self.kind != "CoSimulation":
            raise PlantError(f"{self.source.path.name}: FMI 3.0 plants are driven in Co-Simulation")
        self._fmi3_error = fmi3Error
        self._start_time = start_time
        self.fmu.instantiate(logMessage=log)

    def initialize(self) -> None:
        self.fmu.enterInitializationMode(startTime=self._start_time)
        self.fmu.exitInitializationMode()

    def set(self, **values) -> None:
        for name, value in values.items():
            var = self.variables[name]
            if var.type == "Real":
                self.fmu.setFloat64([var.valueReference], [float(value)])
            elif var.type == "Integer":
                self.fmu.setInt32([var.valueReference], [int(value)])
            elif var.type == "Boolean":
                self.fmu.setBoolean([var.valueReference], [bool(value)])
            else:
                raise PlantError(f"{self.source.path.name}: variable {name!r} is a {var.type}; only Float64, Int32"
                                 " and Boolean variables can be set from a number")

    def get(self, *names) -> np.ndarray:
        return np.array(self.fmu.getFloat64(self.vr(names)))

    def step(self, h: float) -> None:
        t = self.time
        self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        if h != self._h:
            self._t0, self._n, self._h = t, 0, h
        self._n += 1

    def _prototypes(self, lib) -> None:
        ptr = ctypes.c_void_p
        exchange = ctypes.CFUNCTYPE(ctypes.c_int, ptr, ptr, ctypes.c_size_t, ptr, ctypes.c_size_t)
        self._get_real = exchange(("fmi3GetFloat64", lib))
        self._set_real = exchange(("fmi3SetFloat64", lib))
        self._do_step = ctypes.CFUNCTYPE(ctypes.c_int, ptr, ctypes.c_double, ctypes.c_double, ctypes.c_bool,
                                         ptr, ptr, ptr, ptr)(("fmi3DoStep", lib))
        self._flags = (ctypes.c_bool * 3)()  # fmi3DoStep's event, terminate and early-return answers
        self._last_time = ctypes.c_double()
        self._flag_addresses = [ctypes.addressof(self._flags) + k * ctypes.sizeof(ctypes.c_bool) for k in range(3)]

    def c_handles(self) -> dict:
        return {**super().c_handles(), "fmi3": 1}

    def read(self, t: float | None = None) -> int:
        status = self._get_real(self._c, self._vr_out, self._n_out, self._y, self._n_out)
        if status > WARNING:
            self.raise_status("fmi3GetFloat64", status, t)
        return status

    def write(self, t: float | None = None) -> int:
        status = self._set_real(self._c, self._vr_in, self._n_in, self._u, self._n_in)
        if status > WARNING:
            self.raise_status("fmi3SetFloat64", status, t)
        return status

    def do_step(self, t: float, h: float) -> int:
        event, terminate, early = self._flag_addresses
        status = self._do_step(self._c, t, h, True, event, terminate, early, ctypes.addressof(self._last_time))
        if status > WARNING:
            self.raise_status("fmi3DoStep", status, t)
        return status

    def set_tunable(self, refs: tuple, values: tuple, names: str, t: float) -> int:
        vr, value = (ctypes.c_uint * len(refs))(*refs), (ctypes.c_double * len(values))(*values)
        status = self._set_real(self._c, ctypes.addressof(vr), len(refs), ctypes.addressof(value), len(values))
        if status > WARNING:
            self.raise_status(f"fmi3SetFloat64 of tunable {names}", status, t)
        return status

    @staticmethod
    def _free(slave) -> None:
        slave.fmi3FreeInstance(slave.component)
