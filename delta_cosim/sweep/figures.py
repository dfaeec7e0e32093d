"""Sweep figures: metric distributions per controller, metric against each parameter, wins."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..report.figures import submit_figures
from ..report.style import controller_colours, safe_filename
from ..metric_table import drawn_in
from .axes import axis_label, plant_variables
from .spec import param_columns
from .stats import finite, ok_rows, win_fractions


def _figure(cols: int, width: float = 4.0, height: float = 3.6):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width * cols, height), layout="constrained")
    return fig, fig.subplots(1, cols, squeeze=False).ravel()


def distributions(rows, controllers, colours):
    """Box plots (with the samples overlaid) per controller of the metrics the table draws as
    distributions (RMSE and chattering)."""
    shown = drawn_in("distributions")
    fig, axes = _figure(len(shown))
    good = ok_rows(rows)
    for ax, m in zip(axes, shown):
        heading = m.sweep.heading
        data = [m.sweep.scale * finite(r.get(m.column) for r in good if r["controller"] == c) for c in controllers]
        shown = [i for i, d in enumerate(data) if d.size]
        if not shown:
            continue
        boxes = ax.boxplot([data[i] for i in shown], positions=shown, widths=0.6, patch_artist=True, showfliers=False,
                           medianprops={"color": "black"})
        for i, box in zip(shown, boxes["boxes"]):
            box.set(facecolor=colours[controllers[i]], alpha=0.35, edgecolor=colours[controllers[i]])
            jitter = np.random.default_rng(i).uniform(-0.15, 0.15, data[i].size)  # fixed: figures reproduce
            ax.scatter(i + jitter, data[i], s=6, color=colours[controllers[i]], alpha=0.7)
        _log_if_wide(ax)
        ax.set_xticks(range(len(controllers)), controllers)
        ax.set_ylabel(m.sweep.label())
        ax.set_title(heading)
        ax.grid(True, axis="y", alpha=0.3)
    return fig


def against_parameter(rows, controllers, colours, column: str, grid: bool, xlabel: str):
    """The metrics the table draws against a parameter (RMSE and chattering): every complete run,
    joined by medians on a grid."""
    shown = drawn_in("against_parameter")
    fig, axes = _figure(len(shown), width=5.0)
    name = column.removeprefix("param.")
    for ax, m in zip(axes, shown):
        for c in controllers:
            pairs = [(r.get(column), r.get(m.column)) for r in ok_rows(rows) if r["controller"] == c]
            pairs = [(float(x), m.sweep.scale * float(y)) for x, y in pairs
                     if isinstance(x, (int, float)) and isinstance(y, (int, float))]
            if not pairs:
                continue
            x, y = np.array(pairs).T
            ax.scatter(x, y, s=10, color=colours[c], alpha=0.6, label=c)
            if grid:
                values = np.unique(x)
                ax.plot(values, [np.median(y[x == v]) for v in values], color=colours[c], lw=1.5)
        _log_if_wide(ax)
        ax.locator_params(axis="x", nbins=5)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(m.sweep.label())
        ax.set_title(f"{m.sweep.heading} against {name}")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize="small")
    return fig


def _log_if_wide(ax) -> None:
    """Log scale when the plotted values span more than 30×, so small errors stay readable."""
    data = [np.asarray(c.get_offsets())[:, 1] for c in ax.collections]
    values = np.concatenate(data) if data else np.zeros(0)
    if values.size and np.all(values > 0) and values.max() > 30 * values.min():
        ax.set_yscale("log")


def wins(rows, controllers, colours, metric: str):
    """Bar chart: fraction of samples each controller wins."""
    fractions, counted, tied = win_fractions(rows, controllers, metric)
    fig, axes = _figure(1, width=5.0)
    ax = axes[0]
    ax.bar(range(len(controllers)), [100 * np.nan_to_num(fractions[c]) for c in controllers],
           color=[colours[c] for c in controllers])
    ax.set_xticks(range(len(controllers)), controllers)
    ax.set_ylabel("samples won (%)")
    ax.set_ylim(0, 100)
    ax.set_title(f"Lowest {metric}\n{counted} samples, {tied} ties (won by none)")
    ax.grid(True, axis="y", alpha=0.3)
    return fig


def write_sweep_figures(sweep, rows, out: Path, formats=("png",)) -> list[Path]:
    """Write every sweep figure, drawn by the output pool when it runs (:mod:`delta_cosim.report.pool`);
    returns the paths."""
    controllers = sweep.controllers
    colours = controller_colours([(c, sweep.scenario.controller(c).law) for c in controllers])
    common = dict(rows=rows, controllers=controllers, colours=colours)
    jobs = {"distributions": (distributions, common), "wins": (wins, common | dict(metric=sweep.spec.metric))}
    variables = plant_variables(sweep.scenario)  # for the units the FMU declares
    for column in param_columns(sweep):
        name = column.removeprefix("param.")
        jobs[f"metrics_vs_{safe_filename(name)}"] = (against_parameter, common | dict(
            column=column, grid=name in sweep.spec.grid, xlabel=axis_label(sweep, name, variables)))
    return submit_figures(jobs, out, formats)()
