"""The ``dualdeblur`` command: ``synth | psf | deblur | batch | evaluate | demo | bench``.

Every command checks its input before it writes anything, writes its output
whole or not at all, never overwrites, and on bad input prints one line
``dualdeblur <command>: error: ...`` and exits with status 2
(:data:`EXIT_USAGE`). Each sub-command is a module of this package with
``add_parser(subparsers)`` and ``run(args)``. ``batch`` needs Dask, an optional
dependency: without it, only ``dualdeblur batch`` fails (with how to install it).
"""

from __future__ import annotations

import argparse

from .._version import __version__
from ..allocator import tune_allocator
from . import batch, deblur, demo, evaluate, psf, synth
from ._common import EXIT_USAGE, CLIError, run_command
from .bench import add_parser as add_bench_parser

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
    for module in (synth, psf, deblur, batch, evaluate, demo):
        module.add_parser(sub)
    add_bench_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run ``dualdeblur`` with ``argv`` (default ``sys.argv[1:]``); returns the exit status.

    argparse exits (status 2) on an option it does not know; every other user
    error is one line on stderr and status :data:`EXIT_USAGE`.
    """
    args = build_parser().parse_args(argv)
    tune_allocator()  # reuse freed memory: fresh pages are slow to touch (allocator.py)
    return run_command(args)
