"""``dualdeblur synth``: simulate a blurred dual-lens capture with ground truth."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from ..data import (
    DEFAULT_DEPTH_RANGE,
    SCENES,
    depth_from_disparity,
    fill_depth,
    load_scene,
    rescale_depth,
)
from ..io import claim_output, read_depth, read_disparity_png, read_image
from ..synth import (
    CONFIGS,
    DEFAULT_BASELINE,
    DEFAULT_BLUR_PX,
    DEFAULT_COR,
    DEFAULT_EXPOSURE,
    DEFAULT_NOISE,
    make_rig,
    simulate,
    write_capture,
)
from ._common import CLIError, DefaultsFormatter, add_output_argument, check_new_output, log

__all__ = ["add_parser", "run"]


def _metres(values) -> str:
    return " ".join(f"{v:g}" for v in values)


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``synth`` sub-command to ``subparsers`` (what ``add_subparsers()`` returned)."""
    ranges = ", ".join(f"{k} {v[0]:g}-{v[1]:g} m" for k, v in DEFAULT_DEPTH_RANGE.items())
    p = subparsers.add_parser(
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
        formatter_class=DefaultsFormatter,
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
    rig.add_argument(
        "--seed",
        type=int,
        default=0,
        help="seed of the trajectory, the noise and the unconstrained draws; the same seed "
        "gives the same capture",
    )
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
        help=f"narrow exposure window, seconds (default {_metres(DEFAULT_EXPOSURE)})",
    )
    rig.add_argument(
        "--exposure-wide",
        type=float,
        nargs=2,
        metavar=("START", "END"),
        help=f"wide exposure window, seconds (default {_metres(DEFAULT_EXPOSURE)})",
    )
    rig.add_argument(
        "--cor",
        type=float,
        nargs=3,
        metavar=("X", "Y", "Z"),
        help=f"centre of rotation, metres, wide-lens frame (default {_metres(DEFAULT_COR)})",
    )
    rig.add_argument(
        "--rig-baseline",
        type=float,
        nargs=3,
        metavar=("X", "Y", "Z"),
        help=f"narrow-lens offset, metres (default {_metres(DEFAULT_BASELINE)}); Z must be 0",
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
    add_output_argument(out, "capture folder to create (must not exist, or be empty)")
    out.add_argument(
        "--bit-depth", type=int, choices=(8, 16), default=8, help="bit depth of the blurred PNGs"
    )
    out.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    p.set_defaults(func=run)
    return p


def _load_source(args) -> tuple[np.ndarray, np.ndarray, np.ndarray, str]:
    """The source image, its depth (metres, filled), where it was known, and its name."""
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


def run(args: argparse.Namespace) -> int:
    """Simulate the capture of ``args`` and write it to ``args.output``; returns 0."""
    t0 = time.perf_counter()
    check_new_output(args.output)  # refuse an existing output before any work
    with claim_output(args.output):  # another run to the same -o is refused
        return _run(args, t0)


def _run(args: argparse.Namespace, t0: float) -> int:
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
    log(
        args,
        f"synth: source {name} {image.shape[1]}x{image.shape[0]}, "
        f"depth {np.min(depth):.2f}-{np.max(depth):.2f} m",
    )
    log(
        args,
        f"synth: {args.config}, views {r.narrow.width}x{r.narrow.height}, focal "
        f"{r.narrow.focal_px:.1f}/{r.wide.focal_px:.1f} px, exposure "
        f"{r.narrow.exposure} / {r.wide.exposure} s, COR {np.round(r.cor, 3).tolist()} m",
    )
    log(
        args,
        f"synth: blur extent narrow {info['extent_px_narrow']:.1f} px, wide "
        f"{info['extent_px_wide']:.1f} px; PSNR blurred vs sharp: narrow "
        f"{info['psnr_blurred_narrow']:.2f} dB, wide {info['psnr_blurred_wide']:.2f} dB",
    )
    log(args, f"synth: wrote {args.output} in {time.perf_counter() - t0:.1f} s")
    return 0
