"""The Agg canvas every figure file is drawn on: its pixels kept, and the images of its text.

Matplotlib's Agg renderer lays out and renders text glyph by glyph at each drawing, which is most
of the cost of a figure's tick labels. A figure drawn again on its kept canvas (the sweep's
figures against each parameter, :mod:`delta_cosim.report.kept`) has most of its text unchanged:
the same string, font and place (the y tick labels, the axis labels, the legend). The renderer of
such a canvas keeps the glyph images each string was drawn with, by string, font, angle and
position, and draws a string met again from them: the same calls with the same images, so the
same pixels, without laying it out and rendering it again.
"""
from __future__ import annotations

import numpy as np

#: A renderer keeps the glyph images of at most this many strings (a figure has about a hundred).
TEXT_IMAGES_KEPT = 2000


class _Discard:
    """A file that forgets what is written to it (the canvas keeps the pixels)."""

    def write(self, data) -> int:
        return len(data)

    def seek(self, offset: int, whence: int = 0) -> int:  # what matplotlib takes a file to have
        return 0


def canvas_pixels(fig, dpi: float) -> np.ndarray:
    """``fig`` drawn at ``dpi``: its (height, width, 4) RGBA pixels, a view of its Agg canvas.

    The figure is drawn by ``savefig`` (as raw RGBA, which keeps savefig's handling of colours and
    layout) onto an Agg canvas of its own, which keeps the pixels, its renderer for the next
    drawing at that size, and the renderer's text images (:func:`_keep_text`), instead of a
    temporary one.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = fig.canvas
    if not isinstance(canvas, FigureCanvasAgg):
        canvas = FigureCanvasAgg(fig)
        plain = canvas.get_renderer

        def get_renderer():
            return _keep_text(plain())

        canvas.get_renderer = get_renderer
    fig.savefig(_Discard(), format="rgba", dpi=dpi)
    return np.asarray(canvas.buffer_rgba())


class _Recorder:
    """Stands in for an Agg renderer's C++ part while one string is drawn: forwards every call,
    and records the glyph images drawn (and whether anything else was called)."""

    def __init__(self, real):
        self.real, self.images, self.other = real, [], False

    def draw_text_image(self, image, x, y, angle, gc) -> None:
        self.images.append((np.array(image), x, y, angle))
        self.real.draw_text_image(image, x, y, angle, gc)

    def __getattr__(self, name):
        self.other = True
        return getattr(self.real, name)


def _font_key(prop) -> tuple:
    """What of a FontProperties picks the font and its size (it is mutable, and compares by hash)."""
    return (tuple(prop.get_family()), prop.get_style(), prop.get_variant(), prop.get_weight(), prop.get_stretch(),
            prop.get_size(), prop.get_file(), prop.get_math_fontfamily())


def _shaping(mtext) -> tuple | None:
    """What of a Text object changes its glyphs beyond the font: its font features and language
    (Matplotlib 3.10 and later; None for older versions, which have neither, or no Text)."""
    if mtext is None:
        return None
    return tuple(getattr(mtext, name, lambda: None)() for name in ("get_fontfeatures", "get_language"))


def _keep_text(renderer):
    """``renderer`` (a RendererAgg) made to keep the glyph images of the plain text it draws and
    to draw a string met again from them (mathematical text is drawn as usual)."""
    import matplotlib as mpl

    if getattr(renderer, "text_images", None) is not None:
        return renderer
    renderer.text_images = {}
    plain = renderer.draw_text

    def draw_text(gc, x, y, s, prop, angle, ismath=False, mtext=None):
        if ismath:
            return plain(gc, x, y, s, prop, angle, ismath, mtext)
        key = (s, _font_key(prop), angle, x, y, gc.get_antialiased(), mpl.rcParams["text.hinting"], _shaping(mtext))
        images = renderer.text_images.get(key)  # (the colour is the gc's, at each drawing)
        if images is None:
            recorder = _Recorder(renderer._renderer)
            renderer._renderer = recorder
            try:
                plain(gc, x, y, s, prop, angle, ismath, mtext)
            finally:
                renderer._renderer = recorder.real
            # kept only when the string was drawn by glyph images alone (as matplotlib's Agg does)
            if recorder.images and not recorder.other:
                if len(renderer.text_images) >= TEXT_IMAGES_KEPT:  # a canvas redrawn for ever keeps a bounded few
                    renderer.text_images.clear()
                renderer.text_images[key] = recorder.images
            return None
        for image, ix, iy, image_angle in images:
            renderer._renderer.draw_text_image(image, ix, iy, image_angle, gc)
        return None

    renderer.draw_text = draw_text
    return renderer
