"""``dualdeblur bench``: the paper's experiments from the command line.

Every experiment sub-command takes ``-o DIR`` (created; refused if it exists
and is not empty), ``--quick``, ``--seed``, ``--size WxH``, ``--scenes`` and
``-q``, and prints one progress line per run to stderr unless ``-q``.
``bench gains`` reads the CSV files of ``table-s1`` runs and prints the mean
gains over the blurred input to stdout.
"""

from __future__ import annotations

import argparse
import functools
import sys
import time
from pathlib import Path

from ..bench import (
    ablation,
    cor_sensitivity,
    depth_noise,
    format_gains,
    homography_error,
    image_noise,
    mean_gains,
    prior_effect,
    psf_depth,
    read_scores,
    table_s1,
)
from ..bench.gains import DEFAULT_BLOCKS
from ..bench.harness import METHODS, TABLE_METHODS
from ..bench.spec import DEFAULT_SIZE, QUICK_SIZE, check_size
from ..data import SCENES
from ..io import claim_output
from ..synth import CONFIGS
from ._common import (
    CLIError,
    DefaultsFormatter,
    add_output_argument,
    check_output_dir,
    log,
    progress,
)

__all__ = ["EXPERIMENTS", "add_parser", "parse_size"]

#: The sub-commands that run an experiment into ``-o DIR``.
EXPERIMENTS = (
    "table-s1",
    "ablation",
    "cor",
    "noise",
    "depth-noise",
    "homography",
    "psf",
    "prior",
)


def parse_size(text: str) -> tuple[int, int]:
    """``"WxH"`` -> ``(W, H)`` in pixels (argparse type)."""
    parts = str(text).lower().split("x")
    try:
        w, h = (int(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"size must be WIDTHxHEIGHT in pixels, e.g. 192x128; got {text!r}"
        ) from None
    if w <= 0 or h <= 0:
        raise argparse.ArgumentTypeError(f"size must be positive, got {text!r}")
    return w, h


def _names(text: str) -> tuple[str, ...]:
    return tuple(s.strip() for s in str(text).split(",") if s.strip())


def _choice_list(text, choices, what, hint="") -> tuple[str, ...]:
    """Comma-separated names among ``choices`` (argparse type); ``hint`` ends the error."""
    names = _names(text)
    bad = [s for s in names if s not in choices]
    if bad or not names:
        raise argparse.ArgumentTypeError(
            f"unknown {what} {bad[0] if bad else text!r}; choose from {', '.join(choices)}{hint}"
        )
    return names


def _scene_list(text: str) -> tuple[str, ...]:
    """Comma-separated bundled scenes, or ``all`` (argparse type)."""
    if _names(text) == ("all",):
        return tuple(SCENES)
    return _choice_list(text, SCENES, "scene", " or 'all' (comma-separated)")


def _name_list(text: str) -> tuple[str, ...]:
    names = _names(text)
    if not names:
        raise argparse.ArgumentTypeError(f"expected comma-separated names, got {text!r}")
    return names


def _common(p, *, multi_seed: bool, scenes_default: str) -> None:
    add_output_argument(p, "output folder to create (must not exist, or be empty)")
    p.add_argument(
        "--quick",
        action="store_true",
        help=f"smoke test: {QUICK_SIZE[0]}x{QUICK_SIZE[1]} images, 2 scales x 1 iteration, "
        "1 scene, fewer points (not a measurement)",
    )
    if multi_seed:
        p.add_argument(
            "--seed",
            type=int,
            nargs="+",
            default=[0],
            metavar="N",
            help="capture seeds to average over (trajectory, noise, protocol draws)",
        )
    else:
        p.add_argument("--seed", type=int, default=0, metavar="N", help="capture seed")
    p.add_argument(
        "--size",
        type=parse_size,
        default=None,
        metavar="WxH",
        help=f"image size of both views (default {DEFAULT_SIZE[0]}x{DEFAULT_SIZE[1]}, "
        f"--quick {QUICK_SIZE[0]}x{QUICK_SIZE[1]})",
    )
    p.add_argument(
        "--scenes",
        type=_scene_list,
        default=None,
        metavar="LIST",
        help=f"comma-separated scenes among {', '.join(SCENES)}, or 'all' "
        f"(default: {scenes_default})",
    )
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add ``bench`` and its sub-commands to an argparse subparsers object.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        What ``parser.add_subparsers()`` returned.

    Returns
    -------
    argparse.ArgumentParser
        The ``bench`` parser; each sub-command sets ``func`` (called with the
        parsed args, returns the exit status) and ``command = "bench"``.
    """
    bench = subparsers.add_parser(
        "bench",
        help="the paper's experiments on simulated captures (Table S1, Figs. S1-S3)",
        description=(
            "Run every method on the same simulated captures of the bundled scenes and write "
            "the paper's tables and analyses: CSV (long format), markdown and PNG into a new "
            "folder. The default size is the demo's (370x250, 15 px blur); --size 192x128 "
            "gives the thumbnails of earlier figures, --quick a smoke test."
        ),
    )
    sub = bench.add_subparsers(dest="bench_command", metavar="EXPERIMENT")
    sub.required = True
    fmt = DefaultsFormatter

    p = sub.add_parser(
        "table-s1",
        help="Table S1: all methods x configurations (+ unconstrained protocol)",
        description="Table S1: blurred, oracle, homography, DL-BMD without prior, L0 uniform "
        "and DL-BMD on narrow-narrow, narrow-wide and wide-wide captures with equal exposure "
        "windows, plus the unconstrained protocol (unequal windows, random COR).",
        formatter_class=fmt,
    )
    _common(p, multi_seed=True, scenes_default="all; the first with --quick")
    p.add_argument(
        "--configs",
        type=lambda s: _choice_list(s, tuple(CONFIGS), "configuration"),
        default=tuple(CONFIGS),
        metavar="LIST",
        help=f"comma-separated configurations among {', '.join(CONFIGS)} "
        f"(default: {','.join(CONFIGS)})",
    )
    p.add_argument(
        "--methods",
        type=lambda s: _choice_list(s, tuple(METHODS), "method", " (comma-separated)"),
        default=TABLE_METHODS,
        metavar="LIST",
        help=f"comma-separated methods among {', '.join(METHODS)} "
        f"(default: {','.join(TABLE_METHODS)})",
    )
    p.add_argument(
        "--no-unconstrained", action="store_true", help="leave out the unconstrained block"
    )
    p.add_argument("--blur-px", type=float, default=None, help="largest blur, narrow lens (px)")
    p.set_defaults(func=_claimed(_cmd_table_s1), command="bench")

    p = sub.add_parser(
        "ablation",
        help="thesis Table 5.2: with/without DL prior x with/without COR estimation",
        description="DL-BMD with and without the DL prior and the COR step on the "
        "unconstrained protocol (narrow-wide, exposure overlap 10-100 %, COR in a +-30 cm "
        "cube), beside the blurred input and the non-blind oracle.",
        formatter_class=fmt,
    )
    _common(p, multi_seed=True, scenes_default="all; the first with --quick")
    p.add_argument(
        "--prior",
        choices=("window", "plain"),
        default="window",
        help="the prior of the 'with prior' variants",
    )
    p.add_argument("--blur-px", type=float, default=None, help="largest blur, narrow lens (px)")
    p.set_defaults(func=_claimed(_cmd_ablation), command="bench")

    specs = [
        ("cor", "Fig. S2(b): PSNR vs COR error (non-blind; --blind adds DL-BMD)", _cmd_cor),
        ("noise", "Fig. S2(c): PSNR vs image noise 0-5 (blind DL-BMD)", _cmd_noise),
        ("depth-noise", "Fig. S2(d): PSNR vs depth noise 0-40 %% (non-blind)", _cmd_depth_noise),
        ("homography", "Fig. S2(a): homography error vs depth (geometry)", _cmd_homography),
        ("psf", "Fig. S1: PSF vs depth; constant-depth deblurring (non-blind)", _cmd_psf),
        ("prior", "Fig. S3: MDF and image error with/without the DL prior (blind)", _cmd_prior),
    ]
    for name, help_text, fn in specs:
        p = sub.add_parser(
            name, help=help_text, description=help_text.replace("%%", "%"), formatter_class=fmt
        )
        first = "layers-coffee" if name == "psf" else SCENES[0]
        _common(p, multi_seed=False, scenes_default="none" if name == "homography" else first)
        p.add_argument(
            "--config", choices=tuple(CONFIGS), default="narrow-wide", help="rig configuration"
        )
        if name == "cor":
            p.add_argument(
                "--axis",
                choices=("x", "y", "z"),
                default="z",
                help="direction of the COR displacement",
            )
            p.add_argument(
                "--blind",
                action="store_true",
                help="also run DL-BMD with the COR fixed at each value (slow)",
            )
        if name == "depth-noise":
            p.add_argument("--trials", type=int, default=None, help="draws per level (5; quick 1)")
        p.set_defaults(func=_claimed(fn), command="bench")

    p = sub.add_parser(
        "gains",
        help="mean PSNR gains over the blurred input from table-s1 CSV files",
        description="Read the table_s1.csv files of one or more 'bench table-s1' runs (e.g. "
        "two seeds) and print, per method and metric (PSNR, and after the best translation, "
        "camera rotation and camera pose), the mean gain over the blurred input per block "
        "and over all the blocks, with the number of (capture, lens) pairs. Rows are matched "
        "on configuration, scene, seed and lens.",
        formatter_class=fmt,
    )
    p.add_argument("csv", type=Path, nargs="+", metavar="CSV", help="table_s1.csv files")
    p.add_argument(
        "--methods",
        type=_name_list,
        default=None,
        metavar="LIST",
        help="comma-separated methods (default: all in the files but blurred)",
    )
    p.add_argument(
        "--blocks",
        type=_name_list,
        default=None,
        metavar="LIST",
        help="comma-separated configurations or 'unconstrained' "
        f"(default: {','.join(DEFAULT_BLOCKS)})",
    )
    p.set_defaults(func=_cmd_gains, command="bench")
    return bench


# ----------------------------------------------------------------------- commands
def _claimed(command):
    """``command`` holding the claim on its ``-o DIR`` (another run into it is refused)."""

    @functools.wraps(command)
    def run(args) -> int:
        if not args.output.resolve().parent.is_dir():
            return command(args)  # which says so
        with claim_output(args.output):
            return command(args)

    return run


def _progress(args):
    return progress(args, f"bench {args.bench_command}")


def _prepare(args) -> float:
    check_output_dir(args.output)
    if args.size is not None:
        try:
            check_size(args.size)
        except ValueError as err:
            raise CLIError(str(err)) from None
    seeds = args.seed if isinstance(args.seed, list) else [args.seed]
    if any(s < 0 for s in seeds):
        raise CLIError(f"--seed must be >= 0, got {min(seeds)}")
    return time.perf_counter()


def _check_blur(args) -> None:
    if args.blur_px is not None and not args.blur_px > 0:
        raise CLIError(f"--blur-px must be > 0 pixels, got {args.blur_px:g}")


def _done(args, t0: float, result: dict) -> int:
    files = [str(v) for v in result.values() if isinstance(v, Path)]
    log(
        args,
        f"bench {args.bench_command}: wrote {', '.join(files)} in "
        f"{time.perf_counter() - t0:.0f} s",
    )
    return 0


def _cmd_table_s1(args) -> int:
    t0 = _prepare(args)
    _check_blur(args)
    res = table_s1(
        args.output,
        scenes=args.scenes,
        configs=args.configs,
        seeds=tuple(args.seed),
        size=args.size,
        quick=args.quick,
        methods=args.methods,
        unconstrained=not args.no_unconstrained,
        blur_px=args.blur_px,
        progress=_progress(args),
    )
    return _done(args, t0, res)


def _cmd_ablation(args) -> int:
    t0 = _prepare(args)
    _check_blur(args)
    res = ablation(
        args.output,
        scenes=args.scenes,
        seeds=tuple(args.seed),
        size=args.size,
        quick=args.quick,
        prior=args.prior,
        blur_px=args.blur_px,
        progress=_progress(args),
    )
    return _done(args, t0, res)


def _analysis_kwargs(args) -> dict:
    return {
        "scenes": args.scenes,
        "config": args.config,
        "seed": args.seed,
        "size": args.size,
        "quick": args.quick,
        "progress": _progress(args),
    }


def _cmd_cor(args) -> int:
    t0 = _prepare(args)
    res = cor_sensitivity(args.output, axis=args.axis, blind=args.blind, **_analysis_kwargs(args))
    return _done(args, t0, res)


def _cmd_noise(args) -> int:
    t0 = _prepare(args)
    return _done(args, t0, image_noise(args.output, **_analysis_kwargs(args)))


def _cmd_depth_noise(args) -> int:
    t0 = _prepare(args)
    if args.trials is not None and args.trials < 1:
        raise CLIError(f"--trials must be >= 1, got {args.trials}")
    return _done(args, t0, depth_noise(args.output, trials=args.trials, **_analysis_kwargs(args)))


def _cmd_homography(args) -> int:
    if args.scenes is not None:
        raise CLIError("bench homography is geometry only (rig and shake): it takes no --scenes")
    t0 = _prepare(args)
    kw = _analysis_kwargs(args)
    kw.pop("scenes")
    return _done(args, t0, homography_error(args.output, **kw))


def _cmd_psf(args) -> int:
    t0 = _prepare(args)
    return _done(args, t0, psf_depth(args.output, **_analysis_kwargs(args)))


def _cmd_prior(args) -> int:
    t0 = _prepare(args)
    return _done(args, t0, prior_effect(args.output, **_analysis_kwargs(args)))


def _cmd_gains(args) -> int:
    scores = read_scores(args.csv)
    gains = mean_gains(scores, methods=args.methods, blocks=args.blocks)
    sys.stdout.write(format_gains(gains, args.blocks or DEFAULT_BLOCKS))
    return 0
