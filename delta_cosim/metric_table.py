"""The metrics of a run, declared once: name, unit, per joint or one number, and where each is shown.

:func:`delta_cosim.metrics.compute_metrics` computes them (PHYSICS.md §7) into ``metrics[group][key]``;
everything that lists, flattens, tabulates or draws metrics reads :data:`METRICS`: the flat row of
a sweep table (:func:`delta_cosim.metrics.flatten_metrics`), the run summary table
(:mod:`delta_cosim.report.summary`), the sweep summary (:mod:`delta_cosim.sweep.outputs`) and the
sweep figures (:mod:`delta_cosim.sweep.figures`). A new metric is one row here plus its computation.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Shown:
    """How a table or figure shows a metric: its heading, and ``value × scale`` in ``unit``."""

    heading: str
    scale: float
    unit: str

    def label(self) -> str:
        """``heading (unit)``, for a column or an axis."""
        return f"{self.heading} ({self.unit})"


@dataclass(frozen=True)
class Metric:
    """One metric of a run.

    Attributes
    ----------
    group, key : str
        Where :func:`~delta_cosim.metrics.compute_metrics` puts it: ``metrics[group][key]``.
    unit : str
        The SI unit of the value.
    per_joint : bool
        Three numbers (joints 1..3, or axes x, y, z), else one.
    summary : Shown or None
        Its row in the run's summary table (a per-joint metric shows its largest entry).
    sweep : Shown or None
        Its column in ``sweep_summary.md`` (median and 90 % interval per controller).
    figures : tuple of str
        The sweep figures that draw it: ``distributions`` (per controller), ``against_parameter``.
    """

    group: str
    key: str
    unit: str
    per_joint: bool
    summary: Shown | None = None
    sweep: Shown | None = None
    figures: tuple[str, ...] = ()

    @property
    def column(self) -> str:
        """Its name in a flat row: ``joint_rmse_total`` (per-joint ones add ``_1``, ``_2``, ``_3``)."""
        return f"{self.group}_{self.key}"

    def columns(self) -> list[str]:
        """Its columns in a flat row."""
        return [f"{self.column}_{j}" for j in (1, 2, 3)] if self.per_joint else [self.column]


def _tracking(group: str, unit: str, summary: Shown, sweep: Shown, figures: tuple[str, ...],
              largest: Shown) -> tuple[Metric, ...]:
    """The four tracking metrics of the joint (e, rad) or Cartesian (p_d − p, m) error: RMSE per
    joint or axis and total (paper eq. 23), max |error| per joint or axis and overall."""
    return (Metric(group, "rmse", unit, True), Metric(group, "rmse_total", unit, False, summary, sweep, figures),
            Metric(group, "max_abs_error", unit, True), Metric(group, "max_abs_error_total", unit, False, largest))


#: Every metric, in the order of a flat row and of the tables.
METRICS: tuple[Metric, ...] = (
    *_tracking("joint", "rad", Shown("RMSE θ total", 1.0, "rad"), Shown("total joint RMSE", 1e3, "mrad"),
               ("distributions", "against_parameter"), Shown("max |e|", 1.0, "rad")),
    *_tracking("cartesian", "m", Shown("RMSE p total", 1e3, "mm"), Shown("total Cartesian RMSE", 1e3, "mm"),
               ("distributions",), Shown("max |p_d − p|", 1e3, "mm")),
    Metric("torque", "max_abs", "N·m", True),
    Metric("torque", "max_abs_total", "N·m", False, Shown("max |τ|", 1.0, "N·m"), Shown("max |τ|", 1.0, "N·m")),
    Metric("torque", "rms", "N·m", True, Shown("RMS τ (max joint)", 1.0, "N·m")),
    Metric("torque", "effort", "N²·m²·s", True),
    Metric("torque", "effort_total", "N²·m²·s", False, Shown("effort ∫τ²dt", 1.0, "N²·m²·s")),
    Metric("chattering", "total_variation", "N·m", True),
    Metric("chattering", "total_variation_total", "N·m", False, Shown("TV(τ)", 1.0, "N·m"), Shown("TV(τ)", 1.0, "N·m"),
           ("distributions", "against_parameter")),
    Metric("chattering", "mean_abs_rate", "N·m/s", True, Shown("mean |dτ/dt| (max joint)", 1.0, "N·m/s")),
    Metric("chattering", "hf_power_fraction", "1", True, Shown("power above cutoff (max joint)", 100.0, "%")),
    Metric("chattering", "surface_sign_change_rate", "1/s", True, Shown("S sign changes (max joint)", 1.0, "1/s")),
)
#: The metric groups of :func:`~delta_cosim.metrics.compute_metrics`, in order.
GROUPS = tuple(dict.fromkeys(m.group for m in METRICS))
#: Each metric by its flat column name (``joint_rmse_total``).
BY_COLUMN = {m.column: m for m in METRICS}
#: The run summary table's rows and the sweep summary's columns, in order.
SUMMARY_METRICS = tuple(m for m in METRICS if m.summary)
SWEEP_METRICS = tuple(m for m in METRICS if m.sweep)


def row_layout() -> tuple[tuple[Metric, int, int], ...]:
    """Each metric with its first column and width among the metric columns of a flat row."""
    out, column = [], 0
    for m in METRICS:
        width = 3 if m.per_joint else 1
        out.append((m, column, width))
        column += width
    return tuple(out)


def metric(column: str) -> Metric:
    """The metric of the flat column ``column`` (``joint_rmse_total``)."""
    return BY_COLUMN[column]


def drawn_in(figure: str) -> tuple[Metric, ...]:
    """The metrics the sweep figure ``figure`` draws, in table order."""
    return tuple(m for m in METRICS if figure in m.figures)
