"""``delta-cosim law list|show|verify|margins|export``: inspect, verify, analyse and export the control laws."""
from __future__ import annotations

import argparse


def register(subparsers) -> None:
    """Add the ``law`` subcommand group."""
    parser = subparsers.add_parser("law", help="list, show, verify and analyse control laws",
                                   description="Inspect the CasADi control laws and their generated C.")
    sub = parser.add_subparsers(dest="law_command", metavar="ACTION", required=True)

    listing = sub.add_parser("list", help="list the available laws (built-in, installed plugins, --plugin)")
    _plugin_option(listing)
    listing.set_defaults(func=_list)

    show = sub.add_parser("show", help="inputs/outputs with units, surface, equivalent control, C location")
    show.add_argument("name", help="law name (see 'law list')")
    show.add_argument("--c", action="store_true",
                      help="print only the generated C (a compilable file: law show NAME --c > law.c)")
    _plugin_option(show)
    show.set_defaults(func=_show)

    verify = sub.add_parser("verify", help="check the equivalent control and S'dS/dt < 0 at random states")
    verify.add_argument("name")
    verify.add_argument("--states", type=int, default=500, help="number of random workspace states (500)")
    verify.add_argument("--seed", type=int, default=0, help="seed of the random states (0)")
    verify.add_argument("--radius", type=float, default=None, metavar="R",
                        help="sampling cylinder radius about the base axis, m (0.10)")
    verify.add_argument("--z", nargs=2, type=float, default=None, metavar=("ZMIN", "ZMAX"),
                        help="sampling cylinder heights, m (-0.36 -0.24)")
    _gain_option(verify)
    _plugin_option(verify)
    verify.set_defaults(func=_verify)

    margins = sub.add_parser("margins", help="the sampled-data joint loop: margins, poles in z, largest stable period",
                             description="Linearise the joint loop as the master runs it (measure, compute, apply,"
                                         " torque held for the controller period T) and report its stability, gain"
                                         " and phase margins, closed-loop poles in z and the largest stable period.")
    margins.add_argument("name", help="law name (see 'law list')")
    margins.add_argument("--pose", nargs=3, type=float, metavar=("X", "Y", "Z"), default=None,
                         help="platform position in the base frame, m (default 0 0 -0.30)")
    margins.add_argument("--period", type=float, metavar="T", default=None,
                         help="controller period, s (default: the scenario's, else 0.001)")
    margins.add_argument("--scenario", metavar="FILE", default=None,
                         help="take period, gains, nominal model and plant FMU from this scenario, and search its"
                              " trajectory for the hardest pose")
    margins.add_argument("--controller", metavar="NAME", default=None,
                         help="with --scenario: the controller to analyse (default: the first with this law)")
    margins.add_argument("--out", default=None, metavar="DIR",
                         help="folder of the Bode and Nyquist PNGs (default runs/law-margins); the file names carry"
                              " law, pose and period")
    _gain_option(margins)
    _plugin_option(margins)
    margins.set_defaults(func=_margins)

    export = sub.add_parser("export", help="write the law as an FMI 2.0 Co-Simulation FMU (the same generated C)",
                            description="Write NAME as a controller FMU: inputs theta, theta_dot, theta_d, "
                                        "theta_dot_d, theta_ddot_d; outputs tau, S; gains and nominal model as "
                                        "parameters; one step per controller period.")
    export.add_argument("name", help="law name (see 'law list')")
    export.add_argument("--gains", nargs="+", metavar="NAME=V[,V,V]",
                        help="every gain of the law (one value, or three for joints 1..3); default: the law's defaults")
    export.add_argument("--scenario", metavar="FILE", help="take gains, nominal model and period from this scenario")
    export.add_argument("--controller", metavar="NAME", help="the scenario's controller to export (with --scenario)")
    export.add_argument("--period", type=float, default=None, metavar="S",
                        help="controller period, s (default 0.001, or the scenario's)")
    export.add_argument("--out", required=True, metavar="DIR", help="folder for NAME.fmu")
    _plugin_option(export)
    export.set_defaults(func=_export)


def _gain_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--gain", action="append", default=[], metavar="NAME=VALUE",
                        help="override a gain (repeatable), e.g. --gain K=2")


def _plugin_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--plugin", action="append", default=[], metavar="MODULE|FILE.py",
                        help="load laws from a module or a Python file first (repeatable), e.g. --plugin my_laws.py")


def _law(args):
    """The law ``args.name``, after loading the ``--plugin`` modules."""
    from ..control import get_law

    load_plugins(args)
    return get_law(args.name)


def load_plugins(args) -> None:
    """Load the ``--plugin`` entries (files relative to the working directory)."""
    from ..plugins import load

    for entry in args.plugin:
        load(entry, "--plugin")


def _gains(args) -> dict[str, float]:
    from ..control import LawError

    gains = {}
    for item in args.gain:
        name, _, value = item.partition("=")  # without "=", value is "" and float() refuses it
        try:
            gains[name.strip()] = float(value)
        except ValueError:
            raise LawError(f"--gain {item!r} must read NAME=VALUE with a number, e.g. --gain K=2") from None
    return gains


def _list(args) -> int:
    from ..control import available_laws, get_law

    load_plugins(args)
    for name in available_laws():
        law = get_law(name)
        gains = ", ".join(f"{g.name}={g.default:g}" for g in law.gains)
        print(f"{name:<8} {law.title}\n{'':<8} gains: {gains}")
    return 0


def _show(args) -> int:
    law = _law(args)
    if args.c:  # the C alone, so that `law show NAME --c > law.c` compiles
        print(law.compiled().c_path.read_text(encoding="utf-8"), end="")
    else:
        print(law.show())
    return 0


def _verify(args) -> int:
    from ..control import LawError
    from ..control.verify import RADIUS, Z_RANGE, verify_law

    if args.states < 1:
        raise LawError(f"--states {args.states} must be at least 1")
    law = _law(args)
    radius = RADIUS if args.radius is None else args.radius
    z_range = Z_RANGE if args.z is None else tuple(sorted(args.z))
    if not radius >= 0:
        raise LawError(f"--radius {args.radius} must be a distance >= 0 m")
    result = verify_law(law, n=args.states, seed=args.seed, gains=_gains(args), radius=radius, z_range=z_range)
    print(result.text())
    return 0 if result.passed else 1


def _margins(args) -> int:
    from pathlib import Path

    from ..control import LawError
    from ..control.sampled_margins import analyse

    law = _law(args)
    if args.period is not None and not args.period > 0:
        raise LawError(f"--period {args.period} must be a controller period in seconds > 0")
    pose = (0.0, 0.0, -0.30) if args.pose is None else args.pose
    if args.scenario is None:
        if args.controller:
            raise LawError("--controller needs --scenario FILE (it names one of that scenario's controllers)")
        period = 1e-3 if args.period is None else args.period
        analysis = analyse(law, period, pose, gains=_gains(args), source="--period" if args.period else "default")
    else:
        analysis = _scenario_margins(args, law, pose)
    print(analysis.text())
    for path in analysis.plot(Path(args.out) if args.out else Path("runs") / "law-margins"):
        print(f"figure: {path}")
    return 0


def _scenario_margins(args, law, pose):
    """``law margins --scenario FILE``: the scenario's period, gains, nominal model, plant FMU, trajectory."""
    import numpy as np

    from ..control import LawError
    from ..control.sampled import fmu_plant
    from ..control.sampled_margins import analyse
    from ..cosim.preparation import prepare
    from ..scenario import load_scenario

    scenario = load_scenario(args.scenario)
    ctl = (scenario.controller(args.controller) if args.controller else
           next((c for c in scenario.controllers if c.law == law.name), None))
    if ctl is None:
        raise LawError(f"{scenario.where('controllers')}: no controller of {args.scenario} uses law {law.name!r};"
                       f" its laws are {', '.join(c.law for c in scenario.controllers)}")
    if ctl.law != law.name:
        raise LawError(f"{scenario.where('controllers')}: controller {ctl.name!r} uses law {ctl.law!r}, not {law.name!r}")
    prep = prepare(scenario)
    try:
        h = prep.grid.h
        period, source = prep.grid.ratio * h, f"{args.scenario}"
        if args.period is not None:
            ratio = args.period / h
            if abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
                raise LawError(f"--period {args.period} s is not an integer multiple of the scenario's h = {h:g} s"
                               f" ({scenario.where('simulation', 'h')}); the master runs only such periods,"
                               f" e.g. {max(1, round(ratio)) * h:g} s")
            period, source = args.period, "--period"
        every = max(1, len(prep.grid.t) // 400)
        trajectory = (prep.grid.t[::every], np.asarray(prep.reference.theta)[::every])
        fmu = (lambda theta, tau, label: fmu_plant(prep, theta, tau, f"{label} ({prep.plant.path.name}, h = {h:g} s)")) \
            if prep.layout.start_velocity is not None else None
        return analyse(law, period, pose, gains={**ctl.gains, **_gains(args)}, nominal=prep.nominal,
                       fmu=fmu, trajectory=trajectory, source=source)
    finally:
        prep.close()


def _export(args) -> int:
    from ..export.block import ExportError
    from ..export.controller import export_law, parse_gains, scenario_controller
    from ..scenario import load_scenario

    if (args.scenario is None) != (args.controller is None):
        raise ExportError("law export: --scenario and --controller go together (the scenario's controller to export)")
    scenario = load_scenario(args.scenario) if args.scenario else None  # loads its plugins, too
    law = _law(args)
    gains, nominal, dt, name = parse_gains(law, args.gains), None, args.period or 1e-3, None
    if scenario is not None:
        ctl_law, ctl_gains, nominal, ctl_dt, name = scenario_controller(scenario, args.controller)
        if ctl_law.name != law.name:
            raise ExportError(f"law export {law.name}: controller {name!r} of {args.scenario} uses law "
                              f"{ctl_law.name!r}; export that law, or name another controller")
        gains = ctl_gains if gains is None else gains
        dt = args.period or ctl_dt
    path = export_law(law, args.out, gains=gains, nominal=nominal, dt=dt, name=name)
    print(f"{path} (controller FMU of {law.name}, period {dt:g} s)")
    return 0
