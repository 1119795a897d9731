"""``dualdeblur deblur``: blind deblurring of a dual-lens capture with DL-BMD."""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..camera import read_rig
from ..io import claim_output
from ..phone import deblur_photos, read_photos, rig_toml
from ..photo import JPEG_QUALITY
from ..pipeline import Settings
from ..results import BlurredPair, capture_files, check_limits, deblur_pair, read_pair
from ._common import (
    CLIError,
    DefaultsFormatter,
    add_output_argument,
    check_new_output,
    log,
    progress,
    warn,
)
from .rig import add_photo_arguments, inferred_rig

__all__ = [
    "OPTION_NAMES",
    "add_parser",
    "add_settings_arguments",
    "depth_warning",
    "run",
    "settings_from_args",
]

#: The defaults of the options, from the library's.
_DEFAULTS = Settings()
#: The options of the settings :func:`dualdeblur.results.check_limits` names.
OPTION_NAMES = {"n_scales": "--scales", "max_blur_px": "--max-blur-px"}


def add_settings_arguments(parser) -> None:
    """Add the options of the deblurring settings (``dualdeblur deblur`` and ``batch``).

    ``--scales``, ``--iterations``, ``--final-iterations``, ``--max-blur-px``,
    ``--max-blind-pixels`` and ``--seed``, with the library's defaults; :func:`settings_from_args`
    reads them back.

    Parameters
    ----------
    parser : argparse.ArgumentParser or argument group
    """
    parser.add_argument(
        "--scales", type=int, default=_DEFAULTS.n_scales, metavar="N", help="number of scales"
    )
    parser.add_argument(
        "--iterations",
        type=int,
        default=_DEFAULTS.iterations,
        metavar="N",
        help="alternations per scale",
    )
    parser.add_argument(
        "--final-iterations",
        type=int,
        metavar="N",
        help="alternations at the finest scale (default: --iterations); fewer is faster",
    )
    parser.add_argument(
        "--max-blur-px",
        type=float,
        default=_DEFAULTS.max_blur_px,
        metavar="PX",
        help="largest blur the pose grid covers, pixels on the longer lens (at most a "
        "quarter of its image's longer side)",
    )
    parser.add_argument(
        "--max-blind-pixels",
        type=int,
        default=_DEFAULTS.max_blind_pixels,
        metavar="N",
        help="estimate the blur on the pyramid's levels of at most N pixels, then deblur the "
        "full-size pair once (faster on large photos); 0: every level",
    )
    parser.add_argument(
        "--seed",
        type=int,
        default=_DEFAULTS.seed,
        metavar="N",
        help="seed of the MDF step's pixel subsampling; the same seed gives the same result",
    )


def settings_from_args(args: argparse.Namespace) -> Settings:
    """The :class:`~dualdeblur.pipeline.Settings` of the :func:`add_settings_arguments` options."""
    return Settings(
        n_scales=args.scales,
        iterations=args.iterations,
        final_iterations=args.final_iterations,
        max_blur_px=args.max_blur_px,
        max_blind_pixels=args.max_blind_pixels or None,
        seed=args.seed,
    )


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``deblur`` sub-command to ``subparsers`` (what ``add_subparsers()`` returned)."""
    p = subparsers.add_parser(
        "deblur",
        help="blind deblurring of a dual-lens capture or of two photos (DL-BMD)",
        description=(
            "Deblur a dual-lens capture with DL-BMD: both sharp images, a depth map per lens "
            "and the MDF of each lens, coarse to fine, about a fixed centre of rotation (COR). "
            "Reads a capture folder (narrow.png, wide.png, rig.toml), --narrow/--wide/--rig, "
            "or two photos TELE MAIN of one shot of a phone's dual camera (JPEG, PNG, TIFF, "
            "RAW with the [raw] extra): their rig is inferred from the EXIF and the images "
            "('dualdeblur rig' shows it) unless --rig gives it, and they are deblurred in "
            "linear light. Writes OUT: narrow.png, wide.png (the input's bit depth) or, for "
            "photos, tele.<ext> and main.<ext> in the photos' format with their EXIF, "
            "depth_*.npy (metres) and 16-bit millimetre PNGs, confidence, mdf_*.npy, "
            "poses.npy, result.json (COR, settings, timings, depth check) and report.png. A "
            "warning, printed even with -q, flags depth maps made from views that disagree "
            "across the baseline (as unequal exposure windows make them). The paper's "
            "ablations and baselines: 'dualdeblur bench'."
        ),
        formatter_class=DefaultsFormatter,
        epilog=(
            "examples:\n"
            "  dualdeblur deblur capture/ -o out\n"
            "  dualdeblur deblur tele.jpg main.jpg -o out\n"
            "  dualdeblur deblur tele.jpg main.jpg --baseline -0.012 0 -o out"
        ),
    )
    p.add_argument(
        "inputs",
        type=Path,
        nargs="*",
        metavar="INPUT",
        help="a capture folder with narrow.png, wide.png and rig.toml, or two photos: TELE MAIN",
    )
    p.add_argument(
        "--narrow", type=Path, metavar="PNG", help="blurred narrow image (instead of CAPTURE_DIR)"
    )
    p.add_argument("--wide", type=Path, metavar="PNG", help="blurred wide image")
    p.add_argument(
        "--rig",
        type=Path,
        metavar="TOML",
        help="rig TOML (see dualdeblur.camera); with photos it replaces the inferred rig",
    )
    add_output_argument(p, "result folder to create (must not exist, or be empty)", metavar="OUT")
    add_settings_arguments(p)
    p.add_argument(
        "--cor",
        type=float,
        nargs=3,
        metavar=("X", "Y", "Z"),
        help="the fixed COR, metres, wide-lens frame (default: the rig file's)",
    )
    add_photo_arguments(p)
    p.add_argument(
        "--quality",
        type=int,
        default=JPEG_QUALITY,
        metavar="Q",
        help="JPEG quality of JPEG results (1-100)",
    )
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    p.set_defaults(func=run)
    return p


def _read_pair(args) -> BlurredPair:
    """The blurred pair of CAPTURE_DIR or of --narrow/--wide/--rig."""
    if args.inputs:
        if args.narrow or args.wide or args.rig:
            raise CLIError("give CAPTURE_DIR or --narrow/--wide/--rig, not both")
        return read_pair(*capture_files(args.inputs[0]))
    missing = [
        n
        for n, v in (("--narrow", args.narrow), ("--wide", args.wide), ("--rig", args.rig))
        if v is None
    ]
    if missing:
        raise CLIError(f"no capture: give CAPTURE_DIR, TELE MAIN, or {', '.join(missing)}")
    return read_pair(args.narrow, args.wide, args.rig)


_PHOTO_FLAGS = ("baseline", "focal_mm35", "exposure", "tele_start")


def depth_warning(
    misregistration_px: float, *, command: str = "deblur", capture: str | None = None
) -> str:
    """The warning of ``dualdeblur deblur`` for a depth map it cannot vouch for.

    Parameters
    ----------
    misregistration_px : float
        The views' offset across the baseline, pixels of the full-size narrow
        view (:attr:`dualdeblur.pipeline.Result.depth_misregistration_px`).
    command : str
        The sub-command that warns (its name starts the line).
    capture : str, optional
        The capture the warning is about, named after ``warning:`` (``batch``).
    """
    about = f"{capture}: " if capture else ""
    return (
        f"dualdeblur {command}: warning: {about}the deblurred views were "
        f"{abs(misregistration_px):.1f} px apart across the baseline, where a stereo pair "
        "agrees: they sit at different camera poses (unequal exposure windows do this: each "
        "view sits at the mean pose of its own window). The wide view was moved back across "
        "the baseline and the depth estimated again, but the part of that offset along the "
        "baseline cannot be measured and is read as disparity, so the depth maps may be "
        "wrong. Check the exposure windows and the baseline in the rig file."
    )


def run(args: argparse.Namespace) -> int:
    """Deblur the capture of ``args`` and write the result folder; returns 0."""
    check_new_output(args.output)  # refuse an existing output before any work
    with claim_output(args.output):  # another run to the same OUT is refused
        return _run(args)


def _run(args: argparse.Namespace) -> int:
    if len(args.inputs) > 2:
        raise CLIError(
            f"give one capture folder or two photos (TELE MAIN), got {len(args.inputs)} inputs"
        )
    if len(args.inputs) == 2:
        return _run_photos(args)
    given = [f"--{k.replace('_', '-')}" for k in _PHOTO_FLAGS if getattr(args, k) is not None]
    if given:
        raise CLIError(f"{given[0]} is for photos (TELE MAIN), not for a capture folder")
    settings = settings_from_args(args)
    pair = _read_pair(args)
    if args.cor is not None:
        pair = replace(pair, rig=pair.rig.with_cor(args.cor))
    check_limits(pair.rig, settings, names=OPTION_NAMES)
    rig = pair.rig
    log(
        args,
        f"deblur: {pair.paths[0]} + {pair.paths[1]}, {rig.narrow.width}x{rig.narrow.height}, "
        f"{settings.n_scales} scales x {settings.iterations} iterations",
    )
    res = deblur_pair(pair, args.output, settings=settings, progress=progress(args, "deblur"))
    _report(args, res)
    return 0


def _report(args, res) -> None:
    if not res.depth_trusted:
        warn(depth_warning(res.depth_misregistration_px))
    t = res.timings
    log(
        args,
        f"deblur: COR {np.round(res.cor, 3).tolist()} m; time {t['total']:.1f} s "
        f"(depth {t['depth']:.1f}, COR {t['cor']:.1f}, MDF {t['mdf']:.1f}, latent "
        f"{t['latent']:.1f}); wrote {args.output}",
    )


def _run_photos(args: argparse.Namespace) -> int:
    """``dualdeblur deblur TELE MAIN``: the phone workflow (:mod:`dualdeblur.phone`)."""
    if args.narrow or args.wide:
        raise CLIError("give TELE MAIN or --narrow/--wide, not both")
    if not 1 <= args.quality <= 100:
        raise CLIError(f"--quality must be 1-100, got {args.quality}")
    settings = settings_from_args(args)
    tele, main = args.inputs
    pair = read_photos(tele, main)
    if args.rig is not None:
        given = [f"--{k.replace('_', '-')}" for k in _PHOTO_FLAGS if getattr(args, k) is not None]
        if given:
            raise CLIError(f"{given[0]} and --rig both give the rig; give one of them")
        rig = read_rig(args.rig)
        rig_text, sources = args.rig.read_text(), {"rig": str(args.rig)}
    else:
        inferred = inferred_rig(args, pair)
        rig, rig_text, sources = inferred.rig, rig_toml(inferred), inferred.sources
    if args.cor is not None:
        rig = rig.with_cor(args.cor)
    check_limits(rig, settings, names=OPTION_NAMES)
    log(
        args,
        f"deblur: {tele} + {main}, tele {rig.narrow.width}x{rig.narrow.height}, main "
        f"{rig.wide.width}x{rig.wide.height}, {settings.n_scales} scales x "
        f"{settings.iterations} iterations",
    )
    res = deblur_photos(
        pair,
        rig,
        args.output,
        settings=settings,
        progress=progress(args, "deblur"),
        quality=args.quality,
        meta={"rig_sources": sources},
        rig_text=rig_text,
    )
    _report(args, res)
    return 0
