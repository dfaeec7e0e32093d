"""From a validated scenario to the objects a run needs, with every error located in the YAML.

The schema (:mod:`delta_cosim.scenario.schema`) checks structure; here the pieces are built and so
checked against each other: the robot geometry, the nominal model, the trajectory (it must stay in
the workspace), the time grid, the control laws and their gains, and the plant FMU with its port map
and the plant events (tunable parameters, times on the grid). Every value the run sets in the FMU
(parameters, geometry, start angles and velocities, event values) must lie within the min/max the
FMU declares.
``delta-cosim scenario check`` runs exactly this, without stepping anything.
"""
from __future__ import annotations

import math
import weakref
from dataclasses import dataclass, field
from functools import cached_property, lru_cache
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING

import numpy as np

from ..errors import DeltaCosimError, one_line
from ..fmi import FMU, PlantError, PlantLayout
from ..fmi.fmu import file_key, start_values
from ..metric_windows import resolve_windows
from ..scenario import Scenario, ScenarioError
from ..scenario.load import dotted_path
from ..trajectories import Trajectory, trajectory_class
from .manipulators import DisturbanceSchedule, ParameterChange, PlantEventSchedule, SensorModel

if TYPE_CHECKING:  # the heavy modules load when a run is prepared, not when this one is imported
    from ..control.law import ControlLaw
    from ..fmi.model_exchange import Integrator
    from ..robot import DeltaGeometry, NominalModel
    from ..trajectories import Trajectory, TrajectorySample


def _located(scenario: Scenario, path: tuple, exc: Exception) -> ScenarioError:
    return ScenarioError(f"{scenario.where(*path)}: {dotted_path(path)}: {one_line(exc)}")


#: Most steps a run may have: the reference, the recorder and the record hold about
#: :data:`BYTES_PER_STEP` bytes per step, so this bounds a run's memory before anything is allocated.
MAX_STEPS = 5_000_000
BYTES_PER_STEP = 600


@dataclass(frozen=True)
class Grid:
    """The run's time grid: t = n·h for n = 0..n_steps; the controller runs when n % ratio == 0."""

    h: float
    n_steps: int
    ratio: int

    @cached_property
    def t(self) -> np.ndarray:
        """Sample times, s (computed as n·h, never accumulated; read-only, shared by the runs)."""
        t = np.arange(self.n_steps + 1) * self.h
        t.flags.writeable = False
        return t

    @property
    def n_updates(self) -> int:
        """Number of controller updates, the one at t = 0 included."""
        return self.n_steps // self.ratio + 1


def build_geometry(scenario: Scenario, overrides=None, path=("robot",)):
    """The robot geometry: the paper's (Table 1, corrected) with the scenario's fields replaced."""
    try:
        return geometry_of(tuple(sorted((overrides if overrides is not None else scenario.robot.overrides()).items())))
    except DeltaCosimError as exc:
        raise _located(scenario, path, exc) from None


@lru_cache(maxsize=32)
def geometry_of(fields: tuple) -> DeltaGeometry:
    """The paper's geometry with ``fields`` ((name, value) pairs) replaced, one (immutable) object per
    process for each value; a refused value raises every time."""
    paper = paper_geometry()
    # What dataclasses.replace does, without its walk over the fields (some 30 µs right after a run).
    return type(paper)(**{**paper_fields(), **dict(fields)})


@lru_cache(maxsize=1)
def paper_geometry() -> DeltaGeometry:
    """:meth:`DeltaGeometry.paper`, made once (it is immutable)."""
    from ..robot import DeltaGeometry
    return DeltaGeometry.paper()


@lru_cache(maxsize=1)
def paper_fields() -> dict:
    """:func:`paper_geometry`'s fields by name (shared: read it, do not change it)."""
    return paper_geometry().as_dict()


def build_nominal(scenario: Scenario, geometry):
    """The controllers' nominal model (PHYSICS.md §3); its geometry defaults to the robot's."""
    from ..robot import NominalModel
    nom = scenario.nominal
    geo = geometry if nom.geometry is None else build_geometry(scenario, nom.geometry.overrides(), ("nominal", "geometry"))
    try:
        return NominalModel(geo, r=nom.r, payload=nom.payload, Im=nom.Im, kr=nom.kr)
    except (ValueError, DeltaCosimError) as exc:
        raise _located(scenario, ("nominal",), exc) from None


def build_trajectory(scenario: Scenario, geometry, cache=None, sources: tuple | None = None):
    """The reference trajectory; raises a located error if it leaves the workspace (naming the time and pose).

    With ``cache`` (a :class:`.setup_cache.SetupCache`) one checked before from the same parameters,
    sources and kinematics is reused, put on ``geometry``; ``sources``, the trajectory's
    :func:`trajectory_sources` when the caller has read them already (None: read them here).
    """
    from ..trajectories import make_trajectory
    kind, kwargs = scenario.trajectory.type, scenario.trajectory.parameters()

    def make():
        try:
            return make_trajectory(kind, geometry, kwargs)
        except (DeltaCosimError, TypeError, ValueError) as exc:
            raise _located(scenario, ("trajectory",), exc) from None

    return make() if cache is None else cache.trajectory(kind, kwargs, geometry, make, sources)


def build_grid(scenario: Scenario, trajectory) -> Grid:
    """Steps of h over the duration (the trajectory's T when the scenario gives none)."""
    sim = scenario.simulation
    duration = sim.duration if sim.duration is not None else float(trajectory.T)
    if duration < sim.h:  # only the trajectory's T can be: the schema checks a given duration
        raise _located(scenario, ("simulation", "duration"), f"duration {duration} s (the trajectory's T) is shorter"
                                                             f" than h = {sim.h} s; set simulation.duration or a longer T")
    steps = duration / sim.h
    if not steps <= MAX_STEPS:  # before any array of the run is allocated (inf and NaN fail too)
        field = ("simulation", "duration") if sim.duration is not None else ("trajectory", "T")
        raise _located(scenario, field, f"duration / h = {duration:g} s / {sim.h:g} s is more than"
                                                        f" {MAX_STEPS:,} steps; a run keeps about {BYTES_PER_STEP} bytes"
                                                        f" a step in memory (≈ {MAX_STEPS * BYTES_PER_STEP / 1e9:.0f} GB"
                                                        " at the limit), so shorten the duration or lengthen h")
    # The small slack keeps 10.0/0.001 from flooring to 9999 through rounding.
    return shared_grid(sim.h, int(math.floor(steps + 1e-9)), sim.ratio)


@lru_cache(maxsize=16)
def shared_grid(h: float, n_steps: int, ratio: int) -> Grid:
    """``Grid(h, n_steps, ratio)``, one object per process for each value (its read-only ``t`` is computed once)."""
    return Grid(h=h, n_steps=n_steps, ratio=ratio)


def sample_reference(scenario: Scenario, trajectory, grid: Grid, cache=None):
    """The trajectory sampled at every grid time (θd, θ̇d, θ̈d, p_d, ...); cached and read-only with ``cache``."""
    def make():
        try:
            return trajectory.sample(grid.t)
        except DeltaCosimError as exc:  # past T the reference rests, so this is rare; still locate it
            raise _located(scenario, ("trajectory",), exc) from None

    return make() if cache is None else cache.reference(trajectory, grid, make)


def build_disturbance(scenario: Scenario, grid: Grid, cache=None) -> DisturbanceSchedule:
    """The scenario's disturbances tabulated on the grid, read-only; with ``cache`` one built before from
    the same disturbances and grid is reused."""
    def make():
        return DisturbanceSchedule(scenario.disturbances, grid.n_steps, grid.h).frozen()

    return make() if cache is None else cache.disturbance(scenario.disturbances, grid, make)


def plant_file(scenario: Scenario, override: str | Path | None = None) -> Path:
    """The plant file: ``override`` (``--plant``), else the scenario's ``plant.fmu``, else its ``plant.modelica``."""
    plant = scenario.plant
    return Path(override) if override is not None else plant.fmu if plant.fmu is not None else plant.modelica


def plant_source(scenario: Scenario, override: str | Path | None = None) -> tuple[Path, str]:
    """:func:`plant_file`, and where it was named, for messages."""
    where = "--plant" if override is not None else scenario.where(
        "plant", "fmu" if scenario.plant.fmu is not None else "modelica")
    return plant_file(scenario, override), where


def plant_path(scenario: Scenario, override: str | Path | None = None) -> Path:
    """The plant FMU file: ``override`` (``--plant``) or the scenario's; a ``.mo`` is built (cached)."""
    source = plant_file(scenario, override)
    if source.suffix != ".mo":
        return source
    _, where = plant_source(scenario, override)
    if not source.is_file():
        raise PlantError(f"{where}: Modelica model {source} not found; check the path")
    from ..fmu_build import build_fmu
    return Path(build_fmu(source))


def open_plant(scenario: Scenario, geometry, path: Path, where: str | None, fmu: FMU | None = None
               ) -> tuple[FMU, PlantLayout, dict]:
    """Open and check the plant FMU ``path``, named at ``where`` (or check ``fmu``, already opened from
    it; ``where`` is then not read); return it, its plant layout and the parameters to set, each
    checked against the FMU's declared min/max (:func:`check_range`)."""
    fmu = FMU(path, where, co_simulation=False) if fmu is None else fmu
    ports = scenario.plant.ports
    layout = fmu.resolve(ports, lambda field: scenario.where("plant", "ports", field))
    settable = fmu.settable_parameters()
    # The robot's geometry goes to the plant's parameters of the same name, so plant and reference
    # agree unless the scenario says otherwise in plant.parameters.
    parameters = {k: v for k, v in geometry.as_dict().items() if k in settable}
    for name, value in scenario.plant.parameters.items():
        if name not in settable:
            hint = ", ".join(sorted(settable)[:12])
            raise PlantError(f"{scenario.where('plant', 'parameters', name)}: plant.parameters.{name}: {path.name}"
                             f" has no settable parameter {name!r}; its parameters are: {hint or 'none'}")
        parameters[name] = value
    accepted = _accepted(fmu)
    for name, value in parameters.items():
        if (name, type(value), value) in accepted:  # checked before: the same type and range
            continue
        if name in scenario.plant.parameters:
            fix = f"set plant.parameters.{name} within it"
        else:  # a geometry field, written in `robot` or the paper's value
            fix = f"set robot.{name} within it, or plant.parameters.{name} for the plant alone"
        at = lambda name=name: _parameter_field(scenario, name)  # noqa: E731  (for a message only)
        check_type(fmu, name, value, at)
        check_range(fmu, name, value, at, fix)
        accepted.add((name, type(value), value))
    return fmu, layout, parameters


#: Most parameter values (name, type, value) an opened FMU keeps as passed (:attr:`FMU.accepted`).
ACCEPTED_KEPT = 1024


def _accepted(fmu: FMU) -> set:
    """The parameter values that passed :func:`check_type` and :func:`check_range` against ``fmu``
    (the FMU's declared types and ranges decide both), so that a sweep's samples check only what they
    change; emptied beyond :data:`ACCEPTED_KEPT`."""
    if len(fmu.accepted) > ACCEPTED_KEPT:
        fmu.accepted = set()
    return fmu.accepted


def _parameter_field(scenario: Scenario, name: str) -> str:
    """``file:line: field`` of where the scenario sets FMU parameter ``name``: ``plant.parameters``, else
    the robot's geometry field of that name (written in ``robot``, or the paper's value)."""
    if name in scenario.plant.parameters:
        return f"{scenario.where('plant', 'parameters', name)}: plant.parameters.{name}"
    default = "" if name in scenario.robot.overrides() else " (the paper's value)"
    return f"{scenario.where('robot', name)}: robot.{name}{default}"


#: Range of an FMI 2.0 Integer (fmi2Integer is a C int, 32 bits).
FMI_INTEGER_RANGE = (-2**31, 2**31 - 1)


def check_type(fmu: FMU, name: str, value, at: str) -> None:
    """Refuse ``value`` for the FMU parameter ``name`` unless it is of the variable's type: a Real takes a
    number, an Integer a whole number within 32 bits, a Boolean true or false. ``at`` is ``file:line: field``
    (or a function returning it, called only for the message).

    Raises
    ------
    ScenarioError
        One line: where, the variable and its type, the value, and what to give instead.
    """
    kind = fmu.variables[name].type
    what = lambda: (f"{at() if callable(at) else at}: {name!r} is {'an' if kind == 'Integer' else 'a'} {kind}"  # noqa: E731
                    f" parameter of {fmu.path.name}")
    if kind == "Boolean":
        if not isinstance(value, bool):
            raise ScenarioError(f"{what()}; give true or false, not {value!r}")
    elif isinstance(value, bool):
        raise ScenarioError(f"{what()}; give a number, not {str(value).lower()}")
    elif kind == "Integer":
        if not float(value).is_integer():
            raise ScenarioError(f"{what()}; {value:g} is not a whole number")
        low, high = FMI_INTEGER_RANGE
        if not low <= value <= high:
            raise ScenarioError(f"{what()}; {value:g} is outside what an FMI Integer holds ({low}..{high})")


def check_range(fmu: FMU, name: str, value: float, at: str, fix: str) -> None:
    """Refuse ``value`` for the FMU variable ``name`` if it lies outside the variable's declared min/max.

    ``at`` is ``file:line: field`` of where the scenario sets it (or a function returning it, called
    only for the message) and ``fix`` what to do; an FMU that declares no bound for ``name`` accepts
    any value.

    Raises
    ------
    ScenarioError
        One line: where, the variable, the value with its unit, the range, and ``fix``.
    """
    declared = fmu.declared_range(name)
    if declared is not None and not declared.contains(value):
        raise ScenarioError(f"{at() if callable(at) else at}: {declared.quantity(value)} is outside the range"
                            f" {fmu.path.name} declares for {name!r} ({declared.text(name)}); {fix}")


def _start_location(scenario: Scenario, field: str) -> str:
    """``file:line`` to blame for a start value: the offset ``field`` of ``plant`` when set, else the
    trajectory (the value is then the reference's own start)."""
    offset = any(getattr(scenario.plant, field))
    return scenario.where("plant", field) if offset else scenario.where("trajectory")


def _check_starts(scenario: Scenario, fmu: FMU, names, values, field: str, what: str) -> None:
    """Each start value (``values[k]`` for FMU parameter ``names[k]``) against its declared min/max;
    ``what`` is how messages write it, e.g. ``"start angle {k} (θd(0) + plant.initial_offset)"``."""
    for k, name in enumerate(names):
        check_range(fmu, name, float(values[k]), lambda k=k: f"{_start_location(scenario, field)}: {what.format(k=k + 1)}",
                    f"change plant.{field} or the trajectory's start")


def check_start_angles(scenario: Scenario, fmu: FMU, layout: PlantLayout, theta0) -> None:
    """The start angles θd(0) + ``plant.initial_offset`` (rad) against the start parameters' min/max."""
    _check_starts(scenario, fmu, layout.start.names, theta0, "initial_offset",
                  "start angle {k} (θd(0) + plant.initial_offset)")


def start_velocity_parameters(scenario: Scenario, fmu: FMU, layout: PlantLayout, omega0) -> dict[str, float]:
    """The start-velocity parameters θ̇d(0) + ``plant.initial_velocity_offset`` (rad/s) by FMU name.

    Checked against their min/max like the start angles. An FMU with no start-velocity port gets
    none (it starts at its own joint velocities), which is only allowed with a zero offset.

    Raises
    ------
    ScenarioError
        A nonzero offset for an FMU without ``ports.start_velocity``, or a value out of range.
    """
    if layout.start_velocity is None:
        if any(scenario.plant.initial_velocity_offset):
            raise ScenarioError(f"{_start_location(scenario, 'initial_velocity_offset')}: plant.initial_velocity_offset"
                                f" is nonzero but {fmu.path.name} has no start-velocity parameters mapped; map them"
                                " in plant.ports.start_velocity (three parameter names, rad/s) or leave the offset zero")
        return {}
    _check_starts(scenario, fmu, layout.start_velocity.names, omega0, "initial_velocity_offset",
                  "start velocity {k} (θ̇d(0) + plant.initial_velocity_offset)")
    return {name: float(omega0[k]) for k, name in enumerate(layout.start_velocity.names)}


def build_plant_events(scenario: Scenario, fmu: FMU, grid: Grid, parameters: dict) -> PlantEventSchedule:
    """Resolve ``plant_events`` against the FMU and the grid, each error located at its YAML line.

    A time snaps to step n = round(time / h), which must lie in 0 ≤ n < n_steps (a change at the
    last step would alter nothing); the parameter must be one the FMU declares tunable and Real.
    """
    if not scenario.plant_events:
        return PlantEventSchedule()
    tunable = fmu.tunable_parameters()
    hint = ", ".join(sorted(tunable)) or "none"
    resolved = []
    for i, event in enumerate(scenario.plant_events):
        where = lambda key: f"{scenario.where('plant_events', i, key)}: plant_events[{i}].{key}"  # noqa: E731
        var = fmu.variables.get(event.parameter)
        if var is None or var.causality != "parameter":
            raise PlantError(f"{where('parameter')}: {fmu.path.name} has no parameter {event.parameter!r}; name"
                             f" one of its tunable parameters: {hint}")
        if event.parameter not in tunable:
            raise PlantError(f"{where('parameter')}: parameter {event.parameter!r} of {fmu.path.name} is"
                             f" {var.variability} ({var.type}), not a tunable Real, so it cannot change mid-run;"
                             f" set it for the whole run in plant.parameters, or change a tunable one: {hint}")
        check_range(fmu, event.parameter, float(event.value), where("value"),
                    f"change plant_events[{i}].value within it")
        step = int(round(event.time / grid.h))
        if step >= grid.n_steps:
            raise ScenarioError(f"{where('time')}: {event.time} s is not inside the run: it must be before the"
                                f" end, t = {grid.n_steps * grid.h:g} s (h = {grid.h:g} s); move it earlier or"
                                f" lengthen simulation.duration")
        resolved.append((step, event.parameter, var.valueReference, float(event.value), var.start))
    # In time order (sort is stable: one step keeps the list order), each change's value before it.
    current, changes = dict(parameters), []
    for step, name, vr, value, start in sorted(resolved, key=lambda r: r[0]):
        before = current.get(name, None if start is None else float(start))
        changes.append(ParameterChange(step, name, vr, value, before))
        current[name] = value
    return PlantEventSchedule(changes)


def plant_integrator(scenario: Scenario, fmu: FMU, where: str) -> Integrator | None:
    """The Model Exchange integrator of the plant, or None to run it as Co-Simulation.

    ``plant.interface: auto`` takes Co-Simulation when the FMU offers it, else Model Exchange (so
    ``--plant`` with an FMU of one interface runs it the way it can be run).

    Raises
    ------
    PlantError
        The interface asked for is one the FMU does not offer, located at ``plant.interface``.
    """
    from ..fmi.model_exchange import Integrator as MasterIntegrator

    asked, offered = scenario.plant.interface, fmu.interfaces
    if asked == "auto":
        asked = "co-simulation" if "co-simulation" in offered else "model-exchange"
    if asked not in offered:
        at = scenario.where("plant", "interface") if scenario.plant.interface != "auto" else where
        raise PlantError(f"{at}: plant.interface: {fmu.path.name} offers {' and '.join(offered) or 'no interface'},"
                         f" not {asked}; set plant.interface to {offered[0] if offered else 'another FMU'}")
    if asked == "co-simulation":
        return None
    spec = scenario.plant.integrator
    return MasterIntegrator(spec.method, spec.substeps, spec.rtol, spec.atol)


def get_controller_law(scenario: Scenario, index: int):
    """The registry law of controller ``index``, with its gains checked (name, shape, range)."""
    return controller_law_and_gains(scenario, index)[0]


def controller_law_and_gains(scenario: Scenario, index: int, cache=None):
    """:func:`get_controller_law` and the gain vector it checked (:meth:`ControlLaw.gain_vector`; with
    ``cache``, a :class:`.setup_cache.SetupCache`, one checked before from the same law and gains)."""
    from ..control import get_law
    ctl = scenario.controllers[index]
    try:
        law = get_law(ctl.law)
    except DeltaCosimError as exc:
        raise _located(scenario, ("controllers", index, "law"), exc) from None
    names = law.gain_names
    for name in ctl.gains:
        if name not in names:
            raise _located(scenario, ("controllers", index, "gains", name),
                           f"law {ctl.law!r} has no gain {name!r}; its gains are {', '.join(names)}")
    try:
        gains = law.gain_vector(ctl.gains) if cache is None else cache.gain_vector(law, ctl.gains)
    except DeltaCosimError as exc:
        raise _located(scenario, ("controllers", index, "gains"), exc) from None
    return law, gains


def controller_start(scenario: Scenario, index: int, law, nominal, reference, grid: Grid) -> np.ndarray:
    """The law state at t = 0 of controller ``index`` for its ``start`` (:mod:`delta_cosim.control.start`)."""
    from ..control.start import initial_state
    ctl = scenario.controllers[index]
    try:
        return initial_state(law, ctl.start, ctl.gains, nominal, reference, grid.ratio * grid.h)
    except DeltaCosimError as exc:
        raise _located(scenario, ("controllers", index, "start"), exc) from None


@dataclass
class Prepared:
    """Everything a run of one scenario needs, built and checked once for all its controllers.

    Everything here is read-only for the runs (several controllers, in turn or in threads, share one
    Prepared); what a run changes (the law kernel, the plant instance) it gets from :meth:`rig`
    and :meth:`instance`.

    Attributes
    ----------
    reference : TrajectorySample
        The trajectory sampled at ``grid.t`` (θd, θ̇d, θ̈d, p_d, ...).
    plant, layout
        The opened plant FMU and its resolved ports (what the run reads, writes and sets).
    parameters : dict of str to float
        The FMU parameters to set by name, the start velocities θ̇(0) (rad/s) among them when the
        FMU has them; the start angles are ``theta0`` (rad).
    laws : list of ControlLaw
        One per scenario controller, in order.
    sensors : SensorModel or None
        The measurement effects (the same noise for every controller), None when there are none.
    disturbance : DisturbanceSchedule
        The disturbance tables on the grid.
    gains : list of ndarray
        Each controller's gain vector (:meth:`ControlLaw.gain_vector`, defaults included).
    cache : SetupCache or None
        Where :meth:`rig` and :meth:`instance` take reusable ones from; None builds them afresh.
    """

    scenario: Scenario
    geometry: DeltaGeometry
    nominal: NominalModel
    trajectory: Trajectory
    grid: Grid
    reference: TrajectorySample
    plant: FMU
    layout: PlantLayout
    parameters: dict[str, float]
    theta0: np.ndarray
    laws: list[ControlLaw]
    events: PlantEventSchedule = field(default_factory=PlantEventSchedule)
    starts: list = field(default_factory=list)  # each controller's law state at t = 0 (controllers[i].start)
    windows: dict = field(default_factory=dict)  # metric windows by name (metric_windows.TimeWindow)
    owns_plant: bool = True  # False when a SetupCache holds the plant FMU for later runs
    integrator: Integrator | None = None  # None: Co-Simulation; else the master integrates (Model Exchange)
    sensors: SensorModel | None = None
    disturbance: DisturbanceSchedule | None = None
    gains: list = field(default_factory=list)
    cache: object = None
    read: tuple | None = None  # (plant FMU file, (its file_key, trajectory sources)) a cache keyed this set-up by
    start_velocities: dict = field(default_factory=dict)  # the start-velocity parameters among ``parameters``

    @property
    def interface(self) -> str:
        """``co-simulation`` or ``model-exchange``: how the plant is run."""
        return "co-simulation" if self.integrator is None else "model-exchange"

    @cached_property
    def nominal_vector(self) -> np.ndarray:
        """The laws' ``nominal`` input (:meth:`ControlLaw.nominal_vector` of :attr:`nominal`)."""
        from ..control.law import ControlLaw
        return ControlLaw.nominal_vector(self.nominal)

    @cached_property
    def window_lists(self) -> list[list]:
        """The metric windows as the records note them (:meth:`TimeWindow.as_list`; shared by the runs)."""
        return [window.as_list() for window in self.windows.values()]

    def gain_values(self, index: int) -> dict:
        """Controller ``index``'s effective gains by name, defaults included (a new dict)."""
        law, vector = self.laws[index], self.gains[index]
        return law.gains_of(vector) if self.cache is None else dict(self._cached_gain_values[index])

    @cached_property
    def _cached_gain_values(self) -> list[dict]:
        """Each controller's effective gains as the cache shares them (looked up once per set-up)."""
        return [self.cache.gain_values(law, vector) for law, vector in zip(self.laws, self.gains)]

    @property
    def period(self) -> float:
        """The controller period, s."""
        return self.grid.ratio * self.grid.h

    def rig(self, index: int) -> Rig:
        """The :class:`Rig` of controller ``index``, for a ``with`` block: its law kernel with its gains,
        nominal model and period bound and its state at the start; with a cache an idle rig of its law
        re-pointed (given back when the block ends), else a kernel compiled afresh: the same buffers either way."""
        law, ctl = self.laws[index], self.scenario.controllers[index]
        library = law.compiled().library_path
        pool = None if self.cache is None or library is None else self.cache.kernels
        if pool is None:
            rig = Rig(law.compile(gains=ctl.gains, nominal=self.nominal, dt=self.period))
            rig.kernel.state[:] = self.starts[index]  # zero, or preloaded for a bumpless start
        else:
            key = (law.name, library)
            rig = pool.take(key, lambda: Rig(law.compile(gains=ctl.gains, nominal=self.nominal, dt=self.period)))
            rig.kernel.load(self.kernel_settings[index])
            rig.home = (pool, key)
        return rig

    @cached_property
    def kernel_settings(self) -> list[np.ndarray]:
        """Each controller's start state, gains, nominal model and period as its kernel loads them
        (:func:`~delta_cosim.control.kernel.settings`), made together when the first run takes a rig."""
        from ..control.kernel import settings
        return [settings(start, gains, self.nominal_vector, self.period) for start, gains in zip(self.starts, self.gains)]

    @cached_property
    def start_lists(self) -> list[list[float]]:
        """Each controller's law state at t = 0 as the records note it (``extra["start"]``; shared by the runs)."""
        return [start.tolist() for start in self.starts]

    def instance(self, name: str):
        """A new plant instance for controller ``name`` (:meth:`FMU.instantiate`); with a cache one of
        this project's FMUs may be an idle instance reset to its start (``fmi2Reset``)."""
        return self.plant.start(self.layout, self.start_values, name=name, integrator=self.integrator,
                                reuse=self.cache is not None)

    def controller_index(self, name: str) -> int:
        """The position of controller ``name`` among the scenario's (a located error for a name it lacks)."""
        index = self._controller_indices.get(name)
        return self._controller_indices[self.scenario.controller(name).name] if index is None else index

    @cached_property
    def _controller_indices(self) -> dict[str, int]:
        return {c.name: i for i, c in enumerate(self.scenario.controllers)}

    @cached_property
    def start_values(self) -> MappingProxyType:
        """What every run's plant instance starts from: :attr:`parameters` and the start angles
        ``theta0`` by variable name (read-only, one mapping for all the runs)."""
        return MappingProxyType(start_values(self.layout, self.parameters, self.theta0))

    def close(self) -> None:
        """Release the extracted plant FMU, unless a cache keeps it."""
        if self.owns_plant:
            self.plant.close()


class Rig:
    """A law kernel and what its last run built around it on a plant instance, kept together by a
    cache's pool so that the next run of the law on the same instance (a sweep's next sample)
    re-points them rather than building them again (:func:`.master.run_controller` decides).

    Attributes
    ----------
    kernel : LawKernel
    stage, loop
        The :class:`.master.ControllerStage` and :class:`.fastloop.FastLoop` of the last run (None
        before), bound to its plant instance, :attr:`plant`.
    recorder
        The :class:`.observers.Recorder` of the last run whose record was measured and dropped
        (:func:`.master.run_controller`'s ``measure``), or None.
    """

    def __init__(self, kernel):
        self.kernel, self.stage, self.loop, self.recorder = kernel, None, None, None
        self._plant = lambda: None
        self.home = None  # (pool, key) it goes back to when its run's ``with`` block ends

    def __enter__(self) -> "Rig":
        return self

    def __exit__(self, *exc) -> None:
        home, self.home = self.home, None
        if home is not None:
            home[0].give_back(home[1], self)

    @property
    def plant(self):
        """The plant instance of the last run, while it exists (None once freed): held weakly, as its
        FMU frees it when it closes."""
        return self._plant()

    @plant.setter
    def plant(self, instance) -> None:
        self._plant = weakref.ref(instance)


def prepare(scenario: Scenario, plant: str | Path | None = None, cache=None) -> Prepared:
    """Build and cross-check every piece of ``scenario``; ``plant`` overrides its FMU (``--plant``).

    ``cache``, a :class:`.setup_cache.SetupCache`, lets runs in one process share what does not
    change between them, each keyed by what it is computed from: the whole set-up of a scenario the
    cache made (a sweep sample's, :meth:`~.setup_cache.SetupCache.scenario`), else the checked
    trajectory, its sampled reference and the opened plant FMU; the records are the same as without it.
    """
    sample = None if cache is None else cache.sample_key(scenario)
    if sample is None:
        return _prepare(scenario, plant, cache)
    path = plant_path(scenario, plant)
    files = (file_key(path), trajectory_sources(scenario))
    if None in files:  # no file to key on, or an unknown trajectory type: build (and fail) as without
        return _prepare(scenario, plant, cache, path)
    key = (sample, None if plant is None else str(plant), files)
    prep = cache.prepared_run(key, scenario, lambda: _prepare(scenario, plant, cache, path, *files))
    if plant_file(scenario, plant).suffix != ".mo":  # a built model's FMU is found again only by building it
        prep.read = (path, files)
    return prep


def still_current(prep: Prepared) -> bool:
    """Whether a set-up :func:`prepare` handed out from its cache may serve its sample's next run: it
    was keyed by the identity of its files (the plant FMU and the trajectory's sources, read when it
    was built: a sample's controllers run on one plant) and the cache still holds its plant FMU
    (False for a set-up not so keyed)."""
    return prep.read is not None and prep.cache.plants.holds(prep.plant)


def trajectory_sources(scenario: Scenario) -> tuple | None:
    """:meth:`~delta_cosim.trajectories.Trajectory.source_key` of the scenario's trajectory (what it
    reads, e.g. a CSV file's sha256), or None for a type not registered."""
    try:
        kind = trajectory_class(scenario.trajectory.type)
    except DeltaCosimError:
        return None
    if kind.source_key.__func__ is Trajectory.source_key.__func__:  # reads nothing: skip dumping the parameters
        return ()
    return kind.source_key(scenario.trajectory.parameters())


class _Earlier:
    """The set-up a cache made last, for the next scenario it prepares: a piece of it serves the new
    scenario when the scenario sections and pieces it was built from are the very objects the new
    one has (a sweep's overrides leave the sections they do not touch shared with the base, and
    nothing alters a section in place), so a sample builds only what its overrides change."""

    def __init__(self, prep: Prepared | None, scenario: Scenario):
        self.prep, self._scenario = prep, scenario

    def same(self, *sections: str) -> bool:
        """Whether there is an earlier set-up and these top-level sections are its scenario's own."""
        if self.prep is None:
            return False
        for name in sections:  # a loop, not all() of a generator: a sample asks this a few times
            if getattr(self._scenario, name) is not getattr(self.prep.scenario, name):
                return False
        return True

    def laws(self) -> tuple[list, list] | None:
        """The earlier laws and gain vectors, if the controllers are the earlier ones and the registry
        still holds the same laws under their names."""
        from ..control.laws import registered
        if not self.same("controllers") or any(registered(c.law) is not law
                                               for c, law in zip(self._scenario.controllers, self.prep.laws)):
            return None
        return self.prep.laws, self.prep.gains


def _plant_start(scenario: Scenario, plant, fmu: FMU, layout: PlantLayout, reference, earlier: _Earlier
                 ) -> tuple[Integrator | None, np.ndarray, dict[str, float]]:
    """How the plant is run (:func:`plant_integrator`, its binary checked), its start angles θd(0) +
    ``plant.initial_offset`` (rad, checked) and start-velocity parameters (:func:`start_velocity_parameters`);
    the earlier set-up's when it had the same FMU, layout, reference and these plant fields. ``plant``
    is the ``--plant`` override or None, for where messages name the plant (:func:`plant_source`)."""
    old = earlier.prep
    if old is not None and fmu is old.plant and layout is old.layout and reference is old.reference \
            and _start_fields(scenario.plant) == _start_fields(old.scenario.plant):
        return old.integrator, old.theta0, old.start_velocities
    _, where = plant_source(scenario, plant)
    integrator = plant_integrator(scenario, fmu, where)
    fmu.check_binary(integrator is not None, where)  # what instantiating needs, before it extracts
    theta0 = reference.theta[0] + np.asarray(scenario.plant.initial_offset, dtype=float)
    omega0 = reference.dtheta[0] + np.asarray(scenario.plant.initial_velocity_offset, dtype=float)
    check_start_angles(scenario, fmu, layout, theta0)
    return integrator, theta0, start_velocity_parameters(scenario, fmu, layout, omega0)


def _start_fields(plant) -> tuple:
    """The fields of a scenario's ``plant`` that :func:`_plant_start` reads."""
    return plant.interface, plant.integrator, plant.initial_offset, plant.initial_velocity_offset


def _prepare(scenario: Scenario, plant, cache, path: Path | None = None, file: tuple | None = None,
             sources: tuple | None = None) -> Prepared:
    earlier = _Earlier(None if cache is None else cache.last_prepared, scenario)
    old = earlier.prep
    geometry = build_geometry(scenario)  # one object per robot fields (geometry_of)
    nominal = old.nominal if earlier.same("robot", "nominal") else build_nominal(scenario, geometry)
    if earlier.same("robot", "trajectory") and sources is not None and old.read and old.read[1][1] == sources:
        trajectory = old.trajectory  # and its sources (a spline's file) read the same
    else:
        trajectory = build_trajectory(scenario, geometry, cache, sources)
    same_path = old is not None and trajectory is old.trajectory
    if same_path and earlier.same("simulation"):
        grid = old.grid  # built from the simulation section and the trajectory's T alone
    else:
        grid = build_grid(scenario, trajectory)  # one object per h, step count and ratio (shared_grid)
    same_grid = same_path and grid is old.grid
    reference = old.reference if same_grid else sample_reference(scenario, trajectory, grid, cache)
    laws, gains = earlier.laws() or map(list, zip(*[controller_law_and_gains(scenario, i, cache)
                                                    for i in range(len(scenario.controllers))]))
    starts = [controller_start(scenario, i, law, nominal, reference, grid) for i, law in enumerate(laws)]
    windows = old.windows if same_grid and earlier.same("metrics") else resolve_windows(
        scenario.metrics.windows, grid.h, grid.n_steps,
        lambda name: f"{scenario.where('metrics', 'windows', name)}: metrics.windows.{name}")
    path = path or plant_path(scenario, plant)

    def where() -> str:  # file:line naming the plant, looked up only for a file that is opened
        return plant_source(scenario, plant)[1]

    opened, owned = (None, True) if cache is None else cache.plant(path, lambda: FMU(path, where(), co_simulation=False),
                                                                   file)
    fmu, layout, parameters = open_plant(scenario, geometry, path, where() if opened is None else None, opened)
    try:
        integrator, theta0, velocities = _plant_start(scenario, plant, fmu, layout, reference, earlier)
        # Set with the other parameters before initialization; the scenario's value wins over a
        # plant.parameters entry of the same name, as θd(0) + initial_offset does for the angles.
        parameters = {**parameters, **velocities}
        events = build_plant_events(scenario, fmu, grid, parameters)
    except DeltaCosimError:
        if owned:
            fmu.close()
        raise
    # One noise sequence and one disturbance table for every controller (the same seed gives the
    # same noise), read-only as the reference is.
    sensors = SensorModel(scenario.sensors, grid.n_updates).frozen() if scenario.sensors.active else None
    same_disturbances = old is not None and grid is old.grid and earlier.same("disturbances")
    disturbance = old.disturbance if same_disturbances else build_disturbance(scenario, grid, cache)
    prep = Prepared(scenario, geometry, nominal, trajectory, grid, reference, fmu, layout, parameters, theta0, laws,
                    events, starts=starts, windows=windows, owns_plant=owned, integrator=integrator, sensors=sensors,
                    disturbance=disturbance, gains=gains, cache=cache, start_velocities=velocities)
    if cache is not None:
        if old is not None:  # what the runs look up once per set-up, where it is built from the same pieces
            for name, same in (("window_lists", windows is old.windows), ("_controller_indices", earlier.same("controllers")),
                               ("_cached_gain_values", laws is old.laws and gains is old.gains)):
                if same and name in old.__dict__:
                    prep.__dict__[name] = old.__dict__[name]
        cache.last_prepared = prep
    return prep
