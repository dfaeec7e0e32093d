"""Sweep figures: metric distributions per controller, metric against each parameter, wins."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..report.figures import submit_figures
from ..report.style import controller_colours, safe_filename
from .outputs import SUMMARY_METRICS, param_columns
from .stats import finite, ok_rows, win_fractions

#: Metrics drawn as distributions: RMSE and chattering (PHYSICS.md §7).
DISTRIBUTIONS = (SUMMARY_METRICS[0], SUMMARY_METRICS[1], SUMMARY_METRICS[3])


def _figure(cols: int, width: float = 4.0, height: float = 3.6):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width * cols, height), layout="constrained")
    return fig, fig.subplots(1, cols, squeeze=False).ravel()


def distributions(rows, controllers, colours):
    """Box plots (with the samples overlaid) of RMSE and chattering per controller."""
    fig, axes = _figure(len(DISTRIBUTIONS))
    good = ok_rows(rows)
    for ax, (column, heading, scale, unit) in zip(axes, DISTRIBUTIONS):
        data = [scale * finite(r.get(column) for r in good if r["controller"] == c) for c in controllers]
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
        ax.set_ylabel(f"{heading} ({unit})")
        ax.set_title(heading)
        ax.grid(True, axis="y", alpha=0.3)
    return fig


def against_parameter(rows, controllers, colours, column: str, grid: bool, xlabel: str):
    """RMSE and chattering against one parameter: every complete run, joined by medians on a grid."""
    fig, axes = _figure(2, width=5.0)
    name = column.removeprefix("param.")
    for ax, (key, heading, scale, unit) in zip(axes, (SUMMARY_METRICS[0], SUMMARY_METRICS[3])):
        for c in controllers:
            pairs = [(r.get(column), r.get(key)) for r in ok_rows(rows) if r["controller"] == c]
            pairs = [(float(x), scale * float(y)) for x, y in pairs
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
        ax.set_ylabel(f"{heading} ({unit})")
        ax.set_title(f"{heading} against {name}")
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
    ax.set_title(f"Lowest {metric}, {counted} samples ({tied} ties, won by none)")
    ax.grid(True, axis="y", alpha=0.3)
    return fig


#: Units of the scenario fields a sweep commonly varies, by the last part of their dotted path.
FIELD_UNITS = {
    "payload": "kg", "mn": "kg", "mab": "kg", "mb": "kg", "mc": "kg", "bv": "N·m·s/rad", "tau_c": "N·m",
    "omega_s": "rad/s", "Jm": "kg·m²", "tau_max": "N·m", "K": "N·m", "phi": "N·m", "Kp": "N·m/rad",
    "Kd": "N·m·s/rad", "KI": "N·m/(rad·s)", "T": "s", "duration": "s", "h": "s", "controller_period": "s",
    "R": "m", "L": "m", "l": "m", "sB": "m", "sP": "m", "noise_std": "rad", "velocity_noise_std": "rad/s",
}


def _xlabel(sweep, name: str) -> str:
    """A parameter's axis label: its name, its unit when known, and the scenario fields it sets."""
    mc = sweep.spec.monte_carlo.parameters if sweep.spec.monte_carlo else {}
    param = sweep.spec.grid.get(name) or mc[name]
    units = {FIELD_UNITS.get(target.rsplit(".", 1)[-1]) for target in param.targets} - {None}
    unit = f" [{units.pop()}]" if len(units) == 1 else ""
    return f"{name}{unit} ({', '.join(param.targets)})"


def write_sweep_figures(sweep, rows, out: Path, formats=("png",)) -> list[Path]:
    """Write every sweep figure, drawn by the output pool when it runs (:mod:`delta_cosim.report.pool`);
    returns the paths."""
    controllers = sweep.controllers
    colours = controller_colours([(c, sweep.scenario.controller(c).law) for c in controllers])
    common = dict(rows=rows, controllers=controllers, colours=colours)
    jobs = {"distributions": (distributions, common), "wins": (wins, common | dict(metric=sweep.spec.metric))}
    for column in param_columns(sweep):
        name = column.removeprefix("param.")
        jobs[f"metrics_vs_{safe_filename(name)}"] = (against_parameter, common | dict(
            column=column, grid=name in sweep.spec.grid, xlabel=_xlabel(sweep, name)))
    return submit_figures(jobs, out, formats)()
