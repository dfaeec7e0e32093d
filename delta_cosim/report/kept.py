"""Figures kept in a drawing process and drawn again for the next figure of the same layout.

Making a matplotlib figure's axes and the ticks of their first drawing costs about a third of one
of a sweep's figures. A drawing process draws one figure at a time and saves it before it begins
the next (:func:`delta_cosim.report.figures.draw_and_save`), so the figure of each layout can be
kept and redrawn: :func:`take` hands out the kept one, stripped of what the last figure drew on
it, or a blank one made ahead of time (:func:`blank`: in a drawing worker while the sweep sets
up, when a core is free), and makes a new one only when neither is there.

A figure handed out by :func:`take` is the caller's until its next :func:`take` of that layout;
the figures are kept per thread, so two threads drawing at once never share one.
"""
from __future__ import annotations

import threading

_local = threading.local()


def _kept() -> dict:
    """This thread's kept figures: per layout, ``(fig, axes, used)``, a blank figure or, used,
    the one last drawn."""
    if not hasattr(_local, "figures"):
        _local.figures = {}
    return _local.figures


def blank(layout, make) -> None:
    """Make and keep a blank figure of ``layout`` (a hashable key) with ``make()`` -> ``(fig,
    axes)``, drawn once at the files' resolution, empty, so that its axes, their first ticks and
    the canvas exist before the first figure of that layout is drawn."""
    from .figures import DPI
    from .agg import canvas_pixels

    fig, axes = make()
    canvas_pixels(fig, DPI)
    _kept()[layout] = (fig, axes, False)


def take(layout, make, strip=None):
    """``(fig, axes)`` of ``layout`` to draw the next figure on: the blank one kept (:func:`blank`),
    else the one last drawn, passed through ``strip(fig, axes)`` first, else a new one, ``make()``.

    Only a layout with a ``strip`` keeps the figure it hands out (to be redrawn at the next
    :func:`take`); any other is handed out once, its blank or a new one.
    """
    fig, axes, used = _kept().pop(layout, (None, None, False))
    if fig is None or (used and strip is None):
        fig, axes = make()
    elif used:
        strip(fig, axes)
    if strip is not None:
        _kept()[layout] = (fig, axes, True)
    return fig, axes


def clear() -> None:
    """Drop this thread's kept figures (and the memory of their canvases)."""
    _kept().clear()
