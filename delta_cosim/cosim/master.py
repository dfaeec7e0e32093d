"""The co-simulation master: one controller against one plant FMU, in lockstep on a fixed grid.

Each step n (t = n·h) reads as manipulators → algorithm → observers: plant events due at step n set
tunable FMU parameters (the FMU then steps from t_n with them); read the plant outputs; every
``ratio`` steps the sensors turn them into measurements and the compiled law computes τ, which is
then held (zero-order hold); disturbances add to the plant input (joint torques, and Jᵀ(θ)·F of a
force on the platform at the true θ); the observers record; the FMU advances by h. Recording is an
observer, so the stepping knows nothing of what is kept. A Model Exchange plant's step is the
master's integrator (:mod:`delta_cosim.fmi.model_exchange`) behind the same interface.

:func:`step_loop` is the reference implementation, readable on one screen. ``delta-cosim run`` uses
its compiled twin (:mod:`.fastloop`, ``fastloop.c``) when a C compiler exists: the same algorithm
on the same FMU pointers and compiled law, bit-identical records, without the interpreter's ~6 µs
per step.
"""
from __future__ import annotations

import math
import time
from functools import lru_cache

import numpy as np

from ..errors import DeltaCosimError, Terminated, interruption
from ..records import RunRecord
from . import fastloop
from .manipulators import DisturbanceSchedule, PlantEventSchedule, SensorModel
from .observers import LimitCheck, Progress, Recorder
from .platform_force import PlatformForce
from .preparation import Grid, Prepared, prepare


class ControllerStage:
    """Sensors plus a compiled law kernel: measurement and reference in, τ and S out (in place).

    Parameters
    ----------
    kernel : delta_cosim.control.kernel.LawKernel
        The compiled law, its gains, nominal model and dt already bound.
    reference : TrajectorySample
        θd, θ̇d, θ̈d at every step of the grid.
    sensors : SensorModel or None
        Measurement effects; None passes the true plant values through.
    plant : delta_cosim.fmi.Instance
        The plant instance: its live output buffer ``y``, read through its layout's θ and θ̇ slices.
    coupling : {"gauss-seidel", "jacobi"}
        What the plant receives: ``applied`` is the τ of this update (Gauss–Seidel: ``applied`` is
        ``tau`` itself) or of the previous one (Jacobi, as a fixed-step FMI master such as libcosim
        couples a controller FMU: it reads each FMU's outputs after all have stepped; the first
        update's τ goes to the plant from t_0, as that master's initialisation passes it on).
    """

    def __init__(self, kernel, reference, sensors: SensorModel | None, plant, coupling: str = "gauss-seidel"):
        self.kernel, self.sensors, self.reference, self.coupling = kernel, sensors, reference, coupling
        self.tau, self.S = kernel.tau, kernel.S
        self.jacobi = coupling == "jacobi"
        self.applied = self.tau.copy() if self.jacobi else self.tau
        self.layout = layout = plant.layout
        self._theta, self._omega = plant.y[layout.theta.slice], plant.y[layout.omega.slice]  # views, bound once
        self._in = (kernel.theta, kernel.dtheta, kernel.theta_d, kernel.dtheta_d, kernel.ddtheta_d)
        self._state, self._state_next = kernel.state, kernel.state_next
        self._theta_d = np.ascontiguousarray(reference.theta)
        self._dtheta_d = np.ascontiguousarray(reference.dtheta)
        self._ddtheta_d = np.ascontiguousarray(reference.ddtheta)
        self._stateful = kernel.state.size > 0

    def references(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """θd, θ̇d, θ̈d at every step (contiguous (N, 3) arrays)."""
        return self._theta_d, self._dtheta_d, self._ddtheta_d

    def update(self, k: int, n: int) -> None:
        """Controller update ``k`` at step ``n``: measure, set the references, run the law, advance its state."""
        theta, dtheta, theta_d, dtheta_d, ddtheta_d = self._in
        if self.sensors is None:
            theta[:] = self._theta  # slice assignment: the cheapest copy of 3 floats numpy offers
            dtheta[:] = self._omega
        else:
            self.sensors.measure(k, self._theta, self._omega, theta, dtheta)
        theta_d[:] = self._theta_d[n]
        dtheta_d[:] = self._dtheta_d[n]
        ddtheta_d[:] = self._ddtheta_d[n]
        if self.jacobi and k:
            self.applied[:] = self.tau  # Jacobi: the plant gets the previous update's τ
        self.kernel()
        if self._stateful:
            self._state[:] = self._state_next  # the law is stateless: the run holds its state
        if self.jacobi and not k:
            self.applied[:] = self.tau  # the first update's τ drives the plant from t_0


def rig_stage(rig, plant, reference, sensors: SensorModel | None, coupling: str) -> ControllerStage:
    """The :class:`ControllerStage` of ``rig``'s kernel on ``plant``: the one of its last run if that was
    on the same instance (its outputs bound the same way), reference and coupling, with ``sensors``
    put in, else a new one the rig keeps (and its compiled loop, bound to the old instance, dropped)."""
    stage = rig.stage
    if (stage is None or rig.plant is not plant or stage.layout is not plant.layout or stage.reference is not reference
            or stage.coupling != coupling):
        stage = rig.stage = ControllerStage(rig.kernel, reference, sensors, plant, coupling)
        if rig.plant is not plant:
            rig.plant, rig.loop = plant, None
    stage.sensors = sensors
    return stage


def rig_recorder(rig, n_rows: int, y, tau, S, force_tau, joint_errors: bool) -> Recorder:
    """A :class:`Recorder` (its arguments) for a run whose record is measured and dropped: ``rig``'s
    last one, emptied, if it has the same tables on the same live buffers, else a new one the rig keeps."""
    kept = rig.recorder
    if (kept is None or kept.y.shape != (n_rows, y.size) or (kept.e is not None) != joint_errors
            or any(old is not new for old, new in zip(kept.live, (y, tau, S, force_tau)))):
        kept = rig.recorder = Recorder(n_rows, y, tau, S, force_tau, joint_errors)
    kept.count = 0
    return kept


def step_loop(plant, controller: ControllerStage, disturbance: DisturbanceSchedule, observers: tuple,
              grid: Grid, events: PlantEventSchedule | None = None, force: PlatformForce | None = None) -> None:
    """Run the grid: the whole master algorithm. Raises on plant failure or divergence."""
    h, ratio, last = grid.h, grid.ratio, grid.n_steps
    torque, edges, u, theta = disturbance.torque, disturbance.edges, plant.u, plant.y[plant.layout.theta.slice]
    changes = events.at if events else {}
    for n in range(last + 1):
        t = n * h                                        # t_n = n·h, never accumulated
        if n in changes:
            plant.set_tunable(*changes[n], t)            # plant events: tunable parameters, from t_n on
        plant.read(t)                                    # y(t_n)
        update = n % ratio == 0
        if update:
            controller.update(n // ratio, n)             # sensors → law → τ, held until the next update
        if update or edges[n]:
            np.add(controller.applied, torque[n], out=u)  # plant input = τ (as coupled) + joint disturbances
            if force is not None:
                force.add(n, theta, u)                   # + Jᵀ(θ_n)·F_n, a force on the platform
            plant.write(t)
        for observe in observers:                        # recorder, limit check, progress
            observe(n)
        if n < last:
            plant.do_step(t, h)                          # FMU: [t_n, t_n + h]


def run_controller(prep: Prepared, index: int, progress=None, engine: str = "auto", measure=None):
    """Co-simulate controller ``index`` of a prepared scenario and return its record.

    Parameters
    ----------
    prep : Prepared
        From :func:`delta_cosim.cosim.preparation.prepare`.
    index : int
        Which of the scenario's controllers.
    progress : callable, optional
        ``progress(total_steps, description)`` → bar with ``update(k)`` and ``close()``.
    engine : {"auto", "c", "python"}
        ``"python"`` runs :func:`step_loop`; ``"c"`` its compiled twin (:mod:`.fastloop`, same
        records, several times faster); ``"auto"`` takes C when a compiler and a compiled law exist.
    measure : callable, optional
        For a caller that keeps only numbers of the record (a sweep's metrics row): the run records
        into tables its law's rig keeps for the next run, and what ``measure(record)`` returns is
        returned instead of the record, which must not outlive the call (the next run overwrites it).

    Returns
    -------
    RunRecord
        A plant error, divergence or Ctrl-C ends the run early: the record then holds the steps
        done, with ``status="incomplete"`` and the reason in ``message`` (Ctrl-C or SIGTERM also set
        ``extra["interrupted"]``).
    """
    scenario, grid = prep.scenario, prep.grid
    ctl, law = scenario.controllers[index], prep.laws[index]
    with prep.rig(index) as rig:
        kernel = rig.kernel
        disturbance = prep.disturbance
        force = PlatformForce(prep.geometry, disturbance.force) if disturbance.force is not None else None
        compiled = kernel.library_path is not None and (force is None or force.library_path is not None)
        lib = fastloop.library() if engine != "python" and compiled else None
        if engine == "c" and lib is None:
            raise DeltaCosimError("engine 'c': the compiled master loop needs a C compiler ($CC or gcc) that builds it and"
                                  " the law; install gcc, or use --engine python (or auto)")
        status, message = "complete", ""
        extra = {"engine": "c" if lib else "python", "coupling": scenario.simulation.coupling,
                 "gains": prep.gain_values(index),
                 "start": {"mode": ctl.start, "initial_state": list(prep.start_lists[index])},
                 "windows": prep.window_lists,
                 "settling_band": scenario.metrics.settling_band}
        start = time.perf_counter()
        with prep.instance(ctl.name) as plant:
            stage = rig_stage(rig, plant, prep.reference, prep.sensors, scenario.simulation.coupling)
            # τ as the plant receives it (with Jacobi coupling the previous update's)
            tables = (grid.n_steps + 1, plant.y, stage.applied, stage.S, None if force is None else force.tau, lib is not None)
            recorder = rig_recorder(rig, *tables) if measure is not None else Recorder(*tables)
            limits = LimitCheck(scenario.simulation.limits, recorder, grid.h, prep.layout)
            bar = Progress(progress(grid.n_steps, ctl.name), grid.n_steps) if progress else None
            stepping = None  # this thread's CPU time when the step loop began, s
            try:
                if lib is not None:
                    loop = fastloop.kept_loop(lib, rig, law).bind(plant, stage, disturbance, recorder, limits, grid,
                                                                  prep.events, force)
                    stepping = time.thread_time()
                    loop.run(bar)
                else:
                    observers = (recorder.observe, limits.observe) + ((bar.observe,) if bar else ())
                    stepping = time.thread_time()
                    try:
                        step_loop(plant, stage, disturbance, observers, grid, prep.events, force)
                    finally:
                        # The rows after the last block check: a divergence there came before any plant
                        # error it caused, and is reported instead (as the C loop, which checks every step).
                        limits.check()
            except DeltaCosimError as exc:
                status, message = "incomplete", f"controller {ctl.name}: {exc}"
            except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM through the CLI's handler
                status, message = "incomplete", f"controller {ctl.name}: {stopped_at(interruption(exc), recorder.count, grid.h)}"
                extra["interrupted"] = interruption(exc)
            finally:
                extra["stepping_cpu_s"] = math.nan if stepping is None else time.thread_time() - stepping
                if bar:
                    bar.finish(max(0, recorder.count - 1))
                    bar.bar.close()
        extra["wall_time_s"] = time.perf_counter() - start
        record = make_record(prep, ctl.name, law, recorder, status, message, extra, disturbance)
        if measure is not None:
            return measure(record)  # while this run holds the rig, whose tables the record is on
    return record


def stopped_at(how: str, count: int, h: float) -> str:
    """``interrupted (Ctrl-C) at t = ... s``: the time of the last of the ``count`` rows recorded."""
    return f"interrupted ({how}) " + (f"at t = {(count - 1) * h:.6g} s, the last step recorded" if count
                                      else "before the first step")


def make_record(prep: Prepared, name: str, law, recorder: Recorder, status: str, message: str,
                extra: dict, disturbance: DisturbanceSchedule | None = None) -> RunRecord:
    """Turn the recorder's arrays (first ``recorder.count`` rows) into a :class:`RunRecord`.

    Each plant output is read through its slice of the layout. p is the plant's position output
    when the port map has one, else forward kinematics of θ; further mapped outputs (v) are
    recorded under their own names. With disturbances, ``tau_dist`` is the disturbance torque applied
    at each step (joint torques plus Jᵀ(θ)·F of platform forces, N·m) and ``force`` the platform
    force (N, {B}). The joint errors e = θd − θ and ė are the compiled loop's (written with each
    row, :class:`.observers.Recorder`), else computed here by the same subtraction. Nothing is
    copied that need not be: the plant outputs are views of the recorder's table (rows strided) and
    the reference's signals the shared, read-only reference's tables, as the :class:`RunRecord`
    contract allows (a complete run takes every table as it is, a run stopped early their first rows).
    """
    n, ref, rows = recorder.count, prep.reference, len(recorder.y)

    def head(table):  # its first n rows: a table of n rows as it is (a complete run's), without a view of it
        return table if len(table) == n else table[:n]

    outputs = recorder.outputs(prep.layout, n)
    theta, dtheta = outputs.pop("theta"), outputs.pop("omega")
    p = outputs.pop("p") if "p" in outputs else forward_kinematics_or_nan(prep.geometry, theta)
    if recorder.e is not None:  # the compiled loop's, written with each row
        e, de = head(recorder.e), head(recorder.de)
    else:
        e, de = ref.theta[:n] - theta, ref.dtheta[:n] - dtheta
    signals = {
        "theta": theta, "dtheta": dtheta, "theta_d": head(ref.theta), "dtheta_d": head(ref.dtheta),
        "e": e, "de": de, "tau": head(recorder.tau),
        "S": head(recorder.S if law.has_surface else zeros(rows)), "p": p, "p_d": head(ref.p), **outputs,
    }
    if prep.scenario.disturbances and disturbance is not None:
        applied = head(disturbance.torque) if recorder.force_tau is None else disturbance.torque[:n] + recorder.force_tau[:n]
        signals["tau_dist"] = applied
        signals["force"] = head(disturbance.force if disturbance.force is not None else zeros(rows))
    return RunRecord(controller=name, law=law.name, t=head(prep.grid.t), signals=signals, status=status,
                     message=message, has_surface=law.has_surface, extra=extra)


@lru_cache(maxsize=4)
def zeros(n_rows: int) -> np.ndarray:
    """A read-only (n_rows, 3) table of zeros, shared by the records that need one (S of a law without a
    surface, the force of a run without platform forces)."""
    table = np.zeros((n_rows, 3))
    table.flags.writeable = False
    return table


def forward_kinematics_or_nan(geometry, theta: np.ndarray) -> np.ndarray:
    """p = FK(θ) (m) row by row where it exists, NaN where it does not (a diverged incomplete run)."""
    from ..robot import forward_kinematics
    if len(theta) == 0:
        return np.zeros((0, 3))
    try:
        return np.asarray(forward_kinematics(geometry, theta), dtype=float)
    except (DeltaCosimError, ValueError):
        pass
    out = np.full((len(theta), 3), np.nan)
    for i, row in enumerate(theta):
        try:
            out[i] = forward_kinematics(geometry, row)
        except (DeltaCosimError, ValueError):
            pass
    return out


def simulate(scenario, controller_name: str, plant=None, progress=None, engine: str = "auto",
             cache=None) -> RunRecord:
    """Co-simulate one controller of ``scenario``; no files are written.

    Parameters
    ----------
    scenario : Scenario
        A loaded scenario (see :func:`delta_cosim.scenario.load_scenario`).
    controller_name : str
        The ``name`` of one of its controllers.
    plant : str or Path, optional
        A plant FMU (or ``.mo`` model) replacing the scenario's.
    progress : callable, optional
        ``progress(total_steps, description)`` returning a bar with ``update(k)`` and ``close()``.
    engine : {"auto", "c", "python"}
        The step-loop implementation, as in :func:`run_controller`.
    cache : SetupCache, optional
        Set-up shared with earlier runs in this process (:mod:`.setup_cache`); the same record.

    Returns
    -------
    RunRecord
        ``status="incomplete"`` with a ``message`` if the plant failed or diverged.

    Raises
    ------
    KeyboardInterrupt
        On Ctrl-C (:class:`~delta_cosim.errors.Terminated` on the CLI's SIGTERM), after the plant
        instance is released (use :func:`run` to keep partial records).
    """
    scenario.controller(controller_name)  # a name the scenario lacks fails before any set-up
    prep = prepare(scenario, plant, cache)
    try:
        return simulate_prepared(prep, prep.controller_index(controller_name), progress, engine)
    finally:
        prep.close()


def simulate_prepared(prep: Prepared, index: int, progress=None, engine: str = "auto", measure=None):
    """:func:`simulate` of controller ``index`` on a set-up already prepared (the caller closes it);
    with ``measure``, what it returns of the record (:func:`run_controller`)."""
    def checked(record: RunRecord):
        if record.extra.get("interrupted"):
            raise (Terminated if record.extra["interrupted"] == "SIGTERM" else KeyboardInterrupt)(record.message)
        return record if measure is None else measure(record)

    if measure is None:
        return checked(run_controller(prep, index, progress, engine))
    return run_controller(prep, index, progress, engine, measure=checked)
