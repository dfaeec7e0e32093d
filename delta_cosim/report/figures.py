"""Run figures in the manner of the paper's figs. 5–15, made to be read where controllers overlap.

Drawing is split in two so it can run in another process (:mod:`delta_cosim.report.pool`):
:func:`figure_jobs` turns records into small, picklable drawing data here (envelopes of the time
series, a few thousand points per line), and :func:`draw_and_save` draws and saves one figure from
that data wherever it runs (the drawing functions are in :mod:`delta_cosim.report.drawing`).
Matplotlib is imported in the drawing functions only, so importing the package stays fast.

What the figures promise: every controller keeps one colour and one dash pattern, and the most
chattering line is drawn lowest, so lines of equal values stay visible; errors that differ between
controllers by more than :data:`LOG_RATIO` are drawn as |e| on a log axis; a controller that stopped
early is drawn to where it stopped, marked there, and left out of the other lines' axis limits;
plant events and disturbances are marked on every time axis.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .style import controller_styles

JOINT_LABELS = ("joint 1", "joint 2", "joint 3")
AXIS_LABELS = ("x", "y", "z")

#: Time-series plots keep at most this many min/max pairs per line, about one per pixel column.
ENVELOPE_BUCKETS = 1000

#: On a log axis |e| is drawn as its maximum over this many buckets (a sign change is a dip to
#: zero that a log axis would draw as a spike down to nothing).
LOG_BUCKETS = 500

#: Errors whose RMS differ between controllers by more than this factor are drawn on a log axis.
LOG_RATIO = 10.0

#: The 3-D path figure draws at most this many points per path (a smooth curve at any zoom).
PATH_POINTS = 2000

#: The top views draw a path with its error from the desired path magnified so that the error's
#: RMS norm is about this fraction of the path's size.
PATH_ERROR_SHARE = 0.02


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


def abs_peaks(t: np.ndarray, y: np.ndarray, buckets: int = LOG_BUCKETS) -> dict:
    """|y| for a log axis: its maximum per bucket (every sample of a short signal); zeros are NaN."""
    a = np.abs(y)
    if len(t) > 2 * buckets:
        edges = np.linspace(0, len(t), buckets + 1).astype(int)
        t, a = 0.5 * (t[edges[:-1]] + t[edges[1:] - 1]), np.maximum.reduceat(a, edges[:-1])
    return {"t": t, "y": np.where(a > 0, a, np.nan)}


def log_scale_wanted(records, signal) -> bool:
    """Whether the complete records' RMS of ``signal(record)`` differ by more than :data:`LOG_RATIO`."""
    rms = [float(np.sqrt(np.nanmean(np.asarray(signal(r)) ** 2))) for r in _limit_setters(records)]
    rms = [v for v in rms if np.isfinite(v) and v > 0]
    return len(rms) > 1 and max(rms) > LOG_RATIO * min(rms)


def _limit_setters(records) -> list:
    """The records that set axis limits: the complete ones (all of them if none is complete)."""
    complete = [r for r in records if r.complete and len(r.t)]
    return complete or [r for r in records if len(r.t)]


def _stop_note(rec) -> str:
    """Legend suffix of a record that stopped early."""
    return "" if rec.complete or not len(rec.t) else f" (stopped at {rec.t[-1]:.3g} s)"


def channel_lines(records, styles, signal, scale: float = 1.0, log: bool = False) -> list[list[dict]]:
    """Drawing data of a three-channel signal: per channel, one dict per controller.

    ``signal(record)`` is an (N, 3) array. Each dict holds the label, colour, dashes, whether it
    sets the axis limits, where it stopped if it stopped early, its :func:`line_data` (or
    :func:`abs_peaks` with ``log``) scaled by ``scale``, and a z-order: the most chattering record
    (summed over the channels) is drawn lowest in every panel, so its band does not hide the
    smooth ones, and the order is the same in every panel.
    """
    ys = [scale * np.asarray(signal(rec)) for rec in records]
    roughness = [-np.nansum(np.abs(np.diff(y, axis=0))) for y in ys]
    rank = np.argsort(np.argsort(roughness, kind="stable"), kind="stable")
    setters = {id(r) for r in _limit_setters(records)}
    channels = []
    for j in range(3):
        lines = []
        for rec, y, z in zip(records, ys, rank):
            t = np.asarray(rec.t)
            data = abs_peaks(t, y[:, j]) if log else line_data(t, y[:, j])
            stop = None if rec.complete or not len(t) else (float(t[-1]), float(abs(y[-1, j]) if log else y[-1, j]))
            # A smooth line drawn under others is wider, so it shows on both sides of one on top;
            # the roughest, lowest line is thin and solid: its own jaggedness tells it apart.
            style = styles[rec.controller] | ({"dashes": "-", "lw": 0.7} if z == 0 and len(records) > 1 else
                                              {"lw": min(0.8 + 0.4 * (len(records) - 1 - int(z)), 1.6)})
            lines.append(data | style | {"label": rec.controller + _stop_note(rec), "zorder": 2 + int(z),
                                         "sets_limits": id(rec) in setters, "stop": stop})
        channels.append(lines)
    return channels


def zoom_window(records, zoom) -> tuple[float, float]:
    """``(start, end)`` of the zoomed figure, s: ``zoom.start`` (default the middle of the longest
    record) for ``zoom.length``, kept inside the records."""
    t = max((np.asarray(r.t) for r in records), key=len)
    length = min(float(zoom["length"]), float(t[-1] - t[0]))
    start = float(zoom["start"]) if zoom.get("start") is not None else 0.5 * (t[0] + t[-1] - length)
    start = min(max(start, float(t[0])), float(t[-1]) - length)
    return start, start + length


def zoom_lines(records, styles, signal, window) -> list[list[dict]]:
    """Every sample of ``signal(record)`` inside ``window`` (and the one before, where a held value
    starts), per channel and controller; controllers without the signal are left out."""
    channels = [[], [], []]
    for rec in records:
        t = np.asarray(rec.t)
        if signal(rec) is None or not len(t) or t[-1] < window[0]:  # no such signal, or stopped before
            continue
        keep = slice(max(int(np.searchsorted(t, window[0], "right")) - 1, 0), int(np.searchsorted(t, window[1], "right")))
        if keep.stop - keep.start < 1:
            continue
        y = np.asarray(signal(rec))[keep]
        for j in range(3):
            channels[j].append({"t": t[keep], "y": y[:, j], "label": rec.controller + _stop_note(rec),
                                **styles[rec.controller], "dashes": "-", "sets_limits": rec.complete, "stop": None,
                                "zorder": 2, "lw": 0.8})
    return channels


def _decimated(points: np.ndarray, n: int = PATH_POINTS) -> np.ndarray:
    """Every k-th row of ``points`` with the last one kept, at most ``n + 1`` rows."""
    step = -(-len(points) // n)  # ceil: len(points[::step]) <= n
    if step <= 1:
        return points
    kept = points[::step]
    return kept if (len(points) - 1) % step == 0 else np.vstack([kept, points[-1:]])


def error_gain(desired: np.ndarray, errors: list[np.ndarray]) -> float:
    """A round magnification (1, 2, 5 × 10^k, at least 1) that makes the largest RMS error norm
    about :data:`PATH_ERROR_SHARE` of the desired path's largest extent."""
    worst = max((float(np.sqrt(np.nanmean(np.sum(e ** 2, axis=1)))) for e in errors if len(e)), default=0.0)
    size = float(np.max(np.ptp(desired, axis=0))) if len(desired) else 0.0
    if not (worst > 0 and size > 0) or worst >= PATH_ERROR_SHARE * size:
        return 1.0
    raw = PATH_ERROR_SHARE * size / worst
    decade = 10.0 ** np.floor(np.log10(raw))
    return float(max(m for m in (1.0, 2.0, 5.0) if m * decade <= raw) * decade)


def path_lines(records, styles) -> dict:
    """Drawing data of the path figure, mm in the base frame {B}: the desired path, each
    controller's path as it is, and, for a top view per controller, p_d + gain·(p − p_d) with the
    controller's own :func:`error_gain`."""
    desired = 1e3 * max(records, key=lambda rec: len(rec.t)).signals["p_d"]  # whole, if the first stopped early
    setters = {id(r) for r in _limit_setters(records)}
    paths = []
    for rec in records:
        p, p_d = 1e3 * rec.signals["p"], 1e3 * rec.signals["p_d"]
        gain = error_gain(desired, [p - p_d])
        paths.append({"label": rec.controller + _stop_note(rec), **styles[rec.controller], "gain": gain,
                      "sets_limits": id(rec) in setters, "stopped": not rec.complete, "points": _decimated(p),
                      "magnified": _decimated(p_d + gain * (p - p_d))})
    return {"desired": _decimated(desired), "paths": paths}


def rmse_values(metrics_by_controller, styles, window: str) -> dict:
    """Drawing data of the RMSE bars: per controller its style and joint / Cartesian RMSE (×1000)."""
    bars = {}
    for name, metrics in metrics_by_controller.items():
        bars[name] = {"colour": styles[name]["colour"], "hatch": styles[name].get("hatch"),
                      "complete": bool(metrics.get("complete", True))}
        for group in ("joint", "cartesian"):
            values = metrics.get(group)
            bars[name][group] = None if not values else 1e3 * np.array([*values["rmse"], values["rmse_total"]], dtype=float)
    return {"bars": bars, "window": window}


def event_marks(metadata: dict | None, scenario: dict | None) -> list[dict]:
    """Plant events (instants) and disturbances (spans) of a run, for the time axes:
    ``{"t0": s, "t1": s or None, "text": ...}``."""
    from .summary import event_text

    marks = [{"t0": float(ev["time_s"]), "t1": None, "text": event_text(ev)}
             for ev in (metadata or {}).get("plant_events") or []]
    from ..cosim.manipulators import disturbance_text
    for d in (metadata or {}).get("disturbances") or []:  # with their times as snapped to the grid
        marks.append({"t0": float(d["start_s"]), "t1": d["end_s"], "text": disturbance_text(d)})
    return marks


def time_window(records) -> str:
    """The span the records cover, in words: ``t = 0–10 s``."""
    t = [np.asarray(r.t) for r in records if len(r.t)]
    return f"t = {min(x[0] for x in t):.4g}–{max(x[-1] for x in t):.4g} s" if t else "no samples"


#: The run figures, in the order a run lists (and ``report.html`` shows) them.
RUN_FIGURES = ("joint_errors", "torques", "chattering_zoom", "rmse", "cartesian_errors", "path_3d")

#: The run figures drawn from the metrics rather than the records.
METRIC_FIGURES = ("rmse",)


def figure_jobs(records, metrics_by_controller, styles=None, metadata: dict | None = None,
                scenario: dict | None = None, marks: list | None = None) -> dict[str, tuple]:
    """Every run figure as ``stem -> (draw function, keyword arguments)``, small enough to pickle,
    in :data:`RUN_FIGURES` order.

    Parameters
    ----------
    records : list of RunRecord
        Runs in display order.
    metrics_by_controller : dict or None
        :func:`delta_cosim.metrics.compute_metrics` results keyed by controller name; None leaves
        out the figures drawn from them (:data:`METRIC_FIGURES`).
    styles : dict, optional
        Colour and dashes per controller name (:func:`delta_cosim.report.style.controller_styles`).
    metadata, scenario : dict, optional
        The run metadata (for plant events) and the scenario as run (disturbances, ``output.zoom``).
    marks : list, optional
        Event marks replacing the ones of ``metadata`` and ``scenario`` (:func:`event_marks`).
    """
    from . import drawing

    styles = styles or controller_styles([(r.controller, r.law) for r in records])
    marks = event_marks(metadata, scenario) if marks is None else marks
    zoom = zoom_window(records, ((scenario or {}).get("output") or {}).get("zoom") or {"length": 0.05})
    error = lambda r: r.signals["e"]
    log = log_scale_wanted(records, error)
    jobs = {
        "joint_errors": (drawing.draw_channels, dict(
            channels=channel_lines(records, styles, error, 1e3, log), log=log, marks=marks,
            ylabel=_error_label("e = θd − θ", "mrad", log, records), labels=JOINT_LABELS, title="Joint tracking errors")),
        "torques": (drawing.draw_channels, dict(
            channels=channel_lines(records, styles, lambda r: r.signals["tau"]), log=False, marks=marks, span=zoom,
            split=True,
            ylabel="τ (N·m)", labels=JOINT_LABELS, title=f"Joint torques (grey band: {zoom[0]:g}–{zoom[1]:g} s, enlarged in chattering_zoom)")),
        "chattering_zoom": (drawing.draw_zoom, dict(
            columns=[("τ (N·m)", zoom_lines(records, styles, lambda r: r.signals["tau"], zoom)),
                     (f"S ({surface_unit(records)})", zoom_lines(records, styles, lambda r: r.signals["S"]
                                                                 if r.has_surface else None, zoom))],
            window=zoom, marks=marks)),
    }
    if metrics_by_controller is not None:
        jobs |= metric_jobs(records, metrics_by_controller, styles)
    with_p = [r for r in records if "p" in r.signals and np.any(np.isfinite(r.signals["p"]))]
    if with_p:
        cart = lambda r: r.signals["p_d"] - r.signals["p"]
        log_p = log_scale_wanted(with_p, cart)
        jobs["cartesian_errors"] = (drawing.draw_channels, dict(
            channels=channel_lines(with_p, styles, cart, 1e3, log_p), log=log_p, marks=marks,
            ylabel=_error_label("p_d − p", "mm", log_p, with_p), labels=AXIS_LABELS,
            title="Cartesian tracking errors (base frame {B})"))
        jobs["path_3d"] = (drawing.draw_path_3d, path_lines(with_p, styles))
    return {stem: jobs[stem] for stem in RUN_FIGURES if stem in jobs}


def metric_jobs(records, metrics_by_controller, styles=None) -> dict[str, tuple]:
    """The figures drawn from the metrics (:data:`METRIC_FIGURES`) as :func:`figure_jobs` has them."""
    from . import drawing

    styles = styles or controller_styles([(r.controller, r.law) for r in records])
    return {"rmse": (drawing.draw_rmse_bars, rmse_values(metrics_by_controller, styles, time_window(records)))}


def surface_unit(records) -> str:
    """The unit of S of the sliding laws among ``records`` (each law's own, when they differ)."""
    from ..control import get_law

    units = {}
    for rec in records:
        if rec.has_surface:
            try:
                units[rec.controller] = get_law(rec.law).surface_unit
            except Exception:  # noqa: BLE001 - a law no longer registered (an old or plugin run)
                units[rec.controller] = "law's surface unit"
    if len(set(units.values())) == 1:
        return next(iter(units.values()))
    return ", ".join(f"{u}: {name}" for name, u in units.items())


def _error_label(name: str, unit: str, log: bool, records) -> str:
    """Axis label of an error: the signal, or on a log axis its peak magnitude per bucket."""
    if not log:
        return f"{name} ({unit})"
    longest = max(records, key=lambda r: len(r.t))
    n = len(longest.t)
    if n <= 2 * LOG_BUCKETS:
        return f"|{name}| ({unit})"
    bucket_ms = 1e3 * (longest.t[-1] - longest.t[0]) / LOG_BUCKETS
    return f"|{name}| ({unit}), peak per {bucket_ms:.2g} ms"


def draw_and_save(draw, kwargs: dict, out_dir: Path, stem: str, formats, look: dict | None = None) -> list[Path]:
    """Draw one figure with ``draw(**kwargs)`` and save it in every format; returns the paths.

    ``look`` holds ``size`` (``output.figure_size``, None for the drawing's own size) and ``style``
    (a matplotlib style file applied over :data:`~delta_cosim.report.style.BASE_RC`, or None).
    """
    import contextlib

    import matplotlib
    import matplotlib.style

    from .style import BASE_RC, FONT_EMBEDDING

    look = look or {}
    rc = (BASE_RC if look.get("size") is not None else FONT_EMBEDDING) | (
        {"font.size": 7.0, "axes.titlesize": 7.5} if look.get("size") == "single" else {}) | (
        # another style's fonts may not fit the fixed margins: let constrained layout place them
        {"figure.constrained_layout.use": True} if look.get("style") else {})
    with matplotlib.rc_context(rc):
        with matplotlib.style.context(look["style"]) if look.get("style") else contextlib.nullcontext():
            fig = draw(**kwargs, **({"size": look["size"]} if look.get("size") is not None else {}))
            return save(fig, Path(out_dir), stem, formats)


#: Resolution of every figure file, dots per inch.
DPI = 150


def save(fig, out_dir: Path, stem: str, formats) -> list[Path]:
    """Save ``fig`` as ``stem.<fmt>`` for each format, return the paths."""
    from .png import save_png

    paths = []
    for fmt in formats:
        path = out_dir / f"{stem}.{fmt}"
        if fmt == "png":
            save_png(fig, path, DPI)
        else:
            fig.savefig(path, dpi=DPI)
        paths.append(path)
    return paths


def figure_calls(jobs: dict[str, tuple], out_dir: Path, formats, look: dict | None = None) -> list[tuple]:
    """The ``(draw_and_save, arguments)`` call of each figure of ``jobs`` (``stem -> (draw, kwargs)``)."""
    folder = Path(out_dir).absolute()  # a worker keeps the working directory it started in
    return [(draw_and_save, (draw, kwargs, folder, stem, tuple(formats), look)) for stem, (draw, kwargs) in jobs.items()]


def submit_figures(jobs: dict[str, tuple], out_dir: Path, formats, look: dict | None = None):
    """Hand every figure of ``jobs`` (``stem -> (draw, kwargs)``) to the output pool to be drawn into
    ``out_dir``; returns ``collect()``, which waits for them and returns their paths (in ``out_dir``
    as given), and whose ``cancel()`` drops those not begun. The caller writes its other files
    meanwhile. ``look`` as in :func:`draw_and_save`.
    """
    from . import pool

    calls = figure_calls(jobs, out_dir, formats, look)
    futures = pool.submit_all(calls)

    def collect() -> list[Path]:
        return [Path(out_dir) / path.name for drawn in pool.gather(futures, calls) for path in drawn]

    collect.cancel = lambda: pool.cancel(futures)
    return collect


class RunDrawing:
    """A run's figures in the drawing processes' hands: those drawn from the records at once
    (:meth:`start`), so that they are drawn while the metrics are computed, and the metrics'
    figures (:data:`METRIC_FIGURES`) once those are known (:meth:`finish`), to whichever drawing
    process is free by then.

    :meth:`collect` waits for every figure and returns the paths in :data:`RUN_FIGURES` order;
    :meth:`cancel` drops those no process has begun.
    """

    def __init__(self, out_dir: Path, records, metadata: dict | None, scenario: dict | None, formats):
        from . import pool

        self.out_dir, self.formats, self.look = Path(out_dir), tuple(formats), run_look(scenario)
        self.records = records
        self.calls = figure_calls(figure_jobs(records, None, None, metadata, scenario), self.out_dir, self.formats,
                                  self.look)
        self.futures = pool.submit_all(self.calls, late=len(METRIC_FIGURES))

    def finish(self, metrics_by_controller) -> None:
        """Hand out the figures drawn from the metrics (:data:`METRIC_FIGURES`)."""
        from . import pool

        late = figure_calls(metric_jobs(self.records, metrics_by_controller), self.out_dir, self.formats, self.look)
        pool.supply(self.futures, late)
        self.calls += late

    def collect(self) -> list[Path]:
        """Wait for every figure; their paths (in ``out_dir`` as given), in :data:`RUN_FIGURES` order."""
        from . import pool

        drawn = [self.out_dir / path.name for paths in pool.gather(self.futures, self.calls) for path in paths]
        rank = {stem: k for k, stem in enumerate(RUN_FIGURES)}
        return sorted(drawn, key=lambda path: rank.get(path.stem, len(rank)))  # stable: formats stay in order

    def cancel(self) -> None:
        """Drop the figures no drawing process has begun (the caller gives up on the run)."""
        from . import pool

        pool.cancel(self.futures)


def run_look(scenario: dict | None) -> dict:
    """The ``look`` of a run's figures from its scenario's ``output`` section."""
    output = (scenario or {}).get("output") or {}
    style = output.get("style")
    if style and not Path(style).is_file():  # a saved run moved away from its style file
        import warnings
        warnings.warn(f"style file {style} not found; figures drawn without it", stacklevel=2)
        style = None
    return {"size": output.get("figure_size") or "double", "style": style}
