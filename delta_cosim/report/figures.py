"""Run figures in the manner of the paper's figs. 5–15.

Drawing is split in two so it can run in another process (:mod:`delta_cosim.report.pool`):
:func:`figure_jobs` turns records into small, picklable drawing data here (envelopes of the time
series, a few thousand points per line), and :func:`draw_and_save` draws and saves one figure from
that data wherever it runs. Matplotlib is imported in the drawing functions only, and only through
its object-oriented API (``Figure`` with the Agg canvas), so importing the package stays fast and no
GUI backend or pyplot global state is touched.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

JOINT_LABELS = ("joint 1", "joint 2", "joint 3")
AXIS_LABELS = ("X", "Y", "Z")

#: Time-series plots keep at most this many min/max pairs per line, about one per pixel column.
ENVELOPE_BUCKETS = 1000

#: The 3-D path figure draws at most this many points per path (a smooth curve at any zoom).
PATH_POINTS = 2000


def _figure(rows: int = 1, cols: int = 1, height: float = 2.4, **kwargs):
    """A new figure and its axes as a flat array (row-major)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8.0, 0.6 + height * rows))
    # Fixed margins: constrained layout re-measures every tick label on each draw, about a third
    # of the figure time (benchmarks/bench_run.py).
    fig.subplots_adjust(left=0.12, right=0.98, top=0.93, bottom=0.08, hspace=0.25, wspace=0.3)
    return fig, fig.subplots(rows, cols, squeeze=False, **kwargs).ravel()


def save(fig, out_dir: Path, stem: str, formats) -> list[Path]:
    """Save ``fig`` as ``stem.<fmt>`` for each format, return the paths."""
    paths = []
    for fmt in formats:
        path = out_dir / f"{stem}.{fmt}"
        # zlib level 1: a third of the PNG time of the default 6, for files a quarter larger.
        options = {"pil_kwargs": {"compress_level": 1}} if fmt == "png" else {}
        fig.savefig(path, dpi=150, **options)
        paths.append(path)
    return paths


def envelope(t: np.ndarray, y: np.ndarray, buckets: int = ENVELOPE_BUCKETS):
    """Bucket mid-times with the min and max of ``y`` per bucket: what a screen shows of a dense signal.

    A chattering torque switches every step; drawn point by point (or as a min/max zigzag) it costs
    Agg most of a second per figure, while the band between the two bounds, filled, gives the same
    pixels. Signals of up to ``2·buckets`` samples come back unchanged as ``(t, y, y)``.
    """
    if len(t) <= 2 * buckets:
        return t, y, y
    edges = np.linspace(0, len(t), buckets + 1).astype(int)
    lo, hi = np.minimum.reduceat(y, edges[:-1]), np.maximum.reduceat(y, edges[:-1])
    return 0.5 * (t[edges[:-1]] + t[edges[1:] - 1]), lo, hi


#: A line whose min/max bands add up to more than this many times its travel from bucket to bucket
#: chatters within pixel columns and is drawn as a filled band; any other is drawn sample by sample
#: (Agg's path simplification makes 10,000 smooth points as cheap as the band).
CHATTER_RATIO = 3.0


def chatters(lo: np.ndarray, hi: np.ndarray) -> bool:
    """Whether a signal's envelope is wider than its own slope explains (see :data:`CHATTER_RATIO`).

    For a smooth signal each bucket's band is the stretch the curve travels through it, so the
    bands sum to about the travel between bucket midpoints; a signal switching every sample has
    wide bands around a slowly moving middle.
    """
    width = np.nansum(hi - lo)
    travel = np.nansum(np.abs(np.diff(0.5 * (lo + hi))))
    return bool(width > CHATTER_RATIO * travel + 1e-300)


def line_data(t: np.ndarray, y: np.ndarray) -> dict:
    """What to draw of one signal: its min/max band (``t``, ``lo``, ``hi``) if it chatters, else
    every sample (``t``, ``y``)."""
    mid, lo, hi = envelope(t, y)
    return {"t": mid, "lo": lo, "hi": hi} if lo is not hi and chatters(lo, hi) else {"t": t, "y": y}


def channel_lines(records, colours, signal, scale: float = 1.0) -> list[list[dict]]:
    """Drawing data of a three-channel signal: per channel, one dict per controller.

    ``signal(record)`` is an (N, 3) array. Each dict holds the label, colour, :func:`line_data`
    (scaled by ``scale``) and a z-order: the most chattering line is drawn lowest, so its band does
    not hide the smooth ones.
    """
    channels = []
    for j in range(3):
        ys = [scale * np.asarray(signal(rec))[:, j] for rec in records]
        rank = np.argsort(np.argsort([-np.nansum(np.abs(np.diff(y))) for y in ys]))
        channels.append([line_data(np.asarray(rec.t), y) | {"label": rec.controller, "colour": colours[rec.controller],
                                                            "zorder": 2 + int(z)}
                         for rec, y, z in zip(records, ys, rank)])
    return channels


def draw_channels(channels, ylabel: str, labels, title: str):
    """One axes per channel (joint or axis), every controller on each, from :func:`channel_lines`."""
    from matplotlib.lines import Line2D

    fig, axes = _figure(3, 1, sharex=True)
    for ax, lines, label in zip(axes, channels, labels):
        for line in lines:
            if "y" in line:
                ax.plot(line["t"], line["y"], color=line["colour"], lw=1.0, zorder=line["zorder"])
            else:  # min to max per bucket, with a thin edge
                ax.fill_between(line["t"], line["lo"], line["hi"], facecolor=line["colour"],
                                edgecolor=line["colour"], lw=0.8, zorder=line["zorder"])
        ax.set_ylabel(f"{label}\n{ylabel}")
        ax.grid(True, alpha=0.3)
    axes[0].set_title(title)
    handles = [Line2D([], [], color=line["colour"], lw=1.0, label=line["label"]) for line in channels[0]]
    axes[0].legend(handles=handles, loc="upper right", fontsize="small", ncols=max(len(handles), 1))
    axes[-1].set_xlabel("time t (s)")
    return fig


def _decimated(points: np.ndarray, n: int = PATH_POINTS) -> np.ndarray:
    """Every k-th row of ``points`` with the last one kept, at most ``n + 1`` rows."""
    step = -(-len(points) // n)  # ceil: len(points[::step]) <= n
    if step <= 1:
        return points
    kept = points[::step]
    return kept if (len(points) - 1) % step == 0 else np.vstack([kept, points[-1:]])


def path_lines(records, colours) -> dict:
    """Drawing data of the 3-D path figure: the desired path and each controller's, mm, base frame {B}."""
    desired = max(records, key=lambda rec: len(rec.t)).signals["p_d"]  # whole, if the first stopped early
    return {"desired": _decimated(1e3 * desired),
            "paths": [(rec.controller, colours[rec.controller], _decimated(1e3 * rec.signals["p"])) for rec in records]}


def draw_path_3d(desired, paths):
    """Desired and actual platform paths in the base frame {B}, mm."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.5, 6.5))
    ax = fig.add_subplot(projection="3d")
    fig.subplots_adjust(left=0.02, right=0.9, bottom=0.05, top=0.93)
    ax.plot(*desired.T, color="black", ls="--", lw=1.2, label="desired")
    for label, colour, points in paths:
        ax.plot(*points.T, color=colour, lw=1.0, label=label)
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_zlabel("z (mm)", labelpad=14)
    ax.tick_params(axis="z", pad=8)
    ax.set_title("Platform path, desired vs actual (base frame)")
    ax.legend(fontsize="small")
    return fig


def rmse_values(metrics_by_controller, colours) -> dict:
    """Drawing data of the RMSE bars: per controller its colour and joint / Cartesian RMSE (×1000)."""
    bars = {}
    for name, metrics in metrics_by_controller.items():
        bars[name] = {"colour": colours[name]}
        for group in ("joint", "cartesian"):
            values = metrics.get(group)
            bars[name][group] = None if not values else 1e3 * np.array([*values["rmse"], values["rmse_total"]])
    return {"bars": bars}


def draw_rmse_bars(bars):
    """Grouped bars: joint RMSE per joint and total (mrad), Cartesian RMSE per axis and total (mm)."""
    fig, axes = _figure(1, 2, height=3.6)
    width = 0.8 / max(len(bars), 1)
    panels = (("joint", "RMSE (mrad)", [*JOINT_LABELS, "total"]),
              ("cartesian", "RMSE (mm)", [*AXIS_LABELS, "total"]))
    for ax, (group, ylabel, ticks) in zip(axes, panels):
        for k, (name, bar) in enumerate(bars.items()):
            if bar[group] is not None:
                ax.bar(np.arange(4) + (k - (len(bars) - 1) / 2) * width, bar[group], width,
                       color=bar["colour"], label=name)
        ax.set_xticks(np.arange(4), ticks)
        ax.set_ylabel(ylabel)
        ax.set_title(f"{group.capitalize()} RMSE")
        ax.grid(True, axis="y", alpha=0.3)
    axes[0].legend(fontsize="small")
    return fig


def figure_jobs(records, metrics_by_controller, colours) -> dict[str, tuple]:
    """Every run figure as ``stem -> (draw function, keyword arguments)``, small enough to pickle.

    Parameters
    ----------
    records : list of RunRecord
        Runs in display order.
    metrics_by_controller : dict
        :func:`delta_cosim.metrics.compute_metrics` results keyed by controller name.
    colours : dict
        Colour per controller name (:func:`delta_cosim.report.style.controller_colours`).
    """
    jobs = {
        "joint_errors": (draw_channels, dict(channels=channel_lines(records, colours, lambda r: r.signals["e"], 1e3),
                                             ylabel="e = θd − θ (mrad)", labels=JOINT_LABELS,
                                             title="Joint tracking errors")),
        "torques": (draw_channels, dict(channels=channel_lines(records, colours, lambda r: r.signals["tau"]),
                                        ylabel="τ (N·m)", labels=JOINT_LABELS, title="Joint torques")),
        "rmse": (draw_rmse_bars, rmse_values(metrics_by_controller, colours)),
    }
    with_p = [r for r in records if "p" in r.signals and np.all(np.isfinite(r.signals["p"]))]
    if with_p:
        jobs["cartesian_errors"] = (draw_channels, dict(
            channels=channel_lines(with_p, colours, lambda r: r.signals["p_d"] - r.signals["p"], 1e3),
            ylabel="p_d − p (mm)", labels=AXIS_LABELS, title="Cartesian tracking errors"))
        jobs["path_3d"] = (draw_path_3d, path_lines(with_p, colours))
    return jobs


def draw_and_save(draw, kwargs: dict, out_dir: Path, stem: str, formats) -> list[Path]:
    """Draw one figure with ``draw(**kwargs)`` and save it in every format; returns the paths."""
    return save(draw(**kwargs), Path(out_dir), stem, formats)


def submit_figures(jobs: dict[str, tuple], out_dir: Path, formats):
    """Hand every figure of ``jobs`` (``stem -> (draw, kwargs)``) to the output pool to be drawn into
    ``out_dir``; returns ``collect()``, which waits for them and returns their paths (in ``out_dir``
    as given). The caller writes its other files meanwhile.
    """
    from . import pool

    folder = Path(out_dir).absolute()  # a worker keeps the working directory it started in
    calls = [(draw_and_save, (draw, kwargs, folder, stem, tuple(formats))) for stem, (draw, kwargs) in jobs.items()]
    futures = pool.submit_all(calls)
    return lambda: [Path(out_dir) / path.name for drawn in pool.gather(futures, calls) for path in drawn]
