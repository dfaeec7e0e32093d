"""Sweep files: which base scenario to run, and which of its fields to vary (grid, Monte Carlo).

A sweep file is YAML, read with the scenario loader's line-keeping parser so that every error names
``file:line``; parameter paths are the dotted override paths of
:func:`delta_cosim.scenario.with_overrides` and are tried on the base scenario at load time, so a
misspelt path fails before anything runs::

    name: robustness_payload
    base: ../paper_comparison.yaml        # relative to this file
    overrides: {simulation.duration: 4}   # fixed, for every sample
    grid:                                 # every combination of the listed values
      payload: {path: plant.parameters.payload, values: [0.0, 0.1, 0.2]}
    monte_carlo:                          # seeded draws, `samples` of them (per grid point)
      samples: 200
      seed: 1
      parameters:
        friction: {path: plant.parameters.bv, distribution: uniform, low: 0, high: 0.02}
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from ..scenario import Scenario, ScenarioError, load_scenario, with_overrides
from ..scenario.load import describe_validation_error
from ..scenario.fieldtypes import Finite, FolderName, NonNegative, Whole
from ..scenario.yamlsource import line_of, parse_yaml, read_source

#: Most tasks (samples × controllers) of one sweep: each is a run of its own, and the plan and the
#: rows of every task are held in memory. Counted from the file, before a sample is built.
MAX_TASKS = 1_000_000


class SweepError(ScenarioError):
    """A sweep file is invalid; the message names file:line, the field and what was expected."""


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid")


class _Targets(_Model):
    """Where a parameter's value goes: one dotted override path, or several that take the same value."""

    path: str | None = Field(None, description="dotted scenario path, e.g. plant.parameters.payload")
    paths: list[str] | None = Field(None, description="several paths set to the same value")

    @model_validator(mode="after")
    def _one_of(self):
        if (self.path is None) == (self.paths is None):
            raise ValueError("give exactly one of `path` (a dotted scenario field) or `paths` (a list of them)")
        if self.paths is not None and not self.paths:
            raise ValueError("`paths` must list at least one dotted scenario field")
        return self

    @property
    def targets(self) -> list[str]:
        """Every override path this parameter sets."""
        return [self.path] if self.path is not None else list(self.paths)


class Linspace(_Model):
    """``num`` evenly spaced values from ``start`` to ``stop`` inclusive."""

    start: Finite
    stop: Finite
    num: Annotated[Whole, Field(ge=1)]


class GridParameter(_Targets):
    """A grid axis: explicit ``values`` or a ``linspace``."""

    values: list[Any] | None = Field(None, min_length=1)
    linspace: Linspace | None = None

    @model_validator(mode="after")
    def _values_or_linspace(self):
        if (self.values is None) == (self.linspace is None):
            raise ValueError("give exactly one of `values` (a list) or `linspace` ({start, stop, num})")
        return self

    def count(self) -> int:
        """Number of values on the axis (a linspace is not built to count it)."""
        return len(self.values) if self.values is not None else self.linspace.num

    def first_value(self) -> Any:
        """The axis' first value, without building the axis."""
        return self.values[0] if self.values is not None else self.linspace.start

    def grid_values(self) -> list[Any]:
        """The axis' values in order."""
        if self.values is not None:
            return list(self.values)
        s = self.linspace
        return [s.start + (s.stop - s.start) * i / max(s.num - 1, 1) for i in range(s.num)]


class Distribution(_Targets):
    """A seeded random parameter.

    ``uniform`` (low, high), ``loguniform`` (low, high > 0), ``normal`` (mean, std, optionally
    clipped to [low, high]), ``choice`` (values, equally likely), ``integers`` (low..high inclusive,
    for example a noise seed per sample).
    """

    distribution: Literal["uniform", "loguniform", "normal", "choice", "integers"]
    low: Finite | None = None
    high: Finite | None = None
    mean: Finite | None = None
    std: NonNegative | None = None
    values: list[Any] | None = Field(None, min_length=1)

    @model_validator(mode="after")
    def _needs(self):
        needed = {"uniform": ("low", "high"), "loguniform": ("low", "high"), "normal": ("mean", "std"),
                  "choice": ("values",), "integers": ("low", "high")}[self.distribution]
        missing = [name for name in needed if getattr(self, name) is None]
        if missing:
            raise ValueError(f"distribution {self.distribution} needs {' and '.join(missing)}")
        if self.low is not None and self.high is not None and self.low > self.high:
            raise ValueError(f"low = {self.low} is above high = {self.high}")
        if self.distribution == "loguniform" and self.low <= 0:
            raise ValueError(f"loguniform needs low > 0 (got {self.low})")
        if self.distribution == "integers" and not (float(self.low).is_integer() and float(self.high).is_integer()):
            raise ValueError(f"integers needs whole-number low and high (got {self.low}, {self.high})")
        return self

    def representative(self) -> Any:
        """A value inside the distribution, used to check the paths at load time."""
        if self.distribution == "choice":
            return self.values[0]
        if self.distribution == "integers":
            return int(self.low)
        return self.mean if self.distribution == "normal" else self.low


class MonteCarlo(_Model):
    """``samples`` seeded draws of every parameter (sample k is the same whatever ``samples`` is)."""

    samples: Annotated[Whole, Field(ge=1)]
    seed: Annotated[Whole, Field(ge=0)] = 0
    parameters: dict[str, Distribution] = Field(min_length=1)


class SweepFile(_Model):
    """A sweep: base scenario, fixed overrides, grid and/or Monte Carlo parameters."""

    name: FolderName
    description: str = ""
    base: Path = Field(description="the scenario file to vary, relative to this sweep file")
    controllers: list[str] | None = Field(None, min_length=1, description="subset of the base's controllers")
    overrides: dict[str, Any] = Field(default_factory=dict, description="fixed overrides for every sample")
    grid: dict[str, GridParameter] = Field(default_factory=dict)
    monte_carlo: MonteCarlo | None = None
    metric: str = Field("joint_rmse_total", description="metric column that decides which controller wins; a"
                                                        " window's column is <window>.<column>, e.g."
                                                        " settled.joint_rmse_total")

    @field_validator("metric")
    @classmethod
    def _known_metric(cls, value: str) -> str:
        from ..metric_windows import metric_columns

        column = value.rpartition(".")[2]
        if column not in metric_columns([]):
            raise ValueError(f"unknown metric {value!r}; use a metric column such as joint_rmse_total,"
                             " cartesian_rmse_total, torque_max_abs_total, chattering_total_variation_total,"
                             " or <window>.<column> such as settled.joint_rmse_total")
        return value

    @model_validator(mode="after")
    def _names_unique(self):
        shared = set(self.grid) & set(self.monte_carlo.parameters if self.monte_carlo else {})
        if shared:
            raise ValueError(f"parameter names used in both grid and monte_carlo: {', '.join(sorted(shared))}")
        return self


@dataclass
class Sweep:
    """A loaded sweep: its validated file, the base scenario, and where both came from."""

    spec: SweepFile
    scenario: Scenario
    source: str
    lines: dict

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def controllers(self) -> list[str]:
        """Controllers to run, in the base scenario's order unless the sweep lists them."""
        return self.spec.controllers or [c.name for c in self.scenario.controllers]

    @property
    def n_samples(self) -> int:
        """Grid points × Monte Carlo draws, counted without building them."""
        mc = self.spec.monte_carlo
        return math.prod(p.count() for p in self.spec.grid.values()) * (mc.samples if mc else 1)

    @property
    def n_tasks(self) -> int:
        """Samples × controllers: the runs of the sweep."""
        return self.n_samples * len(self.controllers)

    def where(self, *path) -> str:
        """``file:line`` of a field of the sweep file."""
        line = line_of(self.lines, tuple(path))
        return f"{self.source}:{line}" if line else self.source


def param_columns(sweep: Sweep) -> list[str]:
    """``param.<name>`` columns of the results table, grid parameters first, in the sweep file's order."""
    mc = list(sweep.spec.monte_carlo.parameters) if sweep.spec.monte_carlo else []
    return list(param_column_names((*sweep.spec.grid, *mc)))


@lru_cache(maxsize=16)
def param_column_names(names: tuple[str, ...]) -> tuple[str, ...]:
    """The results table's column of each parameter of ``names``, ``param.<name>`` (made once for a
    sweep's names: each of its rows names them)."""
    return tuple(f"param.{name}" for name in names)


def load_sweep(path: str | Path) -> Sweep:
    """Read and validate a sweep file and its base scenario.

    Raises
    ------
    SweepError
        Malformed YAML, a schema violation, a base scenario that does not load, an unknown
        controller, or a parameter path that does not resolve on the base scenario; the one-line
        message names the sweep file and line.
    """
    path = Path(path)
    try:
        text = read_source(path, "sweep")
    except ScenarioError as exc:  # re-typed so callers catch one sweep error
        raise SweepError(str(exc)) from None
    return sweep_from_text(text, str(path), path.resolve().parent)


def sweep_from_text(text: str, source: str = "<sweep>", base_dir: str | Path = ".") -> Sweep:
    """Validate sweep YAML ``text``; ``source`` names it in errors, ``base_dir`` anchors ``base``."""
    try:
        data, lines = parse_yaml(text, source)
    except ScenarioError as exc:  # already located; re-typed so callers catch one sweep error
        raise SweepError(str(exc)) from None
    if not isinstance(data, dict):
        raise SweepError(f"{source}:1: a sweep is a YAML mapping (name:, base:, grid:, monte_carlo:)")
    try:
        spec = SweepFile.model_validate(data)
    except ValidationError as exc:
        raise SweepError(describe_validation_error(exc, lines, source)) from None
    base = spec.base if spec.base.is_absolute() else Path(base_dir) / spec.base
    sweep = Sweep(spec, None, source, lines)
    try:
        sweep.scenario = load_scenario(base)
    except ScenarioError as exc:
        raise SweepError(f"{sweep.where('base')}: base scenario does not load: {exc}") from None
    _check_controllers(sweep)
    _check_size(sweep)
    _check_paths(sweep)
    _check_metric_window(sweep)
    return sweep


def _check_metric_window(sweep: Sweep) -> None:
    """The window of ``metric`` (``settled.joint_rmse_total``) must be one the base scenario measures."""
    from ..metric_windows import window_names

    window, dot, _ = sweep.spec.metric.rpartition(".")
    names = window_names(with_overrides(sweep.scenario, sweep.spec.overrides))
    if dot and window not in names[1:]:
        raise SweepError(f"{sweep.where('metric')}: metric: {sweep.spec.metric!r} names window {window!r}, which the"
                         f" base scenario does not measure; its windows are {', '.join(names)} (the whole run's"
                         " columns have no prefix), or add it under the scenario's metrics.windows")


def _check_size(sweep: Sweep) -> None:
    """Refuse a sweep of more than :data:`MAX_TASKS` tasks, counted without building a sample,
    naming the line of its largest factor (a grid axis or ``monte_carlo.samples``)."""
    spec = sweep.spec
    factors = [(p.count(), ("grid", n)) for n, p in spec.grid.items()]
    factors += [(spec.monte_carlo.samples, ("monte_carlo", "samples"))] if spec.monte_carlo else []
    if sweep.n_tasks > MAX_TASKS:
        count, loc = max(factors, key=lambda f: f[0])
        raise SweepError(f"{sweep.where(*loc)}: {'.'.join(loc)}: the sweep has {sweep.n_tasks:,} tasks (samples x"
                         f" controllers), more than {MAX_TASKS:,}; each task is a run and its plan and row are"
                         f" kept in memory, so use fewer values (this one gives {count:,}) or split the sweep")


def _check_controllers(sweep: Sweep) -> None:
    known = [c.name for c in sweep.scenario.controllers]
    for i, name in enumerate(sweep.spec.controllers or []):
        if name not in known:
            raise SweepError(f"{sweep.where('controllers', i)}: controllers[{i}]: {name!r} is not a controller"
                             f" of the base scenario; it has {', '.join(known)}")


def _check_paths(sweep: Sweep) -> None:
    """Apply each parameter alone (after the fixed overrides) so a bad path names its own line."""
    spec = sweep.spec
    for key, value in spec.overrides.items():
        _try(sweep, {key: value}, ("overrides", key), f"overrides.{key}")
    mc = spec.monte_carlo.parameters if spec.monte_carlo else {}
    checks = [("grid", n, p, p.first_value()) for n, p in spec.grid.items()]
    checks += [("monte_carlo", n, p, p.representative()) for n, p in mc.items()]
    for group, name, param, value in checks:
        loc = (group, name) if group == "grid" else (group, "parameters", name)
        overrides = dict(spec.overrides) | {target: value for target in param.targets}
        _try(sweep, overrides, loc, ".".join(map(str, loc)))


def _try(sweep: Sweep, overrides: dict, loc: tuple, field: str) -> None:
    try:
        with_overrides(sweep.scenario, overrides)
    except ScenarioError as exc:
        raise SweepError(f"{sweep.where(*loc)}: {field}: {exc}") from None
