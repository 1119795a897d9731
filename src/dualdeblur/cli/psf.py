"""``dualdeblur psf``: draw the PSF field of a simulated capture (Fig. S1(b))."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ..blur import LensBlur
from ..camera import LENSES
from ..io import claim_output
from ..report import plot_psf_field
from ..synth import read_capture
from ._common import CLIError, DefaultsFormatter, add_output_argument, log

__all__ = ["MAX_GRID", "add_parser", "run"]

#: Most PSFs across or down (``--grid``).
MAX_GRID = 64


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``psf`` sub-command to ``subparsers`` (what ``add_subparsers()`` returned)."""
    p = subparsers.add_parser(
        "psf",
        help="draw the PSF field of a capture (Fig. S1(b))",
        description=(
            "Draw the point-spread functions of a simulated capture on a grid over each "
            "lens's image, next to its depth map, as in Fig. S1(b): the PSF is the image of a "
            "point under the blur (Eq. 4), so it changes with position and with depth. Uses "
            "truth/ (depth, trajectory or MDF, COR) of a capture written by 'dualdeblur synth'."
        ),
        formatter_class=DefaultsFormatter,
    )
    p.add_argument(
        "capture",
        type=Path,
        metavar="CAPTURE_DIR",
        help="capture folder written by 'dualdeblur synth' (with truth/)",
    )
    add_output_argument(p, "PNG to write (must not exist)", metavar="FILE.png")
    p.add_argument(
        "--grid",
        type=int,
        nargs=2,
        default=(6, 4),
        metavar=("NX", "NY"),
        help=f"number of PSFs across and down (1 to {MAX_GRID} each)",
    )
    p.add_argument(
        "--lens", choices=("both", *LENSES), default="both", help="the lens(es) to draw"
    )
    p.add_argument(
        "--use-mdf",
        action="store_true",
        help="draw the gridded truth MDF instead of the continuous trajectory",
    )
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Draw the PSF field of ``args.capture`` into ``args.output``; returns 0."""
    if args.output.exists():
        raise CLIError(f"{args.output} already exists; choose another output file")
    if args.output.suffix.lower() != ".png":
        raise CLIError(f"{args.output}: the PSF field is written as PNG; name it FILE.png")
    if min(args.grid) < 1:
        raise CLIError(f"--grid needs at least 1x1 PSFs, got {args.grid[0]}x{args.grid[1]}")
    if max(args.grid) > MAX_GRID:
        raise CLIError(
            f"--grid draws at most {MAX_GRID}x{MAX_GRID} PSFs (1 to {MAX_GRID} across and "
            f"down), got {args.grid[0]}x{args.grid[1]}"
        )
    if not args.output.resolve().parent.is_dir():
        raise CLIError(
            f"{args.output.resolve().parent}: the folder for -o FILE.png does not exist"
        )
    with claim_output(args.output):  # another run to the same file is refused
        if args.output.exists():  # written by another run while this one started
            raise CLIError(f"{args.output} already exists; choose another output file")
        return _run(args)


def _run(args: argparse.Namespace) -> int:
    cap = read_capture(args.capture)
    if cap.truth is None:
        raise CLIError(
            f"{args.capture} has no truth/ folder: the PSF field needs the true "
            "depth, motion and COR of a simulated capture"
        )
    t = cap.truth
    lenses = LENSES if args.lens == "both" else (args.lens,)
    ops, images, depths = {}, {}, {}
    for which in lenses:
        depth = getattr(t, f"depth_{which}")
        if args.use_mdf:
            poses, w = t.poses, getattr(t, f"mdf_{which}")
        else:
            poses, w = t.trajectory.poses_in(cap.rig.lens(which).exposure)
        ops[which] = LensBlur.from_rig(cap.rig, which, depth, poses, w, cache_maps=False)
        images[which] = getattr(cap, which)
        depths[which] = depth
    title = (
        f"{args.capture.name}: COR {np.round(cap.rig.cor, 3).tolist()} m, baseline "
        f"{np.round(cap.rig.baseline, 3).tolist()} m"
    )
    _, diffs = plot_psf_field(ops, images, depths, args.output, grid=tuple(args.grid), title=title)
    for which, d in diffs.items():
        z = depths[which]
        log(
            args,
            f"psf: {which} centre PSF, nearest {z.min():.2f} m vs farthest "
            f"{z.max():.2f} m: poses differ by up to {d['max_px']:.2f} px, centroids "
            f"by {d['centroid_px']:.2f} px",
        )
    log(args, f"psf: wrote {args.output}")
    return 0
