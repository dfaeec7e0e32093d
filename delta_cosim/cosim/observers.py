"""Observers: they watch the loop and never change it. The recorder, the limit check, progress."""
from __future__ import annotations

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
    """

    def __init__(self, n_rows: int, y: np.ndarray, tau: np.ndarray, S: np.ndarray):
        self._y_live, self._tau_live, self._S_live = y, tau, S
        self.y = np.full((n_rows, y.size), np.nan)
        self.tau = np.full((n_rows, 3), np.nan)
        self.S = np.full((n_rows, 3), np.nan)
        self.count = 0  # rows written: the record's length if the run stops early

    def observe(self, n: int) -> None:
        """Store step ``n``."""
        self.y[n] = self._y_live
        self.tau[n] = self._tau_live
        self.S[n] = self._S_live
        self.count = n + 1


class LimitCheck:
    """Stops the run when |θ| or |θ̇| exceeds its limit or any output is not finite.

    Parameters
    ----------
    limits : delta_cosim.scenario.schema.Limits
        θ limit (rad) and θ̇ limit (rad/s).
    n_outputs : int
        Size of the plant output vector (6, or 9 with platform position).
    h : float
        Communication step, s, to name the time in the message.
    """

    def __init__(self, limits, n_outputs: int, h: float):
        self._bound = np.full(n_outputs, np.inf)  # inf: only finiteness is checked (positions)
        self._bound[:3], self._bound[3:6] = limits.theta, limits.omega
        self._abs = np.empty(n_outputs)
        self._ok = np.empty(n_outputs, dtype=bool)
        self._h = h

    def check(self, n: int, y: np.ndarray) -> None:
        """Raise :class:`DivergenceError` if ``y`` at step ``n`` is out of bounds (NaN included)."""
        np.abs(y, out=self._abs)
        np.less_equal(self._abs, self._bound, out=self._ok)  # False for NaN, so NaN fails too
        if not self._ok.all():
            i = int(np.argmin(self._ok))
            signal = ("theta", "omega", "p")[min(i // 3, 2)]
            limit = f" exceeds the limit {self._bound[i]:g}" if np.isfinite(self._bound[i]) else " is not finite"
            raise DivergenceError(f"the plant diverged at t = {n * self._h:.6g} s: |{signal}[{i % 3 + 1}]| ="
                                  f" {self._abs[i]:.4g}{limit} (simulation.limits)")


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
