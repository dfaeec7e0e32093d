"""Sweep figures: metric distributions per controller, metric against each parameter, wins.

The client reduces the rows to the few arrays each figure shows (:func:`figure_jobs`), so a drawing
worker receives kilobytes, not every row; the drawing functions take those arrays and draw with
fixed margins (measuring every label, as constrained layout does, would cost about half of a
figure's drawing time). A drawing process draws them on figures it keeps
(:mod:`delta_cosim.report.kept`): a blank one of each kind, made while the sweep sets up
(:func:`prepare_drawing`), and the figure against one parameter redrawn for the next.
"""
from __future__ import annotations

import re
from functools import lru_cache
from pathlib import Path

import numpy as np

from ..report.figures import submit_figures
from ..report.style import MARKERS, controller_colours, safe_filename
from ..metric_table import drawn_in
from .axes import axis_label, plant_variables
from .spec import param_columns
from .stats import ok_rows, win_fractions

#: Margins around the axes and the gap between them, inches (left, right, top, bottom, gap): room
#: for the tick labels, the axis labels and a one-line title.
MARGINS = (0.75, 0.15, 0.35, 0.55, 0.85)
#: Bottom margin of axes with tick labels but no axis label below them, inches.
BOTTOM_UNLABELLED = 0.35
#: Height of the legend row below the axes, inches.
LEGEND_ROW = 0.3
#: Where an axes title goes: a fixed place above the axes (else matplotlib measures the tick labels).
TITLE_AT = {"y": 1.0, "pad": 5.0}


def _layouts() -> dict[str, dict]:
    """:func:`_figure`'s arguments for each kind of sweep figure (the panels are the metric table's)."""
    return {"distributions": dict(cols=len(drawn_in("distributions"))),
            "against_parameter": dict(cols=len(drawn_in("against_parameter")), width=5.0, xlabel=True, legend=True),
            "wins": dict(cols=1, width=5.0, top=MARGINS[2] + 0.25)}  # a two-line title


def _maker(kind: str, cols: int):
    """``make()`` -> a new figure of ``kind`` with ``cols`` panels (:func:`_figure`)."""
    from functools import partial

    return partial(_figure, **_layouts()[kind] | {"cols": cols})


def _take(kind: str, cols: int, reuse: bool, strip=None):
    """A figure of ``kind`` with ``cols`` panels to draw on: with ``reuse``, this process's kept
    one (:func:`delta_cosim.report.kept.take`), else a new one."""
    from ..report import kept

    make = _maker(kind, cols)
    return kept.take((kind, cols), make, strip) if reuse else make()


def make_blanks() -> None:
    """Make a blank figure of each kind of sweep figure in this process, for the sweep's figures to
    be drawn on (:mod:`delta_cosim.report.kept`)."""
    from ..report import kept

    for kind, layout in _layouts().items():
        kept.blank((kind, layout["cols"]), _maker(kind, layout["cols"]))


def prepare_drawing() -> None:
    """Have the drawing worker, if one runs, make the blank figures now (:func:`make_blanks`): called
    as a sweep starts, it does so while the sweep sets up, with a core to spare, instead of after
    the last run; its copies forked later inherit them."""
    from ..report import pool

    if pool.draw_processes():
        pool.submit(make_blanks)


def _figure(cols: int, width: float = 4.0, height: float = 3.6, top: float = MARGINS[2], xlabel: bool = False,
            legend: bool = False):
    """A figure of ``cols`` axes side by side, each ``width`` × ``height`` inches with its margins
    (below them room for an x-axis label and a legend row if asked)."""
    from matplotlib.figure import Figure

    left, right, _, bottom, gap = MARGINS
    bottom = (bottom if xlabel else BOTTOM_UNLABELLED) + (LEGEND_ROW if legend else 0.0)
    fig = Figure(figsize=(width * cols, height))
    axes = fig.subplots(1, cols, squeeze=False).ravel()
    w, h = fig.get_size_inches()
    cell = (w - left - right - (cols - 1) * gap) / cols
    fig.subplots_adjust(left=left / w, right=1 - right / w, top=1 - top / h, bottom=bottom / h, wspace=gap / cell)
    return fig, axes


def _numbers(values) -> np.ndarray:
    """``values`` as floats, NaN where a value is not a number (None, text)."""
    return np.fromiter((v if isinstance(v, (int, float)) else np.nan for v in values), dtype=float)


def _log_if_wide(ax, values: list[np.ndarray]) -> None:
    """Log scale when the plotted values span more than 30×, so small errors stay readable."""
    from ..report.drawing import _log_axis

    v = np.concatenate(values) if values else np.zeros(0)
    v = v[np.isfinite(v)]
    if v.size and np.all(v > 0) and v.max() > 30 * v.min():
        _log_axis(ax)


def distributions(panels, controllers, colours, reuse: bool = False):
    """Box plots (with the samples overlaid) per controller of the metrics the table draws as
    distributions (RMSE and chattering). ``panels``: per metric its heading, axis label and the
    finite values of each controller, in its sweep unit. ``reuse``: draw on this process's blank
    figure if it has one (:func:`_take`)."""
    fig, axes = _take("distributions", len(panels), reuse)
    for ax, (heading, label, data) in zip(axes, panels):
        shown = [i for i, d in enumerate(data) if d.size]
        if not shown:
            continue
        boxes = ax.boxplot([data[i] for i in shown], positions=shown, widths=0.6, patch_artist=True, showfliers=False,
                           medianprops={"color": "black"})
        for i, box in zip(shown, boxes["boxes"]):
            box.set(facecolor=colours[controllers[i]], alpha=0.35, edgecolor=colours[controllers[i]])
            jitter = np.random.default_rng(i).uniform(-0.15, 0.15, data[i].size)  # fixed: figures reproduce
            ax.scatter(i + jitter, data[i], s=6, color=colours[controllers[i]], alpha=0.7)
        _log_if_wide(ax, [data[i] for i in shown])
        ax.set_xticks(range(len(controllers)), controllers)
        ax.set_xlim(-0.5, len(controllers) - 0.5)
        ax.set_ylabel(label)
        ax.set_title(heading, **TITLE_AT)
        ax.grid(True, axis="y", alpha=0.3)
    return fig


def against_parameter(panels, controllers, colours, grid: bool, xlabel: str, name: str, reuse: bool = False):
    """The metrics the table draws against a parameter (RMSE and chattering): every complete run,
    joined by medians on a grid. ``panels``: per metric its heading, axis label and per controller
    the (x, y) of its runs, y in the metric's sweep unit.

    With ``reuse`` the figure is this process's kept one (:func:`_take`), which the next figure
    against a parameter drawn with ``reuse`` redraws: only the data, the scales, the labels and,
    if its entries change, the legend are drawn anew; its axes and ticks, a third of the cost of
    such a figure, are made once.
    """
    from matplotlib.colors import to_rgba

    fig, axes = _take("against_parameter", len(panels), reuse, _strip)
    stripped = getattr(fig, "stripped_points", {})  # the point sets the last figure drew, by panel and controller
    for i, (ax, (heading, label, points)) in enumerate(zip(axes, panels)):
        for k, (c, (x, y)) in enumerate(zip(controllers, points)):
            if not x.size:
                continue
            earlier = stripped.pop((i, k, c, colours[c]), None)
            if earlier is not None:  # the same markers again: only the points move (a new set costs ten times more)
                earlier.set_offsets(np.column_stack([x, y]))
                ax.add_collection(earlier)
                ax.autoscale()
            else:
                # Hollow markers of a shape per controller: where two controllers' runs coincide
                # (PID's and PD-ASMC's torque variation), the one drawn first still shows through.
                # A face of zero alpha rather than none, and the alpha in the edge colour: a marker
                # of one face and one edge colour is rasterised once and stamped at each point (each
                # at a whole pixel), a third of the time of drawing every point's outline as a path.
                points_set = ax.scatter(x, y, s=14, marker=MARKERS[k % len(MARKERS)], facecolors=(0.0, 0.0, 0.0, 0.0),
                                        edgecolors=to_rgba(colours[c], 0.8), linewidths=0.8, label=c)
                points_set.key = (i, k, c, colours[c])
            if grid:
                values = np.unique(x)
                ax.plot(values, [np.median(y[x == v]) for v in values], color=colours[c], lw=1.5)
        _log_if_wide(ax, [y for _, y in points])
        ax.locator_params(axis="x", nbins=5)
        # A noise std of 0.0001 rad reads "1" with "×10⁻⁴" beside the axis, not as ticks of "0.000100".
        if not isinstance(ax.xaxis.get_major_formatter(), _power_of_ten_formatter()):
            ax.xaxis.set_major_formatter(_power_of_ten_formatter()())
        ax.ticklabel_format(axis="x", style="sci", scilimits=(-3, 4))
        ax.set_xlabel(xlabel)
        ax.set_ylabel(label)
        ax.set_title(f"{heading} against {name}", **TITLE_AT)
        ax.grid(True, alpha=0.3)
    _legend_below(fig, axes[0], [(c, k, colours[c]) for k, (c, (x, _)) in enumerate(zip(controllers, panels[0][2]))
                                 if x.size])
    return fig


#: Unicode superscripts of an exponent's characters.
_SUPERSCRIPT = str.maketrans("0123456789-\u2212", "⁰¹²³⁴⁵⁶⁷⁸⁹⁻⁻")


@lru_cache(maxsize=1)
def _power_of_ten_formatter():
    """A ScalarFormatter class whose tick labels are plain text and whose power of ten beside the
    axis reads "×10⁻⁴" in Unicode. Matplotlib's own way to that text (``useMathText``) writes every
    tick label as mathtext too, which parses each new one: a third of such a figure's first drawing."""
    from matplotlib.ticker import ScalarFormatter

    class PowerOfTenFormatter(ScalarFormatter):
        def get_offset(self) -> str:
            def power(match) -> str:
                return "×10" + match.group(1).lstrip("+").translate(_SUPERSCRIPT)

            return re.sub(r"1e([-+\u2212]?\d+)", power, super().get_offset(), count=1)

    return PowerOfTenFormatter


def _strip(fig, axes) -> None:
    """Take off what :func:`against_parameter` drew on ``fig``: the points (kept aside as
    ``fig.stripped_points``, for the next figure to move) and lines, the log scale, the data
    limits and the view limits (back to those of new axes); not the legend, which the next figure
    keeps if its entries are the same."""
    from matplotlib.transforms import Bbox

    fig.stripped_points = {points.key: points for ax in axes for points in ax.collections}
    for ax in axes:
        for artist in [*ax.collections, *ax.lines]:
            artist.remove()
        ax.set_yscale("linear")
        ax.dataLim.set(Bbox.null())
        ax.ignore_existing_data_limits = True  # the next data set the limits afresh (minimum positive too)
        ax.viewLim.set(Bbox.unit())


def _legend_below(fig, ax, entries) -> None:
    """The legend of ``ax``'s points in one row below the axes, clear of them; a legend of the same
    ``entries`` (controller, marker number, colour) already there is kept (it is drawn alike)."""
    shown = fig.legends[0] if fig.legends else None
    if shown is not None and getattr(shown, "entries", None) == entries:
        return
    if shown is not None:
        shown.remove()
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        legend = fig.legend(handles, labels, loc="lower center", ncol=len(handles), frameon=False, fontsize="small",
                            bbox_to_anchor=(0.5, 0.0))
        legend.entries = entries


def wins(fractions, counted: int, tied: int, controllers, colours, metric: str, reuse: bool = False):
    """Bar chart: fraction of samples each controller wins (``reuse``: on this process's blank
    figure if it has one, :func:`_take`)."""
    fig, axes = _take("wins", 1, reuse)
    ax = axes[0]
    ax.bar(range(len(controllers)), [100 * np.nan_to_num(fractions[c]) for c in controllers],
           color=[colours[c] for c in controllers])
    ax.set_xticks(range(len(controllers)), controllers)
    ax.set_ylabel("samples won (%)")
    ax.set_ylim(0, 100)
    ax.set_title(f"Lowest {metric}\n{counted} samples, {tied} ties (won by none)", **TITLE_AT)
    ax.grid(True, axis="y", alpha=0.3)
    return fig


def figure_jobs(sweep, rows) -> dict[str, tuple]:
    """Every sweep figure as ``stem -> (draw, kwargs)``, the kwargs reduced from ``rows`` to the
    arrays drawn: the complete runs' values of each metric shown, per controller. Each is drawn
    with ``reuse`` (on the drawing process's kept figure of its kind): the figures are drawn and
    saved one at a time (:func:`delta_cosim.report.figures.draw_and_save`)."""
    controllers = sweep.controllers
    colours = controller_colours([(c, sweep.scenario.controller(c).law) for c in controllers])
    good = ok_rows(rows)
    mine = [np.fromiter((r["controller"] == c for r in good), dtype=bool, count=len(good)) for c in controllers]
    columns: dict[str, np.ndarray] = {}

    def column(name: str) -> np.ndarray:
        if name not in columns:
            columns[name] = _numbers(r.get(name) for r in good)
        return columns[name]

    shown = drawn_in("distributions")
    panels = [(m.sweep.heading, m.sweep.label(),
               [m.sweep.scale * v[np.isfinite(v)] for v in (column(m.column)[k] for k in mine)]) for m in shown]
    common = dict(controllers=controllers, colours=colours, reuse=True)
    fractions, counted, tied = win_fractions(rows, controllers, sweep.spec.metric)
    jobs = {"distributions": (distributions, common | dict(panels=panels)),
            "wins": (wins, common | dict(fractions=fractions, counted=counted, tied=tied, metric=sweep.spec.metric))}
    variables = plant_variables(sweep.scenario)  # for the units the FMU declares
    against = drawn_in("against_parameter")
    numeric = {m.column: _is_number(good, m.column) for m in against}
    for param in param_columns(sweep):
        name = param.removeprefix("param.")
        x = column(param)
        panels = []
        for m in against:
            y = column(m.column)
            # a run is drawn when its parameter and metric are numbers (a NaN metric leaves a gap)
            keep = [k & ~np.isnan(x) & numeric[m.column] for k in mine]
            panels.append((m.sweep.heading, m.sweep.label(), [(x[k], m.sweep.scale * y[k]) for k in keep]))
        jobs[f"metrics_vs_{safe_filename(name)}"] = (against_parameter, common | dict(
            panels=panels, grid=name in sweep.spec.grid, xlabel=axis_label(sweep, name, variables), name=name))
    return jobs


def _is_number(rows, column: str) -> np.ndarray:
    return np.fromiter((isinstance(r.get(column), (int, float)) for r in rows), dtype=bool, count=len(rows))


def submit_sweep_figures(sweep, rows, out: Path, formats=("png",)):
    """Hand every sweep figure to the output pool (:mod:`delta_cosim.report.pool`; drawn here and now
    when none runs) and return ``collect()``, which waits for them and returns their paths."""
    return submit_figures(figure_jobs(sweep, rows), out, formats)


def write_sweep_figures(sweep, rows, out: Path, formats=("png",)) -> list[Path]:
    """Draw every sweep figure (:func:`submit_sweep_figures`) and return the paths."""
    return submit_sweep_figures(sweep, rows, out, formats)()
