"""Run figures in the manner of the paper's figs. 5–15.

Matplotlib is imported here only, and only through its object-oriented API (``Figure`` with the Agg
canvas), so importing the package stays fast and no GUI backend or pyplot global state is touched.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

JOINT_LABELS = ("joint 1", "joint 2", "joint 3")
AXIS_LABELS = ("X", "Y", "Z")

#: Time-series plots keep at most this many min/max pairs per line, about one per pixel column.
ENVELOPE_BUCKETS = 1000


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
        fig.savefig(path, dpi=150)
        paths.append(path)
    return paths


def envelope(t: np.ndarray, y: np.ndarray, buckets: int = ENVELOPE_BUCKETS) -> tuple[np.ndarray, np.ndarray]:
    """Min and max of ``y`` per time bucket, interleaved: what a screen shows of a dense signal.

    A chattering torque switches every step; drawn point by point it costs Agg seconds per figure
    for the same pixels. Signals of up to ``2·buckets`` samples are returned unchanged.
    """
    if len(t) <= 2 * buckets:
        return t, y
    edges = np.linspace(0, len(t), buckets + 1).astype(int)
    lo, hi = np.minimum.reduceat(y, edges[:-1]), np.maximum.reduceat(y, edges[:-1])
    mid = 0.5 * (t[edges[:-1]] + t[edges[1:] - 1])
    return np.repeat(mid, 2), np.column_stack([lo, hi]).ravel()


def _per_channel(records, colours, signal, scale: float, ylabel: str, labels, title: str):
    """One axes per channel (joint or axis), every controller on each axes; ``signal(record)`` is (N, 3)."""
    fig, axes = _figure(3, 1, sharex=True)
    for j, ax in enumerate(axes):
        ys = [scale * signal(rec)[:, j] for rec in records]
        # The most chattering signal is drawn lowest, so its band does not hide the smooth ones.
        rank = np.argsort(np.argsort([-np.nansum(np.abs(np.diff(y))) for y in ys]))
        for rec, y, z in zip(records, ys, rank):
            ax.plot(*envelope(rec.t, y), color=colours[rec.controller], lw=1.0, label=rec.controller, zorder=2 + z)
        ax.set_ylabel(f"{labels[j]}\n{ylabel}")
        ax.grid(True, alpha=0.3)
    axes[0].set_title(title)
    axes[0].legend(loc="upper right", fontsize="small", ncols=len(records))
    axes[-1].set_xlabel("time t (s)")
    return fig


def path_3d(records, colours):
    """Desired and actual platform paths in the base frame {B}, mm."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.5, 6.5))
    ax = fig.add_subplot(projection="3d")
    fig.subplots_adjust(left=0.02, right=0.9, bottom=0.05, top=0.93)
    desired = 1e3 * max(records, key=lambda rec: len(rec.t)).signals["p_d"]  # whole, if the first stopped early
    ax.plot(*desired.T, color="black", ls="--", lw=1.2, label="desired")
    for rec in records:
        ax.plot(*(1e3 * rec.signals["p"]).T, color=colours[rec.controller], lw=1.0, label=rec.controller)
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_zlabel("z (mm)", labelpad=14)
    ax.tick_params(axis="z", pad=8)
    ax.set_title("Platform path, desired vs actual (base frame)")
    ax.legend(fontsize="small")
    return fig


def rmse_bars(metrics_by_controller, colours):
    """Grouped bars: joint RMSE per joint and total (mrad), Cartesian RMSE per axis and total (mm)."""
    fig, axes = _figure(1, 2, height=3.6)
    names = list(metrics_by_controller)
    width = 0.8 / max(len(names), 1)
    panels = (("joint", 1e3, "RMSE (mrad)", [*JOINT_LABELS, "total"]),
              ("cartesian", 1e3, "RMSE (mm)", [*AXIS_LABELS, "total"]))
    for ax, (group, scale, ylabel, ticks) in zip(axes, panels):
        for k, name in enumerate(names):
            values = metrics_by_controller[name].get(group)
            if not values:
                continue
            heights = scale * np.array([*values["rmse"], values["rmse_total"]])
            ax.bar(np.arange(4) + (k - (len(names) - 1) / 2) * width, heights, width,
                   color=colours[name], label=name)
        ax.set_xticks(np.arange(4), ticks)
        ax.set_ylabel(ylabel)
        ax.set_title(f"{group.capitalize()} RMSE")
        ax.grid(True, axis="y", alpha=0.3)
    axes[0].legend(fontsize="small")
    return fig


def write_figures(out_dir: Path, records, metrics_by_controller, colours, formats=("png",)) -> list[Path]:
    """Write every run figure in every format; returns the written paths.

    Parameters
    ----------
    out_dir : Path
        The run folder.
    records : list of RunRecord
        Runs in display order.
    metrics_by_controller : dict
        :func:`delta_cosim.metrics.compute_metrics` results keyed by controller name.
    colours : dict
        Colour per controller name (:func:`delta_cosim.report.style.controller_colours`).
    formats : sequence of str
        File formats understood by matplotlib, e.g. ``("png", "svg")``.
    """
    figures = {
        "joint_errors": _per_channel(records, colours, lambda r: r.signals["e"], 1e3, "e = θd − θ (mrad)",
                                     JOINT_LABELS, "Joint tracking errors"),
        "torques": _per_channel(records, colours, lambda r: r.signals["tau"], 1.0, "τ (N·m)",
                                JOINT_LABELS, "Joint torques"),
        "rmse": rmse_bars(metrics_by_controller, colours),
    }
    with_p = [r for r in records if "p" in r.signals and np.all(np.isfinite(r.signals["p"]))]
    if with_p:
        figures["cartesian_errors"] = _per_channel(with_p, colours, lambda r: r.signals["p_d"] - r.signals["p"],
                                                   1e3, "p_d − p (mm)", AXIS_LABELS, "Cartesian tracking errors")
        figures["path_3d"] = path_3d(with_p, colours)
    paths = []
    for stem, fig in figures.items():
        paths += save(fig, out_dir, stem, formats)
    return paths
