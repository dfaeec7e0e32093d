"""What a sweep meets before it runs: its base scenario set up as a run sets it up, and every varied
path naming a parameter the plant FMU has and a gain the controller's law has.

:func:`.spec.load_sweep` checks the sweep file against the scenario schema; a path such as
``plant.parameters.paylod`` or ``controllers.PID.gains.kp`` passes the schema (parameters and gains are
open mappings) and would fail in every task. ``sweep --check`` and :func:`.runner.run_sweep` call
:func:`check_sweep`, so such a sweep stops at the sweep file's line instead.
"""
from __future__ import annotations

import difflib

from ..errors import DeltaCosimError, one_line
from ..scenario import with_overrides
from .spec import Sweep, SweepError


def check_sweep(sweep: Sweep) -> None:
    """Set up the base scenario with the fixed overrides (:func:`delta_cosim.cosim.preparation.prepare`, the
    run's own checks: FMU, ports, ranges, laws, trajectory) and check every varied path's names.

    Raises
    ------
    SweepError
        The base does not set up, or a path names a parameter or gain that does not exist; the message
        names the sweep file's line.
    """
    from ..cosim.preparation import prepare

    spec = sweep.spec
    base = with_overrides(sweep.scenario, spec.overrides) if spec.overrides else sweep.scenario
    try:
        prep = prepare(base)
    except DeltaCosimError as exc:
        where = sweep.where("overrides") if spec.overrides else sweep.where("base")
        raise SweepError(f"{where}: the base scenario{' with these overrides' if spec.overrides else ''} does not"
                         f" set up, so no task could run: {one_line(exc)}") from None
    try:
        settable = prep.plant.settable_parameters()
        names = [c.name for c in base.controllers]
        for loc, path in targets(sweep):
            keys = path.split(".")
            problem = None
            if keys[:2] == ["plant", "parameters"] and len(keys) == 3 and keys[2] not in settable:
                close = difflib.get_close_matches(keys[2], settable, n=1)
                problem = (f"{prep.plant.path.name} has no settable parameter {keys[2]!r}"
                           + (f"; did you mean {close[0]!r}?" if close else "")
                           + f" Its parameters are: {', '.join(sorted(settable)) or 'none'}")
            elif keys[0] == "controllers" and len(keys) == 4 and keys[2] == "gains":
                index = names.index(keys[1]) if keys[1] in names else int(keys[1]) % len(names)
                law = prep.laws[index]
                if keys[3] not in law.gain_names:
                    problem = (f"law {law.name!r} of controller {names[index]} has no gain {keys[3]!r}; its gains"
                               f" are {', '.join(law.gain_names)}")
            if problem:
                raise SweepError(f"{sweep.where(*loc)}: {'.'.join(map(str, loc))}: {path}: {problem}")
    finally:
        prep.close()


def targets(sweep: Sweep):
    """(location in the sweep file, dotted scenario path) of every path the sweep sets."""
    spec = sweep.spec
    for key in spec.overrides:
        yield ("overrides", key), key
    for name, param in spec.grid.items():
        for path in param.targets:
            yield ("grid", name), path
    for name, param in (spec.monte_carlo.parameters if spec.monte_carlo else {}).items():
        for path in param.targets:
            yield ("monte_carlo", "parameters", name), path
