"""``dualdeblur batch``: deblur many captures in parallel on Dask (:mod:`dualdeblur.batch`).

Dask is an optional dependency: without it this module still imports (the
rest of the command works) and ``dualdeblur batch`` says how to install it.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import sys
from pathlib import Path

from ..io import claim_output
from ._common import (
    EXIT_USAGE,
    CLIError,
    DefaultsFormatter,
    add_output_argument,
    interrupt_status,
    log,
    warn,
)
from .deblur import add_settings_arguments, depth_warning, settings_from_args

__all__ = ["EXIT_FAILED", "NEEDS_DASK", "add_parser", "run"]

#: What ``dualdeblur batch`` prints (exit status 2) when Dask is not installed.
NEEDS_DASK = "dualdeblur batch needs Dask: pip install 'dualdeblur[dask]'"
#: Exit status when a capture failed (the others were deblurred).
EXIT_FAILED = 1
#: Local worker processes by default.
DEFAULT_WORKERS = 2
#: Seconds to wait for the scheduler of ``--scheduler``.
_CONNECT_TIMEOUT_S = 10


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``batch`` sub-command to ``subparsers`` (what ``add_subparsers()`` returned)."""
    p = subparsers.add_parser(
        "batch",
        help="deblur many captures in parallel on Dask (resumable)",
        description=(
            "Deblur each capture as 'dualdeblur deblur' does, in parallel on a Dask cluster "
            "(a local one of --workers single-threaded processes, or the one of --scheduler), "
            "into OUT/<capture folder name>/ with the files 'deblur' writes. A CAPTURE_DIR "
            "without narrow.png stands for its sub-folders that have one. A result folder "
            "that is already in OUT is finished (results are written whole or not at all) "
            "and is skipped: run the same command again after a stop and it does the rest. "
            "A capture that fails is reported in one line and the others go on; the exit "
            "status is then 1. Needs Dask: pip install 'dualdeblur[dask]'."
        ),
        formatter_class=DefaultsFormatter,
    )
    p.add_argument(
        "captures",
        type=Path,
        nargs="+",
        metavar="CAPTURE_DIR",
        help="capture folder (narrow.png, wide.png, rig.toml), or a folder of them",
    )
    add_output_argument(
        p,
        "folder of the result folders, one per capture (created if missing; finished "
        "results in it are kept and skipped)",
        metavar="OUT",
    )
    cluster = p.add_mutually_exclusive_group()
    cluster.add_argument(
        "--workers",
        type=int,
        metavar="N",
        help=f"single-threaded processes of the local cluster (default: {DEFAULT_WORKERS})",
    )
    cluster.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run on the running Dask cluster of this scheduler (tcp://HOST:PORT) instead; "
        "its workers need dualdeblur installed",
    )
    add_settings_arguments(p)
    p.add_argument(
        "-q", "--quiet", action="store_true", help="print nothing but errors and warnings"
    )
    p.set_defaults(func=run)
    return p


def _batch_module():
    """:mod:`dualdeblur.batch`, or ``None`` when Dask is not installed.

    Loaded when the command runs, not with the CLI: Dask takes about a second
    to import, which the other sub-commands should not pay.
    """
    try:
        return importlib.import_module("dualdeblur.batch")
    except ImportError as exc:
        if (exc.name or "").split(".")[0] in ("dask", "distributed"):
            return None
        raise


def _client(batch, address: str | None):
    """A context with the ``Client`` of ``address``, or ``None`` (a local cluster)."""
    if address is None:
        return contextlib.nullcontext(None)
    try:
        return batch.Client(address, timeout=_CONNECT_TIMEOUT_S)
    except OSError as exc:
        raise CLIError(f"cannot reach the Dask scheduler at {address}: {exc}") from None


def run(args: argparse.Namespace) -> int:
    """Deblur the captures of ``args`` into ``args.output``; 0, or 1 if a capture failed."""
    batch = _batch_module()
    if batch is None:
        print(NEEDS_DASK, file=sys.stderr)
        return EXIT_USAGE
    if not args.output.resolve().parent.is_dir():  # run_batch creates it
        return _run(args, batch)
    with claim_output(args.output):  # another batch into the same OUT is refused
        return _run(args, batch)


def _run(args: argparse.Namespace, batch) -> int:
    settings = settings_from_args(args)
    captures = batch.find_captures(args.captures)
    workers = DEFAULT_WORKERS if args.workers is None else args.workers
    where = (
        f"the Dask cluster at {args.scheduler}"
        if args.scheduler
        else f"{workers} local worker processes"
    )
    log(
        args,
        f"batch: {len(captures)} captures into {args.output}, on {where}, "
        f"{settings.n_scales} scales x {settings.iterations} iterations",
    )
    seen = []

    def report(outcome) -> None:
        seen.append(outcome)
        if outcome.status == "failed":
            print(f"dualdeblur batch: error: {outcome.name}: {outcome.error}", file=sys.stderr)
            return
        log(args, f"batch: [{len(seen)}/{len(captures)}] {outcome}")
        if not outcome.depth_trusted:
            warn(
                depth_warning(
                    outcome.depth_misregistration_px, command="batch", capture=outcome.name
                )
            )

    try:
        with _client(batch, args.scheduler) as client:
            rep = batch.run_batch(
                captures,
                args.output,
                settings=settings,
                client=client,
                workers=workers,
                progress=report,
            )
    except KeyboardInterrupt as exc:  # the cluster is closed: count what its workers finished
        n = sum(batch.is_finished(args.output / c.name) for c in captures)
        print(
            f"dualdeblur batch: interrupted; {n} of {len(captures)} results are finished in "
            f"{args.output}; the same command again does the rest",
            file=sys.stderr,
        )
        return interrupt_status(exc)
    log(
        args,
        f"batch: {len(rep.done)} done, {len(rep.skipped)} skipped, {len(rep.failed)} failed "
        f"in {rep.seconds:.1f} s",
    )
    if rep.failed:
        print(
            f"dualdeblur batch: error: {len(rep.failed)} of {len(captures)} captures failed "
            "(above); the same command again skips the finished ones",
            file=sys.stderr,
        )
        return EXIT_FAILED
    return 0
