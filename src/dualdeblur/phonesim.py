"""Simulated phone photos: a tele and a main JPEG as a dual-camera phone takes them.

From one sharp sRGB image and its depth (the *source*, see
:mod:`dualdeblur.synth`), :func:`simulate_phone` renders what a phone's two
lenses record when one hand shake blurs them: each photo at its own size and
focal length, blurred in linear light, with noise, clipped highlights, a small
misalignment of the lenses, sRGB-encoded; :func:`write_phone_capture` writes
them as JPEGs with the EXIF a phone writes (make, model, focal lengths,
exposure time, capture time to the millisecond) and the truth beside them.
This is the input of the "your own photos" workflow, with its answer.

Conventions
-----------
* The **main** lens is the rig's wide lens, the reference frame; the **tele**
  is its narrow lens (:mod:`dualdeblur.camera`). OpenCV camera frames: x right,
  y down, z forward; metres, pixels, seconds, radians (degrees where a name
  ends in ``_deg``).
* Baseline: the tele's optical centre is at ``p = (baseline_m, 0, 0)`` in the
  main's frame, to the **right** of the main lens in the upright photo. The
  tele is turned by ``R`` (:attr:`Rig.rotation`) from the main, so a main-frame
  point ``X`` is at ``R (X - p)`` in the tele frame: the rig's baseline is
  ``-R p`` (with its z component, below 0.1 mm for a degree, set to 0, as a
  :class:`~dualdeblur.camera.Rig` needs). A tele to the right sees a point at
  depth ``Z`` shifted by ``f_n * baseline[0] / Z`` pixels: to the left.
* Exposure windows on one clock: the main's is ``[0, main_exposure_s]``, the
  tele's ``[start_offset_s, start_offset_s + tele_exposure_s]``.
* Colour: the source is sRGB-encoded. It is decoded to linear light
  (:func:`dualdeblur.colour.srgb_to_linear`) and multiplied by a gain that puts
  ``highlight_share`` of the sharp main view's pixels (any channel) at the
  white level 1.0; both views are blurred in linear light, the noise is added
  there, the values are clipped to ``[0, 1]`` (where the blurred value reached
  1 is saturated) and sRGB-encoded (:func:`dualdeblur.colour.linear_to_srgb`).
  The truth's sharp views have the same gain and clipping, encoded.
* Capture time: the main starts at :data:`CAPTURE_TIME`, the tele
  ``start_offset_s`` later; EXIF DateTimeOriginal + SubSecTimeOriginal give
  each start to the millisecond.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from datetime import datetime, timedelta
from pathlib import Path

import cv2
import numpy as np
from PIL import Image

from .camera import Lens, Rig, read_rig, write_rig
from .colour import DTYPE, linear_to_srgb, srgb_to_linear
from .io import atomic_file, output_folder
from .metrics import psnr
from .phones import PHONES, Phone, _positive, _vector3, as_phone, generic_phone, phone_rig
from .photo import exif_block, read_photo
from .synth import (
    DEFAULT_COR,
    DEFAULT_NOISE,
    SOURCE_FOCAL_MM35,
    Truth,
    check_source,
    read_truth,
    simulate,
    write_truth,
)

__all__ = [
    "CAPTURE_TIME",
    "FULL_SCALE_BLUR_PX",
    "PHONES",
    "PHONE_JPEG_QUALITY",
    "ROTATION_DRAW_DEG",
    "Phone",
    "PhoneCapture",
    "capture_times",
    "generic_phone",
    "phone_rig",
    "read_phone_capture",
    "simulate_phone",
    "write_phone_capture",
]

#: JPEG quality of the simulated photos (Pillow's 1..100 scale, 4:4:4 chroma).
PHONE_JPEG_QUALITY = 90
#: Default largest blur on the tele photo at the phone's full size (pixels); at
#: ``scale`` it is ``scale`` times this.
FULL_SCALE_BLUR_PX = 60.0
#: Half-width of the default draw of each axis of the lenses' rotation (degrees).
ROTATION_DRAW_DEG = 0.5
#: When the main lens starts its exposure (EXIF DateTimeOriginal, local time).
CAPTURE_TIME = "2026:01:01 12:00:00"
_EXIF_TIME_FORMAT = "%Y:%m:%d %H:%M:%S"
_PHOTOS = {"tele": "narrow", "main": "wide"}  # photo -> lens of the rig


@dataclass
class PhoneCapture:
    """Two phone photos of one hand shake and their truth.

    Attributes
    ----------
    tele, main : (H, W, 3) float32 ndarray, sRGB-encoded, [0, 1]
        The blurred photos (each at its own size), before JPEG compression
        (:func:`read_phone_capture` gives the JPEGs' pixels).
    rig : Rig
        The true rig: narrow = tele, wide = main, with its rotation, windows and
        COR (metres, main frame).
    truth : dualdeblur.synth.Truth
        Sharp views (sRGB-encoded, the photos' gain and clipping), depths
        (metres), MDF poses and weights, trajectory, masks (``disoccluded_*``,
        ``source_depth_valid``, ``saturated_narrow`` / ``saturated_wide``: where
        the blurred linear value reached the white level in any channel) and
        ``info`` (settings and measures; what truth/truth.json holds).
    phone : Phone
    exif : dict
        ``"tele"`` / ``"main"`` -> the EXIF block (bytes, ``b"Exif\\x00\\x00..."``)
        of that photo's JPEG.
    timestamps : dict
        ``"tele"`` / ``"main"`` -> ``{"datetime_original": "YYYY:MM:DD HH:MM:SS",
        "subsec": "ddd", "start_s": float}``: the EXIF capture time of that
        photo and its exposure start on the rig's clock (seconds).
    """

    tele: np.ndarray
    main: np.ndarray
    rig: Rig
    truth: Truth
    phone: Phone
    exif: dict = field(default_factory=dict)
    timestamps: dict = field(default_factory=dict)


def capture_times(start_offset_s: float) -> dict[str, dict]:
    """EXIF capture times of the two photos: the main at :data:`CAPTURE_TIME`.

    Returns
    -------
    dict
        ``"tele"`` / ``"main"`` -> ``{"datetime_original", "subsec", "start_s"}``:
        DateTimeOriginal, SubSecTimeOriginal (3 digits, milliseconds) and the
        exposure start (seconds on the rig's clock) that they round.
    """
    base = datetime.strptime(CAPTURE_TIME, _EXIF_TIME_FORMAT)
    out = {}
    for photo, start in (("main", 0.0), ("tele", float(start_offset_s))):
        t = base + timedelta(milliseconds=int(round(start * 1000.0)))
        out[photo] = {
            "datetime_original": t.strftime(_EXIF_TIME_FORMAT),
            "subsec": f"{t.microsecond // 1000:03d}",
            "start_s": start,
        }
    return out


def _fit_source(img, dep, valid, rig: Rig):
    """The source cut to the main photo's aspect and enlarged so no view upsamples it.

    The central crop keeps the source's convention (it covers the field of view
    of a :data:`~dualdeblur.synth.SOURCE_FOCAL_MM35` lens, defined on its
    diagonal) and makes the main photo see all of it rather than past its edges.
    The image is enlarged with bicubic interpolation, the depth and the mask
    with the nearest neighbour (no depth between two surfaces).
    """
    hs, ws = dep.shape
    aspect = rig.wide.width / rig.wide.height
    if ws > hs * aspect + 1:
        w2 = int(round(hs * aspect))
        x0 = (ws - w2) // 2
        img, dep, valid = img[:, x0 : x0 + w2], dep[:, x0 : x0 + w2], valid[:, x0 : x0 + w2]
    elif hs > ws / aspect + 1:
        h2 = int(round(ws / aspect))
        y0 = (hs - h2) // 2
        img, dep, valid = img[y0 : y0 + h2], dep[y0 : y0 + h2], valid[y0 : y0 + h2]
    hs, ws = dep.shape
    f_src = Lens.from_mm35(ws, hs, SOURCE_FOCAL_MM35).focal_px
    need = rig.max_focal_px / f_src
    factor = 1.0
    if need > 1.0:
        k = need
        while True:  # the smallest size whose focal length is not below the views'
            w2, h2 = int(math.ceil(ws * k)), int(math.ceil(hs * k))
            if Lens.from_mm35(w2, h2, SOURCE_FOCAL_MM35).focal_px >= rig.max_focal_px:
                break
            k *= 1.0 + 1e-4
        factor = w2 / ws
        img = np.clip(cv2.resize(img, (w2, h2), interpolation=cv2.INTER_CUBIC), 0.0, 1.0)
        dep = cv2.resize(dep, (w2, h2), interpolation=cv2.INTER_NEAREST)
        valid = cv2.resize(valid.astype(np.uint8), (w2, h2), interpolation=cv2.INTER_NEAREST)
        valid = valid.astype(bool)
    return (
        np.ascontiguousarray(img, dtype=DTYPE),
        np.ascontiguousarray(dep),
        np.ascontiguousarray(valid),
        factor,
    )


def simulate_phone(
    image,
    depth,
    *,
    phone: str | Phone = "s9plus",
    scale: float = 1.0,
    blur_px: float | None = None,
    rng=None,
    noise: float = DEFAULT_NOISE,
    rotation_deg=None,
    start_offset_s: float = 0.0,
    highlight_share: float = 0.01,
    cor=None,
    valid=None,
) -> PhoneCapture:
    """Simulate the tele and main photos of a phone blurred by one hand shake.

    Parameters
    ----------
    image : (Hs, Ws, 3) or (Hs, Ws) float array, sRGB-encoded, [0, 1]
        Sharp source image covering the field of view of a 26 mm-equivalent lens
        (:data:`dualdeblur.synth.SOURCE_FOCAL_MM35`); any aspect (it is cut to the
        main photo's, centred) and any size (it is enlarged, bicubic, when the
        tele would see it at more than its resolution).
    depth : (Hs, Ws) float array, metres
        Its depth (finite, > 0).
    phone : str or Phone
        A name of :data:`PHONES` or a :class:`Phone` (:func:`generic_phone`). Its
        main lens must not be wider than the source (``main_mm35 >= 26``).
    scale : float
        Photo size as a fraction of the phone's full size (0.25: 1008 x 756 for a
        12 MP phone); focal lengths follow from the 35 mm equivalents.
    blur_px : float, pixels, optional
        Largest image motion on the tele photo over its exposure; default
        :data:`FULL_SCALE_BLUR_PX` times ``scale``.
    rng : int or numpy.random.Generator, optional
        Seed of the rotation draw, the trajectory and the noise (in that order).
    noise : float
        Standard deviation of white Gaussian noise in linear light, levels of 255
        of the white level.
    rotation_deg : (3,) degrees, optional
        The tele's rotation from the main (rotation vector); default each axis
        drawn uniformly in +-:data:`ROTATION_DRAW_DEG` from ``rng``.
    start_offset_s : float, seconds
        The tele's exposure start minus the main's.
    highlight_share : float in [0, 0.5]
        Share of the sharp main view's pixels the gain puts at the white level.
    cor : (3,) metres, optional
        Centre of rotation, main frame; default :data:`dualdeblur.synth.DEFAULT_COR`.
    valid : (Hs, Ws) bool, optional
        Where the source depth was measured (kept, fitted like the source, in
        the truth's ``source_depth_valid`` mask).

    Returns
    -------
    PhoneCapture
        ``truth.info`` holds the settings and measures (``gain``,
        ``psnr_blurred_tele`` / ``_main`` in dB on the sRGB-encoded photos,
        ``saturated_share_tele`` / ``_main``, ``rotation_deg``, ...).

    Raises
    ------
    ValueError
        Bad settings or inputs (the message names them).
    """
    ph = as_phone(phone)
    scale = _positive("scale", scale)
    share = _positive("highlight_share", highlight_share, allow_zero=True)
    if share > 0.5:
        raise ValueError(f"highlight_share must be at most 0.5, got {share:g}")
    if ph.main_mm35 < SOURCE_FOCAL_MM35 - 1e-9:
        raise ValueError(
            f"the main lens ({ph.main_mm35:g} mm) sees more than the source image "
            f"({SOURCE_FOCAL_MM35:g} mm-equivalent); give a phone whose main is at least "
            f"{SOURCE_FOCAL_MM35:g} mm"
        )
    if blur_px is None:
        blur_px = FULL_SCALE_BLUR_PX * scale
    blur_px = _positive("blur_px", blur_px, allow_zero=True)
    noise = _positive("noise", noise, allow_zero=True)
    seed = int(rng) if isinstance(rng, int | np.integer) and not isinstance(rng, bool) else None
    rng = np.random.default_rng(rng)
    if rotation_deg is None:
        rotation_deg = rng.uniform(-ROTATION_DRAW_DEG, ROTATION_DRAW_DEG, 3)
    rotation_deg = _vector3("rotation_deg", rotation_deg)
    rig = phone_rig(
        ph,
        scale=scale,
        rotation_deg=rotation_deg,
        start_offset_s=start_offset_s,
        cor=DEFAULT_COR if cor is None else cor,
    )

    img, dep = check_source(image, depth)
    given_valid = valid is not None
    mask = np.ones(dep.shape, bool) if valid is None else np.asarray(valid, bool)
    if mask.shape != dep.shape:
        raise ValueError(f"valid is {mask.shape[::-1]} but the depth is {dep.shape[::-1]}")
    source_size = (img.shape[1], img.shape[0])
    lin, dep, mask, enlarged = _fit_source(srgb_to_linear(img), dep, mask, rig)

    # Blur (linear in the image) the linear source as it is, then apply the gain:
    # the same as blurring the brightened scene, whose highlights pass 1.0.
    cap = simulate(
        lin,
        dep,
        rig=rig,
        blur_px=blur_px,
        rng=rng,
        noise=0.0,
        valid=mask if given_valid else None,
    )
    t = cap.truth
    peak = np.max(t.wide, axis=2)
    level = float(np.quantile(peak, 1.0 - share)) if share > 0 else float(peak.max())
    if not level > 0:
        raise ValueError("the image is black: no gain brings its highlights to the white level")
    gain = 1.0 / level

    photos, sharp, masks = {}, {}, dict(t.masks)
    info = dict(t.info)
    for photo, lens in _PHOTOS.items():
        b = getattr(cap, lens).astype(np.float64) * gain
        if noise > 0:
            b += rng.normal(0.0, noise / 255.0, b.shape)
        saturated = np.any(b >= 1.0, axis=2)
        masks[f"saturated_{lens}"] = saturated
        photos[photo] = linear_to_srgb(b)  # clips to [0, 1]
        sharp[lens] = linear_to_srgb(getattr(t, lens).astype(np.float64) * gain)
        info[f"saturated_share_{photo}"] = float(saturated.mean())
    for photo, lens in _PHOTOS.items():
        info.pop(f"psnr_blurred_{lens}", None)  # of the linear views: replaced
        info[f"psnr_blurred_{photo}"] = psnr(photos[photo], sharp[lens])
        info[f"extent_px_{photo}"] = info.pop(f"extent_px_{lens}")
    times = capture_times(start_offset_s)
    info.update(
        {
            "config": "phone",
            "phone": ph.name,
            "scale": scale,
            "gain": gain,
            "highlight_share": share,
            "rotation_deg": rotation_deg.tolist(),
            "start_offset_s": float(start_offset_s),
            "source_size": list(source_size),
            "source_enlarged": enlarged,
            "noise_sigma_255": noise,
            "noise_space": "linear",
        }
    )
    if seed is not None:
        info["seed"] = seed
    truth = replace(t, narrow=sharp["narrow"], wide=sharp["wide"], masks=masks, info=info)
    exif = {}
    for photo, lens in _PHOTOS.items():
        ln = rig.lens(lens)
        exif[photo] = exif_block(
            make=ph.make,
            model=ph.model,
            focal_mm=getattr(ph, f"{photo}_focal_mm"),
            focal_mm35=getattr(ph, f"{photo}_mm35"),
            exposure_s=getattr(ph, f"{photo}_exposure_s"),
            datetime_original=times[photo]["datetime_original"],
            subsec=times[photo]["subsec"],
            width=ln.width,
            height=ln.height,
        )
    return PhoneCapture(
        tele=photos["tele"],
        main=photos["main"],
        rig=rig,
        truth=truth,
        phone=ph,
        exif=exif,
        timestamps=times,
    )


# ----------------------------------------------------------------------- disk
def _write_jpeg(path: Path, image: np.ndarray, exif: bytes, quality: int) -> None:
    pixels = np.rint(np.clip(np.asarray(image, np.float64), 0.0, 1.0) * 255).astype(np.uint8)
    with atomic_file(path, suffix=path.suffix) as tmp:
        Image.fromarray(pixels).save(
            tmp, format="JPEG", quality=int(quality), subsampling=0, exif=exif
        )


def write_phone_capture(cap: PhoneCapture, path, *, quality: int = PHONE_JPEG_QUALITY) -> Path:
    """Write a phone capture folder (whole or not at all; never overwrites).

    Layout::

        tele.jpg, main.jpg          the blurred photos (JPEG ``quality``, 4:4:4, EXIF)
        truth/rig.toml              the true rig (dualdeblur.camera), true COR included
        truth/narrow.png, wide.png  sharp views, sRGB-encoded, 16 bit
        truth/depth_narrow.npy, depth_wide.npy   float32 metres
        truth/poses.npy             (N, 3) rotation vectors of the MDFs (radians)
        truth/mdf_narrow.npy, mdf_wide.npy       (N,) MDFs on those poses
        truth/trajectory.npz        times (s), rotvecs (radians)
        truth/masks.npz             boolean masks (disocclusion, saturation, valid depth)
        truth/truth.json            phone, scale, gain, quality, COR, baseline,
                                    rotation_deg, exposures, start offset, EXIF
                                    times, blurred PSNRs, seed / scene if known

    Parameters
    ----------
    cap : PhoneCapture
    path : str or path-like
        Folder to create (must not exist, or be empty).
    quality : int
        JPEG quality, 1..100.

    Returns
    -------
    pathlib.Path
    """
    if isinstance(quality, bool) or not isinstance(quality, int | np.integer):
        raise ValueError(f"quality must be an integer in 1..100, got {quality!r}")
    if not 1 <= quality <= 100:
        raise ValueError(f"quality must be an integer in 1..100, got {quality!r}")
    path = Path(path)
    t = cap.truth
    with output_folder(path) as tmp:
        for photo in _PHOTOS:
            _write_jpeg(tmp / f"{photo}.jpg", getattr(cap, photo), cap.exif[photo], quality)
        r = cap.rig
        meta = {
            "phone": asdict(cap.phone),
            "quality": int(quality),
            "cor": t.cor.tolist(),
            "baseline": r.baseline.tolist(),
            "rotation_deg": np.degrees(r.rotation).tolist(),
            "exposure_tele": list(r.narrow.exposure),
            "exposure_main": list(r.wide.exposure),
            "timestamps": cap.timestamps,
        }
        td = write_truth(tmp / "truth", t, meta)
        write_rig(cap.rig, td / "rig.toml")
    return path


def read_phone_capture(path) -> PhoneCapture:
    """Read a folder written by :func:`write_phone_capture`.

    Returns
    -------
    PhoneCapture
        ``tele`` / ``main`` are the JPEGs' pixels (:func:`dualdeblur.photo.read_photo`,
        float32 sRGB-encoded), ``exif`` their EXIF blocks as stored, the rest as
        written (``truth.info`` is truth/truth.json).
    """
    path = Path(path)
    if not path.is_dir():
        raise FileNotFoundError(f"{path}: no such phone capture folder")
    td = path / "truth"
    truth = read_truth(td)
    meta = truth.info
    photos, exif = {}, {}
    for photo in _PHOTOS:
        photos[photo], pinfo = read_photo(path / f"{photo}.jpg")
        exif[photo] = pinfo.exif
    rig = read_rig(td / "rig.toml")
    p = dict(meta["phone"])
    p["tele_size"], p["main_size"] = tuple(p["tele_size"]), tuple(p["main_size"])
    return PhoneCapture(
        tele=photos["tele"],
        main=photos["main"],
        rig=rig,
        truth=truth,
        phone=Phone(**p),
        exif=exif,
        timestamps=meta["timestamps"],
    )
