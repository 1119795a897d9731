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
from ..phonesim import (
    FULL_SCALE_BLUR_PX,
    PHONE_JPEG_QUALITY,
    PHONES,
    generic_phone,
    simulate_phone,
    write_phone_capture,
)
from ..synth import (
    CONFIGS,
    DEFAULT_BASELINE,
    DEFAULT_BLUR_PX,
    DEFAULT_COR,
    DEFAULT_EXPOSURE,
    DEFAULT_NOISE,
    SOURCE_FOCAL_MM35,
    make_rig,
    simulate,
    write_capture,
)
from ._common import CLIError, DefaultsFormatter, add_output_argument, check_new_output, log

__all__ = ["add_parser", "run"]


def _metres(values) -> str:
    return " ".join(f"{v:g}" for v in values)


# Defaults of the options --phone refuses or gives another default: values equal to the
# plain ones (the rest of the command sees no difference) that say "not given".
class _DefaultStr(str):
    """A default string value: the option was not given."""


class _DefaultInt(int):
    """A default integer value: the option was not given."""


class _DefaultFloat(float):
    """A default float value: the option was not given."""


#: The phone kinds of --phone: the named phones and "generic" (--tele-mm35, --main-mm35).
PHONE_CHOICES = (*sorted(PHONES), "generic")
#: Default --phone-scale: a quarter of the phone's 12 MP in each direction (1008 x 756).
DEFAULT_PHONE_SCALE = 0.25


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
            "  dualdeblur synth --scene layers-coffee --unconstrained --seed 3 -o cap\n"
            "  dualdeblur synth --phone s9plus --scene motorcycle -o photos\n"
            "  dualdeblur synth --phone generic --tele-mm35 77 --main-mm35 26 "
            "--image photo.png --depth depth.npy --phone-scale 0.5 -o photos"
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
        default=_DefaultStr("narrow-wide"),
        help="Table S1 configuration: 35 mm-equivalent focal lengths narrow/wide "
        "52/52, 52/26 or 26/26 mm",
    )
    rig.add_argument(
        "--blur-px",
        type=float,
        default=_DefaultFloat(DEFAULT_BLUR_PX),
        help="largest image motion on the narrow lens over its exposure (pixels; default "
        f"%(default)s, with --phone {FULL_SCALE_BLUR_PX:g} x --phone-scale on the tele)",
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
        "--bit-depth",
        type=int,
        choices=(8, 16),
        default=_DefaultInt(8),
        help="bit depth of the blurred PNGs",
    )
    out.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    _add_phone_arguments(p)
    p.set_defaults(func=run)
    return p


def _add_phone_arguments(p: argparse.ArgumentParser) -> None:
    """The --phone options: a phone's tele and main JPEGs instead of a Table S1 capture."""
    g = p.add_argument_group(
        "phone photos (--phone)",
        "Write what a phone takes instead: tele.jpg and main.jpg at the phone's sizes, with "
        "EXIF (make, model, focal lengths, exposure, capture time to the millisecond), blurred "
        "by one hand shake in linear light, with noise, clipped highlights and slightly "
        "misaligned lenses, and truth/ (rig.toml with the true COR and rotation, sharp views, "
        "depths, MDFs, trajectory, truth.json). --scene/--image/--depth, --seed, --noise "
        "(linear light), --blur-px (on the tele) and --cor keep their meaning; --config, "
        "--size, --bit-depth, --exposure-*, --unconstrained and --rig-baseline do not apply.",
    )
    g.add_argument(
        "--phone",
        choices=PHONE_CHOICES,
        help="simulate this phone's photos (s9plus: Samsung Galaxy S9+, tele 52 mm / main "
        "26 mm 35 mm-equivalent, 1 cm apart, 1/25 s; generic: give --tele-mm35 and "
        "--main-mm35)",
    )
    g.add_argument(
        "--tele-mm35",
        type=float,
        metavar="MM",
        help="35 mm-equivalent focal length of the tele lens (--phone generic only)",
    )
    g.add_argument(
        "--main-mm35",
        type=float,
        metavar="MM",
        help="35 mm-equivalent focal length of the main lens, at least 26 (--phone generic only)",
    )
    g.add_argument(
        "--phone-scale",
        type=float,
        default=_DefaultFloat(DEFAULT_PHONE_SCALE),
        metavar="S",
        help="photo size as a fraction of the phone's (1 = the phone's full 12 MP, 4032x3024; "
        "0.25 = 1008x756)",
    )
    g.add_argument(
        "--tele-start",
        type=float,
        default=_DefaultFloat(0.0),
        metavar="S",
        help="the tele's exposure start minus the main's (seconds)",
    )
    g.add_argument(
        "--rotation-deg",
        type=float,
        nargs=3,
        metavar=("X", "Y", "Z"),
        help="rotation of the tele from the main lens, a rotation vector in degrees "
        "(default: each axis drawn in +-0.5 from --seed)",
    )
    g.add_argument(
        "--quality",
        type=int,
        default=_DefaultInt(PHONE_JPEG_QUALITY),
        metavar="Q",
        help="JPEG quality of the photos, 1..100",
    )


#: Options of a Table S1 capture that --phone refuses: (flag, attribute, not given).
_NOT_WITH_PHONE = (
    ("--config", "config", lambda v: isinstance(v, _DefaultStr)),
    ("--size", "size", lambda v: v is None),
    ("--bit-depth", "bit_depth", lambda v: isinstance(v, _DefaultInt)),
    ("--exposure-narrow", "exposure_narrow", lambda v: v is None),
    ("--exposure-wide", "exposure_wide", lambda v: v is None),
    ("--unconstrained", "unconstrained", lambda v: not v),
    ("--rig-baseline", "rig_baseline", lambda v: v is None),
)
#: The --phone options (flag, attribute, not given) a Table S1 capture refuses.
_PHONE_ONLY = (
    ("--tele-mm35", "tele_mm35", lambda v: v is None),
    ("--main-mm35", "main_mm35", lambda v: v is None),
    ("--phone-scale", "phone_scale", lambda v: isinstance(v, _DefaultFloat)),
    ("--tele-start", "tele_start", lambda v: isinstance(v, _DefaultFloat)),
    ("--rotation-deg", "rotation_deg", lambda v: v is None),
    ("--quality", "quality", lambda v: isinstance(v, _DefaultInt)),
)


def _given(args, options) -> list[str]:
    """The flags of ``options`` given on the command line (absent attributes: not given)."""
    return [
        flag
        for flag, key, unset in options
        if hasattr(args, key) and not unset(getattr(args, key))
    ]


def _phone_of(args):
    """The Phone of --phone (with --tele-mm35/--main-mm35 for "generic"); CLIError if wrong."""
    refused = _given(args, _NOT_WITH_PHONE)
    if refused:
        raise CLIError(
            f"--phone simulates the phone's own lenses, sizes, exposures and JPEGs: "
            f"{', '.join(refused)} {'does' if len(refused) == 1 else 'do'} not apply "
            "(use --phone-scale, --tele-start, --rotation-deg, --quality)"
        )
    mm = {"--tele-mm35": args.tele_mm35, "--main-mm35": args.main_mm35}
    if args.phone != "generic":
        given = [k for k, v in mm.items() if v is not None]
        if given:
            raise CLIError(
                f"{', '.join(given)} set the focal lengths of --phone generic; "
                f"--phone {args.phone} has its own"
            )
        return PHONES[args.phone]
    missing = [k for k, v in mm.items() if v is None]
    if missing:
        raise CLIError(f"--phone generic needs {' and '.join(missing)} (35 mm-equivalent, mm)")
    try:
        return generic_phone(args.tele_mm35, args.main_mm35)
    except ValueError as exc:
        raise CLIError(f"--phone generic: {exc}") from None


def _check_phone_settings(args, phone) -> None:
    """Refuse bad --phone settings before any work (one line naming the option)."""
    if not (np.isfinite(args.phone_scale) and args.phone_scale > 0):
        raise CLIError(f"--phone-scale must be > 0, got {args.phone_scale:g}")
    if not np.isfinite(args.tele_start):
        raise CLIError(f"--tele-start must be finite seconds, got {args.tele_start:g}")
    if not 1 <= args.quality <= 100:
        raise CLIError(f"--quality must be in 1..100, got {args.quality}")
    if phone.main_mm35 < SOURCE_FOCAL_MM35:
        raise CLIError(
            f"--main-mm35 {phone.main_mm35:g} sees more than the source image "
            f"({SOURCE_FOCAL_MM35:g} mm-equivalent); give at least {SOURCE_FOCAL_MM35:g}"
        )
    try:
        phone.sizes(args.phone_scale)
    except ValueError as exc:
        raise CLIError(f"--phone-scale: {exc}") from None


def _note_source(args, cap, name: str, image, depth) -> None:
    """Record the source scene and seed in the truth's info, and say what the source is."""
    cap.truth.info.update(scene=name, seed=args.seed)
    log(
        args,
        f"synth: source {name} {image.shape[1]}x{image.shape[0]}, "
        f"depth {np.min(depth):.2f}-{np.max(depth):.2f} m",
    )


def _run_phone(args: argparse.Namespace, t0: float) -> int:
    """``synth --phone``: simulate the phone's photos and write them with their truth."""
    phone = _phone_of(args)
    _check_phone_settings(args, phone)
    if args.cor is not None:
        make_rig("narrow-wide", (1, 1), cor=args.cor)  # a one-line error naming the COR
    image, depth, valid, name = _load_source(args)
    cap = simulate_phone(
        image,
        depth,
        phone=phone,
        scale=args.phone_scale,
        blur_px=None if isinstance(args.blur_px, _DefaultFloat) else args.blur_px,
        rng=args.seed,
        noise=args.noise,
        rotation_deg=args.rotation_deg,
        start_offset_s=args.tele_start,
        cor=args.cor,
        valid=valid,
    )
    _note_source(args, cap, name, image, depth)
    write_phone_capture(cap, args.output, quality=args.quality)
    r, info = cap.rig, cap.truth.info
    log(
        args,
        f"synth: phone {phone.name} ({phone.make} {phone.model}) at scale "
        f"{args.phone_scale:g}: tele {r.narrow.width}x{r.narrow.height} "
        f"{phone.tele_mm35:g} mm (focal {r.narrow.focal_px:.1f} px), main "
        f"{r.wide.width}x{r.wide.height} {phone.main_mm35:g} mm (focal {r.wide.focal_px:.1f} "
        f"px), tele {phone.baseline_m:g} m right of the main, rotation "
        f"{np.round(info['rotation_deg'], 3).tolist()} deg",
    )
    log(
        args,
        f"synth: exposure tele {r.narrow.exposure} / main {r.wide.exposure} s, COR "
        f"{np.round(r.cor, 3).tolist()} m; gain {info['gain']:.3f} (white level at "
        f"{100 * info['highlight_share']:g} % of the sharp main), saturated tele "
        f"{100 * info['saturated_share_tele']:.2f} %, main "
        f"{100 * info['saturated_share_main']:.2f} %",
    )
    log(
        args,
        f"synth: blur extent tele {info['extent_px_tele']:.1f} px, main "
        f"{info['extent_px_main']:.1f} px; PSNR blurred vs sharp (sRGB): tele "
        f"{info['psnr_blurred_tele']:.2f} dB, main {info['psnr_blurred_main']:.2f} dB",
    )
    log(
        args,
        f"synth: wrote {args.output} (JPEG quality {args.quality}) in "
        f"{time.perf_counter() - t0:.1f} s",
    )
    return 0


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
    if getattr(args, "phone", None) is not None:
        return _run_phone(args, t0)
    phone_only = _given(args, _PHONE_ONLY)
    if phone_only:
        raise CLIError(
            f"{', '.join(phone_only)} {'applies' if len(phone_only) == 1 else 'apply'} "
            "only with --phone"
        )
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
    _note_source(args, cap, name, image, depth)
    write_capture(cap, args.output, bit_depth=args.bit_depth)
    r, info = cap.rig, cap.truth.info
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
