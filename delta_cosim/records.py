"""What one co-simulated controller run records: the data contract between the master, the metrics,
the report writers and the sweeps."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: The unit of S: the law's own (N·m for PD-SMC and PD-ASMC, rad/s for ISMC; ``law show`` says it).
SURFACE_UNIT = "surface"


@dataclass(frozen=True)
class Signal:
    """One per-step signal of a record: an (N, 3) array per joint (or per axis x, y, z of {B}).

    ``unit`` is a required field, so no signal exists without one.
    """

    name: str
    unit: str
    description: str
    per_axis: bool = False
    optional: bool = False  # recorded only when the plant layout maps it


#: Every signal a record may hold, by name, in the order they are written to CSV.
SIGNALS = {signal.name: signal for signal in (
    Signal("theta", "rad", "joint angles θ"),
    Signal("dtheta", "rad/s", "joint velocities θ̇"),
    Signal("theta_d", "rad", "reference joint angles θd"),
    Signal("dtheta_d", "rad/s", "reference joint velocities θ̇d"),
    Signal("e", "rad", "joint error e = θd − θ"),
    Signal("de", "rad/s", "joint velocity error ė = θ̇d − θ̇"),
    Signal("tau", "N·m", "joint torque command τ (before disturbances)"),
    Signal("S", SURFACE_UNIT, "sliding surface S (zeros for laws without one)"),
    Signal("p", "m", "platform position p, base frame {B}", per_axis=True),
    Signal("p_d", "m", "reference platform position p_d, base frame {B}", per_axis=True),
    Signal("v", "m/s", "platform velocity v, base frame {B}", per_axis=True, optional=True),
)}
#: The signals every record holds.
REQUIRED_SIGNALS = tuple(name for name, signal in SIGNALS.items() if not signal.optional)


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
        One array per name in :data:`REQUIRED_SIGNALS`: θ, θ̇, θd, θ̇d, e = θd − θ, ė, τ, S (zeros
        for laws without a sliding surface), platform position p and its reference p_d; and the
        optional ones of :data:`SIGNALS` the plant layout maps (v).
    status : str
        ``"complete"``, or ``"incomplete"`` when the run stopped early (FMU error, divergence, Ctrl-C).
    message : str
        Why the run is incomplete; empty when complete.
    has_surface : bool
        Whether ``S`` is a sliding surface (False for PID, whose S is zeros).
    extra : dict
        Run metadata set by the master: ``engine`` (``"c"`` or ``"python"``), ``wall_time_s`` (s),
        ``interrupted`` (True after Ctrl-C) and, with disturbances, ``disturbance`` ((N, 3), N·m).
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
