"""``delta-cosim scenario schema``, ``scenario check FILE`` and ``scenario export FILE --controller NAME --ssp OUT``."""
from __future__ import annotations

import json


def _schema(args) -> int:
    from ..scenario import Scenario

    print(json.dumps(Scenario.model_json_schema(), indent=2))
    return 0


def _check(args) -> int:
    from ..cosim import prepare
    from ..cosim.runner import out_folder
    from ..report.writer import check_folder
    from ..report.summary import event_text
    from ..scenario import load_scenario

    scenario = load_scenario(args.file)
    check_folder(*out_folder(scenario))  # as `run` does before the work, without creating it
    # Builds every piece (and the plant FMU from Modelica if needed) without stepping anything.
    prep = prepare(scenario, args.plant)
    try:
        g, plant = prep.grid, prep.plant
        p_source = "FMU outputs" if prep.layout.position else "forward kinematics"
        print(f"{args.file}: ok")
        print(f"  plant       {plant.path} (GUID {plant.guid}; platform position from {p_source})")
        integ = prep.integrator
        print(f"  interface   {prep.interface}" + ("" if integ is None else
              f", integrated by the master: {integ.method}" + (f", {integ.substeps} substep(s) per h" if integ.method == "rk4"
                                                               else f", rtol {integ.rtol:g}, atol {integ.atol:g}")))
        if scenario.plant.parameters:
            print("  parameters  " + " ".join(f"{k}={v:g}" for k, v in scenario.plant.parameters.items()))
        for change in prep.events.changes:  # times as snapped to the grid
            print(f"  event       {event_text(change.as_dict(g.h))} (step {change.step})")
        print(f"  grid        h = {g.h:g} s, controller period = {g.ratio * g.h:g} s, {g.n_steps} steps"
              f" ({g.n_steps * g.h:g} s)")
        print(f"  trajectory  {scenario.trajectory.type}, stays in the workspace")
        for ctl, law in zip(scenario.controllers, prep.laws):
            gains = {**law.default_gains(), **ctl.gains}
            print(f"  controller  {ctl.name}: {law.name} " + " ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in gains.items()))
    finally:
        prep.close()
    return 0


def _export(args) -> int:
    from ..export.ssp import export_ssp
    from ..scenario import load_scenario

    scenario = load_scenario(args.file)
    path = export_ssp(scenario, args.controller, args.ssp, args.plant)
    print(f"{path} (SSP 1.0: plant, controller {args.controller}, reference; run it in any SSP importer)")
    return 0


def register(sub) -> None:
    """Add the ``scenario`` subcommand group."""
    parser = sub.add_parser("scenario", help="scenario files: print the JSON Schema, validate a file")
    group = parser.add_subparsers(dest="scenario_command", metavar="ACTION", required=True)
    schema = group.add_parser("schema", help="print the scenario JSON Schema")
    schema.set_defaults(func=_schema)
    check = group.add_parser("check", help="validate a scenario without running it (laws, trajectory, plant ports)")
    check.add_argument("file", help="scenario YAML file")
    check.add_argument("--plant", metavar="FMU", help="check against this plant FMU instead of the scenario's")
    check.set_defaults(func=_check)
    export = group.add_parser("export", help="write the closed loop of one controller as an SSP 1.0 archive",
                              description="Write plant, controller and reference FMUs, their connections, "
                                          "parameter values and step into an SSP 1.0 archive.")
    export.add_argument("file", help="scenario YAML file")
    export.add_argument("--controller", required=True, metavar="NAME", help="the scenario's controller to export")
    export.add_argument("--ssp", required=True, metavar="OUT.ssp", help="the archive to write")
    export.add_argument("--plant", metavar="FMU", help="use this plant FMU instead of the scenario's")
    export.set_defaults(func=_export)
