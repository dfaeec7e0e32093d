"""Names, colours and file names shared by every report and sweep figure and table.

One controller keeps one colour in every figure of a run and of a sweep: the paper's three laws have
fixed colours, any other controller takes the next free colour in the order it is listed.
"""
from __future__ import annotations

import itertools
import re
from functools import lru_cache

#: The paper's controllers, keyed by role; the role is found from the law or controller name.
PAPER_ROLES = ("pid", "pd-smc", "pd-asmc")

#: Fixed colours of the paper's roles (matplotlib's tab10 blue, orange, green).
ROLE_COLOURS = {"pid": "#1f77b4", "pd-smc": "#ff7f0e", "pd-asmc": "#2ca02c"}

#: Colours for other controllers, in order (the rest of tab10).
OTHER_COLOURS = ("#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf")


@lru_cache(maxsize=256)  # a sweep's summary asks for every row's
def role_of(law: str | None, controller: str | None = None) -> str | None:
    """The paper role (``"pid"``, ``"pd-smc"``, ``"pd-asmc"``) of a law or controller name, or None.

    Matching ignores case and punctuation, so ``"PD-ASMC"``, ``"pd_asmc"`` and ``"pdasmc"`` agree.
    The law name is tried first, then the controller name.
    """
    for name in (law, controller):
        key = re.sub(r"[^a-z0-9]", "", (name or "").lower())
        for role in PAPER_ROLES:
            if key == role.replace("-", ""):
                return role
    return None


def controller_colours(controllers: list[tuple[str, str]]) -> dict[str, str]:
    """Colour per controller name from ``[(controller, law), ...]`` in display order."""
    colours: dict[str, str] = {}
    others = itertools.cycle(OTHER_COLOURS)
    used_roles: set[str] = set()
    for controller, law in controllers:
        role = role_of(law, controller)
        if role and role not in used_roles:  # a second PID (other gains) gets its own colour
            colours[controller] = ROLE_COLOURS[role]
            used_roles.add(role)
        else:
            colours[controller] = next(others)
    return colours


def safe_filename(name: str) -> str:
    """A controller name made safe as a file stem (letters, digits, ``-``, ``_``, ``.``)."""
    stem = re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("._")
    return stem or "controller"


#: Dash patterns given to controllers in display order: the first solid, the next ones broken, so
#: a line drawn over another of the same values leaves the lower one visible between its dashes.
LINE_STYLES = ("-", (0, (5, 2)), (0, (1.5, 1.5)), (0, (6, 2, 1.5, 2)), (0, (3, 1, 1, 1, 1, 1)))

#: Hollow markers given to controllers in the same order, for plots of single samples, each a size
#: smaller than the one before (points): where two controllers' samples coincide, the one drawn
#: first rings the one drawn over it.
MARKERS = ("o", "s", "^", "D", "v", "P")
MARKER_SIZES = (5.0, 4.0, 3.0, 2.4, 2.0, 1.6)


def controller_styles(controllers: list[tuple[str, str]]) -> dict[str, dict]:
    """Colour, dash pattern, marker and its size per controller name from ``[(controller, law), ...]``
    in display order: ``{"colour": ..., "dashes": ..., "marker": ..., "marker_size": ...}``, the same
    in every figure of a run."""
    colours = controller_colours(controllers)
    return {name: {"colour": colours[name], "dashes": LINE_STYLES[k % len(LINE_STYLES)],
                   "marker": MARKERS[k % len(MARKERS)], "marker_size": MARKER_SIZES[k % len(MARKER_SIZES)]}
            for k, (name, _) in enumerate(controllers)}


#: Figure widths, inches: one column and the full text width of a two-column journal page.
COLUMN_WIDTHS = {"single": 3.5, "double": 7.16}

#: Fonts kept as fonts in every figure: TrueType (Type 42) embedded in PDF, where matplotlib's
#: default Type 3 fonts fail common publishers' PDF checks, and text as <text> in SVG, editable.
FONT_EMBEDDING = {"pdf.fonttype": 42, "ps.fonttype": 42, "svg.fonttype": "none"}

#: matplotlib settings every run figure is drawn with, before a scenario's own style file: font
#: sizes for print at the :data:`COLUMN_WIDTHS`.
BASE_RC = FONT_EMBEDDING | {"font.size": 8.0, "axes.titlesize": 8.5, "axes.labelsize": 8.0, "legend.fontsize": 7.0,
                            "xtick.labelsize": 7.0, "ytick.labelsize": 7.0, "lines.linewidth": 1.0}


def figure_size(size, aspect: float) -> tuple[float, float]:
    """(width, height) in inches for ``output.figure_size``: ``"single"`` or ``"double"`` column (the
    height is ``aspect`` × width) or an explicit ``[width, height]``."""
    if isinstance(size, str):
        width = COLUMN_WIDTHS[size]
        return width, aspect * width
    width, height = size
    return float(width), float(height)
