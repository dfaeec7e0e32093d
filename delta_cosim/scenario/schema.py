"""The scenario schema (pydantic v2): what a scenario YAML may say, with units and defaults.

Only structure and single-field ranges are checked here; checks that need the robot, the control-law
registry or the plant FMU live in :mod:`delta_cosim.cosim.preparation` and :mod:`delta_cosim.fmi`.
Every model forbids unknown keys, so a misspelt field is an error rather than a silently ignored
default.
"""
from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Annotated, Literal, Union

from pydantic import (AfterValidator, BaseModel, ConfigDict, Discriminator, Field, PlainSerializer, PlainValidator, PrivateAttr, Tag,
                      ValidationInfo, WithJsonSchema, create_model, field_validator, model_validator)
from pydantic.json_schema import SkipJsonSchema

from ..fmi.ports import ROLE
from ..trajectories import BUILT_IN as TRAJECTORY_TYPES, QuinticFlower, trajectory_class
from .fieldtypes import Finite, Flag, FolderName, NonNegative, ParameterValue, Positive, Whole
from .yamlsource import ScenarioError, line_of

Vector3 = tuple[Finite, Finite, Finite]
Names3 = tuple[str, str, str]

#: Relative tolerance for "the controller period is an integer multiple of h".
PERIOD_TOLERANCE = 1e-9


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", validate_default=True)


class Geometry(_Model):
    """Delta-robot geometry and masses (SI). An omitted field keeps the paper's value (Table 1)."""

    sB: Positive | None = Field(None, description="base triangle side, m")
    sP: Positive | None = Field(None, description="platform triangle side, m")
    L: Positive | None = Field(None, description="upper-arm length, m")
    l: Positive | None = Field(None, description="forearm (parallelogram) length, m")
    mn: NonNegative | None = Field(None, description="platform mass, kg")
    mab: NonNegative | None = Field(None, description="mass of one forearm parallelogram, kg")
    mb: NonNegative | None = Field(None, description="mass of one upper arm, kg")
    mc: NonNegative | None = Field(None, description="elbow point mass, kg")
    g: NonNegative | None = Field(None, description="gravity, m/s²")

    def overrides(self) -> dict[str, float]:
        """The fields given explicitly, as keyword arguments for ``DeltaGeometry``."""
        # The validated values themselves: numbers, which a dump would give unchanged, without the serializer.
        return {k: v for k, v in self.__dict__.items() if v is not None}




class PortMap(_Model):
    """Names of the plant FMU's variables, three per signal (joints 1, 2, 3; axes x, y, z).

    The defaults are the names of this project's FMUs; map a foreign FMU here. The roles and what
    ``auto`` maps are :data:`delta_cosim.fmi.ports.ROLES`; :func:`delta_cosim.fmi.ports.resolve_layout`
    turns a map into the plant layout.
    """

    torque: Names3 = Field(ROLE["torque"].defaults, description="joint torque inputs, N·m")
    theta: Names3 = Field(ROLE["theta"].defaults, description="joint angle outputs, rad")
    omega: Names3 = Field(ROLE["omega"].defaults, description="joint velocity outputs, rad/s")
    position: Names3 | Literal["auto"] | None = Field(
        ROLE["position"].default,
        description="platform position outputs, m, base frame. auto: p[1], p[2], p[3] when the FMU has"
                    " them, else forward kinematics of theta; null: always forward kinematics")
    velocity: Names3 | Literal["auto"] | None = Field(
        ROLE["velocity"].default,
        description="platform velocity outputs, m/s, base frame, recorded as v when mapped. auto: v[1],"
                    " v[2], v[3] when the FMU has them; null: not read")
    start: Names3 = Field(ROLE["start"].defaults,
                          description="start-angle parameters, rad, set to θd(0) + initial_offset")
    start_velocity: Names3 | Literal["auto"] | None = Field(
        ROLE["start_velocity"].default,
        description="start-velocity parameters, rad/s, set to θ̇d(0) + initial_velocity_offset. auto:"
                    " omega0[1], omega0[2], omega0[3] when the FMU has them, else none; null: none (then"
                    " initial_velocity_offset must be zero)")


class Integrator(_Model):
    """How the master integrates a Model Exchange plant (``plant.interface: model-exchange``)."""

    method: Literal["rk4", "dopri"] = Field(
        "rk4", description="rk4: fixed-step RK4, the CS FMUs' solver 0; dopri: adaptive Dormand-Prince 5(4)")
    substeps: Annotated[Whole, Field(ge=1, le=10_000)] = Field(
        1, description="RK4 substeps per communication step h (as the CS FMUs' n_substeps)")
    rtol: Positive = Field(1e-8, description="Dormand-Prince relative tolerance, 1")
    atol: Positive = Field(1e-10, description="Dormand-Prince absolute tolerance, in the states' units")


class Plant(_Model):
    """The plant: a ready FMU, or a Modelica model built into one on first use (cached)."""

    fmu: Path | None = Field(None, description="FMI 2.0 FMU (Co-Simulation or Model Exchange); relative to the"
                                               " scenario file")
    interface: Literal["auto", "co-simulation", "model-exchange"] = Field(
        "auto", description="co-simulation: the FMU steps itself; model-exchange: the master integrates it"
                            " (plant.integrator); auto: co-simulation when the FMU has it, else model-exchange")
    integrator: Integrator = Field(default_factory=Integrator)
    modelica: Path | None = Field(None, description="Modelica model to build; relative to the scenario file")
    parameters: dict[str, ParameterValue] = Field(
        default_factory=dict,
        description="FMU parameters by name (payload, bv, tau_c, ...). Geometry fields of `robot` are"
                    " written too, to the parameters of the same name the FMU has; these win")
    ports: PortMap = Field(default_factory=PortMap)
    initial_offset: Vector3 = Field((0.0, 0.0, 0.0), description="added to θd(0) for the start angles, rad")
    initial_velocity_offset: Vector3 = Field(
        (0.0, 0.0, 0.0),
        description="added to θ̇d(0) for the start velocities, rad/s; nonzero needs ports.start_velocity")

    @field_validator("fmu", "modelica")
    @classmethod
    def _relative_to_scenario(cls, value: Path | None, info: ValidationInfo) -> Path | None:
        # Paths in a file are relative to that file, so a scenario works from any working directory.
        base = (info.context or {}).get("base_dir")
        if value is None or value.is_absolute() or base is None:
            return value
        return (Path(base) / value).resolve()

    @model_validator(mode="after")
    def _one_source(self) -> "Plant":
        if (self.fmu is None) == (self.modelica is None):
            raise ValueError("give exactly one of `fmu` (a .fmu file) or `modelica` (a .mo file to build)")
        return self


class Nominal(_Model):
    """The model the controllers believe in; it may differ from the plant (mismatch studies)."""

    geometry: Geometry | None = Field(None, description="null: the same as `robot`")
    r: Annotated[NonNegative, Field(le=1.0)] = Field(2.0 / 3.0, description="forearm mass split to the elbow")
    payload: NonNegative = Field(0.0, description="payload the controllers assume, kg")
    Im: NonNegative = Field(0.0, description="motor rotor inertia, kg·m²")
    kr: Positive = Field(1.0, description="gear ratio")


class _TrajectorySpec:
    """What the scenario's trajectory specs share: their parameters, without ``type``."""

    def parameters(self) -> dict:
        """The trajectory's own parameters (every field but ``type``)."""
        extra = dict(self.model_extra or {})
        return {**{k: v for k, v in self.model_dump(exclude={"type"}).items() if k not in extra}, **extra}


def _spec(cls, name: str = "") -> type:
    """A built-in type's spec: its parameter model (units, ranges, defaults) with ``type`` added."""
    return create_model(name or f"{cls.__name__}Trajectory", __base__=(cls.Parameters, _TrajectorySpec),
                        __doc__=f"Trajectory `{cls.type}`: {cls.__doc__}",
                        type=(Literal[cls.type], Field(cls.type, description="trajectory type")))


class QuinticFlowerTrajectory(_spec(QuinticFlower, "_QuinticFlowerSpec")):
    # The old name of z_amplitude: a clear error at its line rather than "unknown field".
    h: SkipJsonSchema[float | None] = Field(None, exclude=True)

    @field_validator("h")
    @classmethod
    def _renamed(cls, value):
        if value is not None:
            raise ValueError("the flower's vertical oscillation amplitude is now called z_amplitude (m), so that h"
                             f" means only the simulation step; write z_amplitude: {value!r}")
        return value


class PluginTrajectory(_Model, _TrajectorySpec):
    """A trajectory type of a plugin (``plugins:``); its own parameters are checked when it is built."""

    model_config = ConfigDict(extra="allow")
    type: str = Field(description="a type registered by a plugin")

    @field_validator("type")
    @classmethod
    def _registered(cls, value: str) -> str:
        from ..errors import DeltaCosimError
        try:
            trajectory_class(value)
        except DeltaCosimError as exc:  # pydantic locates a ValueError at the field
            raise ValueError(str(exc)) from None
        return value


#: The built-in specs by type; anything else must be a plugin's type.
_SPECS = {QuinticFlower.type: QuinticFlowerTrajectory, **{c.type: _spec(c) for c in TRAJECTORY_TYPES if c is not QuinticFlower}}


def _trajectory_tag(value) -> str:
    kind = value.get("type", QuinticFlower.type) if isinstance(value, dict) else getattr(value, "type", None)
    return kind if kind in _SPECS else "plugin"


TrajectorySpec = Annotated[
    Union[tuple(Annotated[spec, Tag(kind)] for kind, spec in _SPECS.items()) + (Annotated[PluginTrajectory, Tag("plugin")],)],
    Discriminator(_trajectory_tag)]

#: Tags pydantic puts into error locations of the trajectory union (dropped for messages).
TRAJECTORY_TAGS = frozenset(_SPECS) | {"plugin"}


class Limits(_Model):
    """Divergence limits: a plant output (true, not measured) beyond one of these stops the run as incomplete."""

    theta: Positive = Field(math.pi / 2, description="max |θ|, rad (the knee-out branch ends at π/2)")
    omega: Positive = Field(200.0, description="max |θ̇|, rad/s")


class Simulation(_Model):
    """Time grid: communication step h, controller period (an integer multiple of h), duration."""

    # h comes first so the validators of the other two can compare with it.
    h: Positive = Field(1e-3, description="communication step, s")
    duration: Positive | None = Field(None, description="s; null: the trajectory's duration")
    controller_period: Positive | None = Field(None, description="s, an integer multiple of h; null: h")
    limits: Limits = Field(default_factory=Limits)
    coupling: Literal["gauss-seidel", "jacobi"] = Field(
        "gauss-seidel", description="gauss-seidel: the law at t_n sees the plant at t_n and its τ drives the plant "
        "from t_n; jacobi: as a fixed-step FMI master (libcosim), the plant gets the τ of the previous "
        "controller update (one update of delay; the first update's τ from t_0)")

    @field_validator("duration")
    @classmethod
    def _longer_than_h(cls, value: float | None, info: ValidationInfo) -> float | None:
        h = info.data.get("h")
        if value is not None and h is not None and value < h:
            raise ValueError(f"duration {value} s is shorter than the step h = {h} s; make it at least h")
        return value

    @field_validator("controller_period")
    @classmethod
    def _multiple_of_h(cls, value: float | None, info: ValidationInfo) -> float | None:
        h = info.data.get("h")
        if value is None or h is None:
            return value
        ratio = value / h
        if ratio < 1.0 - PERIOD_TOLERANCE or abs(ratio - round(ratio)) > PERIOD_TOLERANCE * ratio:
            raise ValueError(f"controller_period {value} s is not an integer multiple of h = {h} s;"
                             f" use e.g. {max(1, round(ratio)) * h:g} s")
        return value

    @property
    def ratio(self) -> int:
        """Communication steps per controller period."""
        return 1 if self.controller_period is None else int(round(self.controller_period / self.h))


def _gain_value(value):
    # One validator instead of a union, so an error is one message at the gain's own location.
    values = list(value) if isinstance(value, (list, tuple)) else [value]
    if len(values) not in (1, 3):
        raise ValueError(f"a gain is one number (all joints) or three (joints 1..3), not {len(values)}")
    for v in values:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ValueError(f"a gain must be a number, got {v!r}")
        if not math.isfinite(v) or v < 0:
            raise ValueError(f"a gain must be finite and ≥ 0, got {v!r}")
    return float(values[0]) if len(values) == 1 else tuple(float(v) for v in values)


def _dump_gain(value: float | tuple[float, float, float]) -> float | list[float]:
    # Without it pydantic serializes the union member by member and warns for a per-joint tuple.
    return value if isinstance(value, float) else list(value)


_GAIN_SCHEMA = {"anyOf": [{"type": "number", "minimum": 0},
                          {"type": "array", "items": {"type": "number", "minimum": 0}, "minItems": 3, "maxItems": 3}]}
GainValue = Annotated[float | tuple[float, float, float], PlainValidator(_gain_value), PlainSerializer(_dump_gain),
                      WithJsonSchema(_GAIN_SCHEMA)]


class Controller(_Model):
    """One controller: a name for tables and figures, a law from the registry, its gains."""

    name: Annotated[str, Field(min_length=1)]
    law: Annotated[str, Field(min_length=1, description="control-law name, e.g. pid, pd-smc, pd-asmc")]
    gains: dict[str, GainValue] = Field(
        default_factory=dict,
        description="gains by name, one number (all joints) or three (joints 1..3); omitted ones take the"
                    " law's defaults (`delta-cosim law show NAME` lists them)")
    start: Literal["zero", "bumpless"] = Field(
        "zero",
        description="the law's state at t = 0. zero: the paper's (a PID starts with τ(0) = 0). bumpless: preloaded"
                    " so that τ(0) at zero error equals the nominal model's torque holding the reference start"
                    " (its gravity torque G(θd(0)) for a start at rest); changes only laws whose state reaches τ"
                    " (the PID)")


class Sensors(_Model):
    """Measurement effects applied to what the controllers see (the record keeps the true values)."""

    encoder_counts_per_rev: Annotated[Whole, Field(gt=0)] | None = Field(
        None, description="quantizes θ to 2π/counts rad; null: no quantization")
    noise_std: NonNegative = Field(0.0, description="Gaussian noise on θ, rad (standard deviation)")
    velocity_noise_std: NonNegative = Field(0.0, description="Gaussian noise on θ̇, rad/s")
    seed: Annotated[Whole, Field(ge=0)] = Field(0, description="noise seed, ≥ 0; every controller sees the same noise")

    @property
    def active(self) -> bool:
        """Whether any effect is on."""
        return bool(self.encoder_counts_per_rev or self.noise_std or self.velocity_noise_std)


class Disturbance(_Model):
    """A disturbance added to the plant input: a joint torque or a Cartesian force on the platform.

    On a joint: ``value`` N·m on joint ``joint``. On the platform: ``force`` N in {B}, applied as the
    joint torques τ = Jᵀ(θ)·F at the plant's true angles θ at every step (virtual work: Fᵀṗ = τᵀθ̇).
    Its time course (``shape``): ``pulse`` from ``time`` for ``duration`` s; ``step`` from ``time`` on;
    ``sine``: amplitude·sin(2π·frequency·(t − time) + phase) from ``time`` for ``duration`` s (null: to
    the end). Times snap to the grid; disturbances add.
    """

    shape: Literal["pulse", "step", "sine"] = Field("pulse", description="time course: pulse, step or sine")
    time: NonNegative = Field(description="start, s")
    duration: Positive | None = Field(None, description="s; pulse: required; sine: null runs to the end; step: none")
    joint: Annotated[Whole, Field(ge=1, le=3)] | None = Field(None, description="joint 1..3 of a torque disturbance")
    value: Finite | None = Field(None, description="torque on `joint`, N·m (a sine's amplitude)")
    force: Vector3 | None = Field(None, description="force on the platform in {B}, N (a sine's amplitude), instead"
                                                     " of joint and value")
    frequency: Positive | None = Field(None, description="sine frequency, Hz")
    phase: Finite = Field(0.0, description="sine phase at `time`, rad")

    @model_validator(mode="after")
    def _complete(self) -> "Disturbance":
        if (self.force is None) == (self.joint is None):
            raise ValueError("give either joint and value (a torque, N·m) or force (three numbers, N, on the platform)")
        if self.joint is not None and self.value is None:
            raise ValueError(f"a torque disturbance on joint {self.joint} needs value (N·m)")
        if self.force is not None and self.value is not None:
            raise ValueError("value is a joint torque; a force disturbance gives only force (N)")
        if self.shape == "pulse" and self.duration is None:
            raise ValueError("a pulse needs its duration (s)")
        if self.shape == "step" and self.duration is not None:
            raise ValueError("a step lasts to the end and takes no duration; use shape: pulse for a limited one")
        if (self.shape == "sine") != (self.frequency is not None):
            raise ValueError("a sine needs frequency (Hz)" if self.shape == "sine" else
                             "frequency is only for shape: sine")
        return self

    @property
    def on_platform(self) -> bool:
        """Whether this is a Cartesian force on the platform (else a joint torque)."""
        return self.force is not None


class PlantEvent(_Model):
    """A plant parameter changed mid-run: FMU parameter ``parameter`` takes ``value`` from ``time`` on.

    The controllers are not told (their nominal model stays as it is). ``time`` snaps to the grid,
    n = round(time / h), like a disturbance's; the change applies at step n, before the FMU steps
    from t_n = n·h. The parameter must be one the FMU declares ``tunable`` (for this project's
    plants: payload, bv, tau_c, omega_s, Jm, N, tau_max and the rigid model's alpha).
    """

    time: NonNegative = Field(description="s, from the start of the run; snapped to the nearest step")
    parameter: Annotated[str, Field(min_length=1, description="the FMU parameter's name, e.g. payload")]
    value: Finite = Field(description="its new value, in the parameter's own unit (payload: kg)")


class Zoom(_Model):
    """The time window of the zoomed torque and surface figure (``chattering_zoom``)."""

    start: NonNegative | None = Field(None, description="s; null: the middle of the run")
    length: Positive = Field(0.05, description="s; 50 ms shows single controller updates at 1 kHz")


class Output(_Model):
    """What ``run`` writes."""

    folder: str | None = Field(None, description="run folder, relative to the working directory (not to the scenario"
                                                 " file, unlike the plant paths); null: runs/<name>")
    formats: list[Literal["png", "svg", "pdf"]] = Field(default_factory=lambda: ["png"])
    figures: Flag = True
    mat: Flag = Field(False, description="also write MATLAB .mat time series")
    figure_size: Literal["single", "double"] | tuple[Positive, Positive] = Field(
        "double", description="figure width: single (3.5 in) or double (7.16 in) journal column, or [width, height]"
                              " in inches")
    style: Path | None = Field(None, description="a matplotlib style file (.mplstyle) applied to every figure after"
                                                 " the package's own settings; relative to the scenario file")
    zoom: Zoom = Field(default_factory=Zoom)

    @field_validator("style")
    @classmethod
    def _style_file(cls, value: Path | None, info: ValidationInfo) -> Path | None:
        base = (info.context or {}).get("base_dir")
        if value is None:
            return None
        path = value if value.is_absolute() or base is None else (Path(base) / value).resolve()
        if not path.is_file():
            raise ValueError(f"style file {path} not found; give a matplotlib .mplstyle file, relative to the scenario")
        return path


#: Name of the window that always covers the whole run.
WHOLE = "whole"


def _window_order(value):
    t0, t1 = value
    if t1 is not None and t1 <= t0:
        raise ValueError(f"the window [{t0:g}, {t1:g}] s ends before it starts (or is empty); give t0 < t1")
    return value


Window = Annotated[tuple[NonNegative, NonNegative | None], AfterValidator(_window_order)]


class MetricOptions(_Model):
    """Where in time the metrics are computed, and the settling band."""

    windows: dict[str, Window] | None = Field(
        None,
        description="named time windows [t0, t1] in s (t1 null: the end of the run); every metric is computed in"
                    " each, and the controllers are ranked in each. `whole` ([0, null]) is always added. null: whole,"
                    " transient [0, ts] and settled [ts, null] with ts = 0.5 s (half the run if it is shorter than 1 s)")
    settling_band: Positive = Field(1e-4, description="settling time: the last time the total joint error ‖e‖ = sqrt(Σ"
                                                      " e_i²) leaves this band, rad")

    @field_validator("windows")
    @classmethod
    def _ordered(cls, value):
        for name, (t0, t1) in (value or {}).items():
            if not re.fullmatch(r"[A-Za-z][A-Za-z0-9_-]*", name):
                raise ValueError(f"window name {name!r} must start with a letter and hold only letters, digits, '_', '-'")
            if name == WHOLE and (t0 != 0 or t1 is not None):
                raise ValueError(f"window {WHOLE!r} is always [0, null] (the whole run); name yours otherwise")
        return value


class Report(_Model):
    """What the summaries add beyond the metrics."""

    paper_claims: bool = Field(False, description="set the paper's claims (PHYSICS.md §8) against this run in"
                                                  " summary.md; for scenarios that reproduce the paper's study")


class Scenario(_Model):
    """A complete co-simulation scenario. Load one with :func:`delta_cosim.scenario.load_scenario`."""

    name: FolderName
    description: str = ""
    robot: Geometry = Field(default_factory=Geometry, description="the robot: trajectory IK, FK for p, plant")
    plant: Plant
    nominal: Nominal = Field(default_factory=Nominal)
    plugins: list[str] = Field(
        default_factory=list,
        description="modules (mypkg.laws) or Python files (./my_laws.py, relative to this file) defining control"
                    " laws and trajectory types; loaded before the rest is read")
    trajectory: TrajectorySpec = Field(default_factory=QuinticFlowerTrajectory, description="the reference path; `type` picks its kind")
    simulation: Simulation = Field(default_factory=Simulation)
    controllers: Annotated[list[Controller], Field(min_length=1)]
    sensors: Sensors = Field(default_factory=Sensors)
    disturbances: list[Disturbance] = Field(
        default_factory=list, description="joint torques and platform forces added to the plant input: pulses,"
                                          " steps and sines")
    plant_events: list[PlantEvent] = Field(
        default_factory=list, description="plant parameter changes during the run, applied in time order"
                                          " (same step: in list order)")
    output: Output = Field(default_factory=Output)
    metrics: MetricOptions = Field(default_factory=MetricOptions)
    report: Report = Field(default_factory=Report)

    # Where the scenario came from, for located errors; not part of the schema.
    _source: str = PrivateAttr("<scenario>")
    _lines: dict = PrivateAttr(default_factory=dict)
    _text: str = PrivateAttr("")

    @field_validator("plugins")
    @classmethod
    def _plugin_files_absolute(cls, value: list[str], info: ValidationInfo) -> list[str]:
        # A file is named relative to the scenario; kept absolute so copies (sweeps) find it too.
        from ..plugins import is_file_entry
        base = (info.context or {}).get("base_dir")
        return [str((Path(base) / e).resolve()) if base is not None and is_file_entry(e) and not Path(e).is_absolute()
                else e for e in value]

    @field_validator("controllers")
    @classmethod
    def _unique_names(cls, value: list[Controller]) -> list[Controller]:
        names = [c.name for c in value]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise ValueError(f"controller names must be unique; repeated: {', '.join(duplicates)}")
        return value

    def with_origin(self, source: str, lines: dict, text: str = "") -> "Scenario":
        """Mark this scenario as read from ``source``: its line map (key path → line) for located
        errors and its text for the hash. Returns the scenario."""
        self._source, self._lines, self._text = source, lines, text
        return self

    @property
    def source(self) -> str:
        """Where the scenario was read from (a file name, or ``<scenario>``)."""
        return self._source

    @property
    def lines(self) -> dict:
        """The line of every field written in its file, by key path."""
        return self._lines

    @property
    def text(self) -> str:
        """The file's text ("" for a scenario not read from text)."""
        return self._text

    def where(self, *path) -> str:
        """``file:line`` of the field at ``path`` (or its nearest written ancestor), for messages."""
        line = line_of(self._lines, tuple(path))
        return f"{self._source}:{line}" if line else self._source

    def controller(self, name: str) -> Controller:
        """The controller called ``name``."""
        for c in self.controllers:
            if c.name == name:
                return c
        raise ScenarioError(f"{self.where('controllers')}: no controller named {name!r}; the scenario has"
                            f" {', '.join(c.name for c in self.controllers)}")
