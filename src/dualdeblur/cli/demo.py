"""``dualdeblur demo``: synth + deblur + evaluate on the bundled motorcycle scene."""

from __future__ import annotations

import argparse

from ..io import claim_output
from . import deblur, evaluate, synth
from ._common import DefaultsFormatter, add_output_argument, check_output_dir, run_command

__all__ = ["add_parser", "run"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``demo`` sub-command to ``subparsers`` (what ``add_subparsers()`` returned)."""
    p = subparsers.add_parser(
        "demo",
        help="synth + deblur + evaluate on the bundled motorcycle scene",
        description="Simulate the motorcycle scene (narrow-wide, default blur) into "
        "DIR/capture, deblur it into DIR/result with the default settings and evaluate it "
        "against the truth, writing the figures to DIR/evaluation.json.",
        formatter_class=DefaultsFormatter,
    )
    add_output_argument(p, "folder to create (must not exist, or be empty; parents are created)")
    p.add_argument(
        "--seed",
        type=int,
        default=0,
        help="seed of the simulated capture (trajectory and noise); the same seed gives the "
        "same figures",
    )
    p.add_argument("-q", "--quiet", action="store_true", help="print only the figures and errors")
    p.set_defaults(func=run)
    return p


def _steps_parser() -> argparse.ArgumentParser:
    """A parser of the three sub-commands the demo runs (as ``dualdeblur`` parses them)."""
    parser = argparse.ArgumentParser(prog="dualdeblur")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module in (synth, deblur, evaluate):
        module.add_parser(sub)
    return parser


def run(args: argparse.Namespace) -> int:
    """Run the three steps into ``args.output``; the first non-zero exit status, else 0."""
    out = args.output
    check_output_dir(out, parent_must_exist=False)
    out.resolve().parent.mkdir(parents=True, exist_ok=True)
    with claim_output(out):  # another demo into the same DIR is refused
        check_output_dir(out)
        out.mkdir(exist_ok=True)
        return _run_steps(args, out)


def _run_steps(args: argparse.Namespace, out) -> int:
    """The synth, deblur and evaluate steps into ``out``."""
    q = ["-q"] if args.quiet else []
    steps = [
        ["synth", "--scene", "motorcycle", "--config", "narrow-wide", "--seed", str(args.seed)]
        + ["-o", str(out / "capture"), *q],
        ["deblur", str(out / "capture"), "-o", str(out / "result"), *q],
        ["evaluate", str(out / "result"), "--truth", str(out / "capture" / "truth")]
        + ["--json", str(out / "evaluation.json")],
    ]
    parser = _steps_parser()
    for argv in steps:
        rc = run_command(parser.parse_args(argv))
        if rc:
            return rc
    return 0
