"""``dualdeblur rig``: the rig of a tele and a main photo, inferred and written as TOML."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ..io import atomic_file
from ..phone import DEFAULT_BASELINE_M, InferredRig, PhotoPair, infer_rig, read_photos, rig_toml
from ._common import CLIError, DefaultsFormatter, log, warn

__all__ = ["add_parser", "add_photo_arguments", "inferred_rig", "run"]

#: What the rig flags say, for ``--help`` of ``rig`` and ``deblur``.
BASELINE_HELP = (
    "the tele lens's position relative to the main lens, metres, x right and y down in the "
    f"upright photos (default: {100 * DEFAULT_BASELINE_M:g} cm, on the side the photos' "
    "parallax shows; a side the photos contradict is refused)"
)


def add_photo_arguments(parser) -> None:
    """The flags that supply or override what the photos' EXIF says (``rig``, ``deblur``)."""
    g = parser.add_argument_group(
        "photos (TELE MAIN): the rig is inferred from their EXIF and images; these flags "
        "supply or override values"
    )
    g.add_argument(
        "--baseline", type=float, nargs=2, metavar=("X", "Y"), default=None, help=BASELINE_HELP
    )
    g.add_argument(
        "--focal-mm35",
        type=float,
        nargs=2,
        metavar=("TELE", "MAIN"),
        help="35 mm-equivalent focal lengths, mm, for photos whose EXIF has neither "
        "FocalLengthIn35mmFilm nor FocalLength with FocalPlaneXResolution (the tele's only "
        "checks the focal ratio fitted to the photos)",
    )
    g.add_argument(
        "--exposure",
        type=float,
        nargs=2,
        metavar=("TELE", "MAIN"),
        help="exposure times, seconds, for photos without EXIF ExposureTime",
    )
    g.add_argument(
        "--tele-start",
        type=float,
        metavar="S",
        help="the tele's exposure start minus the main's, seconds (default: from the EXIF "
        "sub-second capture times, else 0)",
    )


def inferred_rig(args: argparse.Namespace, pair: PhotoPair) -> InferredRig:
    """The rig of ``pair`` from its EXIF and images and the :func:`add_photo_arguments` flags."""
    inferred = infer_rig(
        pair,
        focal_mm35=args.focal_mm35,
        exposure_s=args.exposure,
        tele_start_s=args.tele_start,
        baseline_m=args.baseline,
        rng=getattr(args, "seed", 0),
    )
    for note in inferred.notes:
        warn(f"dualdeblur {args.command}: note: {note}")
    p, r = inferred.placement, inferred.rig
    deg = np.round(np.degrees(r.rotation), 3).tolist()
    log(
        args,
        f"{args.command}: tele {r.narrow.width}x{r.narrow.height} at {r.narrow.focal_px:.1f} "
        f"px, main {r.wide.width}x{r.wide.height} at {r.wide.focal_px:.1f} px (ratio "
        f"{p.focal_ratio:.4f}), lens rotation {deg} deg from {p.n_inliers} matched features "
        f"(rms {p.rms_px:.2f} px)",
    )
    return inferred


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``rig`` sub-command to ``subparsers`` (what ``add_subparsers()`` returned)."""
    p = subparsers.add_parser(
        "rig",
        help="infer the rig of a tele and a main photo and write it as TOML",
        description=(
            "Infer the rig of a phone's tele and main photo of one shot: focal lengths and "
            "exposure times from their EXIF, the tele's focal ratio and the lenses' relative "
            "rotation from features matched between the photos, the baseline from --baseline. "
            "Writes the rig file that 'dualdeblur deblur TELE MAIN' would use, each value's "
            "source in a comment, to inspect, edit and pass back with --rig."
        ),
        formatter_class=DefaultsFormatter,
        epilog="example:\n  dualdeblur rig tele.jpg main.jpg -o rig.toml",
    )
    p.add_argument("tele", type=Path, metavar="TELE", help="the tele (narrow) photo")
    p.add_argument("main", type=Path, metavar="MAIN", help="the main (wide) photo")
    p.add_argument(
        "-o", "--output", type=Path, required=True, metavar="TOML", help="rig file to write"
    )
    p.add_argument("--force", action="store_true", help="overwrite an existing rig file")
    add_photo_arguments(p)
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Infer the rig of ``args.tele`` and ``args.main`` and write it; returns 0."""
    out: Path = args.output
    if out.exists() and not args.force:
        raise CLIError(f"{out} already exists; choose another -o TOML or give --force")
    if out.is_dir():
        raise CLIError(f"{out} is a folder; -o names the rig file to write")
    if not out.resolve().parent.is_dir():
        raise CLIError(f"{out.resolve().parent}: the folder for -o TOML does not exist")
    pair = read_photos(args.tele, args.main)
    inferred = inferred_rig(args, pair)
    with atomic_file(out, suffix=".toml") as tmp:
        tmp.write_text(rig_toml(inferred))
    log(args, f"rig: wrote {out}")
    return 0
