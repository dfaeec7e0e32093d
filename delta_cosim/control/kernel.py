"""The allocation-free evaluator of a compiled law: the co-simulation master's hot-loop object.

A :class:`LawKernel` owns one float64 NumPy array per input and output of the law Function and binds
them once to a CasADi ``FunctionBuffer`` over the compiled C (``casadi.external`` of the generated
library). Calling the kernel runs the C on those arrays: no argument conversion and no allocation
per call (about 0.1 µs of overhead on top of the law's arithmetic).

Write inputs in place (``kernel.theta[:] = theta``) and read outputs in place (``kernel.tau``); the
buffers cannot be rebound, because the compiled code holds their addresses.
"""
from __future__ import annotations

import numpy as np

from .codegen import CompiledFunction
from .signals import INPUT_NAMES, OUTPUT_NAMES


#: The inputs a run sets before its first call, adjacent in :data:`INPUT_NAMES`' order.
SETTINGS = tuple(INPUT_NAMES.index(name) for name in ("state", "gains", "nominal", "dt"))
assert SETTINGS == tuple(range(SETTINGS[0], SETTINGS[0] + 4))


def settings(state: np.ndarray, gains: np.ndarray, nominal: np.ndarray, dt: float) -> np.ndarray:
    """A run's law state at the start, gains, nominal model and dt as one vector, for :meth:`LawKernel.load`."""
    return np.concatenate((state, gains, nominal, (dt,)))


def _buffer(name: str) -> property:
    return property(lambda self: self._arrays[name], doc=f"the bound float64 buffer ``{name}``")


class LawKernel:
    """A compiled law with gains, nominal model and sample period fixed in its buffers.

    Attributes
    ----------
    theta, dtheta, theta_d, dtheta_d, ddtheta_d : numpy.ndarray, (3,)
        Input buffers: rad, rad/s, rad, rad/s, rad/s².
    state : numpy.ndarray, (state_size,)
        Controller state input; copy ``state_next`` into it after each call to advance the law.
    gains, nominal, dt : numpy.ndarray
        Set by :meth:`ControlLaw.compile`; may be rewritten in place between calls.
    tau, S, state_next : numpy.ndarray
        Output buffers: N·m, surface units, state units.
    library_path : pathlib.Path or None
        The compiled shared library (None when running the CasADi Function for want of a compiler).
    c_path : pathlib.Path
        The generated C source.
    """

    theta, dtheta, theta_d, dtheta_d, ddtheta_d, state, gains, nominal, dt = map(_buffer, INPUT_NAMES)
    tau, S, state_next = map(_buffer, OUTPUT_NAMES)

    def __init__(self, name: str, compiled: CompiledFunction, gains: np.ndarray, nominal: np.ndarray, dt: float):
        function = compiled.function
        self.name = name
        self.library_path = compiled.library_path
        self.c_path = compiled.c_path
        self._function = function  # the buffer refers into it: keep it alive
        self._buffer, self._eval = function.buffer()
        # Every buffer a slice of one block, so that :meth:`load` zeroes them all at once.
        sizes = [function.nnz_in(i) for i in range(len(INPUT_NAMES))]
        sizes += [function.nnz_out(i) for i in range(len(OUTPUT_NAMES))]
        self._block = np.zeros(sum(sizes))
        ends = np.cumsum(sizes)
        self._arrays = {port: self._block[end - size:end]
                        for port, size, end in zip(INPUT_NAMES + OUTPUT_NAMES, sizes, ends)}
        for i, port in enumerate(INPUT_NAMES):
            self._buffer.set_arg(i, memoryview(self._arrays[port]))
        for i, port in enumerate(OUTPUT_NAMES):
            self._buffer.set_res(i, memoryview(self._arrays[port]))
        # The inputs :func:`settings` gathers, adjacent in the block in this order.
        self._settings = slice(ends[SETTINGS[0]] - sizes[SETTINGS[0]], ends[SETTINGS[-1]])
        self.load(settings(np.zeros(self.state.size), gains, nominal, dt))

    def load(self, values: np.ndarray) -> None:
        """Make this kernel as :meth:`ControlLaw.compile` makes a new one, starting from the state, with
        the gains, nominal model and dt of ``values`` (:func:`settings`): every other buffer zero
        again, in two writes to the block, in place (the addresses stay, so a compiled loop bound to
        them stays bound)."""
        self._block.fill(0.0)
        self._block[self._settings] = values

    def __call__(self) -> None:
        """Evaluate the law on the input buffers into the output buffers (allocates nothing)."""
        self._eval()

    def __repr__(self) -> str:
        where = self.library_path or "CasADi Function (no compiler)"
        return f"LawKernel({self.name!r}, {where})"
