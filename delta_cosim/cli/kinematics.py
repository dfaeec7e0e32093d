"""``delta-cosim ik X Y Z`` and ``delta-cosim fk T1 T2 T3``: kinematics of the paper's robot."""
from __future__ import annotations

import json
import math

from ..errors import DeltaCosimError


def _finite_floats(texts, names: str, unit: str) -> list[float]:
    """The command-line numbers ``texts`` (named ``names``, e.g. "X Y Z") as floats, or a one-line error."""
    values = []
    for text, name in zip(texts, names.split()):
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not math.isfinite(value):
            raise DeltaCosimError(f"{name} = {text!r} is not a finite number; give {names} in {unit}")
        values.append(value)
    return values


def _ik(args) -> int:
    from .. import DeltaGeometry, inverse_kinematics

    p = _finite_floats((args.x, args.y, args.z), "X Y Z", "m")
    theta = inverse_kinematics(DeltaGeometry.paper(), p)
    _print({"p_m": p, "theta_rad": theta.tolist(), "theta_deg": [math.degrees(t) for t in theta]}, args.json,
           f"theta = {_vec(theta)} rad = {_vec([math.degrees(t) for t in theta])} deg")
    return 0


def _fk(args) -> int:
    from .. import DeltaGeometry, forward_kinematics

    theta = _finite_floats((args.t1, args.t2, args.t3), "T1 T2 T3", "deg" if args.deg else "rad")
    if args.deg:
        theta = [math.radians(t) for t in theta]
    p = forward_kinematics(DeltaGeometry.paper(), theta)
    _print({"theta_rad": theta, "theta_deg": [math.degrees(t) for t in theta], "p_m": p.tolist()}, args.json,
           f"theta = {_vec(theta)} rad = {_vec([math.degrees(t) for t in theta])} deg\np = {_vec(p)} m")
    return 0


def _vec(v) -> str:
    return "(" + ", ".join(f"{x:.6f}" for x in v) + ")"


def _print(data: dict, as_json: bool, text: str) -> None:
    print(json.dumps(data) if as_json else text)


def register(sub) -> None:
    """Add the ``ik`` and ``fk`` subcommands."""
    ik = sub.add_parser("ik", help="inverse kinematics of the paper's robot: platform position (m) → joint angles")
    # One positional per coordinate: argparse cannot print a tuple metavar for a positional's help.
    for axis in "XYZ":
        ik.add_argument(axis.lower(), metavar=axis, help=f"platform-centre {axis.lower()} in the base frame, m"
                        + (" (z < 0: below the base)" if axis == "Z" else ""))
    ik.add_argument("--json", action="store_true", help="print JSON")
    ik.set_defaults(func=_ik)
    fk = sub.add_parser("fk", help="forward kinematics of the paper's robot: joint angles → platform position (m)")
    for joint in (1, 2, 3):
        fk.add_argument(f"t{joint}", metavar=f"T{joint}", help=f"angle of joint {joint}, rad (positive downward)")
    fk.add_argument("--deg", action="store_true", help="angles are in degrees")
    fk.add_argument("--json", action="store_true", help="print JSON")
    fk.set_defaults(func=_fk)
