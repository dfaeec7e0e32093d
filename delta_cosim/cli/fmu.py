"""``delta-cosim fmu``: build plant FMUs from Modelica and check any FMU for use as a plant."""
from __future__ import annotations


def register(subparsers) -> None:
    """Add ``fmu build`` and ``fmu check``."""
    parser = subparsers.add_parser("fmu", help="build plant FMUs from Modelica; check an FMU for use as a plant")
    sub = parser.add_subparsers(dest="fmu_command", metavar="ACTION", required=True)

    build = sub.add_parser("build", help="Modelica model -> FMI 2.0 or 3.0 FMU (Co-Simulation + Model Exchange)",
                           description="Build MODEL.mo into OUT/<Model>.fmu; unchanged sources are not rebuilt.")
    build.add_argument("model", nargs="?", help="the .mo file (class named as the file)")
    build.add_argument("--all", action="store_true", help="build every model in the project's modelica/ folder")
    build.add_argument("--out", help="output folder (default: fmu/build/, fmu/build/fmi3/ with --fmi 3)")
    build.add_argument("--fmi", type=int, choices=(2, 3), default=2,
                       help="FMI version: 2 (default) or 3 (FMI 3.0 Co-Simulation + Model Exchange, same glue)")
    build.set_defaults(func=_build)

    check = sub.add_parser("check", help="check that an FMU can serve as the plant",
                           description="Validate the archive's member paths, the XML, start values within min/max, the "
                                       "exported FMI 2.0 or 3.0 functions, the mapped ports and a short smoke run; one verdict line per check. Exit 0 if all pass, else 1.")
    check.add_argument("fmu", help="the .fmu file")
    check.add_argument("--map", metavar="YAML",
                       help="port map: a scenario file (its plant.ports) or a mapping of torque/theta/omega/position/"
                            "velocity/start/start_velocity to three variable names each, read as a run reads"
                            " it (default: this project's names)")
    check.set_defaults(func=_check)


def _build(args) -> int:
    from pathlib import Path

    from ..errors import DeltaCosimError
    from ..fmu_build import buildable_models, update_fmu

    if args.all == bool(args.model):
        raise DeltaCosimError("fmu build: give either MODEL.mo or --all")
    models = buildable_models() if args.all else [Path(args.model)]
    for model in models:
        fmu, built = update_fmu(model, args.out, args.fmi)
        print(f"{fmu}: {'built from ' + str(model) if built else 'up to date'}")
    return 0


def _check(args) -> int:
    from ..fmi.check import check_fmu, load_port_map

    verdicts = check_fmu(args.fmu, load_port_map(args.map), mapped=args.map is not None)
    for verdict in verdicts:
        print(verdict)
    return 0 if all(v.ok for v in verdicts) else 1
