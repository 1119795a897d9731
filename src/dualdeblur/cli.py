"""Command-line interface: ``dualdeblur synth | psf``.

Every command checks its input before it writes anything, writes its output
whole or not at all, never overwrites, and on bad input prints one line
``dualdeblur <command>: error: ...`` and exits with status 2.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from ._version import __version__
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


# ----------------------------------------------------------------------- deblur
def _add_deblur(sub):
    p = sub.add_parser(
        "deblur",
        help="blind deblurring of a dual-lens capture (DL-BMD)",
        description=(
            "Deblur a dual-lens capture with DL-BMD (ICCV 2019): both sharp images, depth per "
            "lens, the MDF of each lens and the centre of rotation. Reads CAPTURE_DIR "
            "(narrow.png, wide.png, rig.toml) or --narrow/--wide/--rig, and writes OUT: "
            "narrow.png, wide.png (the input's bit depth), depth_*.npy (metres) and previews, "
            "mdf_*.npy, poses.npy, result.json (COR, settings, per-stage timings, depth check) "
            "and report.png. A warning (printed even with -q) flags a depth map made from views "
            "that disagree across the baseline, as unequal exposure windows make them. "
            "Status: on simulated equal-exposure captures it gains +3.5 dB on average over the "
            "blurred input after alignment (a blind result is defined up to a global pose), "
            "-0.4 dB without it, and little on unequal exposure windows "
            "(see docs/benchmarks.md)."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("capture", type=Path, nargs="?", metavar="CAPTURE_DIR")
    p.add_argument("--narrow", type=Path, help="blurred narrow image (instead of CAPTURE_DIR)")
    p.add_argument("--wide", type=Path, help="blurred wide image")
    p.add_argument("--rig", type=Path, help="rig TOML (see dualdeblur.camera)")
    p.add_argument(
        "-o",
        "--output",
        type=Path,
        required=True,
        metavar="OUT",
        help="result folder to create (must not exist, or be empty)",
    )
    p.add_argument("--scales", type=int, default=5, help="number of scales (S2f: 5)")
    p.add_argument("--iterations", type=int, default=6, help="iterations per scale (S2f: 6)")
    p.add_argument(
        "--final-iterations",
        type=int,
        default=None,
        metavar="N",
        help="iterations at the finest scale (default: --iterations); 4 is a faster mode, "
        "about 0.1 dB lower on the simulated benchmarks (docs/benchmarks.md, Speed)",
    )
    p.add_argument(
        "--max-blur-px",
        type=float,
        default=30.0,
        help="largest blur the pose grid covers, pixels on the longer lens",
    )
    p.add_argument(
        "--prior",
        choices=("window", "plain", "none"),
        default="window",
        help="DL prior: window-aware, the paper's plain prior, or none",
    )
    p.add_argument(
        "--estimate-cor",
        action="store_true",
        help="run the paper's COR step (thesis Eq. 5.17); off by default: on the bundled "
        "captures it drifts and makes the images worse (docs/benchmarks.md)",
    )
    p.add_argument(
        "--cor-compensate",
        action="store_true",
        help="with --estimate-cor: hold each lens's motion at its median depth as the MDFs "
        "were fitted, so the COR step sees only the depth-dependent part of a change of COR "
        "(ours; measured worse in the blind pipeline so far, docs/benchmarks.md)",
    )
    p.add_argument(
        "--start",
        choices=("shock", "uniform"),
        default="shock",
        help="start of the alternation: the paper's (shock-filtered blurred images, delta "
        "MDFs) or each lens's uniform L0 blind estimate (docs/mdf.md)",
    )
    p.add_argument(
        "--max-roll-px",
        type=float,
        default=0.0,
        help="largest roll (in-plane rotation) the pose grid covers, pixels at the image "
        "corner; 0: pan and tilt only, measured better on simulated hand shake "
        "(docs/mdf.md)",
    )
    p.add_argument(
        "--latent-pose-merge",
        type=float,
        default=2.0,
        metavar="STEPS",
        help="the latent steps blur with the MDF's poses merged in cells of this many "
        "pose-grid steps (about a third of the poses at 2); 1: the MDF's own poses, "
        "about 1.6x slower and ~0.1 dB better on average (docs/benchmarks.md, Speed)",
    )
    p.add_argument(
        "--edge-prediction",
        action="store_true",
        help="the MDF step sees the shock-filtered latent image (Cho & Lee 2009; ours, the "
        "default until 2026-12-15); by default it sees the latent image itself, as the paper "
        "does (docs/mdf.md)",
    )
    p.add_argument(
        "--no-centre",
        dest="centre",
        action="store_false",
        help="keep the MDFs where the alternation leaves them; by default they are centred "
        "on their mean pose after every MDF step, so the result lines up with the input "
        "(docs/mdf.md)",
    )
    p.add_argument(
        "--no-register",
        dest="register",
        action="store_false",
        help="leave the result at the MDFs' mean pose; by default it is moved at the end by "
        "the pan/tilt that best registers it to the blurred input (docs/mdf.md)",
    )
    p.add_argument(
        "--cor",
        type=float,
        nargs=3,
        metavar=("X", "Y", "Z"),
        help="the COR (fixed, or the start with --estimate-cor), metres, wide frame; "
        "default the rig file's",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    p.set_defaults(func=cmd_deblur)


def _read_pair(args):
    from .camera import read_rig
    from .data import read_image

    if args.capture is not None:
        if args.narrow or args.wide or args.rig:
            raise CLIError("give CAPTURE_DIR or --narrow/--wide/--rig, not both")
        if not args.capture.is_dir():
            raise CLIError(f"{args.capture}: no such capture folder")
        paths = (args.capture / "narrow.png", args.capture / "wide.png", args.capture / "rig.toml")
    else:
        missing = [
            n
            for n, v in (("--narrow", args.narrow), ("--wide", args.wide), ("--rig", args.rig))
            if v is None
        ]
        if missing:
            raise CLIError(f"no capture: give CAPTURE_DIR, or {', '.join(missing)}")
        paths = (args.narrow, args.wide, args.rig)
    rig = read_rig(paths[2])
    imgs = []
    for which, path in zip(("narrow", "wide"), paths[:2], strict=True):
        img = read_image(path)
        if img.ndim == 2:
            img = np.repeat(img[..., None], 3, axis=2)
        lens = rig.lens(which)
        if img.shape[:2] != lens.shape:
            raise CLIError(
                f"{path} is {img.shape[1]}x{img.shape[0]} but {paths[2]} says the "
                f"{which} lens is {lens.width}x{lens.height}; fix the rig or the image"
            )
        imgs.append(img)
    import cv2

    depth = 16 if cv2.imread(str(paths[0]), cv2.IMREAD_UNCHANGED).dtype == np.uint16 else 8
    return imgs[0], imgs[1], rig, [str(p) for p in paths], depth


def depth_warning(misregistration_px: float) -> str:
    """The warning of ``dualdeblur deblur`` for a depth map it cannot vouch for."""
    return (
        f"dualdeblur deblur: warning: the deblurred views are {abs(misregistration_px):.1f} px "
        "apart across the baseline, where a stereo pair agrees: they sit at different camera "
        "poses (unequal exposure windows do this: each view sits at the mean pose of its own "
        "window), and the part of that offset along the baseline is read as disparity, so "
        "the depth maps may be wrong. Check the exposure windows and the baseline in the rig "
        "file."
    )


def cmd_deblur(args) -> int:
    from .pipeline import Settings, deblur
    from .results import write_result
    from .synth import prepare_output

    if args.cor_compensate and not args.estimate_cor:
        raise CLIError("--cor-compensate acts on the COR step: give --estimate-cor too")
    prepare_output(args.output).rmdir()  # refuse an existing output before any work
    narrow, wide, rig, paths, bit_depth = _read_pair(args)
    if args.cor is not None:
        rig = rig.with_cor(args.cor)
    settings = Settings(
        n_scales=args.scales,
        iterations=args.iterations,
        final_iterations=args.final_iterations,
        max_blur_px=args.max_blur_px,
        prior=args.prior,
        estimate_cor=args.estimate_cor,
        cor_compensate=args.cor_compensate,
        start=args.start,
        centre=args.centre,
        register=args.register,
        edge_prediction=args.edge_prediction,
        max_roll_px=args.max_roll_px,
        latent_pose_merge=args.latent_pose_merge,
        seed=args.seed,
    )
    _log(
        args,
        f"deblur: {paths[0]} + {paths[1]}, {rig.narrow.width}x{rig.narrow.height}, "
        f"{settings.n_scales} scales x {settings.iterations} iterations",
    )
    res = deblur(
        narrow,
        wide,
        rig,
        settings=settings,
        progress=None if args.quiet else (lambda m: _log(args, "deblur: " + m)),
    )
    write_result(
        res,
        args.output,
        blurred={"narrow": narrow, "wide": wide},
        bit_depth=bit_depth,
        meta={"inputs": paths},
    )
    if not res.depth_trusted:  # a warning: printed even with -q
        print(depth_warning(res.depth_misregistration_px), file=sys.stderr, flush=True)
    t = res.timings
    _log(
        args,
        f"deblur: COR {np.round(res.cor, 3).tolist()} m; time {t['total']:.1f} s "
        f"(depth {t['depth']:.1f}, COR {t['cor']:.1f}, MDF {t['mdf']:.1f}, latent "
        f"{t['latent']:.1f}); wrote {args.output}",
    )
    return 0


# ----------------------------------------------------------------------- evaluate
def _add_evaluate(sub):
    p = sub.add_parser(
        "evaluate",
        help="compare a deblurring result with the truth of a simulated capture",
        description=(
            "Print PSNR and SSIM of each deblurred view against its sharp truth view (and of "
            "the blurred view, for reference, when the capture folder is next to truth/), the "
            "PSNR after the best sub-pixel translation (<= 10 px; blind estimates are defined "
            "up to a global pose), and the depth RMSE (metres) over pixels the source saw "
            "(not disoccluded). With the capture folder next to truth/, also the depth RMSE "
            "of the blurred pair (and of the sharp truth pair: the depth step's own floor), the "
            "PSNR after the best camera rotation, and the reblur residual (the result blurred "
            "with its own MDFs, depth and COR against the input, RMS in grey levels of 255, "
            "beside the capture's noise)."
        ),
    )
    p.add_argument("result", type=Path, metavar="OUT")
    p.add_argument("--truth", type=Path, required=True, metavar="CAPTURE_DIR/truth")
    p.add_argument(
        "--border",
        type=int,
        default=8,
        help="pixels ignored at each image border (replicated-border effects)",
    )
    p.add_argument("--json", type=Path, help="also write the figures to this JSON file")
    p.set_defaults(func=cmd_evaluate)


def evaluate(result_dir, truth_dir, *, border: int = 8) -> dict:
    """Figures of a result folder against a truth folder (see ``dualdeblur evaluate``)."""
    from .camera import read_rig
    from .data import read_image
    from .geometry import lens_cor
    from .metrics import (
        depth_rmse,
        psnr,
        psnr_aligned,
        psnr_pose_aligned,
        psnr_rotation_aligned,
        ssim,
    )
    from .results import read_result

    truth_dir = Path(truth_dir)
    if not (truth_dir / "truth.json").is_file():
        raise CLIError(f"{truth_dir}: not a truth folder (no truth.json)")
    res = read_result(result_dir)
    masks = np.load(truth_dir / "masks.npz")
    rig_file = truth_dir.parent / "rig.toml"
    rig = read_rig(rig_file) if rig_file.is_file() else None
    meta = json.loads((truth_dir / "truth.json").read_text())
    out = {}
    for k in ("narrow", "wide"):
        sharp = read_image(truth_dir / f"{k}.png")
        z = np.load(truth_dir / f"depth_{k}.npy")
        if sharp.shape != res[k].shape:
            raise CLIError(
                f"{result_dir}/{k}.png is {res[k].shape[1]}x{res[k].shape[0]} but "
                f"the truth is {sharp.shape[1]}x{sharp.shape[0]}"
            )
        row = {
            "psnr": psnr(res[k], sharp, border=border),
            "ssim": ssim(res[k], sharp, border=border),
            "psnr_aligned": psnr_aligned(res[k], sharp, border=border),
        }
        if rig is not None:
            K = rig.lens(k).K
            # the true pose about the true COR, with the true depth (align_pose)
            cor = lens_cor(meta["cor"], rig.lens_baseline(k))
            row["psnr_rotation_aligned"] = psnr_rotation_aligned(res[k], sharp, K, border=border)
            row["psnr_pose_aligned"] = psnr_pose_aligned(res[k], sharp, K, z, cor, border=border)
        blurred = truth_dir.parent / f"{k}.png"
        if blurred.is_file():
            b = read_image(blurred)
            row["psnr_blurred"] = psnr(b, sharp, border=border)
            row["ssim_blurred"] = ssim(b, sharp, border=border)
            row["psnr_aligned_blurred"] = psnr_aligned(b, sharp, border=border)
            if rig is not None:
                row["psnr_rotation_aligned_blurred"] = psnr_rotation_aligned(
                    b, sharp, K, border=border
                )
                row["psnr_pose_aligned_blurred"] = psnr_pose_aligned(
                    b, sharp, K, z, cor, border=border
                )
        seen = ~masks[f"disoccluded_{k}"] if f"disoccluded_{k}" in masks.files else None
        row["depth_rmse_m"] = depth_rmse(res[f"depth_{k}"], z, mask=seen, border=border)
        field = Path(result_dir) / "depth_wide_measured.png"
        if k == "wide" and field.is_file():
            row.update(_field_split(res["depth_wide"], z, read_image(field) > 0.5, seen, border))
        out[k] = row
    out["cor_error_m"] = float(
        np.linalg.norm(np.asarray(res["meta"]["cor"]) - np.asarray(meta["cor"]))
    )
    if "depth_trusted" in res["meta"]:  # results written since the depth check
        out["depth_trusted"] = bool(res["meta"]["depth_trusted"])
        out["depth_misregistration_px"] = res["meta"]["depth_misregistration_px"]
    capture = truth_dir.parent
    if all((capture / f).is_file() for f in ("narrow.png", "wide.png", "rig.toml")):
        extra = _blurred_pair_figures(res, capture, truth_dir, masks, border)
        for k in ("narrow", "wide"):
            out[k].update(extra.pop(k))
        out.update(extra)
    if "noise_sigma_255" in meta:
        out["noise_sigma_255"] = float(meta["noise_sigma_255"])
    return out


def _field_split(z, zt, measured, seen, border) -> dict:
    """Wide depth RMSE inside the narrow's field of view and outside it (extrapolated)."""
    from .metrics import depth_rmse

    measured = measured[..., 0] if measured.ndim == 3 else measured
    ok = np.ones(zt.shape, bool) if seen is None else seen
    out = {}
    for name, part in (("in_field", measured), ("extrapolated", ~measured)):
        if np.any(part & ok):
            out[f"depth_rmse_{name}_m"] = depth_rmse(z, zt, mask=part & ok, border=border)
    return out


def _blurred_pair_figures(res, capture, truth_dir, masks, border) -> dict:
    """Depth RMSE from the blurred pair, and how well the result reblurs to its input.

    The reblur residual is the deblurred image blurred with the estimated MDF,
    depth and COR against the blurred input, RMS over both views' pixels inside
    ``border`` (grey levels of 255): a consistent estimate is near the noise level.
    The same residual of the truth (sharp views, true MDFs, depth and COR) is
    the floor a lattice MDF can reach on a simulated capture: the simulator
    blurs with the continuous trajectory's poses, and a blend of the warps at
    neighbouring lattice poses is not the warp between them (bilinear
    interpolation smooths; ``benchmarks/reblur_floor.py``).
    """
    from .blur import LensBlur
    from .camera import read_rig
    from .data import read_image
    from .metrics import depth_rmse
    from .solve.depth import estimate_depth

    rig = read_rig(capture / "rig.toml")
    blurred = {k: read_image(capture / f"{k}.png") for k in ("narrow", "wide")}
    grey = {k: blurred[k].mean(axis=2).astype(np.float32) for k in blurred}
    out = {"narrow": {}, "wide": {}}

    def pair_depth_rmse(pair, key, split=False) -> None:
        """Depth RMSE per lens of the depth step on one image pair (grey)."""
        est = estimate_depth(pair["narrow"], pair["wide"], rig)
        for k, z in (("narrow", est.narrow), ("wide", est.wide)):
            zt = np.load(truth_dir / f"depth_{k}.npy")
            seen = ~masks[f"disoccluded_{k}"] if f"disoccluded_{k}" in masks.files else None
            out[k][f"depth_rmse_{key}_m"] = depth_rmse(z, zt, mask=seen, border=border)
            if split and k == "wide":
                parts = _field_split(z, zt, est.wide_measured, seen, border)
                out[k].update({f"{n}_{key}": v for n, v in parts.items()})

    pair_depth_rmse(grey, "blurred_pair", split=True)
    # the depth step's own floor: the same step on the sharp truth pair
    if all((truth_dir / f"{k}.png").is_file() for k in ("narrow", "wide")):
        sharp = {
            k: read_image(truth_dir / f"{k}.png").mean(axis=2).astype(np.float32)
            for k in ("narrow", "wide")
        }
        pair_depth_rmse(sharp, "truth_pair")

    def reblur_rms(cor, sharp, depth, poses, mdf, key) -> None:
        sq, n = 0.0, 0
        for k in ("narrow", "wide"):
            op = LensBlur.from_rig(rig.with_cor(cor), k, depth[k], poses, mdf[k], cache_maps=False)
            r = (op.forward(sharp[k]) - blurred[k]).astype(np.float64)
            r = r[border : r.shape[0] - border, border : r.shape[1] - border]
            sq += float(np.sum(r**2))
            n += r.size
            out[k][key] = 255.0 * float(np.sqrt(np.mean(r**2)))
        out[key] = 255.0 * float(np.sqrt(sq / n))

    lenses = ("narrow", "wide")
    reblur_rms(
        res["meta"]["cor"],
        {k: res[k] for k in lenses},
        {k: res[f"depth_{k}"] for k in lenses},
        res["poses"],
        {k: res[f"mdf_{k}"] for k in lenses},
        "reblur_rms_255",
    )
    # the floor: the truth itself through the same operator, its MDF on the pose lattice
    # (the simulator blurs with the continuous trajectory: benchmarks/reblur_floor.py)
    files = [f"{k}.png" for k in lenses] + [
        f"{s}_{k}.npy" for s in ("depth", "mdf") for k in lenses
    ]
    if all((truth_dir / f).is_file() for f in files + ["poses.npy"]):
        reblur_rms(
            json.loads((truth_dir / "truth.json").read_text())["cor"],
            {k: read_image(truth_dir / f"{k}.png") for k in lenses},
            {k: np.load(truth_dir / f"depth_{k}.npy") for k in lenses},
            np.load(truth_dir / "poses.npy"),
            {k: np.load(truth_dir / f"mdf_{k}.npy") for k in lenses},
            "reblur_rms_truth_255",
        )
    return out


#: ``evaluate``'s lines of PSNR after a camera alignment: (figure, label).
_ALIGNED_LINES = (
    (
        "psnr_rotation_aligned",
        "rotation-aligned PSNR (after the best camera rotation K R K^-1: the global pose a "
        "translation matches only near the centre of a wide lens)",
    ),
    (
        "psnr_pose_aligned",
        "pose-aligned PSNR (after the best camera pose about the true COR, with the true "
        "depth: the rotation's parallax too)",
    ),
)


def cmd_evaluate(args) -> int:
    if args.json is not None and args.json.exists():
        raise CLIError(f"{args.json} already exists; choose another file")
    fig = evaluate(args.result, args.truth, border=args.border)
    print(
        f"{'view':7s} {'PSNR dB':>8s} {'SSIM':>6s} {'blurred PSNR':>13s} {'blurred SSIM':>13s} "
        f"{'depth RMSE m':>13s} {'aligned PSNR':>13s} {'blurred aligned':>16s}"
    )
    for k in ("narrow", "wide"):
        r = fig[k]
        print(
            f"{k:7s} {r['psnr']:8.2f} {r['ssim']:6.3f} {r.get('psnr_blurred', np.nan):13.2f} "
            f"{r.get('ssim_blurred', np.nan):13.3f} {r['depth_rmse_m']:13.3f} "
            f"{r['psnr_aligned']:13.2f} {r.get('psnr_aligned_blurred', np.nan):16.2f}"
        )
    print(
        "aligned PSNR: after the best sub-pixel translation (a blind estimate is defined "
        "up to a global pose)"
    )
    for key, label in _ALIGNED_LINES:
        if all(key in fig[k] for k in ("narrow", "wide")):
            cells = [
                f"{k} {fig[k][key]:.2f} (blurred {fig[k].get(key + '_blurred', np.nan):.2f})"
                for k in ("narrow", "wide")
            ]
            print(label + ": " + ", ".join(cells))
    print(f"COR error: {fig['cor_error_m']:.3f} m")
    if fig.get("depth_trusted") is False:
        print(
            f"depth check: the result's views were {abs(fig['depth_misregistration_px']):.1f} px "
            "apart across the baseline (result.json: depth_trusted false); its depth may be wrong"
        )
    if "reblur_rms_255" in fig:
        pair = [f"{k} {fig[k]['depth_rmse_blurred_pair_m']:.3f}" for k in ("narrow", "wide")]
        line = "depth RMSE from the blurred pair (m): " + ", ".join(pair)
        if all("depth_rmse_truth_pair_m" in fig[k] for k in ("narrow", "wide")):
            floor = [f"{fig[k]['depth_rmse_truth_pair_m']:.3f}" for k in ("narrow", "wide")]
            line += " (the same depth step on the sharp truth pair: " + ", ".join(floor) + ")"
        print(line)
        w = fig["wide"]
        names = ("depth_rmse_in_field_m", "depth_rmse_extrapolated_m")
        if all(n in w and f"{n}_blurred_pair" in w for n in names):
            print(
                "wide depth RMSE inside the narrow's field / extrapolated outside it (m): "
                f"result {w[names[0]]:.3f} / {w[names[1]]:.3f}, blurred pair "
                f"{w[names[0] + '_blurred_pair']:.3f} / {w[names[1] + '_blurred_pair']:.3f}"
            )
        noise = fig.get("noise_sigma_255")
        floor = fig.get("reblur_rms_truth_255")
        notes = []
        if floor is not None:
            notes.append(f"the truth reblurred the same way: {floor:.2f}")
        if noise is not None:
            notes.append(f"the capture's noise: sigma {noise:.2f}")
        print(
            f"reblur residual (result reblurred with its MDFs, depth and COR vs the input): "
            f"RMS {fig['reblur_rms_255']:.2f} / 255"
            + (f" ({'; '.join(notes)} / 255)" if notes else "")
        )
    if args.json is not None:
        args.json.write_text(json.dumps(fig, indent=2) + "\n")
    return 0


# ----------------------------------------------------------------------- demo
def _add_demo(sub):
    p = sub.add_parser(
        "demo",
        help="synth + deblur + evaluate on the bundled motorcycle scene",
        description="Simulate the motorcycle scene (narrow-wide, default blur, seed 0) into "
        "DIR/capture, deblur it into DIR/result and evaluate it against the truth.",
    )
    p.add_argument("-o", "--output", type=Path, required=True, metavar="DIR")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("-q", "--quiet", action="store_true")
    p.set_defaults(func=cmd_demo)


def cmd_demo(args) -> int:
    out = args.output
    if out.exists() and any(out.iterdir()):
        raise CLIError(f"{out} already exists and is not empty; choose another -o DIR")
    out.mkdir(parents=True, exist_ok=True)
    q = ["-q"] if args.quiet else []
    rc = main(
        [
            "synth",
            "--scene",
            "motorcycle",
            "--config",
            "narrow-wide",
            "--seed",
            str(args.seed),
            "-o",
            str(out / "capture"),
            *q,
        ]
    )
    if rc:
        return rc
    rc = main(["deblur", str(out / "capture"), "-o", str(out / "result"), *q])
    if rc:
        return rc
    return main(
        [
            "evaluate",
            str(out / "result"),
            "--truth",
            str(out / "capture" / "truth"),
            "--json",
            str(out / "evaluation.json"),
        ]
    )


# ----------------------------------------------------------------------- main
def build_parser() -> argparse.ArgumentParser:
    from .bench.cli import add_bench_parser

    parser = argparse.ArgumentParser(
        prog="dualdeblur",
        description="Blind motion deblurring for dual-lens (tele + wide) cameras: simulate "
        "captures, draw their PSFs, deblur, evaluate, and run the paper's experiments.",
    )
    parser.add_argument("--version", action="version", version=f"dualdeblur {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    _add_synth(sub)
    _add_psf(sub)
    _add_deblur(sub)
    _add_evaluate(sub)
    _add_demo(sub)
    add_bench_parser(sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    from .allocator import tune_allocator

    tune_allocator()  # reuse freed memory: fresh pages are slow to touch (allocator.py)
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
