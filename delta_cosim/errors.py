"""User-facing error types.

Every error a user can cause derives from :class:`DeltaCosimError`. The CLI prints such an error as
one line (what went wrong, where, what to do) and exits non-zero; anything else is a bug and shows
a traceback only with ``--debug``.
"""


class DeltaCosimError(Exception):
    """Base class of errors caused by user input; the message is a single line for the CLI."""


class UnreachableError(DeltaCosimError, ValueError):
    """A Cartesian point (or a trajectory sample) lies outside the robot's workspace."""


class SingularityError(DeltaCosimError, ValueError):
    """The kinematic Jacobian is (near) singular; the message carries the measure used."""


class GeometryError(DeltaCosimError, ValueError):
    """A robot geometry or mass parameter is invalid; the message names the field."""


def one_line(message) -> str:
    """``message`` (text or an exception) folded onto one line: user-facing errors are one line."""
    return " ".join(str(message).split())
