"""The compiled master loop: :func:`master.step_loop`'s algorithm in C (``fastloop.c``).

The Python loop costs about 7 µs per step, nearly all of it interpreter overhead (three ctypes calls,
the law kernel call, a dozen small array copies); the FMU's own step is about 1.2 µs. The C loop calls
the same FMU function pointers and the same compiled law (through CasADi's C calling convention,
on the kernel's own buffers), with every table built here in Python, so it produces bit-identical
records. With a progress bar it runs in chunks so the bar moves; a chunk (or, without a bar, the
one call over the grid) also ends at each plant-event step, where Python sets the tunable
parameters (the same ``Instance.set_tunable`` call as the Python loop's, at the same point of the
step), so the C loop knows nothing of events. A SIGINT or SIGTERM stops C at the next step with every row
before it kept (``cosim_watch_signals`` in ``fastloop.c``), and Python's handler then runs as it
would in the Python loop: Ctrl-C (and the CLI's SIGTERM) raise, another handler lets C go on.

It is used when a C compiler is available and the law was compiled to a library; otherwise the
Python loop runs. The library is built once and cached by the hash of its source.
"""
from __future__ import annotations

import ctypes
import threading
import weakref
from functools import lru_cache
from pathlib import Path

import numpy as np

from ..errors import DeltaCosimError

SOURCE = Path(__file__).with_name("fastloop.c")
#: Steps per call into C with a progress bar: a few ms of work on our FMUs (about 1 µs a step), so
#: the bar moves.
CHUNK = 2048

_p, _d, _l = ctypes.c_void_p, ctypes.c_double, ctypes.c_long


class Loop(ctypes.Structure):
    """Mirror of ``Loop`` in ``fastloop.c``; :func:`check_mirror` holds it against the C at load."""

    _fields_ = [
        ("component", _p), ("get_real", _p), ("set_real", _p), ("do_step", _p),
        ("vr_out", _p), ("vr_in", _p), ("n_out", _l), ("n_in", _l), ("i_theta", _l), ("i_omega", _l),
        ("law", _p), ("arg", _p), ("res", _p), ("iw", _p), ("w", _p),
        ("theta", _p), ("dtheta", _p), ("theta_d", _p), ("dtheta_d", _p), ("ddtheta_d", _p), ("state", _p),
        ("tau", _p), ("S", _p), ("state_next", _p), ("applied", _p), ("jacobi", ctypes.c_int), ("fmi3", ctypes.c_int),
        ("state_size", _l),
        ("h", _d), ("ratio", _l), ("n_steps", _l),
        ("ref_theta", _p), ("ref_dtheta", _p), ("ref_ddtheta", _p),
        ("disturbance", _p), ("edges", _p), ("draws", _p), ("noise_std", _d), ("velocity_noise_std", _d),
        ("quantum", _d), ("bound", _p), ("u", _p), ("rec_y", _p), ("rec_tau", _p), ("rec_S", _p), ("rec_e", _p),
        ("rec_de", _p),
        ("count", _l), ("failed", ctypes.c_int), ("status", ctypes.c_int), ("where", _l),
        ("force_fn", _p), ("force_arg", _p), ("force_res", _p), ("force_iw", _p), ("force_w", _p),
        ("force_theta", _p), ("force_in", _p), ("force_tau", _p), ("force", _p), ("rec_force_tau", _p),
    ]


#: The kernel buffers the C loop writes (law inputs) and reads (law outputs), by Loop field.
LAW_BUFFERS = ("theta", "dtheta", "theta_d", "dtheta_d", "ddtheta_d", "state", "tau", "S", "state_next")


def c_layout(lib) -> tuple[int, dict[str, int]]:
    """``sizeof(Loop)`` and each field's offset as the compiled ``fastloop.c`` has them."""
    from ..native import struct_layout
    return struct_layout(lib.cosim_field, lib.cosim_loop_size)


def check_mirror(lib) -> None:
    """Refuse a ``Loop`` mirror that disagrees with the C struct (a mismatch would corrupt memory).

    Raises
    ------
    RuntimeError
        Naming the size or the fields that differ: a bug in this package, not in the input.
    """
    from ..native import check_struct_mirror
    check_struct_mirror(Loop, lib.cosim_field, lib.cosim_loop_size, "fastloop.py's Loop (fastloop.c)")


@lru_cache(maxsize=1)
def library() -> ctypes.CDLL | None:
    """The compiled loop (built on first use, cached on disk, its struct checked against
    :class:`Loop`), or None without a working compiler."""
    # Cached beside the control laws it calls, built by the same compiler.
    from ..control.codegen import CFLAGS, cache_dir
    from ..native import load_library

    # No fused multiply-add: the noise's draw · std is rounded before it is added, as NumPy does.
    lib = load_library(cache_dir(), "fastloop", SOURCE, (*CFLAGS, "-ffp-contract=off"))
    if lib is None:
        return None  # no compiler, or it failed: the Python loop runs
    lib.cosim_field.argtypes = [_l, ctypes.POINTER(_l)]
    lib.cosim_field.restype = ctypes.c_char_p
    lib.cosim_loop_size.restype = _l
    lib.cosim_failure.argtypes = [ctypes.c_int]
    lib.cosim_failure.restype = ctypes.c_char_p
    check_mirror(lib)
    lib.cosim_run.argtypes = [ctypes.POINTER(Loop), _l, _l]
    lib.cosim_run.restype = ctypes.c_int
    lib.cosim_watch_signals.argtypes = [ctypes.c_int]
    lib.cosim_watch_signals.restype = ctypes.c_int
    return lib


def law_arguments(law_lib, c_name: str, kernel) -> tuple[list[int], list[int]]:
    """Addresses of the kernel's buffers in the order the compiled law declares its inputs and
    outputs (``<c_name>_name_in``/``_name_out`` of CasADi's generated C); any object with one
    buffer attribute per port name serves (a law kernel, a :class:`~.platform_force.PlatformForce`)."""
    for suffix in ("_n_in", "_n_out"):
        getattr(law_lib, c_name + suffix).restype = ctypes.c_longlong
    names = []
    for kind in ("in", "out"):
        name_of = getattr(law_lib, f"{c_name}_name_{kind}")
        name_of.argtypes, name_of.restype = [ctypes.c_longlong], ctypes.c_char_p
        count = getattr(law_lib, f"{c_name}_n_{kind}")()
        names.append([name_of(i).decode() for i in range(count)])
    return tuple([getattr(kernel, name).ctypes.data for name in group] for group in names)


def compiled_call(library_path, c_name: str, buffers) -> tuple[dict, tuple]:
    """The ``law``, ``arg``, ``res``, ``iw``, ``w`` Loop fields that call the CasADi-generated ``c_name``
    of ``library_path`` on the buffers of ``buffers`` (by port name, :func:`law_arguments`), and what
    must outlive the loop."""
    library = ctypes.CDLL(str(library_path))
    function = getattr(library, c_name)
    sizes = [ctypes.c_longlong() for _ in range(4)]
    getattr(library, c_name + "_work")(*[ctypes.byref(size) for size in sizes])
    n_arg, n_res, n_iw, n_w = (max(1, size.value) for size in sizes)
    inputs, outputs = law_arguments(library, c_name, buffers)
    arg, res = (_p * max(n_arg, len(inputs)))(*inputs), (_p * max(n_res, len(outputs)))(*outputs)
    iw, w = np.zeros(n_iw, dtype=np.int64), np.zeros(n_w)
    fields = {"law": ctypes.cast(function, _p).value, "arg": ctypes.addressof(arg), "res": ctypes.addressof(res),
              "iw": iw.ctypes.data, "w": w.ctypes.data}
    return fields, (library, function, arg, res, iw, w)


#: Each law kernel's :func:`compiled_call` binding, made on its first run and kept as long as the
#: kernel: its buffers never move (:meth:`LawKernel.load` rewrites them in place), so a kernel
#: reused from a :class:`~.setup_cache.SetupCache` pool is bound once.
_BINDINGS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_BINDINGS_LOCK = threading.Lock()


def law_binding(kernel, c_name: str) -> tuple[dict, tuple]:
    """The Loop fields that call the kernel's compiled law (:func:`compiled_call`) on its own buffers
    and point at them (:data:`LAW_BUFFERS`), and what must outlive the loop; made once per kernel."""
    with _BINDINGS_LOCK:
        bound = _BINDINGS.get(kernel)
    if bound is None or bound[0] != c_name:
        fields, keep = compiled_call(kernel.library_path, c_name, kernel)
        fields |= {name: getattr(kernel, name).ctypes.data for name in LAW_BUFFERS}
        bound = (c_name, (fields, keep))
        with _BINDINGS_LOCK:
            _BINDINGS[kernel] = bound
    return bound[1]


def _address(array: np.ndarray | None) -> int | None:
    return None if array is None else array.__array_interface__["data"][0]  # ``.ctypes.data``, without its helper object


#: The recorder tables the C loop writes, by :class:`~.observers.Recorder` name (Loop fields ``rec_<name>``).
RECORDED = ("y", "tau", "S", "e", "de")


def _nothing() -> None:
    return None


def kept_loop(lib, rig, law) -> "FastLoop":
    """The :class:`FastLoop` of a :class:`~.preparation.Rig` for its plant instance (``rig.plant``): the one
    it ran last if that was bound to the same law and layout, else a new one the rig keeps; the
    caller then points it at the run's tables (:meth:`FastLoop.bind`)."""
    loop = rig.loop
    if loop is None or loop.c_name != law.c_name or loop.layout is not rig.plant.layout:
        loop = rig.loop = FastLoop(lib, rig.plant, rig.kernel, law.c_name)
    return loop


class FastLoop:
    """The compiled loop bound to a law kernel and a plant instance, run after run (a
    :class:`~.preparation.Rig` keeps it, :func:`kept_loop`).

    A new one holds the fields that stay from run to run (the compiled law on the kernel's buffers,
    the plant's FMI functions and buffers); :meth:`bind` points it at one run's tables, re-pointing
    only those that are not the arrays of its last run, and :meth:`run` runs it.

    Parameters
    ----------
    lib : ctypes.CDLL
        From :func:`library`.
    plant : delta_cosim.fmi.Instance
        Bound to the plant layout, which says where θ and θ̇ are in its outputs; its FMI functions and
        buffers stay from :meth:`~delta_cosim.fmi.Instance.bind` on, so the loop points at them once.
    kernel : delta_cosim.control.kernel.LawKernel
        Whose ``library_path`` must be set; its buffers never move.
    c_name : str
        The C symbol name of the compiled law (:attr:`ControlLaw.c_name`).
    """

    def __init__(self, lib, plant, kernel, c_name: str):
        self._lib, self.kernel, self.c_name, self.layout = lib, kernel, c_name, plant.layout
        law_call, self._law_keep = law_binding(kernel, c_name)  # what C calls into must outlive the loop
        self.loop = Loop(**law_call, **plant.c_handles(), state_size=kernel.state.size,
                         i_theta=plant.layout.theta.start, i_omega=plant.layout.omega.start)
        self._tables: dict[str, object] = {}  # Loop field -> the array it points into, kept alive
        self._recorder_pointed = _nothing  # (a weak reference to) the recorder whose tables the rec_* fields point at
        self._scalars: tuple = ()  # the Loop's grid and sensor numbers, as bind() set them last
        self._plant = self._recorder = self._limits = self._grid = None  # the run's, from bind() to run()'s end

    def _point(self, field: str, array: np.ndarray | None, address: int | None = None) -> None:
        """Point Loop ``field`` at ``array`` (at ``address`` when the caller knows it), unless it does already."""
        if self._tables.get(field, False) is not array:
            setattr(self.loop, field, _address(array) if address is None else address)
            self._tables[field] = array

    def bind(self, plant, stage, disturbance, recorder, limits, grid, events=None, force=None) -> "FastLoop":
        """Point the loop at one run's tables and buffers; returns the loop.

        Parameters
        ----------
        plant : delta_cosim.fmi.Instance
            The instance the loop was made for (events are set and failures named through it).
        stage : ControllerStage
            Its kernel (the loop's), sensors and reference tables.
        disturbance : DisturbanceSchedule
        recorder : Recorder
            The C loop writes its rows, the joint errors among them (it must have ``e`` and ``de``).
        limits : LimitCheck
            Its bounds are checked every step; its message reports a violation.
        grid : Grid
        events : PlantEventSchedule, optional
            Tunable-parameter changes, set from Python at the start of their steps.
        force : PlatformForce, optional
            Jᵀ(θ)·F of a force on the platform, called from C on its own buffers.
        """
        sensors, loop = stage.sensors, self.loop
        self._plant, self._recorder, self._limits, self._grid = plant, recorder, limits, grid
        self._changes = events.at if events else {}
        theta_d, dtheta_d, ddtheta_d = stage.references()
        for field, array in (("ref_theta", theta_d), ("ref_dtheta", dtheta_d), ("ref_ddtheta", ddtheta_d),
                             ("disturbance", disturbance.torque), ("edges", disturbance.edge_bytes),
                             ("bound", limits.bound), ("applied", stage.applied)):
            self._point(field, array)
        if sensors is not None:  # a sample's own table, its address read when it was drawn
            self._point("draws", sensors.draws, sensors.draws_address)
        else:
            self._point("draws", None)
        if self._recorder_pointed() is not recorder:  # a rig's kept recorder (a measured run's) stays pointed at
            address = recorder.addresses
            loop.rec_y, loop.rec_tau, loop.rec_S, loop.rec_e, loop.rec_de = (address[table] for table in RECORDED)
            self._recorder_pointed = weakref.ref(recorder)
        scalars = (grid.h, grid.ratio, grid.n_steps, int(stage.jacobi), sensors.noise_std if sensors else 0.0,
                   sensors.velocity_noise_std if sensors else 0.0, sensors.quantum if sensors else 0.0)
        if scalars != self._scalars:  # a sweep's runs mostly share them
            (loop.h, loop.ratio, loop.n_steps, loop.jacobi, loop.noise_std, loop.velocity_noise_std,
             loop.quantum) = self._scalars = scalars
        loop.count = loop.failed = loop.status = loop.where = 0
        loop.force_fn = None
        if force is not None:  # J(θ)ᵀF of a platform force: the same convention, fields force_*
            force_call, self._tables["force_keep"] = compiled_call(force.library_path, force.c_name, force)
            for key, value in force_call.items():
                setattr(loop, "force_fn" if key == "law" else f"force_{key}", value)
            for field, array in (("force_theta", force.theta), ("force_in", force.force), ("force_tau", force.tau),
                                 ("force", force.table)):
                self._point(field, array)
            loop.rec_force_tau = recorder.addresses["force_tau"]
        return self

    def run(self, progress=None) -> None:
        """Run the whole grid (in chunks with a progress bar); raise what the Python loop would raise,
        after the same rows."""
        last, changes = self._grid.n_steps, self._changes
        # Chunks for a progress bar to move, ending at each plant event; else the whole grid in one call.
        starts = range(0, last + 1, CHUNK) if progress is not None else (0,)
        bounds = sorted({*starts, *changes, last + 1})  # chunk starts, and the end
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
            # The record is the caller's now: the kept loop holds none of this run's own objects
            # (the recorder only weakly, to know it again).
            self._plant = self._recorder = self._limits = self._grid = None

    def _steps(self, n0: int, n1: int) -> None:
        """Steps ``n0 .. n1 - 1`` in C, resumed where a signal whose handler did not raise stopped it."""
        n = n0
        while n < n1:
            try:
                failed = self._lib.cosim_run(ctypes.byref(self.loop), n, n1)
            finally:  # a handler's KeyboardInterrupt comes as the call returns: the rows are kept
                self._recorder.count = self.loop.count
            failure = self._lib.cosim_failure(failed).decode()
            if failure == "stopped":
                n = self.loop.where
            elif failure != "ok":
                self._raise(failure)
            else:
                n = n1

    def _raise(self, failure: str) -> None:
        loop = self.loop
        if failure == "limit":
            self._limits.check()  # raises DivergenceError naming the first bad step, as in Python
        if failure == "law":
            raise DeltaCosimError(f"the control law failed (status {loop.status}) at t = {loop.where * self._grid.h:.6g} s")
        self._plant.raise_status(failure, loop.status, loop.where * self._grid.h)  # the FMI call's name
