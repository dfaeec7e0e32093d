"""Manipulators: what happens to signals between the plant and the controller, per step.

- :class:`SensorModel` turns the plant's true θ, θ̇ into what the controller measures (encoder
  quantization, Gaussian noise with a seed). The record keeps the true values.
- :class:`DisturbanceSchedule` adds scenario joint torques and platform forces (pulses, steps,
  sines) to the plant input; a platform force becomes joint torques Jᵀ(θ)·F (:mod:`.platform_force`).
- :class:`PlantEventSchedule` changes tunable plant parameters mid-run (a payload picked up).

All precompute per-step tables before the loop (the noise as standard normal draws, scaled as they
are used), so the loop only indexes, scales and copies.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .normal import standard_normal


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

    Attributes
    ----------
    draws : ndarray, shape (n_updates, 6)
        Standard normal draws of each update, θ's three then θ̇'s (zeros without noise): the noise of
        update k is ``draws[k, :3] * noise_std`` and ``draws[k, 3:] * velocity_noise_std``, which the
        compiled loop computes as it goes and :attr:`theta_noise` and :attr:`omega_noise` tabulate.
    draws_address : int
        The address of :attr:`draws`' data.
    """

    def __init__(self, sensors, n_updates: int):
        self.quantum = 2 * math.pi / sensors.encoder_counts_per_rev if sensors.encoder_counts_per_rev else 0.0
        self.noise_std, self.velocity_noise_std = float(sensors.noise_std), float(sensors.velocity_noise_std)
        # Drawn for θ and θ̇ together so a zero std on one does not shift the other's sequence.
        if sensors.noise_std > 0 or sensors.velocity_noise_std > 0:
            # NumPy's default_rng(seed).standard_normal, the same bits, compiled (a third of the time).
            self.draws = standard_normal(sensors.seed, (n_updates, 6))
        else:
            self.draws = np.zeros((n_updates, 6))
        self.draws_address = self.draws.ctypes.data  # for the compiled loop, read while the table is at hand

    @cached_property
    def theta_noise(self) -> np.ndarray:
        """nθ of every update, rad, (n_updates, 3)."""
        return self._scaled(self.draws[:, :3], self.noise_std)

    @cached_property
    def omega_noise(self) -> np.ndarray:
        """nω of every update, rad/s, (n_updates, 3)."""
        return self._scaled(self.draws[:, 3:], self.velocity_noise_std)

    def _scaled(self, draws: np.ndarray, std: float) -> np.ndarray:
        table = draws * std
        table.flags.writeable = self.draws.flags.writeable
        return table

    def frozen(self) -> "SensorModel":
        """This model with its draws read-only, so that the runs sharing it cannot alter them."""
        self.draws.flags.writeable = False
        return self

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
    """Joint torques and platform forces on the plant input, tabulated per communication step.

    Parameters
    ----------
    events : list of delta_cosim.scenario.Disturbance
        Pulses, steps and sines, each on a joint (N·m) or on the platform (N, {B}); they add. Start
        and end snap to the nearest step; a sine is value·sin(2πf(t_n − t_0) + phase) at each
        step t_n of its window, t_0 its snapped start.
    n_steps : int
        Number of communication steps in the run.
    h : float
        Communication step, s.

    Attributes
    ----------
    torque : ndarray, shape (n_steps + 1, 3)
        Joint disturbance torque held over step n (N·m).
    force : ndarray, shape (n_steps + 1, 3), or None
        Force on the platform held over step n (N, {B}); None without platform forces.
    edges : ndarray of bool, shape (n_steps + 1,)
        Steps where the plant input must be rewritten: where a pulse or step begins or ends, every
        step of a sine, and every step of a platform force (its Jᵀ(θ) changes as the robot moves).
    """

    def __init__(self, events, n_steps: int, h: float):
        self.torque = np.zeros((n_steps + 1, 3))
        self.force = np.zeros((n_steps + 1, 3)) if any(ev.on_platform for ev in events) else None
        self.edges = np.zeros(n_steps + 1, dtype=bool)
        for ev in events:
            start = min(n_steps + 1, int(round(ev.time / h)))
            end = n_steps + 1 if ev.duration is None else int(round((ev.time + ev.duration) / h))
            stop = min(n_steps + 1, max(start + 1, end))
            if ev.shape == "sine":
                steps = np.arange(start, stop)
                weight = np.sin(2 * math.pi * ev.frequency * (steps - start) * h + ev.phase)
            else:
                weight = np.ones(stop - start)
            if ev.on_platform:
                self.force[start:stop] += weight[:, None] * np.asarray(ev.force, dtype=float)
            else:
                self.torque[start:stop, ev.joint - 1] += ev.value * weight
            if ev.shape == "sine" or ev.on_platform:
                self.edges[start:stop] = True
            for edge in (start, stop):
                if edge <= n_steps:
                    self.edges[edge] = True

    @property
    def edge_bytes(self) -> np.ndarray:
        """:attr:`edges` as one byte per step (the compiled loop's ``unsigned char``); made once when
        the schedule is :meth:`frozen`, else afresh (the table may still change)."""
        if self.edges.flags.writeable:
            return self.edges.astype(np.uint8)
        if getattr(self, "_edge_bytes", None) is None:
            self._edge_bytes = self.edges.astype(np.uint8)
            self._edge_bytes.flags.writeable = False
        return self._edge_bytes

    def frozen(self) -> "DisturbanceSchedule":
        """This schedule with its tables read-only, so that the runs sharing it cannot alter it."""
        for table in (self.torque, self.force, self.edges):
            if table is not None:
                table.flags.writeable = False
        return self


def disturbance_metadata(events, n_steps: int, h: float) -> list[dict]:
    """The disturbances as the run metadata records them: what, where, shape, and the snapped times (s)."""
    out = []
    for ev in events:
        start = min(n_steps, int(round(ev.time / h)))
        end = None if ev.duration is None else min(n_steps, max(start + 1, int(round((ev.time + ev.duration) / h))))
        item = {"shape": ev.shape, "start_s": start * h, "end_s": None if end is None else end * h}
        item |= {"force_N": list(ev.force)} if ev.on_platform else {"joint": ev.joint, "value_Nm": ev.value}
        if ev.shape == "sine":
            item |= {"frequency_Hz": ev.frequency, "phase_rad": ev.phase}
        out.append(item)
    return out


def disturbance_text(item: dict) -> str:
    """One disturbance of the metadata in words: ``force (0, 0, -5) N on the platform, step from t = 2 s``."""
    if "force_N" in item:
        what = "force (" + ", ".join(f"{v:g}" for v in item["force_N"]) + ") N on the platform"
    else:
        what = f"{item['value_Nm']:g} N·m on joint {item['joint']}"
    if item["shape"] == "sine":
        what = f"sine of amplitude {what} at {item['frequency_Hz']:g} Hz"
    until = "" if item["end_s"] is None else f" to {item['end_s']:g} s"
    return f"{what}, {item['shape']} from t = {item['start_s']:g} s{until}"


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
