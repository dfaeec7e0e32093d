"""What one co-simulated controller run records: the data contract between the master, the metrics,
the report writers and the sweeps."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: Per-step signals, each an (N, 3) array, in the order they are written to CSV.
#: θ, θd, e in rad; θ̇, θ̇d, ė in rad/s; τ in N·m; S in the law's surface unit (N·m for PD-SMC/PD-ASMC,
#: rad/s for ISMC); ``p`` and ``p_d`` in m, base frame {B}. With disturbances also ``tau_dist``, the
#: disturbance torque applied to the plant input (N·m), and ``force``, the force on the platform (N, {B}).
SIGNALS = ("theta", "dtheta", "theta_d", "dtheta_d", "e", "de", "tau", "S", "p", "p_d", "tau_dist", "force")


@dataclass
class RunRecord:
    """The recorded time series of one controller on one plant.

    Attributes
    ----------
    controller : str
        The controller's name in the scenario (for example ``"PD-ASMC"``).
    law : str
        The control law's registry name (for example ``"pd-asmc"``).
    t : ndarray, shape (N,)
        Sample times, s (``t[n] = n·h``).
    signals : dict of str to ndarray, shape (N, 3)
        One array per name in :data:`SIGNALS`: θ, θ̇, θd, θ̇d, e = θd − θ, ė, τ, S (zeros for laws
        without a sliding surface), platform position p and its reference p_d; with disturbances
        ``tau_dist`` and ``force``.
    status : str
        ``"complete"``, or ``"incomplete"`` when the run stopped early (FMU error, divergence, Ctrl-C).
    message : str
        Why the run is incomplete; empty when complete.
    has_surface : bool
        Whether ``S`` is a sliding surface (False for PID, whose S is zeros).
    extra : dict
        Run metadata set by the master: ``engine`` (``"c"`` or ``"python"``), ``wall_time_s`` (s),
        ``interrupted`` (True after Ctrl-C).
    """

    controller: str
    law: str
    t: np.ndarray
    signals: dict[str, np.ndarray]
    status: str = "complete"
    message: str = ""
    has_surface: bool = True
    extra: dict = field(default_factory=dict)

    def __getattr__(self, name: str) -> np.ndarray:
        # record.theta etc. read from ``signals``; only called when normal lookup fails.
        signals = self.__dict__.get("signals", {})
        if name in signals:
            return signals[name]
        raise AttributeError(name)

    @property
    def complete(self) -> bool:
        """True when the run reached its final time."""
        return self.status == "complete"
