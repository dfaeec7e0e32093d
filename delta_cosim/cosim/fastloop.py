"""The compiled master loop: :func:`master.step_loop`'s algorithm in C (``fastloop.c``).

The Python loop costs about 7 µs per step, nearly all of it interpreter overhead (three ctypes calls,
the law kernel call, a dozen small array copies); the FMU's own step is about 1.2 µs. The C loop calls
the same FMU function pointers and the same compiled law (through CasADi's C calling convention,
on the kernel's own buffers), with every table built here in Python, so it produces bit-identical
records. It runs in chunks so progress bars move; a chunk
also ends at each plant-event step, where Python sets the tunable parameters (the same
``Instance.set_tunable`` call as the Python loop's, at the same point of the step), so the C
loop knows nothing of events. A SIGINT or SIGTERM stops C at the next step with every row
before it kept (``cosim_watch_signals`` in ``fastloop.c``), and Python's handler then runs as it
would in the Python loop: Ctrl-C (and the CLI's SIGTERM) raise, another handler lets C go on.

It is used when a C compiler is available and the law was compiled to a library; otherwise the
Python loop runs. The library is built once and cached by the hash of its source.
"""
from __future__ import annotations

import ctypes
import threading
from functools import lru_cache
from pathlib import Path

import numpy as np

from ..errors import DeltaCosimError

SOURCE = Path(__file__).with_name("fastloop.c")
#: Steps per call into C: a few ms of work on our FMUs (about 1 µs a step), so progress bars move.
CHUNK = 2048
#: Which call failed, as ``fastloop.c`` reports it.
GET_REAL, SET_REAL, DO_STEP, LIMIT, LAW, STOPPED = 1, 2, 3, 4, 5, 6

_p, _d = ctypes.c_void_p, ctypes.c_double


class Loop(ctypes.Structure):
    """Mirror of ``Loop`` in ``fastloop.c`` (same field order and types)."""

    _fields_ = [
        ("component", _p), ("get_real", _p), ("set_real", _p), ("do_step", _p),
        ("vr_out", _p), ("vr_in", _p), ("n_out", ctypes.c_long), ("i_theta", ctypes.c_long), ("i_omega", ctypes.c_long),
        ("law", _p), ("arg", _p), ("res", _p), ("iw", _p), ("w", _p), ("state_size", ctypes.c_long),
        ("h", _d), ("ratio", ctypes.c_long), ("n_steps", ctypes.c_long),
        ("ref_theta", _p), ("ref_dtheta", _p), ("ref_ddtheta", _p),
        ("disturbance", _p), ("edges", _p), ("noise_theta", _p), ("noise_omega", _p),
        ("quantum", _d), ("bound", _p), ("u", _p), ("rec_y", _p), ("rec_tau", _p), ("rec_S", _p),
        ("count", ctypes.c_long), ("failed", ctypes.c_int), ("status", ctypes.c_int), ("where", ctypes.c_long),
    ]


@lru_cache(maxsize=1)
def library() -> ctypes.CDLL | None:
    """The compiled loop (built on first use, cached on disk), or None without a working compiler."""
    # Built and cached exactly as the control laws are: same compiler, flags and atomic replace.
    from ..control.codegen import load_c_source

    lib = load_c_source("fastloop", SOURCE)
    if lib is None:
        return None  # no compiler, or it failed: the Python loop runs
    lib.cosim_run.argtypes = [ctypes.POINTER(Loop), ctypes.c_long, ctypes.c_long]
    lib.cosim_run.restype = ctypes.c_int
    lib.cosim_watch_signals.argtypes = [ctypes.c_int]
    lib.cosim_watch_signals.restype = ctypes.c_int
    return lib


def _address(array: np.ndarray | None) -> int | None:
    return None if array is None else array.ctypes.data


class FastLoop:
    """One run of the compiled loop over a plant instance, a controller stage and a recorder.

    Parameters
    ----------
    lib : ctypes.CDLL
        From :func:`library`.
    plant : delta_cosim.fmi.Instance
        Bound to the plant layout, which says where θ and θ̇ are in its outputs.
    stage : ControllerStage
        Its kernel (whose ``library_path`` must be set), sensors and reference tables are used.
    law : ControlLaw
        For the C symbol name of the compiled law.
    disturbance : DisturbanceSchedule
    recorder : Recorder
        The C loop writes its rows.
    limits : LimitCheck
        Its bounds are checked every step; its message reports a violation.
    grid : Grid
    events : PlantEventSchedule, optional
        Tunable-parameter changes, set from Python at the start of their steps.
    """

    def __init__(self, lib, plant, stage, law, disturbance, recorder, limits, grid, events=None):
        kernel, sensors = stage.kernel, stage.sensors
        self._lib, self._plant, self._limits, self._recorder, self._grid = lib, plant, limits, recorder, grid
        self._changes = events.at if events else {}
        law_lib = ctypes.CDLL(str(kernel.library_path))
        function = getattr(law_lib, law.c_name)
        sizes = [ctypes.c_longlong() for _ in range(4)]
        getattr(law_lib, law.c_name + "_work")(*[ctypes.byref(size) for size in sizes])
        n_arg, n_res, n_iw, n_w = (max(1, size.value) for size in sizes)
        inputs = [kernel.theta, kernel.dtheta, kernel.theta_d, kernel.dtheta_d, kernel.ddtheta_d,
                  kernel.state, kernel.gains, kernel.nominal, kernel.dt]
        outputs = [kernel.tau, kernel.S, kernel.state_next]
        arg = (_p * max(n_arg, len(inputs)))(*[a.ctypes.data for a in inputs])
        res = (_p * max(n_res, len(outputs)))(*[a.ctypes.data for a in outputs])
        iw, w = np.zeros(n_iw, dtype=np.int64), np.zeros(n_w)
        edges = disturbance.edges.astype(np.uint8)
        refs = stage.references()
        # Everything C points into must outlive the loop.
        self._keep = [law_lib, function, arg, res, iw, w, edges, refs]
        handles = plant.c_handles()
        self.loop = Loop(
            law=ctypes.cast(function, _p).value, arg=ctypes.addressof(arg), res=ctypes.addressof(res),
            iw=iw.ctypes.data, w=w.ctypes.data, state_size=kernel.state.size,
            h=grid.h, ratio=grid.ratio, n_steps=grid.n_steps,
            ref_theta=refs[0].ctypes.data, ref_dtheta=refs[1].ctypes.data, ref_ddtheta=refs[2].ctypes.data,
            disturbance=disturbance.torque.ctypes.data, edges=edges.ctypes.data,
            noise_theta=_address(sensors.theta_noise) if sensors else None,
            noise_omega=_address(sensors.omega_noise) if sensors else None,
            quantum=sensors.quantum if sensors else 0.0, bound=limits.bound.ctypes.data,
            rec_y=recorder.y.ctypes.data, rec_tau=recorder.tau.ctypes.data, rec_S=recorder.S.ctypes.data,
            i_theta=plant.layout.theta.start, i_omega=plant.layout.omega.start, **handles)

    def run(self, progress=None) -> None:
        """Run the whole grid in chunks; raise what the Python loop would raise, after the same rows."""
        last, changes = self._grid.n_steps, self._changes
        bounds = sorted({*range(0, last + 1, CHUNK), *changes, last + 1})  # chunk starts, and the end
        # Python runs signal handlers in the main thread only: elsewhere (a Dask worker) C is not stopped.
        watch = threading.current_thread() is threading.main_thread()
        if watch:
            self._lib.cosim_watch_signals(1)
        try:
            for n0, n1 in zip(bounds, bounds[1:]):
                if n0 in changes:  # plant events, before the FMU steps from t_n0 (as in step_loop)
                    self._plant.set_tunable(*changes[n0], n0 * self._grid.h)
                self._steps(n0, n1)
                if progress is not None:
                    progress.finish(n1 - 1)
        finally:
            if watch:
                self._lib.cosim_watch_signals(0)

    def _steps(self, n0: int, n1: int) -> None:
        """Steps ``n0 .. n1 - 1`` in C, resumed where a signal whose handler did not raise stopped it."""
        n = n0
        while n < n1:
            try:
                failed = self._lib.cosim_run(ctypes.byref(self.loop), n, n1)
            finally:  # a handler's KeyboardInterrupt comes as the call returns: the rows are kept
                self._recorder.count = self.loop.count
            if failed == STOPPED:
                n = self.loop.where
            elif failed:
                self._raise(failed)
            else:
                n = n1

    def _raise(self, failed: int) -> None:
        loop = self.loop
        if failed == LIMIT:
            self._limits.check()  # raises DivergenceError naming the first bad step, as in Python
        if failed == LAW:
            raise DeltaCosimError(f"the control law failed (status {loop.status}) at t = {loop.where * self._grid.h:.6g} s")
        call = {GET_REAL: "fmi2GetReal", SET_REAL: "fmi2SetReal", DO_STEP: "fmi2DoStep"}[failed]
        self._plant.raise_status(call, loop.status, loop.where * self._grid.h)
