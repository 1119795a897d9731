"""Command-line interface: ``dualdeblur synth | psf``.

Every command checks its input before it writes anything, writes its output
whole or not at all, never overwrites, and on bad input prints one line
``dualdeblur <command>: error: ...`` and exits with status 2.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from . import __version__
from .camera import RigError

EXIT_USAGE = 2


class CLIError(Exception):
    """A user error: printed as one line, exit status 2."""


def _log(args, msg: str) -> None:
    if not getattr(args, "quiet", False):
        print(msg, file=sys.stderr, flush=True)


# ----------------------------------------------------------------------- synth
def _add_synth(sub):
    from .data import DEFAULT_DEPTH_RANGE, SCENES
    from .synth import CONFIGS, DEFAULT_BLUR_PX, DEFAULT_COR, DEFAULT_EXPOSURE, DEFAULT_NOISE

    ranges = ", ".join(f"{k} {v[0]:g}-{v[1]:g} m" for k, v in DEFAULT_DEPTH_RANGE.items())
    p = sub.add_parser(
        "synth",
        help="simulate a blurred dual-lens capture with ground truth",
        description=(
            "Render the sharp narrow and wide views of a rig from a sharp image and its depth, "
            "blur each with one hand-shake trajectory over its own exposure window, add noise "
            "and write a capture folder: narrow.png, wide.png, rig.toml and truth/ (sharp views, "
            "depth per view, poses, MDF per lens, COR, trajectory). The source image is taken "
            "to cover the field of view of a 26 mm-equivalent lens; both views get half its "
            "size unless --size is given, so the 52 mm view never upsamples it."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
        epilog=(
            "examples:\n"
            "  dualdeblur synth --scene motorcycle --config narrow-wide -o cap\n"
            "  dualdeblur synth --image photo.png --depth depth.npy -o cap --blur-px 20\n"
            "  dualdeblur synth --image left.png --disparity disp.png --focal 995 "
            "--baseline 0.193 --doffs 31 --depth-range 0.5 2 -o cap\n"
            "  dualdeblur synth --scene layers-coffee --unconstrained --seed 3 -o cap"
        ),
    )
    src = p.add_argument_group("scene (one of)")
    src.add_argument("--scene", choices=SCENES, help=f"bundled scene (depth ranges: {ranges})")
    src.add_argument("--image", type=Path, help="sharp RGB image (PNG/TIFF/JPEG, 8 or 16 bit)")
    src.add_argument(
        "--depth",
        type=Path,
        help="depth of --image: .npy float metres, float TIFF metres, or 16-bit "
        "PNG in millimetres (0 = unknown)",
    )
    src.add_argument(
        "--disparity",
        type=Path,
        help="disparity PNG of --image in pixels (0 = unknown); needs --focal, "
        "--baseline, --doffs",
    )
    src.add_argument(
        "--focal",
        type=float,
        metavar="PX",
        help="focal length of the disparity map's stereo rig (pixels)",
    )
    src.add_argument(
        "--baseline",
        type=float,
        metavar="M",
        help="baseline of the disparity map's stereo rig (metres)",
    )
    src.add_argument(
        "--doffs",
        type=float,
        metavar="PX",
        default=None,
        help="disparity offset of the stereo rig (pixels): Z = f B / (d + doffs)",
    )
    src.add_argument(
        "--depth-range",
        type=float,
        nargs=2,
        metavar=("NEAR", "FAR"),
        help="rescale depth (metres) so its nearest/farthest values become NEAR/FAR "
        "(affine in inverse depth); default: the scene's own range",
    )
    rig = p.add_argument_group("rig and motion")
    rig.add_argument(
        "--config",
        choices=list(CONFIGS),
        default="narrow-wide",
        help="Table S1 configuration: 35 mm-equivalent focal lengths narrow/wide "
        "52/52, 52/26 or 26/26 mm",
    )
    rig.add_argument(
        "--blur-px",
        type=float,
        default=DEFAULT_BLUR_PX,
        help="largest image motion on the narrow lens over its exposure (pixels)",
    )
    rig.add_argument("--seed", type=int, default=0, help="seed of the trajectory and the noise")
    rig.add_argument(
        "--noise",
        type=float,
        default=DEFAULT_NOISE,
        help="Gaussian noise standard deviation, grey levels of 255",
    )
    rig.add_argument(
        "--exposure-narrow",
        type=float,
        nargs=2,
        metavar=("START", "END"),
        help=f"narrow exposure window, seconds (default {DEFAULT_EXPOSURE})",
    )
    rig.add_argument(
        "--exposure-wide",
        type=float,
        nargs=2,
        metavar=("START", "END"),
        help=f"wide exposure window, seconds (default {DEFAULT_EXPOSURE})",
    )
    rig.add_argument(
        "--cor",
        type=float,
        nargs=3,
        metavar=("X", "Y", "Z"),
        help=f"centre of rotation, metres, wide-lens frame (default {DEFAULT_COR})",
    )
    rig.add_argument(
        "--rig-baseline",
        type=float,
        nargs=3,
        metavar=("X", "Y", "Z"),
        default=None,
        help="narrow-lens offset, metres (default 0.015 0 0); Z must be 0",
    )
    rig.add_argument(
        "--unconstrained",
        action="store_true",
        help="the paper's unconstrained protocol: exposure overlap drawn from "
        "10-100 %% and COR from a +-30 cm cube, from --seed",
    )
    rig.add_argument(
        "--size",
        type=int,
        nargs=2,
        metavar=("W", "H"),
        help="image size of both views (default: half the source)",
    )
    out = p.add_argument_group("output")
    out.add_argument(
        "-o",
        "--output",
        type=Path,
        required=True,
        metavar="DIR",
        help="capture folder to create (must not exist, or be empty)",
    )
    out.add_argument(
        "--bit-depth", type=int, choices=(8, 16), default=8, help="bit depth of the blurred PNGs"
    )
    out.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    p.set_defaults(func=cmd_synth)


def _load_source(args):
    from .data import (
        DEFAULT_DEPTH_RANGE,
        depth_from_disparity,
        fill_depth,
        load_scene,
        read_depth,
        read_disparity_png,
        read_image,
        rescale_depth,
    )

    if args.scene is not None:
        if args.image or args.depth or args.disparity:
            raise CLIError("give either --scene or --image with --depth/--disparity, not both")
        rng = tuple(args.depth_range) if args.depth_range else DEFAULT_DEPTH_RANGE.get(args.scene)
        scene = load_scene(args.scene, depth_range=rng)
        return scene.image, scene.depth, scene.valid, args.scene
    if args.image is None:
        raise CLIError("no scene: give --scene NAME, or --image PATH with --depth or --disparity")
    if (args.depth is None) == (args.disparity is None):
        raise CLIError("--image needs exactly one of --depth PATH or --disparity PATH")
    image = read_image(args.image)
    if image.ndim == 2:
        image = np.repeat(image[..., None], 3, axis=2)
    if args.depth is not None:
        if any(v is not None for v in (args.focal, args.baseline, args.doffs)):
            raise CLIError(
                "--focal/--baseline/--doffs convert a --disparity map; "
                "they do not apply to --depth"
            )
        depth = read_depth(args.depth)
        src = args.depth
    else:
        missing = [
            n
            for n, v in (
                ("--focal", args.focal),
                ("--baseline", args.baseline),
                ("--doffs", args.doffs),
            )
            if v is None
        ]
        if missing:
            raise CLIError(f"--disparity needs {', '.join(missing)} to convert it to metres")
        disp = read_disparity_png(args.disparity)
        depth = depth_from_disparity(disp, args.focal, args.baseline, args.doffs)
        src = args.disparity
    if depth.shape != image.shape[:2]:
        raise CLIError(
            f"{src} is {depth.shape[1]}x{depth.shape[0]} but {args.image} is "
            f"{image.shape[1]}x{image.shape[0]}; the depth must have the image's size"
        )
    if not np.any(np.isfinite(depth)):
        raise CLIError(f"{src} has no known depth value")
    if args.depth_range:
        depth = rescale_depth(depth, *args.depth_range)
    depth, valid = fill_depth(depth)
    return image, depth, valid, str(args.image)


def cmd_synth(args) -> int:
    from .synth import (
        DEFAULT_COR,
        DEFAULT_EXPOSURE,
        make_rig,
        prepare_output,
        simulate,
        write_capture,
    )

    t0 = time.perf_counter()
    # refuse an existing output before any work
    prepare_check = prepare_output(args.output)
    prepare_check.rmdir()
    kwargs = {}
    if args.rig_baseline is not None:
        kwargs["baseline"] = tuple(args.rig_baseline)
    # check the rig settings before any work (one-line errors naming the field)
    make_rig(
        args.config,
        (1, 1),
        cor=args.cor if args.cor else DEFAULT_COR,
        exposure_narrow=args.exposure_narrow or DEFAULT_EXPOSURE,
        exposure_wide=args.exposure_wide or DEFAULT_EXPOSURE,
        **kwargs,
    )
    image, depth, valid, name = _load_source(args)
    cap = simulate(
        image,
        depth,
        config=args.config,
        blur_px=args.blur_px,
        rng=args.seed,
        noise=args.noise,
        exposure_narrow=args.exposure_narrow,
        exposure_wide=args.exposure_wide,
        cor=args.cor,
        protocol="unconstrained" if args.unconstrained else "standard",
        size=tuple(args.size) if args.size else None,
        valid=valid,
        **kwargs,
    )
    info = cap.truth.info
    info["scene"] = name
    info["seed"] = args.seed
    write_capture(cap, args.output, bit_depth=args.bit_depth)
    r = cap.rig
    _log(
        args,
        f"synth: source {name} {image.shape[1]}x{image.shape[0]}, "
        f"depth {np.min(depth):.2f}-{np.max(depth):.2f} m",
    )
    _log(
        args,
        f"synth: {args.config}, views {r.narrow.width}x{r.narrow.height}, focal "
        f"{r.narrow.focal_px:.1f}/{r.wide.focal_px:.1f} px, exposure "
        f"{r.narrow.exposure} / {r.wide.exposure} s, COR {np.round(r.cor, 3).tolist()} m",
    )
    _log(
        args,
        f"synth: blur extent narrow {info['extent_px_narrow']:.1f} px, wide "
        f"{info['extent_px_wide']:.1f} px; PSNR blurred vs sharp: narrow "
        f"{info['psnr_blurred_narrow']:.2f} dB, wide {info['psnr_blurred_wide']:.2f} dB",
    )
    _log(args, f"synth: wrote {args.output} in {time.perf_counter() - t0:.1f} s")
    return 0


# ----------------------------------------------------------------------- psf
def _add_psf(sub):
    p = sub.add_parser(
        "psf",
        help="draw the PSF field of a capture (Fig. S1(b))",
        description=(
            "Draw the point-spread functions of a simulated capture on a grid over each "
            "lens's image, next to its depth map, as in Fig. S1(b): the PSF is the image of a "
            "point under the blur (Eq. 4), so it changes with position and with depth. Uses "
            "truth/ (depth, trajectory or MDF, COR) of a capture written by 'dualdeblur synth'."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("capture", type=Path, metavar="CAPTURE_DIR")
    p.add_argument(
        "-o",
        "--output",
        type=Path,
        required=True,
        metavar="FILE.png",
        help="PNG to write (must not exist)",
    )
    p.add_argument(
        "--grid",
        type=int,
        nargs=2,
        default=(6, 4),
        metavar=("NX", "NY"),
        help="number of PSFs across and down",
    )
    p.add_argument("--lens", choices=("both", "narrow", "wide"), default="both")
    p.add_argument(
        "--use-mdf",
        action="store_true",
        help="draw the gridded truth MDF instead of the continuous trajectory",
    )
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    p.set_defaults(func=cmd_psf)


def cmd_psf(args) -> int:
    from .blur import LensBlur
    from .report import plot_psf_field
    from .synth import read_capture

    if args.output.exists():
        raise CLIError(f"{args.output} already exists; choose another output file")
    if args.output.suffix.lower() != ".png":
        raise CLIError(f"{args.output}: the PSF field is written as PNG; name it FILE.png")
    if min(args.grid) < 1:
        raise CLIError(f"--grid needs at least 1x1 PSFs, got {args.grid[0]}x{args.grid[1]}")
    cap = read_capture(args.capture)
    if cap.truth is None:
        raise CLIError(
            f"{args.capture} has no truth/ folder: the PSF field needs the true "
            "depth, motion and COR of a simulated capture"
        )
    t = cap.truth
    lenses = ("narrow", "wide") if args.lens == "both" else (args.lens,)
    ops, images, depths = {}, {}, {}
    for which in lenses:
        depth = t.depth_narrow if which == "narrow" else t.depth_wide
        if args.use_mdf:
            poses, w = t.poses, (t.mdf_narrow if which == "narrow" else t.mdf_wide)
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
        _log(
            args,
            f"psf: {which} centre PSF, nearest {z.min():.2f} m vs farthest "
            f"{z.max():.2f} m: poses differ by up to {d['max_px']:.2f} px, centroids "
            f"by {d['centroid_px']:.2f} px",
        )
    _log(args, f"psf: wrote {args.output}")
    return 0


# ----------------------------------------------------------------------- main
def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="dualdeblur",
        description="Blind motion deblurring for dual-lens (tele + wide) cameras: simulate "
        "captures, draw their PSFs.",
    )
    parser.add_argument("--version", action="version", version=f"dualdeblur {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    _add_synth(sub)
    _add_psf(sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (
        CLIError,
        RigError,
        ValueError,
        FileNotFoundError,
        FileExistsError,
        NotADirectoryError,
        IsADirectoryError,
        PermissionError,
    ) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"dualdeblur {args.command}: error: {msg}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"dualdeblur {args.command}: interrupted; nothing was written", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
