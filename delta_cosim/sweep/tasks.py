"""One sweep task (a sample × a controller), run on a Dask worker or serially: a table row out.

:func:`execute` never raises for a failing sample: the error becomes the row's ``reason``, so one bad
sample (divergence, an FMU error, an unreachable trajectory) leaves the rest of the sweep running.
"""
from __future__ import annotations

import atexit
import math
import time
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

from .. import cosim, metric_windows
from .. import scenario as scenarios
from ..cosim.master import simulate_prepared
from ..cosim.preparation import still_current
from ..cosim.setup_cache import SetupCache
from ..errors import DeltaCosimError, one_line
from ..metric_windows import metric_columns
from .samples import Sample
from .spec import param_column_names

#: Row statuses: ``ok`` (complete run), ``incomplete`` (the run stopped early, metrics over what was
#: recorded), ``failed`` (an error before or during the run), ``lost`` (the task never returned,
#: e.g. its workers died more often than the retries allow; resuming reruns these).
STATUSES = ("ok", "incomplete", "failed", "lost")

#: Metric columns of every row for the whole run (from :func:`flatten_metrics`), in table order; the
#: columns of the other metric windows (``settled.joint_rmse_total``, ...) follow them.
METRIC_COLUMNS = metric_columns([])
_METRIC_SET, _NAN_METRICS = frozenset(METRIC_COLUMNS), dict.fromkeys(METRIC_COLUMNS, math.nan)
#: The columns that time a task, s, after its metrics: the CPU time of its run's step loop alone
#: (``stepping_s``, the work a sweep exists for) and the wall time of the whole task (set-up, run,
#: metrics). They differ between two runs of the same task; every other column is reproducible.
TIMING_COLUMNS = ("stepping_s", "wall_s")


@dataclass(frozen=True)
class Task:
    """One unit of work: run ``controller`` on the base scenario with ``sample``'s overrides."""

    key: str
    sample: Sample
    controller: str
    law: str


def reproducible(row: dict[str, Any]) -> dict[str, Any]:
    """``row`` without its :data:`TIMING_COLUMNS`, NaN spelt ``"NaN"`` (NaN equals nothing, itself
    included): two runs of one task, anywhere, give equal ones."""
    return {k: "NaN" if isinstance(v, float) and v != v else v for k, v in row.items() if k not in TIMING_COLUMNS}


def blank_row(task: Task, status: str, reason: str = "") -> dict[str, Any]:
    """A row with the task's identity and parameters, NaN metrics, and the given status."""
    sample = task.sample
    names = tuple(sample.params)
    row = row_template(names).copy()  # every column in its place: filled, not grown key by key
    row["key"], row["sample"], row["index"] = task.key, sample.id, sample.index
    row["controller"], row["law"], row["status"], row["reason"] = task.controller, task.law, status, reason
    row.update(zip(param_column_names(names), sample.params.values()))
    return row


@lru_cache(maxsize=16)
def row_template(names: tuple[str, ...]) -> dict[str, Any]:
    """A row's columns in table order for parameters ``names`` (the task's identity, ``param.<name>``
    for each, the metric columns, the :data:`TIMING_COLUMNS`), NaN but the identity; shared: copy it."""
    row = dict.fromkeys(IDENTITY)
    row |= dict.fromkeys(param_column_names(names))
    row |= _NAN_METRICS
    row |= dict.fromkeys(TIMING_COLUMNS, math.nan)
    return row


#: The columns that name a row's task, first in every row.
IDENTITY = ("key", "sample", "index", "controller", "law", "status", "reason")


@lru_cache(maxsize=16)
def identity_columns(names: tuple[str, ...]) -> tuple[str, ...]:
    """The columns of a :func:`blank_row` for parameters ``names`` that are not metric columns: the
    task's identity, its parameters and the :data:`TIMING_COLUMNS`."""
    return tuple(name for name in row_template(names) if name not in _METRIC_SET)


def failure_reason(exc: BaseException) -> str:
    """An exception as one line; user errors as their message, others with their type."""
    text = one_line(exc)
    return text if isinstance(exc, DeltaCosimError) else f"{type(exc).__name__}: {text}"


#: The set-up the tasks of this process share (a sample's scenario and whole set-up for its
#: controllers; trajectory, reference, opened plant FMU, law rigs and plant instances across
#: samples), each keyed by what it is built from, so a sample that changes it builds its own. Closed at exit.
PROCESS_CACHE = SetupCache()
atexit.register(PROCESS_CACHE.clear)


def task_overrides(task: Task, artifacts) -> dict:
    """The task's sample's overrides, on this machine's copy of the plant FMU (an override of its own
    only where that is not the base scenario's file, or the sample names one)."""
    local, overrides = artifacts.local_fmu(), dict(task.sample.overrides)
    if local != artifacts.scenario.plant.fmu or "plant.fmu" in overrides:
        overrides["plant.fmu"] = str(local)
    return overrides


def _prepared(task: Task, artifacts, cache: SetupCache):
    """The set-up of the task's sample, through ``cache``'s tables of scenarios and set-ups."""
    overrides = task_overrides(task, artifacts)
    scenario = cache.scenario(artifacts.scenario, overrides, lambda: scenarios.with_overrides(artifacts.scenario, overrides))
    return cosim.prepare(scenario, cache=cache)


def _measured(record) -> tuple[bool, str, dict, float]:
    """What a task's row takes of its run's record: complete or not, the message, the metrics and
    the step loop's CPU time (s)."""
    return record.complete, record.message, metric_windows.measured_row(record), record.extra["stepping_cpu_s"]


#: The artifacts whose plugins and laws this process installed last (held, so the identity stays its own).
_installed: list = [None]


def execute(task: Task, artifacts, cache: SetupCache | None = PROCESS_CACHE) -> dict[str, Any]:
    """Run one task and return its row (status ``ok``, ``incomplete`` or ``failed``).

    Parameters
    ----------
    task : Task
        The sample and controller.
    artifacts : Artifacts
        The prepared scenario, FMU and laws (:func:`delta_cosim.sweep.artifacts.prepare`).
    cache : SetupCache or None
        Set-up shared between tasks; None builds everything afresh (same row, slower).
    """
    start = time.perf_counter()
    try:
        if artifacts is not _installed[0]:  # a worker's tasks share one artifacts object: installed once
            artifacts.install_plugins()  # before the scenario is validated again: it may name a plugin's types
            artifacts.install_laws()
            _installed[0] = artifacts
        if cache is None:
            scenario = scenarios.with_overrides(artifacts.scenario, task_overrides(task, artifacts))
            taken = _measured(cosim.simulate(scenario, task.controller))
        else:  # the sample's other controllers find its scenario, and its whole set-up, in the cache
            prep = cache.sample_prepared(task.sample, artifacts, lambda: _prepared(task, artifacts, cache), still_current)
            try:  # the record's tables are reused by the next run: what the row needs is taken at once
                taken = simulate_prepared(prep, prep.controller_index(task.controller), measure=_measured)
            finally:
                prep.close()  # frees nothing the cache keeps
        complete, message, measured, stepping = taken
        row = blank_row(task, "ok" if complete else "incomplete", message)
        for name in identity_columns(tuple(task.sample.params)):  # a metric never replaces the task's identity
            if name in measured:
                del measured[name]
        row |= measured
        row["stepping_s"] = stepping
    except Exception as exc:  # any failure is this sample's result, not the sweep's end
        row = blank_row(task, "failed", failure_reason(exc))
    row["wall_s"] = time.perf_counter() - start
    return row
