"""The ``delta-cosim`` command line.

Each subcommand lives in its own module of this package and exposes ``register(subparsers)``, which
adds its parser and sets ``func`` (called with the parsed namespace, returns an exit code). Modules
are imported here, but each keeps its heavy imports inside its ``func`` so ``delta-cosim --help``
stays fast. The options every command accepts (``--debug``, ``-v``, ``-q``) are added to each
parser by :func:`build_parser`, so they work before or after the subcommand.
"""
from __future__ import annotations

import argparse
import importlib
import signal
import sys
import traceback

from ..errors import DeltaCosimError, Terminated, interrupt_exit_code, interruption, one_line
from .logs import cli_logging

#: Subcommand modules, in the order ``--help`` lists them.
SUBCOMMAND_MODULES = ["kinematics", "fmu", "law", "scenario", "run", "saved", "sweep"]
#: Exit status of a usage error (argparse's, and every bad-input error of ours).
USAGE = 2


class Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line: what is wrong and where help is."""

    def error(self, message: str):
        self.exit(USAGE, f"{self.prog}: error: {one_line(message)} (see {self.prog} --help)\n")


def _common_options(parser: argparse.ArgumentParser) -> None:
    # SUPPRESS: a subcommand's parser must not reset what was given before the subcommand.
    parser.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                        help="show tracebacks for errors")
    parser.add_argument("-v", "--verbose", action="count", default=argparse.SUPPRESS,
                        help="say more: progress messages (-v), debug messages (-vv); dependencies' warnings")
    parser.add_argument("-q", "--quiet", action="count", default=argparse.SUPPRESS,
                        help="say less: no warnings, only errors")


def _all_parsers(parser: argparse.ArgumentParser):
    """``parser`` and every subcommand parser below it."""
    yield parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in dict.fromkeys(action.choices.values()):  # aliases map to the same parser
                yield from _all_parsers(sub)


def build_parser() -> argparse.ArgumentParser:
    """Return the top-level parser with every available subcommand registered."""
    import platform

    from .. import __version__

    parser = Parser(prog="delta-cosim",
                    description="Delta-robot co-simulation: plant FMUs, symbolic control laws, scenarios, sweeps.")
    parser.add_argument("--version", action="version",
                        version=f"delta-cosim {__version__} (Python {platform.python_version()})")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in SUBCOMMAND_MODULES:
        importlib.import_module(f"{__name__}.{name}").register(sub)
    for each in _all_parsers(parser):
        _common_options(each)
    return parser


def fail(message: str, code: int = USAGE) -> int:
    """Print a one-line error to stderr and return ``code`` (the CLI's error exit code, 2)."""
    print(f"delta-cosim: error: {one_line(message)}", file=sys.stderr)
    return code


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``delta-cosim`` console script; returns the process exit code.

    Run as the console script (``argv`` None, the arguments from ``sys.argv``) on Linux, a command
    whose parser allows it (``leave_at_once``: ``run``) ends the process as soon as it is done
    (:func:`leave`).
    """
    parser = build_parser()
    args = parser.parse_args(sys.argv[1:] if argv is None else list(argv))
    if not getattr(args, "func", None):
        commands = ", ".join(parser._subparsers._group_actions[0].choices)
        return fail(f"give a command, one of: {commands} (see delta-cosim --help)")
    code = _dispatch(args)
    if argv is None and getattr(args, "leave_at_once", False) and sys.platform.startswith("linux"):
        leave(code)
    return code


def leave(code: int) -> None:
    """End the process now with exit status ``code``: output flushed, the interpreter's teardown skipped.

    A finished ``run`` has closed every file it wrote and removed its temporary files; the teardown
    would only unload numpy, scipy, casadi and the FMU libraries and collect their objects, ~0.1 s
    of a one-second command. Its drawing workers die with it (the kernel's parent-death signal,
    :mod:`delta_cosim.report.pool`), so this is for Linux.
    """
    import logging
    import os

    logging.shutdown()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe (`| head`): nothing more can reach it anyway
            pass
    os._exit(code)


def _dispatch(args) -> int:
    """Run the parsed command; its exit code (a user error or Ctrl-C as one line, see :func:`fail`)."""
    debug = getattr(args, "debug", False)
    previous = _handle_sigterm()
    with cli_logging(getattr(args, "verbose", 0) - getattr(args, "quiet", 0)):
        try:
            return int(args.func(args) or 0)
        except KeyboardInterrupt as exc:  # 130 = 128 + SIGINT, 143 = 128 + SIGTERM, as a shell reports them
            if debug:
                traceback.print_exc()
            return fail(f"interrupted ({interruption(exc)})", code=interrupt_exit_code(exc))
        except DeltaCosimError as exc:
            if debug:
                traceback.print_exc()
            return fail(str(exc))
        except Exception as exc:  # a bug, or an error of a dependency we did not anticipate
            if debug:
                raise
            return fail(f"{type(exc).__name__}: {exc} (internal error; rerun with --debug for a traceback)")
        finally:
            if previous is not None:
                signal.signal(signal.SIGTERM, previous)


def _raise_terminated(signum, frame):
    raise Terminated()


def _handle_sigterm():
    """Make SIGTERM raise :class:`Terminated`, handled as Ctrl-C is (what was recorded is written, temporary
    files go), unless something else already handles it; return the handler to restore, or None."""
    import threading

    if threading.current_thread() is not threading.main_thread() or signal.getsignal(signal.SIGTERM) != signal.SIG_DFL:
        return None
    return signal.signal(signal.SIGTERM, _raise_terminated)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
