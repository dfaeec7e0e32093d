"""Names, colours and file names shared by every report and sweep figure and table.

One controller keeps one colour in every figure of a run and of a sweep: the paper's three laws have
fixed colours, any other controller takes the next free colour in the order it is listed.
"""
from __future__ import annotations

import itertools
import re

#: The paper's controllers, keyed by role; the role is found from the law or controller name.
PAPER_ROLES = ("pid", "pd-smc", "pd-asmc")

#: Fixed colours of the paper's roles (matplotlib's tab10 blue, orange, green).
ROLE_COLOURS = {"pid": "#1f77b4", "pd-smc": "#ff7f0e", "pd-asmc": "#2ca02c"}

#: Colours for other controllers, in order (the rest of tab10).
OTHER_COLOURS = ("#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf")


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
