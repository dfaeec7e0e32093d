"""``delta-cosim law list|show|verify|margins``: inspect, verify and analyse the control laws."""
from __future__ import annotations

import argparse


def register(subparsers) -> None:
    """Add the ``law`` subcommand group."""
    parser = subparsers.add_parser("law", help="list, show, verify and analyse control laws",
                                   description="Inspect the CasADi control laws and their generated C.")
    sub = parser.add_subparsers(dest="law_command", metavar="ACTION", required=True)

    sub.add_parser("list", help="list the available laws").set_defaults(func=_list)

    show = sub.add_parser("show", help="inputs/outputs with units, surface, equivalent control, C location")
    show.add_argument("name", help="law name (see 'law list')")
    show.add_argument("--c", action="store_true",
                      help="print only the generated C (a compilable file: law show NAME --c > law.c)")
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
    verify.set_defaults(func=_verify)

    margins = sub.add_parser("margins", help="gain/phase margins and poles of the decoupled joint loop")
    margins.add_argument("name")
    margins.add_argument("--pose", nargs=3, type=float, metavar=("X", "Y", "Z"), default=(0.0, 0.0, -0.30),
                         help="platform position in the base frame, m (default 0 0 -0.30)")
    margins.add_argument("--out", default=None, help="Bode plot PNG (default runs/law-margins/NAME-bode.png)")
    _gain_option(margins)
    margins.set_defaults(func=_margins)


def _gain_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--gain", action="append", default=[], metavar="NAME=VALUE",
                        help="override a gain (repeatable), e.g. --gain K=2")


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

    for name in available_laws():
        law = get_law(name)
        gains = ", ".join(f"{g.name}={g.default:g}" for g in law.gains)
        print(f"{name:<8} {law.title}\n{'':<8} gains: {gains}")
    return 0


def _show(args) -> int:
    from ..control import get_law

    law = get_law(args.name)
    if args.c:  # the C alone, so that `law show NAME --c > law.c` compiles
        print(law.compiled().c_path.read_text(encoding="utf-8"), end="")
    else:
        print(law.show())
    return 0


def _verify(args) -> int:
    from ..control import LawError, get_law
    from ..control.verify import RADIUS, Z_RANGE, verify_law

    if args.states < 1:
        raise LawError(f"--states {args.states} must be at least 1")
    law = get_law(args.name)
    radius = RADIUS if args.radius is None else args.radius
    z_range = Z_RANGE if args.z is None else tuple(sorted(args.z))
    if not radius >= 0:
        raise LawError(f"--radius {args.radius} must be a distance >= 0 m")
    result = verify_law(law, n=args.states, seed=args.seed, gains=_gains(args), radius=radius, z_range=z_range)
    print(result.text())
    return 0 if result.passed else 1


def _margins(args) -> int:
    from pathlib import Path

    from ..control import get_law
    from ..control.margins import margins

    law = get_law(args.name)
    report = margins(law, pose=args.pose, gains=_gains(args))
    print(report.text())
    path = report.plot(Path(args.out) if args.out else Path("runs") / "law-margins" / f"{law.name}-bode.png")
    print(f"Bode plot: {path}")
    return 0
