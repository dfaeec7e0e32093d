"""Manipulators: what happens to signals between the plant and the controller, per step.

- :class:`SensorModel` turns the plant's true θ, θ̇ into what the controller measures (encoder
  quantization, Gaussian noise with a seed). The record keeps the true values.
- :class:`DisturbanceSchedule` adds scenario torque pulses to the plant input.
- :class:`PlantEventSchedule` changes tunable plant parameters mid-run (a payload picked up).

All precompute per-step tables before the loop, so the loop only indexes and copies.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


class SensorModel:
    """Measurement effects: θm = q·round(θ/q) + nθ, θ̇m = θ̇ + nω.

    Parameters
    ----------
    sensors : delta_cosim.scenario.Sensors
        Encoder counts per revolution (q = 2π/counts, rad), noise standard deviations (rad, rad/s)
        and the seed. The same seed gives every controller the same noise sequence, so controllers
        are compared on equal terms.
    n_updates : int
        Number of controller updates in the run (one noise sample per update and joint).
    """

    def __init__(self, sensors, n_updates: int):
        self.quantum = 2 * math.pi / sensors.encoder_counts_per_rev if sensors.encoder_counts_per_rev else 0.0
        rng = np.random.default_rng(sensors.seed)
        noisy = sensors.noise_std > 0 or sensors.velocity_noise_std > 0
        # Drawn for θ and θ̇ together so a zero std on one does not shift the other's sequence.
        draws = rng.standard_normal((n_updates, 6)) if noisy else np.zeros((n_updates, 6))
        self.theta_noise = np.ascontiguousarray(draws[:, :3] * sensors.noise_std)
        self.omega_noise = np.ascontiguousarray(draws[:, 3:] * sensors.velocity_noise_std)

    def measure(self, k: int, theta, omega, theta_out, omega_out) -> None:
        """Write the measurement of update ``k`` into ``theta_out``, ``omega_out`` (no allocation)."""
        if self.quantum:
            np.divide(theta, self.quantum, out=theta_out)
            np.rint(theta_out, out=theta_out)
            np.multiply(theta_out, self.quantum, out=theta_out)
            np.add(theta_out, self.theta_noise[k], out=theta_out)
        else:
            np.add(theta, self.theta_noise[k], out=theta_out)
        np.add(omega, self.omega_noise[k], out=omega_out)


class DisturbanceSchedule:
    """Torque pulses on the plant input, tabulated per communication step.

    Parameters
    ----------
    events : list of delta_cosim.scenario.Disturbance
        ``value`` N·m on joint ``joint`` (1..3) from ``time`` for ``duration`` s; overlapping pulses add.
    n_steps : int
        Number of communication steps in the run.
    h : float
        Communication step, s. Event edges snap to the nearest step.

    Attributes
    ----------
    torque : ndarray, shape (n_steps + 1, 3)
        Disturbance torque held over step n (N·m).
    edges : ndarray of bool, shape (n_steps + 1,)
        Steps where the disturbance changes, so the plant input must be rewritten.
    """

    def __init__(self, events, n_steps: int, h: float):
        self.torque = np.zeros((n_steps + 1, 3))
        self.edges = np.zeros(n_steps + 1, dtype=bool)
        for ev in events:
            start = min(n_steps + 1, int(round(ev.time / h)))
            stop = min(n_steps + 1, max(start + 1, int(round((ev.time + ev.duration) / h))))
            self.torque[start:stop, ev.joint - 1] += ev.value
            for edge in (start, stop):
                if edge <= n_steps:
                    self.edges[edge] = True


@dataclass(frozen=True)
class ParameterChange:
    """One plant event resolved against the FMU (:func:`delta_cosim.cosim.preparation.build_plant_events`).

    Attributes
    ----------
    step : int
        The change applies at step n = round(time / h), before the FMU steps from t_n = n·h.
    name : str
        The FMU parameter (tunable, Real).
    vr : int
        Its value reference.
    value : float
        Its new value, in the parameter's unit.
    before : float or None
        Its value until then (scenario, earlier event or the FMU's start value), for the metadata.
    """

    step: int
    name: str
    vr: int
    value: float
    before: float | None

    def as_dict(self, h: float) -> dict:
        """The change as the run metadata records it (``time_s`` is the snapped n·h)."""
        return {"time_s": self.step * h, "step": self.step, "parameter": self.name, "value": self.value,
                "before": self.before}


class PlantEventSchedule:
    """Tunable plant-parameter changes, tabulated by step for the loops.

    Parameters
    ----------
    changes : sequence of ParameterChange
        In any order; changes at the same step keep their order (the last one of a name wins).

    Attributes
    ----------
    at : dict of int to (tuple of int, tuple of float, str)
        Step → value references, values and their names (for messages), for one ``fmi2SetReal``
        call before the FMU steps from that step's time.
    """

    def __init__(self, changes=()):
        self.changes = tuple(sorted(changes, key=lambda c: c.step))  # sorted() is stable
        grouped: dict[int, list[ParameterChange]] = {}
        for change in self.changes:
            grouped.setdefault(change.step, []).append(change)
        self.at = {n: (tuple(c.vr for c in cs), tuple(c.value for c in cs), ", ".join(c.name for c in cs))
                   for n, cs in grouped.items()}

    @property
    def steps(self) -> list[int]:
        """The steps with a change, ascending."""
        return sorted(self.at)

    def __bool__(self) -> bool:
        return bool(self.changes)
