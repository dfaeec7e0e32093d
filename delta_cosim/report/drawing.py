"""The run figures' drawing functions, from the picklable data of :mod:`delta_cosim.report.figures`.

Each takes its data and ``size`` (``output.figure_size``) and returns a matplotlib ``Figure`` (the
object-oriented API with the Agg canvas: no pyplot state, no GUI backend). Matplotlib is imported
here only, when a figure is drawn.
"""
from __future__ import annotations

import numpy as np

from .style import figure_size

#: Share of the axis span added above and below the plotted values (linear axes).
MARGIN = 0.06


#: Margins around the axes, inches (left, right, top, bottom above the legend), and the gaps
#: between axes (horizontal, vertical): fixed, since measuring every label (constrained layout)
#: would cost about half of a figure's drawing time.
MARGINS = (0.72, 0.12, 0.40, 0.42)
GAPS = (0.55, 0.22)

#: Where an axes title goes: a fixed place above the axes (matplotlib otherwise measures the
#: tick labels to place it, a tenth of a figure's drawing time).
TITLE_AT = {"y": 1.0, "pad": 4.0}

#: Height of one row of the legend below the axes, inches.
LEGEND_ROW = 0.2


def _figure(size, rows: int, cols: int, aspect: float, legend_rows: int = 1, top: float = MARGINS[2],
            gaps=GAPS, **kwargs):
    """A new figure and its axes, flat. Fixed margins, in inches, keep its labels at any size;
    with a style file (``figure.constrained_layout.use`` set) constrained layout places them."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=figure_size(size, aspect))
    axes = fig.subplots(rows, cols, squeeze=False, **kwargs).ravel()
    if fig.get_layout_engine() is None:
        width, height = fig.get_size_inches()
        left, right, _, bottom = MARGINS
        bottom += LEGEND_ROW * legend_rows
        cell_w = (width - left - right - (cols - 1) * gaps[0]) / cols
        cell_h = (height - top - bottom - (rows - 1) * gaps[1]) / rows
        fig.subplots_adjust(left=left / width, right=1 - right / width, top=1 - top / height, bottom=bottom / height,
                            wspace=gaps[0] / cell_w, hspace=gaps[1] / cell_h)
    return fig, axes


def _legend_rows(n: int, ncols: int = 3) -> int:
    return -(-n // ncols)


def _plot(ax, line: dict, steps: bool = False) -> None:
    """One controller's line (or min/max band) of :func:`~delta_cosim.report.figures.channel_lines`."""
    if "y" in line:
        ax.plot(line["t"], line["y"], color=line["colour"], linestyle=line["dashes"], zorder=line["zorder"],
                lw=line.get("lw", 1.0), drawstyle="steps-post" if steps else "default",
                marker=line["marker"] if steps else None, markersize=line.get("marker_size", 3), markerfacecolor="none",
                markeredgewidth=0.6)
    else:  # min to max per bucket, with a thin edge
        ax.fill_between(line["t"], line["lo"], line["hi"], facecolor=line["colour"], edgecolor=line["colour"],
                        lw=0.5, alpha=0.6, zorder=line["zorder"])


_SUPERSCRIPTS = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")


def _power_of_ten(value: float, _position=None) -> str:
    """A log-axis tick label as plain text, ``10⁻³`` (mathtext costs a tenth of a figure)."""
    exponent = int(round(np.log10(value))) if value > 0 else 0
    return "1" if exponent == 0 else f"10{str(exponent).translate(_SUPERSCRIPTS)}"


def _log_axis(ax) -> None:
    """A log y axis: a labelled tick per decade and no minor ticks (each tick is costly to draw)."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullLocator

    ax.set_yscale("log")
    ax.yaxis.set_major_locator(LogLocator(numticks=7))
    ax.yaxis.set_major_formatter(FuncFormatter(_power_of_ten))
    ax.yaxis.set_minor_locator(NullLocator())


def _few_ticks(ax, x: int = 6, y: int = 4) -> None:
    """At most ``x`` and ``y`` intervals between ticks on a linear axes (tick objects are costly)."""
    from matplotlib.ticker import MaxNLocator

    ax.xaxis.set_major_locator(MaxNLocator(x))
    if ax.get_yscale() == "linear":
        ax.yaxis.set_major_locator(MaxNLocator(y))


def _values(lines) -> np.ndarray:
    """Every finite plotted value of the lines that set the axis limits."""
    parts = [np.asarray(v, dtype=float) for line in lines if line["sets_limits"]
             for v in ((line["y"],) if "y" in line else (line["lo"], line["hi"]))]
    values = np.concatenate(parts) if parts else np.zeros(0)
    return values[np.isfinite(values)]


def _set_limits(ax, lines, log: bool) -> None:
    """Y limits from the lines that set them: a line of a run that stopped early may leave them."""
    values = _values(lines)
    if log:
        _log_axis(ax)
        values = values[values > 0]
        if values.size:  # the bottom half-percent is left out: one near-zero sample would add decades
            ax.set_ylim(np.percentile(values, 0.5) / 1.5, values.max() * 1.5)
        return
    if not values.size:
        return
    lo, hi = float(values.min()), float(values.max())
    pad = MARGIN * (hi - lo) if hi > lo else max(abs(hi), 1.0) * 0.1
    ax.set_ylim(lo - pad, hi + pad)


def _mark_stops(ax, lines) -> None:
    """An X where a run that stopped early stopped, held at the axis edge if its value left the axes."""
    lo, hi = ax.get_ylim()
    for line in lines:
        if line.get("stop"):
            t, y = line["stop"]
            y = min(max(y, lo), hi) if np.isfinite(y) else hi
            ax.plot([t], [y], marker="X", markersize=6, color=line["colour"], markeredgecolor="black",
                    markeredgewidth=0.5, clip_on=False, zorder=20)


def _mark_events(axes, marks, span=None) -> None:
    """Plant events as dotted lines, disturbances as red spans, ``span`` (the zoom) grey; the
    words on the top axes only."""
    for ax in axes:
        if span is not None:
            ax.axvspan(*span, color="0.85", lw=0, zorder=0)
        for m in marks:
            if m["t1"] is None:
                ax.axvline(m["t0"], color="0.25", ls=":", lw=0.9, zorder=1)
            else:
                ax.axvspan(m["t0"], m["t1"], color="tab:red", alpha=0.15, lw=0, zorder=1)
    for k, m in enumerate(m for m in marks if m["text"]):
        axes[0].text(m["t0"], 0.97 - 0.14 * k, " " + m["text"], transform=axes[0].get_xaxis_transform(),
                     ha="left", va="top", fontsize="x-small", zorder=30,
                     bbox={"facecolor": "white", "alpha": 0.75, "lw": 0, "pad": 1})


def _legend(fig, lines, markers: bool = False) -> None:
    """One legend for the figure, below its axes (never on the data)."""
    from matplotlib.lines import Line2D

    def marker(line):
        return "X" if line.get("stop") or line.get("stopped") else (line["marker"] if markers else None)

    handles = [Line2D([], [], color=line["colour"], linestyle=line["dashes"], lw=1.5, marker=marker(line),
                      markersize=5, markerfacecolor="none" if markers else line["colour"], label=line["label"])
               for line in lines]
    _figure_legend(fig, handles)


def _figure_legend(fig, handles) -> None:
    """The figure's legend centred below its axes, three entries a row."""
    if fig.get_layout_engine() is None:
        fig.legend(handles=handles, loc="lower center", bbox_to_anchor=(0.5, 0.0), ncols=min(len(handles), 3),
                   frameon=False, borderaxespad=0.2)
    else:
        fig.legend(handles=handles, loc="outside lower center", ncols=min(len(handles), 3), frameon=False)


#: Up to this many controllers, a split figure gives each its own column of panels.
SPLIT_MAX = 4


def draw_channels(channels, ylabel: str, labels, title: str, log: bool = False, marks=(), span=None,
                  split: bool = False, size="double"):
    """One row per channel (joint or axis) from :func:`~delta_cosim.report.figures.channel_lines`,
    every controller on each; with ``split`` (and at most :data:`SPLIT_MAX` controllers) one column
    per controller instead, the rows sharing their y axis. ``span`` is shaded (the zoomed window)."""
    cols = len(channels[0]) if split and len(channels[0]) <= SPLIT_MAX else 1
    fig, axes = _figure(size, 3, cols, 0.85, legend_rows=0 if cols > 1 else _legend_rows(len(channels[0])),
                        top=MARGINS[2] + (0.18 if cols > 1 else 0.0), gaps=(0.12, GAPS[1]),
                        sharex=True, sharey="row" if cols > 1 else False)
    axes = axes.reshape(3, cols)
    for j, (lines, label) in enumerate(zip(channels, labels)):
        for c in range(cols):
            ax = axes[j, c]
            shown = [dict(lines[c], dashes="-", lw=1.0)] if cols > 1 else lines
            for line in shown:
                _plot(ax, line)
            _set_limits(ax, lines, log)  # every controller's limits, so a row compares
            _few_ticks(ax, x=6 if cols == 1 else 3)
            _mark_stops(ax, shown)
            if c == 0:
                ax.text(0.01, 0.97, label, transform=ax.transAxes, ha="left", va="top", fontweight="bold",
                        fontsize="small", zorder=30, bbox={"facecolor": "white", "alpha": 0.75, "lw": 0, "pad": 1})
            ax.grid(True, alpha=0.3, which="major")
    for c in range(cols):
        _mark_events(axes[:, c], marks if c == 0 else [dict(m, text="") for m in marks], span)
        axes[-1, c].set_xlabel("time t (s)")
        if cols > 1:
            axes[0, c].set_title(channels[0][c]["label"], color=channels[0][c]["colour"], fontweight="bold", **TITLE_AT)
    fig.supylabel(ylabel, fontsize="medium")
    fig.suptitle(title)
    if cols == 1:
        _legend(fig, channels[0])
    return fig


def draw_zoom(columns, window, marks=(), size="double"):
    """τ and S of every controller over the zoomed window, sample by sample (τ held between
    controller updates); a column per signal, a row per joint."""
    columns = [(heading, channels) for heading, channels in columns if channels[0]]
    fig, axes = _figure(size, 3, len(columns), 0.85, legend_rows=_legend_rows(len(columns[0][1][0])),
                        gaps=(0.75, GAPS[1]), sharex=True)
    axes = axes.reshape(3, len(columns))
    for c, (heading, channels) in enumerate(columns):
        for j, lines in enumerate(channels):
            ax = axes[j, c]
            for line in lines:
                _plot(ax, line, steps=True)
            _set_limits(ax, lines, log=False)
            ax.set_xlim(*window)
            _few_ticks(ax, x=4)
            ax.set_ylabel(f"joint {j + 1}: {heading}" if c == 0 else heading)
            ax.grid(True, alpha=0.3)
        axes[-1, c].set_xlabel("time t (s)")
    _mark_events([ax for ax in axes[:, 0]], [m for m in marks if m["t0"] <= window[1] and (m["t1"] or m["t0"]) >= window[0]])
    fig.suptitle(f"Zoom on t = {window[0]:.4g}–{window[1]:.4g} s ({1e3 * (window[1] - window[0]):.3g} ms),"
                 " every sample")
    _legend(fig, max((ch[0] for _, ch in columns), key=len), markers=True)
    return fig


def _path_box(desired, paths, key: str):
    """Lower and upper corners of the desired path and the limit-setting paths' ``key`` points."""
    shown = [desired] + [p[key] for p in paths if p["sets_limits"]]
    box = np.concatenate([s[np.all(np.isfinite(s), axis=1)] for s in shown])
    return box.min(axis=0), box.max(axis=0)


def _plot_path(ax, path, points, lo, hi, dims) -> None:
    """One controller's path on ``ax`` (coordinates ``dims`` of ``points``); a run that stopped
    early is cut where it leaves the box ``lo``–``hi`` and marked where it stopped."""
    points = np.array(points, dtype=float)[:, dims]
    if not path["sets_limits"]:
        pad = 0.05 * (hi - lo).max()
        points[np.any((points < lo[dims] - pad) | (points > hi[dims] + pad), axis=1)] = np.nan
    ax.plot(*points.T, color=path["colour"], lw=1.0, zorder=2)
    finite = points[np.all(np.isfinite(points), axis=1)]
    if path["stopped"] and len(finite):
        ax.plot(*finite[-1:].T, marker="X", color=path["colour"], markeredgecolor="black", ls="", zorder=6)


def draw_path_3d(desired, paths, size="double"):
    """Platform paths in the base frame {B}, mm: in 3-D to scale (z stretched as stated) with the
    desired path drawn on top, and one top view per controller with its error from the desired
    path magnified by the factor in its title."""
    from matplotlib.figure import Figure

    views = paths if len(paths) <= SPLIT_MAX else []
    fig = Figure(figsize=figure_size(size, 0.75 if views else 0.8))
    width, height = fig.get_size_inches()
    fixed = {} if fig.get_layout_engine() is not None else dict(
        left=0.6 / width, right=1 - 0.1 / width, top=1 - 0.3 / height, wspace=0.45,
        bottom=(MARGINS[3] + LEGEND_ROW * _legend_rows(len(paths) + 1)) / height, hspace=0.3)
    grid = fig.add_gridspec(2 if views else 1, max(len(views), 1), height_ratios=[2.6, 1] if views else None, **fixed)
    ax = fig.add_subplot(grid[0, :], projection="3d", computed_zorder=False)
    lo, hi = _path_box(desired, paths, "points")
    for path in paths:
        _plot_path(ax, path, path["points"], lo, hi, [0, 1, 2])
    ax.plot(*desired.T, color="black", lw=0.9, zorder=5)
    span = np.maximum(hi - lo, 1e-9)
    z_shown = max(span[2], 0.3 * max(span[0], span[1]))
    stretch = z_shown / span[2]
    ax.set_box_aspect((span[0], span[1], z_shown), zoom=1.1)
    ax.locator_params(axis="z", nbins=4)
    ax.locator_params(axis="x", nbins=5)
    ax.locator_params(axis="y", nbins=5)
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_zlabel("z (mm)" + (f", stretched ×{stretch:.3g}" if stretch > 1.5 else ""))
    ax.set_title("Platform path in the base frame {B}, to scale" + (" but z" if stretch > 1.5 else ""))
    for k, path in enumerate(views):
        top = fig.add_subplot(grid[1, k])
        lo2, hi2 = _path_box(desired, [path | {"sets_limits": True}], "magnified") if path["sets_limits"] else (lo, hi)
        _plot_path(top, path, path["magnified"], lo2, hi2, [0, 1])
        top.plot(*desired[:, :2].T, color="black", lw=0.5, zorder=5)
        top.set_aspect("equal")
        _few_ticks(top, x=3, y=3)
        top.set_title(f"{path['label']}: error ×{path['gain']:g}", color=path["colour"], fontsize="small", **TITLE_AT)
        top.set_xlabel("x (mm)")
        if k == 0:
            top.set_ylabel("y (mm)")
        top.tick_params(labelsize="x-small")
    from matplotlib.lines import Line2D
    handles = [Line2D([], [], color="black", lw=0.9, label="desired (on top)")] + [
        Line2D([], [], color=p["colour"], lw=1.0, marker="X" if p["stopped"] else None, label=p["label"]) for p in paths]
    _figure_legend(fig, handles)
    return fig


def draw_rmse_bars(bars, window: str, size="double"):
    """Grouped bars with their values: joint RMSE per joint and total (mrad), Cartesian RMSE per
    axis and total (mm); a log axis when the bars span more than a decade."""
    fig, axes = _figure(size, 1, 2, 0.42, legend_rows=_legend_rows(len(bars)), top=MARGINS[2] - 0.12, gaps=(0.7, 0))
    width = 0.8 / max(len(bars), 1)
    panels = (("joint", "RMSE (mrad)", ["joint 1", "joint 2", "joint 3", "total"]),
              ("cartesian", "RMSE (mm)", ["x", "y", "z", "total"]))
    for ax, (group, ylabel, ticks) in zip(axes, panels):
        values = []
        for k, (name, bar) in enumerate(bars.items()):
            if bar[group] is None:
                continue
            drawn = ax.bar(np.arange(4) + (k - (len(bars) - 1) / 2) * width, bar[group], width, color=bar["colour"],
                           hatch=bar.get("hatch") if bar["complete"] else "xx", edgecolor="black", lw=0.3,
                           label=name + ("" if bar["complete"] else " (incomplete)"))
            ax.bar_label(drawn, fmt="%.3g", fontsize=5.5, rotation=90, padding=2)
            values += list(bar[group])
        positive = np.array([v for v in values if np.isfinite(v) and v > 0])
        if positive.size and positive.max() > 10 * positive.min():
            _log_axis(ax)
            ax.set_ylim(positive.min() / 3, positive.max() * 8)  # room for the labels above the bars
        elif positive.size:
            ax.set_ylim(0, positive.max() * 1.3)
        ax.set_xticks(np.arange(4), ticks)
        ax.set_ylabel(ylabel)
        ax.set_title(f"{group.capitalize()} RMSE, {window}", **TITLE_AT)
        ax.grid(True, axis="y", alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    _figure_legend(fig, handles)
    return fig
