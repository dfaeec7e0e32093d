"""A figure written as PNG straight from its Agg canvas, with zlib at its fastest level.

Pillow, which matplotlib's ``savefig`` hands PNGs to, picks a filter for every row of pixels before
compressing: on a plot (flat white areas, thin lines) that costs as much as the compression itself
and saves little. Rows stored unfiltered, compressed at zlib level 1, give the same pixels in half
the time (about 10 ms for a 1500 × 540 figure against 22 ms), in files of about the same size.
"""
from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np

#: The 8 bytes every PNG file begins with.
SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _chunk(kind: bytes, data: bytes) -> bytes:
    """One PNG chunk: length, type, data and the CRC of type and data."""
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def png_bytes(rgba: np.ndarray, dpi: float, software: str = "") -> bytes:
    """An (height, width, 4) array of 8-bit RGBA pixels, top row first, as a PNG file's bytes.

    ``dpi`` is stored (as pixels per metre, the ``pHYs`` chunk), so that a viewer or word processor
    places the figure at its size in inches; ``software`` (if given) as the ``Software`` text.
    """
    height, width, channels = rgba.shape
    if channels != 4 or rgba.dtype != np.uint8:
        raise ValueError(f"png_bytes needs 8-bit RGBA pixels, not {channels} channels of {rgba.dtype}")
    rows = np.empty((height, 1 + 4 * width), dtype=np.uint8)
    rows[:, 0] = 0  # each row's filter type: none
    rows[:, 1:] = rgba.reshape(height, 4 * width)
    per_metre = int(dpi / 0.0254 + 0.5)
    header = struct.pack(">IIBBBBB", width, height, 8, 6, 0, 0, 0)  # 8 bits, RGBA, deflate, no interlace
    text = [_chunk(b"tEXt", b"Software\0" + software.encode("latin-1"))] if software else []
    return b"".join([SIGNATURE, _chunk(b"IHDR", header), *text,
                     _chunk(b"pHYs", struct.pack(">IIB", per_metre, per_metre, 1)),
                     _chunk(b"IDAT", zlib.compress(rows.data, 1)), _chunk(b"IEND", b"")])


def figure_png(fig, dpi: float) -> bytes:
    """``fig`` drawn at ``dpi`` (:func:`delta_cosim.report.agg.canvas_pixels`), as a PNG file's
    bytes (:func:`png_bytes`)."""
    import matplotlib

    from .agg import canvas_pixels

    return png_bytes(canvas_pixels(fig, dpi), dpi, f"Matplotlib version{matplotlib.__version__}, https://matplotlib.org/")


def save_png(fig, path: Path, dpi: float) -> Path:
    """Draw ``fig`` at ``dpi`` into the PNG file ``path`` (:func:`figure_png`)."""
    Path(path).write_bytes(figure_png(fig, dpi))
    return Path(path)
