"""What a co-simulated run records: the data contract between the master, the metrics, the report
writers, saved run folders and the sweeps."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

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
    optional: bool = False  # recorded only when the plant layout maps it (disturbances: when there are any)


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
    Signal("tau_dist", "N·m", "disturbance torque added to the plant input (joint torques and Jᵀ(θ)·F)",
           optional=True),
    Signal("force", "N", "force on the platform, base frame {B}", per_axis=True, optional=True),
)}
#: The signals every record holds.
REQUIRED_SIGNALS = tuple(name for name, signal in SIGNALS.items() if not signal.optional)
#: Unit of each exported series, as headers and files write it (ASCII: N·m is ``N*m``): time and
#: every signal (S in the law's surface unit).
UNITS = {"t": "s", **{name: signal.unit.replace("·", "*") for name, signal in SIGNALS.items()}}


def column_unit(column: str) -> str:
    """Unit of a :meth:`RunRecord.columns` name (``theta_2`` → ``rad``)."""
    return UNITS[column if column in UNITS else column.rsplit("_", 1)[0]]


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
        optional ones of :data:`SIGNALS` the plant layout maps (v) and, with disturbances,
        ``tau_dist`` and ``force``. Guaranteed: float64, shape (N, 3), the three values of a row
        adjacent (element stride 8 bytes). Not guaranteed: C-contiguity (a record the master makes
        holds θ, θ̇, p and v as views of its table of plant outputs, rows 8·(outputs) bytes apart)
        nor writability (θd, θ̇d, p_d, the disturbance tables and the zeros of S without a surface
        are views of arrays shared by every run of a set-up, read-only). Read them as they are;
        copy (``np.ascontiguousarray``, ``.copy()``) before writing into one or handing it to code
        that needs contiguous rows.
    status : str
        ``"complete"``, or ``"incomplete"`` when the run stopped early (FMU error, divergence, Ctrl-C).
    message : str
        Why the run is incomplete; empty when complete.
    has_surface : bool
        Whether ``S`` is a sliding surface (False for PID, whose S is zeros).
    extra : dict
        Run metadata set by the master: ``engine`` (``"c"`` or ``"python"``), ``wall_time_s`` (the
        plant instance's start, the step loop and the recorder, s), ``stepping_cpu_s`` (the CPU time
        of the step loop alone, s), ``interrupted`` ("Ctrl-C" or "SIGTERM" when one stopped the run).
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

    def window(self, start: float, end: float) -> "RunRecord":
        """The samples with ``start <= t <= end`` (s) as a record of their own (the run's extras
        that are time series, e.g. ``disturbance``, cut the same way)."""
        keep = (self.t >= start) & (self.t <= end)
        extra = {k: v[keep] if isinstance(v, np.ndarray) and len(v) == len(self.t) else v for k, v in self.extra.items()}
        return RunRecord(self.controller, self.law, self.t[keep], {k: v[keep] for k, v in self.signals.items()},
                         self.status, self.message, self.has_surface, extra)

    def columns(self) -> dict[str, np.ndarray]:
        """The record as named 1-D columns in CSV order: ``t``, ``theta_1``, …, ``p_d_3``.

        A three-channel signal ``name`` gives ``name_1``, ``name_2``, ``name_3`` (joints 1–3, or the
        x, y, z axes of {B} for ``p`` and ``p_d``).
        """
        cols = {"t": np.asarray(self.t)}
        for name in SIGNALS:
            if name in self.signals:
                cols.update({f"{name}_{j + 1}": self.signals[name][:, j] for j in range(3)})
        return cols

    def to_dataframe(self):
        """The record as a pandas DataFrame, one column per :meth:`columns` entry (SI units, listed in
        ``DataFrame.attrs["units"]``); needs pandas (``pip install "delta-cosim[dataframe]"``)."""
        from .extras import require

        pd = require("pandas")

        frame = pd.DataFrame(self.columns())
        frame.attrs.update(controller=self.controller, law=self.law, status=self.status,
                           units={c: column_unit(c) for c in frame.columns})
        return frame


@dataclass
class RunResult:
    """A run: what :func:`delta_cosim.cosim.run` produced, or :func:`delta_cosim.load_run` read back.

    Attributes
    ----------
    records : list of RunRecord
        One per controller run, in scenario order (a Ctrl-C leaves the remaining ones out).
    metrics : dict
        ``compute_metrics`` output per controller name (as stored in ``summary.json`` when loaded:
        non-finite numbers read back as None).
    metadata : dict
        As written to ``summary.json``.
    out_dir : Path
        The run folder.
    paths : list of Path
        Every file written (empty for a loaded run).
    scenario : dict or None
        The scenario as run (``Scenario.model_dump(mode="json")``).
    """

    records: list[RunRecord]
    metrics: dict
    metadata: dict
    out_dir: Path
    paths: list[Path] = field(default_factory=list)
    scenario: dict | None = None

    @property
    def status(self) -> str:
        """``"complete"`` when every selected controller ran to the end."""
        return self.metadata["status"]

    @property
    def interrupted(self) -> str | None:
        """What stopped the run, ``"Ctrl-C"`` or ``"SIGTERM"``; None when nothing did."""
        return next((r.extra["interrupted"] for r in self.records if r.extra.get("interrupted")), None)

    def record(self, controller: str) -> RunRecord:
        """The record of the controller named ``controller``."""
        for rec in self.records:
            if rec.controller == controller:
                return rec
        raise KeyError(f"no controller {controller!r} in this run; it has {', '.join(self.controllers)}")

    @property
    def controllers(self) -> list[str]:
        """The controller names, in run order."""
        return [rec.controller for rec in self.records]

    def to_dataframe(self, controller: str):
        """:meth:`RunRecord.to_dataframe` of one controller's record."""
        return self.record(controller).to_dataframe()
