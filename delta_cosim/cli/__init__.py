"""The ``delta-cosim`` command line.

Each subcommand lives in its own module of this package and exposes ``register(subparsers)``, which
adds its parser and sets ``func`` (called with the parsed namespace, returns an exit code). Modules
are imported here, but each keeps its heavy imports inside its ``func`` so ``delta-cosim --help``
stays fast.
"""
from __future__ import annotations

import argparse
import importlib
import signal
import sys
import traceback

from ..errors import DeltaCosimError, Terminated, interrupt_exit_code, interruption, one_line

#: Subcommand modules, in the order ``--help`` lists them.
SUBCOMMAND_MODULES = ["kinematics", "fmu", "law", "scenario", "run", "sweep"]


def build_parser() -> argparse.ArgumentParser:
    """Return the top-level parser with every available subcommand registered."""
    parser = argparse.ArgumentParser(
        prog="delta-cosim",
        description="Delta-robot co-simulation: plant FMUs, symbolic control laws, scenarios, sweeps.",
    )
    parser.add_argument("--debug", action="store_true", help="show tracebacks for errors (accepted anywhere on the line)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in SUBCOMMAND_MODULES:
        importlib.import_module(f"{__name__}.{name}").register(sub)
    return parser


def fail(message: str, code: int = 2) -> int:
    """Print a one-line error to stderr and return ``code`` (the CLI's error exit code, 2)."""
    print(f"delta-cosim: error: {one_line(message)}", file=sys.stderr)
    return code


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``delta-cosim`` console script; returns the process exit code."""
    argv = sys.argv[1:] if argv is None else list(argv)
    # --debug is accepted anywhere on the line (before or after the subcommand).
    debug = "--debug" in argv
    argv = [a for a in argv if a != "--debug"]
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 1
    previous = _handle_sigterm()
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
