"""What every ``dualdeblur`` sub-command shares: errors, logging, output checks.

A sub-command module has ``add_parser(subparsers)`` (which sets ``func`` to
its ``run(args) -> int``) and reports a user error by raising
:class:`CLIError`; :func:`run_command` turns it (and the library's
``ValueError``, ``RigError`` and file errors) into one line
``dualdeblur <command>: error: ...`` on stderr and an exit status;
:func:`report_unexpected` does the same for a bug, with its traceback in a log
file (:func:`error_log_dir`).
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import tempfile
import threading
import traceback
from collections.abc import Callable
from contextlib import contextmanager
from pathlib import Path

from ..camera import RigError
from ..io import prepare_output

__all__ = [
    "EXIT_BROKEN_PIPE",
    "EXIT_FAILED",
    "EXIT_INTERRUPTED",
    "EXIT_TERMINATED",
    "EXIT_USAGE",
    "CLIError",
    "DefaultsFormatter",
    "Terminated",
    "add_output_argument",
    "check_new_output",
    "check_output_dir",
    "error_log_dir",
    "interrupt_status",
    "log",
    "progress",
    "report_unexpected",
    "run_command",
    "signals_as_interrupts",
    "warn",
]

#: Exit status of an unexpected error (a bug: one line, the traceback in a log file).
EXIT_FAILED = 1
#: Exit status of a user error (bad input, an output that exists), as argparse's.
EXIT_USAGE = 2
#: Exit status after Ctrl-C (128 + SIGINT).
EXIT_INTERRUPTED = 130
#: Exit status after SIGTERM (128 + SIGTERM).
EXIT_TERMINATED = 143
#: Exit status when the reader of the output went away (``... | head -1``): 128 + SIGPIPE.
EXIT_BROKEN_PIPE = 141
#: Environment variable naming the folder of the error logs (default: the temp folder).
LOG_DIR_VARIABLE = "DUALDEBLUR_LOG_DIR"


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where Ctrl-C would be so that the same clean-up runs."""


def interrupt_status(exc: KeyboardInterrupt) -> int:
    """:data:`EXIT_TERMINATED` for :class:`Terminated`, else :data:`EXIT_INTERRUPTED`."""
    return EXIT_TERMINATED if isinstance(exc, Terminated) else EXIT_INTERRUPTED


def _raise_terminated(signum, frame):
    raise Terminated()


@contextmanager
def signals_as_interrupts():
    """While the block runs, SIGTERM raises :class:`Terminated` (a ``KeyboardInterrupt``).

    Outputs are written whole or not at all and their temporary files removed on
    ``KeyboardInterrupt``, so ``kill`` cleans up as Ctrl-C does (SIGINT keeps
    Python's handler). The handler before is restored after the block; an
    ignored SIGTERM stays ignored, and outside the main thread nothing changes.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    before = signal.getsignal(signal.SIGTERM)
    if before is not signal.SIG_IGN:
        signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        yield
    finally:
        if before is not None:
            signal.signal(signal.SIGTERM, before)


def error_log_dir() -> Path:
    """The folder of the error logs: ``$DUALDEBLUR_LOG_DIR``, else the temp folder."""
    return Path(os.environ.get(LOG_DIR_VARIABLE) or tempfile.gettempdir())


def report_unexpected(command: str | None, exc: BaseException) -> int:
    """Print one line for an unexpected error, its traceback to a log file; the exit status.

    The line is ``dualdeblur <command>: error: <type>: <message> (details in <log>)``;
    the log is a new file ``dualdeblur-<command>-XXXXXXXX.log`` in
    :func:`error_log_dir` with the command line and the traceback.

    Returns
    -------
    int
        :data:`EXIT_FAILED`.
    """
    name = f"dualdeblur {command}" if command else "dualdeblur"
    lines = str(exc).splitlines()
    what = f"{type(exc).__name__}: {lines[0]}" if lines else type(exc).__name__
    try:
        fd, log_path = tempfile.mkstemp(
            prefix=f"dualdeblur-{command or 'cli'}-", suffix=".log", dir=error_log_dir()
        )
        with os.fdopen(fd, "w") as f:
            f.write("command: " + " ".join(sys.argv) + "\n")
            f.writelines(traceback.format_exception(exc))
        where = f"details in {log_path}"
    except OSError as log_exc:
        where = f"no log written: {log_exc.strerror or log_exc}"
    print(f"{name}: error: {what} ({where})", file=sys.stderr, flush=True)
    return EXIT_FAILED


#: Library errors that are the user's input, reported as one line with :data:`EXIT_USAGE`.
_USER_ERRORS = (
    RigError,
    ValueError,
    FileNotFoundError,
    FileExistsError,
    NotADirectoryError,
    IsADirectoryError,
    PermissionError,
)


class CLIError(Exception):
    """A user error of a sub-command: printed as one line, then exit with ``exit_code``.

    Parameters
    ----------
    message : str
        What is wrong and how to fix it (its first line is printed).
    exit_code : int
        The command's exit status (default :data:`EXIT_USAGE`).
    """

    def __init__(self, message: str, *, exit_code: int = EXIT_USAGE):
        super().__init__(message)
        self.exit_code = exit_code


class DefaultsFormatter(argparse.HelpFormatter):
    """Help that ends each option with ``(default: X)`` where there is a default to show.

    Unlike :class:`argparse.ArgumentDefaultsHelpFormatter` it says nothing for
    options whose default is ``None`` or ``False`` (no "(default: None)"), or
    whose help already names the default. A description or epilog with line
    breaks (a list of examples) keeps its lines; one without is wrapped.
    """

    def _fill_text(self, text, width, indent):
        if "\n" in text:
            return "".join(indent + line for line in text.splitlines(keepends=True))
        return super()._fill_text(text, width, indent)

    def _get_help_string(self, action):
        text = action.help or ""
        default = action.default
        if (
            "%(default)" in text
            or "default" in text
            or default is None
            or default is False
            or default is argparse.SUPPRESS
            or not (action.option_strings or action.nargs in (argparse.OPTIONAL, "*"))
        ):
            return text
        if isinstance(default, list | tuple):
            return text + " (default: " + " ".join(str(v) for v in default) + ")"
        return text + " (default: %(default)s)"


def add_output_argument(parser, help_text: str, *, metavar: str = "DIR") -> None:
    """Add the required ``-o/--output`` path a sub-command writes to.

    Parameters
    ----------
    parser : argparse.ArgumentParser or argument group
    help_text : str
        What is written there and what may be there already.
    metavar : str
        Its name in the usage line.
    """
    parser.add_argument(
        "-o", "--output", type=Path, required=True, metavar=metavar, help=help_text
    )


def log(args: argparse.Namespace, msg: str) -> None:
    """Print a progress line to stderr unless ``args.quiet``."""
    if not getattr(args, "quiet", False):
        print(msg, file=sys.stderr, flush=True)


def warn(msg: str) -> None:
    """Print a warning line to stderr, even with ``-q``."""
    print(msg, file=sys.stderr, flush=True)


def progress(args: argparse.Namespace, prefix: str) -> Callable[[str], None] | None:
    """A progress callback printing ``"<prefix>: <msg>"`` lines; ``None`` with ``-q``."""
    if getattr(args, "quiet", False):
        return None
    return lambda msg: log(args, f"{prefix}: {msg}")


def check_new_output(path: Path) -> None:
    """Refuse an output folder before any work: it must not exist (or be empty).

    Raises
    ------
    FileExistsError
        ``path`` exists and is not an empty folder, or another run writes it.
    FileNotFoundError
        The parent folder of ``path`` does not exist.
    """
    prepare_output(path).rmdir()


def check_output_dir(path: Path, *, parent_must_exist: bool = True) -> None:
    """Refuse an output folder that exists and is not empty (nothing is created).

    Parameters
    ----------
    path : Path
        The ``-o DIR`` of a command that writes a folder of files.
    parent_must_exist : bool
        Also refuse a ``path`` whose parent folder does not exist (False for
        commands that create the parents).

    Raises
    ------
    CLIError
        ``path`` exists and is not an empty folder, or its parent is missing.
    """
    if path.exists() and (not path.is_dir() or any(path.iterdir())):
        raise CLIError(f"{path} already exists and is not empty; choose another -o DIR")
    if parent_must_exist and not path.resolve().parent.is_dir():
        raise CLIError(f"{path.resolve().parent}: the folder for -o DIR does not exist")


def run_command(args: argparse.Namespace) -> int:
    """Run ``args.func(args)``; report a user error as one line and return the exit status.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments with ``func`` (the sub-command's ``run``) and
        ``command`` (its name, for the message).

    Returns
    -------
    int
        What ``args.func`` returned; the :class:`CLIError`'s ``exit_code``;
        :data:`EXIT_USAGE` for a library error of the user's input (bad
        value, rig file, missing or existing file); :data:`EXIT_INTERRUPTED`
        after Ctrl-C, :data:`EXIT_TERMINATED` after SIGTERM (outputs are written
        whole or not at all, so nothing was). Any other error propagates (a
        bug: :func:`dualdeblur.cli.main` reports it).
    """
    try:
        return args.func(args)
    except (CLIError, *_USER_ERRORS) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"dualdeblur {args.command}: error: {msg}", file=sys.stderr)
        return exc.exit_code if isinstance(exc, CLIError) else EXIT_USAGE
    except KeyboardInterrupt as exc:
        print(f"dualdeblur {args.command}: interrupted; nothing was written", file=sys.stderr)
        return interrupt_status(exc)
