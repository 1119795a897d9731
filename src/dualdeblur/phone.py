"""The phone workflow: a tele and a main photo in, sharp photos out, no rig file.

A phone's dual camera shoots a tele ("narrow") and a main ("wide") photo at
once. :func:`read_photos` reads the two files (:func:`dualdeblur.photo.read_photo`:
EXIF orientation applied), :func:`infer_rig` builds the rig from what the
photos say and show, and :func:`deblur_photos` deblurs the pair in linear light
and writes the result folder with the photos in their own format.

Where each value of the inferred rig comes from (:attr:`InferredRig.sources`):

==================  ===========================================================
main focal length   EXIF ``FocalLengthIn35mmFilm`` (or ``--focal-mm35``)
tele focal length   the photos: the focal ratio fitted to matched features
                    (:func:`dualdeblur.solve.placement.fit_placement`), checked
                    against the EXIF ratio when both focal lengths are known
lens rotation       the photos (the same fit)
exposure windows    EXIF ``ExposureTime`` (or ``--exposure``); the tele's start
                    relative to the main's from the sub-second capture times
                    (``DateTimeOriginal`` + ``SubSecTimeOriginal``) when both
                    photos have them, else equal starts (said so)
baseline            ``--baseline`` (default :data:`DEFAULT_BASELINE_M` to the
                    right): phone modules put the lenses about 1 cm apart
COR                 0, where DL-BMD starts
==================  ===========================================================

Conventions
-----------
The tele's position ``p`` is given relative to the main lens in metres, x to
the right and y down in the upright photos (``--baseline X Y``). The rig's
frame is the main lens's (:mod:`dualdeblur.camera`): a main-frame point ``X``
is at ``R (X - p)`` in the tele frame, so ``rig.baseline = -R p`` (its z, below
0.2 mm for a degree of rotation, is dropped). Photos are sRGB-encoded
(JPEG / PNG / TIFF): they are decoded to linear light for deblurring, where the
blur happens, and encoded again for writing (docs/photos.md).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import tomli_w
from scipy.spatial.transform import Rotation

from .camera import Lens, Rig, RigError, focal_px_from_mm35, mm35_from_focal_px
from .colour import linear_to_srgb, srgb_to_linear
from .io import prepare_output
from .photo import PhotoInfo, read_photo
from .pipeline import Result, Settings, deblur
from .results import write_result
from .solve.placement import Placement, fit_placement

__all__ = [
    "DEFAULT_BASELINE_M",
    "MAX_BRIGHTNESS_RATIO",
    "MAX_SHOT_GAP_S",
    "SIDE_RMS_RATIO",
    "InferredRig",
    "PhotoPair",
    "deblur_photos",
    "infer_rig",
    "read_photos",
    "rig_toml",
]

#: Default distance of the tele lens from the main lens, metres, to the right in
#: the upright photos: phone camera modules hold their lenses about 1 cm apart.
DEFAULT_BASELINE_M = 0.01
#: The side of the tele (the sign of the baseline) is read from the photos when the
#: fit with the other side has an across-baseline residual this many times larger.
SIDE_RMS_RATIO = 1.3
#: Two photos of one shot whose brightness (the median of the tele and of the main
#: photo's central part that the tele sees, in linear light) differs more than this
#: factor are refused: a dual camera meters both lenses for the same scene.
MAX_BRIGHTNESS_RATIO = 4.0
#: Two photos whose capture times differ by more than this (seconds) are not one
#: shot of a dual camera.
MAX_SHOT_GAP_S = 1.0


@dataclass(frozen=True)
class PhotoPair:
    """The tele and main photos as stored (sRGB-encoded values, upright).

    Attributes
    ----------
    tele, main : (H, W, 3) float32 ndarray in [0, 1], RGB
        A grey photo is repeated in three channels.
    tele_info, main_info : PhotoInfo
    """

    tele: np.ndarray
    main: np.ndarray
    tele_info: PhotoInfo
    main_info: PhotoInfo

    @property
    def infos(self) -> dict[str, PhotoInfo]:
        """``{"narrow": tele_info, "wide": main_info}``."""
        return {"narrow": self.tele_info, "wide": self.main_info}


def read_photos(tele, main) -> PhotoPair:
    """Read the tele and the main photo (JPEG, PNG, TIFF, RAW; EXIF orientation applied).

    Raises
    ------
    FileNotFoundError, dualdeblur.photo.PhotoError
        A missing, unreadable, truncated or unsupported file (one line naming it).
    """
    images, infos = [], []
    for path in (tele, main):
        img, info = read_photo(path)
        if img.ndim == 2:
            img = np.repeat(img[..., None], 3, axis=2)
        images.append(img)
        infos.append(info)
    return PhotoPair(images[0], images[1], infos[0], infos[1])


@dataclass(frozen=True)
class InferredRig:
    """A rig built from two photos, and where each value came from.

    Attributes
    ----------
    rig : Rig
    sources : dict of str
        Rig field -> its source, one line each (``"EXIF FocalLengthIn35mmFilm"``,
        ``"the photos (812 matched features)"``, ``"default (--baseline)"``).
    placement : Placement or None
        The fit of the tele in the main's view (None when a rig file was given).
    notes : list of str
        What the user should know (equal starts assumed, an ICC profile that is
        not sRGB, ...).
    """

    rig: Rig
    sources: dict
    placement: Placement | None = None
    notes: list = field(default_factory=list)


def _pair_of(value, flag: str):
    if value is None:
        return (None, None)
    try:
        a, b = value
    except (TypeError, ValueError):
        raise ValueError(f"{flag} takes two values (tele, main), got {value!r}") from None
    return (a, b)


def _focal_mm35(info: PhotoInfo, given) -> tuple[float | None, str]:
    """A photo's 35 mm-equivalent focal length and its source, or ``(None, "")``.

    From the flag, else EXIF FocalLengthIn35mmFilm, else EXIF FocalLength times
    the sensor's pixel density (FocalPlaneXResolution: the focal length in
    pixels, for a photo at the camera's resolution).
    """
    if given is not None:
        return float(given), "--focal-mm35"
    if info.focal_mm35:
        return float(info.focal_mm35), f"EXIF FocalLengthIn35mmFilm of {info.path.name}"
    if info.focal_mm and info.focal_plane_px_per_mm:
        f_px = info.focal_mm * info.focal_plane_px_per_mm
        return mm35_from_focal_px(f_px, info.width, info.height), (
            f"EXIF FocalLength {info.focal_mm:g} mm x FocalPlaneXResolution of {info.path.name}"
        )
    return None, ""


def _main_focal_mm35(info: PhotoInfo, given) -> tuple[float, str]:
    mm35, source = _focal_mm35(info, given)
    if mm35 is not None:
        return mm35, source
    raise RigError(
        f"{info.path}: no 35 mm-equivalent focal length in its EXIF "
        "(FocalLengthIn35mmFilm, or FocalLength with FocalPlaneXResolution); give it with "
        "--focal-mm35 TELE MAIN (mm), or a rig file with --rig"
    )


def _exposure(info: PhotoInfo, given, which: str) -> tuple[float, str]:
    if given is not None:
        t = float(given)
        if not (math.isfinite(t) and t > 0):
            raise RigError(f"--exposure {which} must be > 0 seconds, got {given!r}")
        return t, "--exposure"
    if info.exposure_s:
        return float(info.exposure_s), f"EXIF ExposureTime of {info.path.name}"
    raise RigError(
        f"{info.path}: no exposure time in its EXIF (ExposureTime); give both with "
        "--exposure TELE MAIN (seconds), or a rig file with --rig"
    )


def _tele_start(pair: PhotoPair, given) -> tuple[float, str, list[str]]:
    """The tele's exposure start minus the main's (seconds), its source and notes."""
    if given is not None:
        return float(given), "--tele-start", []
    t, m = pair.tele_info, pair.main_info
    if t.timestamp_s is not None and m.timestamp_s is not None:
        gap = t.timestamp_s - m.timestamp_s
        if abs(gap) > MAX_SHOT_GAP_S:
            raise RigError(
                f"{t.path.name} and {m.path.name} were taken {abs(gap):.3g} s apart (EXIF "
                "DateTimeOriginal): not one shot of the dual camera; give the tele and the "
                "main photo of one shot (or --tele-start S if the clocks are off)"
            )
        if t.has_subsec and m.has_subsec:
            return gap, "EXIF sub-second capture times", []
    return (
        0.0,
        "equal starts (no sub-second capture times)",
        [
            "the photos have no sub-second capture times: the two exposures are taken to "
            "start together (--tele-start S sets the offset)"
        ],
    )


def _position(position) -> tuple[np.ndarray, bool]:
    """The tele's position ``p`` (metres, main frame) and whether the user gave it."""
    if position is None:
        return np.array([DEFAULT_BASELINE_M, 0.0, 0.0]), False
    try:
        x, y = (float(v) for v in position)
    except (TypeError, ValueError):
        raise ValueError(f"--baseline takes two numbers X Y (metres), got {position!r}") from None
    p = np.array([x, y, 0.0])
    if not np.all(np.isfinite(p)) or not np.hypot(x, y) > 0:
        raise RigError(f"--baseline must be a non-zero offset X Y in metres, got {x:g} {y:g}")
    return p, True


def _fit_both_sides(pair: PhotoPair, p: np.ndarray, given: bool, f_w: float, guess, rng):
    """The placement fitted with the tele on either side along ``p``; the better side.

    The parallax of a near point points along the baseline ``-R p``, and the fit
    bounds it on that side; with the wrong side the bound drags the pan away
    and the across-baseline residual grows (docs/photos.md). Returns
    ``(placement, p, source)`` with ``p`` flipped when the photos say so.
    """
    fits = []
    for sign in (1.0, -1.0):
        d = -sign * p[:2]  # the baseline before the rotation; the fit rotates it
        fits.append(
            fit_placement(
                pair.tele,
                pair.main,
                focal_wide_px=f_w,
                focal_ratio_guess=guess,
                baseline_direction=d,
                rng=rng,
            )
        )
    as_given, flipped = fits
    clear = flipped.rms_px * SIDE_RMS_RATIO < as_given.rms_px
    cm = 100 * float(np.hypot(*p[:2]))
    if clear and given:
        x, y = p[:2] + 0.0
        raise RigError(
            f"the photos' parallax says the tele lens is on the other side than --baseline "
            f"{x:g} {y:g} puts it (across-baseline residual {as_given.rms_px:.2f} px against "
            f"{flipped.rms_px:.2f} px flipped): flip the sign, --baseline {0.0 - x:g} {0.0 - y:g}"
        )
    if clear:
        return flipped, -p, f"default distance {cm:g} cm (--baseline); side: the photos' parallax"
    if as_given.rms_px * SIDE_RMS_RATIO < flipped.rms_px:
        side = "side: the photos' parallax" if not given else "side confirmed by the parallax"
    else:
        side = "the photos do not tell the side (a far scene?): taken as given"
    source = "--baseline" if given else f"default: {cm:g} cm (--baseline)"
    return as_given, p, f"{source}; {side}"


def _check_brightness(pair: PhotoPair) -> None:
    """Refuse two photos whose exposures differ wildly (:data:`MAX_BRIGHTNESS_RATIO`).

    The main photo's central half on each axis stands for the tele's view (a
    tele of twice the focal length sees about that); medians in linear light.
    """
    h, w = pair.main.shape[:2]
    centre = pair.main[h // 4 : h - h // 4, w // 4 : w - w // 4]
    lin = {
        "tele": float(np.median(srgb_to_linear(pair.tele))),
        "main": float(np.median(srgb_to_linear(centre))),
    }
    lo, hi = sorted(lin.values())
    if hi > MAX_BRIGHTNESS_RATIO * max(lo, 1e-4):
        dark = min(lin, key=lin.get)
        info = pair.tele_info if dark == "tele" else pair.main_info
        raise RigError(
            f"the {dark} photo {info.path.name} is {hi / max(lo, 1e-4):.1f} times darker than "
            f"the other (more than {MAX_BRIGHTNESS_RATIO:g}x): not two photos of one shot of a "
            "dual camera; give the tele and the main photo taken together"
        )


def infer_rig(
    pair: PhotoPair,
    *,
    focal_mm35=None,
    exposure_s=None,
    tele_start_s: float | None = None,
    baseline_m=None,
    rng=0,
) -> InferredRig:
    """The rig of a photo pair from its EXIF, its images and the defaults.

    Parameters
    ----------
    pair : PhotoPair
    focal_mm35 : (tele, main) mm, optional
        35 mm-equivalent focal lengths, instead of the EXIF ones (either may be
        None: the tele's is only a check of the fitted focal ratio).
    exposure_s : (tele, main) seconds, optional
        Exposure times, instead of the EXIF ones.
    tele_start_s : float, seconds, optional
        The tele's exposure start minus the main's, instead of the capture times.
    baseline_m : (x, y) metres, optional
        The tele's position relative to the main lens, x right and y down in the
        upright photos; default :data:`DEFAULT_BASELINE_M` to the right.
    rng : int or numpy.random.Generator
        Seed of the feature fit's RANSAC (the same seed gives the same rig).

    Returns
    -------
    InferredRig

    Raises
    ------
    RigError
        A value that neither the EXIF nor a flag gives (the message names the
        flag), or capture times more than :data:`MAX_SHOT_GAP_S` apart.
    dualdeblur.solve.placement.PlacementError
        Photos that do not match (not one scene, swapped, the tele not inside
        the main's view, EXIF focal lengths the photos contradict).
    """
    t_mm, m_mm = _pair_of(focal_mm35, "--focal-mm35")
    t_exp, m_exp = _pair_of(exposure_s, "--exposure")
    ti, mi = pair.tele_info, pair.main_info
    sources, notes = {}, []
    for info in (ti, mi):
        if not info.is_srgb:
            notes.append(
                f"{info.path.name} has the ICC profile {info.icc_description!r}, not sRGB: "
                "processed as sRGB"
            )
    _check_brightness(pair)
    main_mm35, sources["wide.focal_px"] = _main_focal_mm35(mi, m_mm)
    hw_main = pair.main.shape[:2]
    f_w = focal_px_from_mm35(main_mm35, hw_main[1], hw_main[0])
    tele_mm35, _ = _focal_mm35(ti, t_mm)
    guess = None
    if tele_mm35:
        hw_t = pair.tele.shape[:2]
        guess = focal_px_from_mm35(tele_mm35, hw_t[1], hw_t[0]) / f_w
    p, given = _position(baseline_m)
    placement, p, sources["baseline"] = _fit_both_sides(pair, p, given, f_w, guess, rng)
    fitted = f"the photos ({placement.n_inliers} matched features)"
    sources["narrow.focal_px"] = fitted + (
        f"; EXIF focal ratio {guess:.4g}, fitted {placement.focal_ratio:.4g}" if guess else ""
    )
    sources["rotation_deg"] = fitted
    te, sources["narrow.exposure"] = _exposure(ti, t_exp, "TELE")
    me, sources["wide.exposure"] = _exposure(mi, m_exp, "MAIN")
    start, start_source, start_notes = _tele_start(pair, tele_start_s)
    sources["narrow.exposure"] += f", start: {start_source}"
    notes += start_notes
    rot = np.array(placement.rotation, np.float64)  # a copy: scipy refuses read-only arrays
    b = -(Rotation.from_rotvec(rot).as_matrix() @ p)
    b[2] = 0.0  # below 0.2 mm for a degree: the rig's lenses see one depth
    sources["cor"] = "0, where DL-BMD starts"
    hn, wn = pair.tele.shape[:2]
    hw, ww = hw_main
    narrow = Lens(wn, hn, placement.focal_ratio * f_w, exposure=(start, start + te), name="narrow")
    wide = Lens(ww, hw, f_w, exposure=(0.0, me), name="wide")
    rig = Rig(narrow, wide, baseline=b, cor=np.zeros(3), rotation=rot)
    return InferredRig(rig, sources, placement, notes)


def rig_toml(inferred: InferredRig) -> str:
    """The inferred rig as a rig file, each value's source in a comment above it."""
    lines = [
        "# dualdeblur rig inferred from two photos: wide lens = main = reference frame;",
        "# metres, pixels, seconds. Check and edit, then pass it back with --rig.",
        "# Sources:",
    ]
    lines += [f"#   {k}: {v}" for k, v in inferred.sources.items()]
    lines += [f"# Note: {n}" for n in inferred.notes]
    return "\n".join(lines) + "\n" + tomli_w.dumps(inferred.rig.to_dict())


def deblur_photos(
    pair: PhotoPair,
    rig: Rig,
    out,
    *,
    settings: Settings | None = None,
    progress: Callable[[str], None] | None = None,
    linear: bool = True,
    quality: int | None = None,
    meta: dict | None = None,
    rig_text: str | None = None,
) -> Result:
    """Deblur a photo pair and write its result folder, the photos in their own format.

    Parameters
    ----------
    pair : PhotoPair
    rig : Rig
        From :func:`infer_rig` or a rig file; its lenses' sizes are the photos'.
    out : str or Path
        The result folder: it must not exist, or be empty (checked first).
    settings : Settings, optional
    progress : callable(str), optional
    linear : bool
        Decode sRGB-encoded photos to linear light before deblurring and encode
        the results again (the blur happens in linear light). False deblurs the
        stored values as they are.
    quality : int, optional
        JPEG quality of JPEG results (default :data:`dualdeblur.photo.JPEG_QUALITY`).
    meta : dict, optional
        Extra entries for ``result.json``.
    rig_text : str, optional
        The ``rig.toml`` to write beside the results (default: the rig itself).

    Returns
    -------
    Result
        With linear-light images when ``linear`` (the files hold them encoded).

    Notes
    -----
    The result folder is that of :func:`dualdeblur.results.write_result`, with
    ``tele.<ext>`` and ``main.<ext>`` (each in its photo's format and bit
    depth, EXIF carried over with the orientation reset) in place of
    ``narrow.png`` and ``wide.png``, and the ``rig.toml`` that was used.
    """
    prepare_output(out).rmdir()  # refuse an existing output before any work
    for which, img in (("narrow", pair.tele), ("wide", pair.main)):
        lens = rig.lens(which)
        if img.shape[:2] != lens.shape:
            name = pair.infos[which].path
            raise RigError(
                f"{name} is {img.shape[1]}x{img.shape[0]} but the rig's {which} lens is "
                f"{lens.width}x{lens.height}; fix the rig or give the right photo"
            )
    _check_brightness(pair)
    decode = {k: linear and pair.infos[k].encoding == "srgb" for k in ("narrow", "wide")}
    src = {"narrow": pair.tele, "wide": pair.main}
    work = {k: srgb_to_linear(v) if decode[k] else v for k, v in src.items()}
    res = deblur(work["narrow"], work["wide"], rig, settings=settings, progress=progress)
    shown = {
        k: linear_to_srgb(getattr(res, k))
        if decode[k] or pair.infos[k].encoding == "linear"
        else getattr(res, k)
        for k in ("narrow", "wide")
    }
    blurred_shown = {
        k: src[k] if pair.infos[k].encoding == "srgb" else linear_to_srgb(src[k])
        for k in ("narrow", "wide")
    }
    names = {"narrow": "tele", "wide": "main"}
    photos = {}
    for k, info in pair.infos.items():
        suffix = info.path.suffix.lower() if info.format != "RAW" else ".tif"
        photos[k] = (f"{names[k]}{suffix}", shown[k], info)
    doc = {
        "inputs": [str(pair.tele_info.path), str(pair.main_info.path)],
        "colour": "linear light" if any(decode.values()) else "as stored",
    }
    doc.update(meta or {})
    write_result(
        res,
        out,
        blurred=blurred_shown,
        meta=doc,
        rig=rig,
        photos=photos,
        quality=quality,
        extra_files={"rig.toml": rig_text or tomli_w.dumps(rig.to_dict())},
    )
    return res
