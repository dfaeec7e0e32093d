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


class OutputError(DeltaCosimError, OSError):
    """The results cannot be written where they should go; the message names the folder and why."""


def one_line(message) -> str:
    """``message`` (text or an exception) folded onto one line: user-facing errors are one line."""
    return " ".join(str(message).split())


class Terminated(KeyboardInterrupt):
    """SIGTERM (``kill``, ``timeout``, a batch scheduler, a container stop), raised by the CLI's handler.

    A :class:`KeyboardInterrupt`, so everything that keeps what was recorded on Ctrl-C does so on
    SIGTERM too; only the exit status (143) and the wording differ.
    """


def interruption(exc: BaseException) -> str:
    """How messages name the interruption ``exc``: ``"SIGTERM"`` or ``"Ctrl-C"``."""
    return "SIGTERM" if isinstance(exc, Terminated) else "Ctrl-C"


def interrupt_exit_code(exc: BaseException) -> int:
    """The exit status a shell reports for the signal: 128 + 15 (SIGTERM) or 128 + 2 (SIGINT)."""
    return 143 if isinstance(exc, Terminated) else 130
