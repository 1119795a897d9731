"""The ``dualdeblur`` command: ``synth | psf | deblur | batch | evaluate | demo | bench``.

Every command checks its input before it writes anything, writes its output
whole or not at all, never overwrites, and on bad input prints one line
``dualdeblur <command>: error: ...`` and exits with status 2
(:data:`EXIT_USAGE`). Each sub-command is a module of this package with
``add_parser(subparsers)`` and ``run(args)``. ``batch`` needs Dask, an optional
dependency: without it, only ``dualdeblur batch`` fails (with how to install it).

No traceback reaches the user: an unexpected error (a bug) is one line
``dualdeblur <command>: error: <type>: <message> (details in <log>)`` with the
traceback in a log file (:func:`~dualdeblur.cli._common.error_log_dir`) and
status 1; Ctrl-C is status 130, SIGTERM 143 (both remove what was being
written); a closed standard output (``dualdeblur evaluate ... | head -1``) ends
the command quietly with status 141. Ctrl-C while the modules are imported
ends the command quietly with status 130.
"""

from __future__ import annotations

import signal
import threading


def _quiet_exit(signum, frame):
    raise SystemExit(130)


# Ctrl-C while the sub-commands (matplotlib, scipy, ...) import: exit quietly, not with
# a traceback of the import machinery. Python's own handler is back once they are in.
_main_thread = threading.current_thread() is threading.main_thread()
_sigint = signal.getsignal(signal.SIGINT) if _main_thread else None
if _sigint is signal.default_int_handler:
    signal.signal(signal.SIGINT, _quiet_exit)
try:
    import argparse
    import os
    import sys

    from .._version import __version__
    from ..allocator import tune_allocator
    from . import batch, deblur, demo, evaluate, psf, rig, synth
    from ._common import (
        EXIT_BROKEN_PIPE,
        EXIT_USAGE,
        CLIError,
        interrupt_status,
        report_unexpected,
        run_command,
        signals_as_interrupts,
    )
    from .bench import add_parser as add_bench_parser
finally:
    if _sigint is signal.default_int_handler:
        signal.signal(signal.SIGINT, _sigint)

__all__ = ["EXIT_USAGE", "CLIError", "build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``dualdeblur`` and all its sub-commands."""
    parser = argparse.ArgumentParser(
        prog="dualdeblur",
        description="Blind motion deblurring for dual-lens (tele + wide) cameras: simulate "
        "captures, draw their PSFs, deblur, evaluate, and run the paper's experiments.",
    )
    parser.add_argument("--version", action="version", version=f"dualdeblur {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for module in (synth, psf, rig, deblur, batch, evaluate, demo):
        module.add_parser(sub)
    add_bench_parser(sub)
    return parser


def _silence_stdout() -> None:
    """Point the process's standard output at the null device (its reader is gone).

    Otherwise Python's flush of the output at exit fails again, with a message.
    """
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):  # not a real file (e.g. captured)
        pass


def main(argv: list[str] | None = None) -> int:
    """Run ``dualdeblur`` with ``argv`` (default ``sys.argv[1:]``); returns the exit status.

    argparse exits (status 2) on an option it does not know; every other user
    error is one line on stderr and status :data:`EXIT_USAGE`. An unexpected
    error is one line naming the log file with its traceback (status 1); a
    reader of the output that went away (``| head -1``) ends it quietly
    (status 141); SIGTERM is handled as Ctrl-C (status 143, 130 for Ctrl-C).
    """
    command = None
    with signals_as_interrupts():
        try:
            try:
                args = build_parser().parse_args(argv)
                command = args.command
                tune_allocator()  # reuse freed memory: fresh pages are slow to touch
                return run_command(args)
            finally:
                sys.stdout.flush()  # a reader that went away shows here, not at exit
        except BrokenPipeError:
            _silence_stdout()
            return EXIT_BROKEN_PIPE
        except KeyboardInterrupt as exc:  # before or after the command ran: quiet
            return interrupt_status(exc)
        except Exception as exc:  # a bug: one line, the traceback in the log
            return report_unexpected(command, exc)
