"""Observers: they watch the loop and never change it. The recorder, the limit check, progress."""
from __future__ import annotations

from functools import lru_cache

import numpy as np

from ..errors import DeltaCosimError


class DivergenceError(DeltaCosimError):
    """The plant state left the scenario's limits or became non-finite (the record so far is kept)."""


class Recorder:
    """Copies each step's plant outputs, torque command and surface into preallocated arrays.

    Parameters
    ----------
    n_rows : int
        Steps in the run, t = 0 included.
    y, tau, S : ndarray
        The live buffers to copy from: plant outputs (θ, θ̇ and possibly p), the law's τ (N·m) and S.
    force_tau : ndarray, optional
        The live Jᵀ(θ)·F of a platform force (N·m), when the run has one.
    joint_errors : bool
        Also hold tables ``e`` and ``de`` for the joint errors e = θd − θ and ė = θ̇d − θ̇ (rad,
        rad/s), which the compiled loop writes with each row; the Python loop leaves them to
        :func:`.master.make_record`, which computes them after the run (``e`` is then None).
    """

    #: The tables, in their order in the one block that holds them (``force_tau``, ``e`` and ``de``
    #: only when the run has them).
    TABLES = ("y", "tau", "S", "force_tau", "e", "de")

    def __init__(self, n_rows: int, y: np.ndarray, tau: np.ndarray, S: np.ndarray, force_tau: np.ndarray | None = None,
                 joint_errors: bool = False):
        self._y_live, self._tau_live, self._S_live, self._force_live = y, tau, S, force_tau
        widths = {"y": y.size, "tau": 3, "S": 3, "force_tau": 3 if force_tau is not None else 0,
                  "e": 3 if joint_errors else 0, "de": 3 if joint_errors else 0}
        # One uninitialised block, each table a C-contiguous slice of it: the compiled loop gets every
        # table's address from the block's (one NumPy address look-up, not six). Only the first
        # ``count`` rows, each written whole before count passes it, are ever read (the limit check, the record).
        self._block = np.empty(n_rows * sum(widths.values()))
        base, offset = self._block.ctypes.data, 0
        #: Each table's address, for the compiled loop (None for a table the run does not have).
        self.addresses: dict[str, int | None] = {}
        for name in self.TABLES:
            width = widths[name]
            table = self._block[offset:offset + n_rows * width].reshape(n_rows, width) if width else None
            setattr(self, name, table)
            self.addresses[name] = base + 8 * offset if width else None
            offset += n_rows * width
        self.count = 0  # rows written: the record's length if the run stops early
        self._outputs: tuple | None = None  # (layout, each mapped output's view of all rows of y)

    @property
    def live(self) -> tuple:
        """The buffers it copies from (y, τ, S, the platform force's τ or None), as given."""
        return self._y_live, self._tau_live, self._S_live, self._force_live

    def outputs(self, layout, n: int) -> dict[str, np.ndarray]:
        """Each output of ``layout`` (:attr:`~delta_cosim.fmi.PlantLayout.signal_slices`) as a view of
        the first ``n`` rows of :attr:`y` (a new dict; the views of all the rows are made once per layout,
        so a complete run's record takes them as they are)."""
        kept = self._outputs
        if kept is None or kept[0] is not layout:
            kept = self._outputs = (layout, {name: self.y[:, where] for name, where in layout.signal_slices.items()})
        return dict(kept[1]) if n == len(self.y) else {name: view[:n] for name, view in kept[1].items()}

    def observe(self, n: int) -> None:
        """Store step ``n``."""
        # Slice assignment: about half the cost of np.copyto for rows this short.
        self.y[n] = self._y_live
        self.tau[n] = self._tau_live
        self.S[n] = self._S_live
        if self.force_tau is not None:
            self.force_tau[n] = self._force_live
        self.count = n + 1


class LimitCheck:
    """Stops the run when |θ| or |θ̇| exceeds its limit or any output is not finite.

    It checks the recorder's rows in blocks (vectorised, every ``block`` steps and at the end)
    rather than every step, which keeps it off the per-step cost; the message still names the first
    step out of bounds, and the record is cut just after it.

    Parameters
    ----------
    limits : delta_cosim.scenario.schema.Limits
        θ limit (rad) and θ̇ limit (rad/s).
    recorder : Recorder
        Whose rows are checked.
    h : float
        Communication step, s, to name the time in the message.
    layout : delta_cosim.fmi.PlantLayout
        Where θ and θ̇ are among the recorded outputs, and the FMU variable behind each one.
    block : int
        Steps between checks.
    """

    #: The bounded outputs, by layout name, which is also their field of ``simulation.limits``.
    LIMITED = ("theta", "omega")

    def __init__(self, limits, recorder: Recorder, h: float, layout, block: int = 64):
        values = tuple(getattr(limits, name) for name in self.LIMITED)
        last = _last_bounds[0]  # the runs of a sweep share one layout: spare hashing it each time
        if last is None or last[0] is not layout or last[1] != values:
            last = _last_bounds[0] = (layout, values, _bounds(layout, *values))
        self.bound, self._limit_of, self._names = last[2]
        self._recorder, self._h, self.block, self._checked = recorder, h, block, 0

    def check(self) -> None:
        """Check the rows recorded since the last call; raise :class:`DivergenceError` on a bad one."""
        rec = self._recorder
        rows = np.abs(rec.y[self._checked:rec.count])
        ok = np.all(rows <= self.bound, axis=1)  # False for NaN, so NaN fails too
        if ok.all():
            self._checked = rec.count
            return
        n = self._checked + int(np.argmin(ok))
        i = int(np.argmin(rows[n - self._checked] <= self.bound))
        rec.count = n + 1
        value, bound = abs(rec.y[n, i]), self.bound[i]
        if np.isfinite(bound):
            limit = f" exceeds the limit {bound:g} (simulation.limits.{self._limit_of[i]})"
        else:
            limit = " is not finite"
        raise DivergenceError(f"the plant diverged at t = {n * self._h:.6g} s: |{self._names[i]}| = {value:.4g}{limit}")

    def observe(self, n: int) -> None:
        """Check every ``block`` steps."""
        if n % self.block == 0:
            self.check()


#: The layout, limits and :func:`_bounds` of the last :class:`LimitCheck` made.
_last_bounds: list = [None]


@lru_cache(maxsize=16)
def _bounds(layout, *limits: float) -> tuple[np.ndarray, tuple[str, ...], tuple[str, ...]]:
    """:class:`LimitCheck`'s bound of each output of ``layout`` (read-only; inf: only finiteness is
    checked, as for positions), the ``simulation.limits`` field behind each, and the outputs' names;
    ``limits`` are those of :attr:`LimitCheck.LIMITED`, in order."""
    bound = np.full(layout.n_out, np.inf)
    limit_of = [""] * layout.n_out
    for name, limit in zip(LimitCheck.LIMITED, limits):
        bound[layout[name].slice] = limit
        limit_of[layout[name].slice] = [name] * len(layout[name].names)
    bound.flags.writeable = False
    return bound, tuple(limit_of), tuple(layout.output_names)


class Progress:
    """Advances a progress bar every ``every`` steps; ``bar`` has ``update(k)`` (tqdm does)."""

    def __init__(self, bar, n_steps: int, updates: int = 200):
        self.bar, self.every, self._done = bar, max(1, n_steps // updates), 0

    def observe(self, n: int) -> None:
        """Report progress at step ``n``."""
        if n % self.every == 0 and n:
            self.bar.update(n - self._done)
            self._done = n

    def finish(self, n: int) -> None:
        """Bring the bar to step ``n`` (the last one run)."""
        if n > self._done:
            self.bar.update(n - self._done)
            self._done = n
